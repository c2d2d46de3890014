"""Train a PPO policy (Stable-Baselines3) on ``mav/Static-v0`` and compare it with the GA's champion.

    pip install stable-baselines3          # an optional extra: not a dependency of mav or its tests
    python examples/02_train_ppo_sb3.py [--arch 5] [--timesteps 2000000] [--shaping 1.0]

Trains on ``mav.envs.DistanceShaping(mav/Static-v0)`` (the paper's fitness paid at the end plus a
potential-based distance term), then measures the deterministic policy's success rate on 1,000
fresh epochs (``evaluation_starts``, seed 1, the epochs ``mav evaluate --epochs 1000 --seed 1``
uses) next to the shipped GA champion of the same architecture.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium
import numpy as np

import mav.envs  # noqa: F401 -- registers the ids
from mav.envs import DistanceShaping
from mav.shared.evaluate import evaluate_individual, evaluation_starts
from mav.shared.individual import load_individual

ROOT = Path(__file__).resolve().parents[1]


def success_rate(model, arch: int, epochs: int = 1000, seed: int = 1) -> float:
    """The trained policy's success rate on the epochs of ``mav evaluate --epochs 1000 --seed 1``."""
    ind = load_individual(ROOT / "saved_individuals" / f"static_arch{arch}.json")
    starts = evaluation_starts(ind.experiment, epochs=epochs, seed=seed)
    env = gymnasium.make("mav/Static-v0", arch=arch, scenario=ind.experiment.scenario)
    hits = 0
    for e in range(epochs):
        obs, _ = env.reset(options={"starts": starts, "epoch": e})
        terminated = False
        while not terminated:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, _, info = env.step(action)
        hits += info["ending"] == "success"
    return hits / epochs


def main() -> None:
    from stable_baselines3 import PPO  # the optional extra
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arch", type=int, default=5, choices=[1, 5, 11])
    ap.add_argument("--timesteps", type=int, default=2_000_000)
    ap.add_argument("--shaping", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    def make_env():  # SB3's make_vec_env asks for render_mode="rgb_array", which mav.envs does not draw
        return Monitor(DistanceShaping(gymnasium.make("mav/Static-v0", arch=args.arch), scale=args.shaping))

    venv = DummyVecEnv([make_env] * 8)
    venv.seed(args.seed)
    model = PPO("MlpPolicy", venv, seed=args.seed, verbose=1, n_steps=1024, gamma=0.999)
    model.learn(total_timesteps=args.timesteps)
    rate = success_rate(model, args.arch)
    ga = evaluate_individual(load_individual(ROOT / "saved_individuals" / f"static_arch{args.arch}.json"),
                             epochs=1000, seed=1)
    print(f"PPO ({args.timesteps} steps): success {100 * rate:.1f}% on 1,000 fresh epochs; "
          f"GA champion (arch {args.arch}): {100 * ga.success_rate:.1f}%")
    np.save(f"ppo_static_arch{args.arch}_rate.npy", np.array([rate]))


if __name__ == "__main__":
    main()
