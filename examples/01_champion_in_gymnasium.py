"""Fly a mav champion through the Gymnasium vector env and compare with `mav evaluate`.

    python examples/01_champion_in_gymnasium.py [--file saved_individuals/static_arch5.json] [--epochs 1000]

The champion's network (``mav.envs.ChampionPolicy``) drives ``mav/Static-v0`` (or ``mav/Evasive-v0``)
from the epochs ``mav evaluate FILE --epochs E --seed S`` measures; the success rates and the
endings are the same, since the env is stepped by the kernel's own step code.
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np

import mav.envs  # noqa: F401 -- registers the ids
from mav.envs import ChampionPolicy
from mav.shared import kernel as K
from mav.shared.evaluate import evaluate_individual, evaluation_starts
from mav.shared.individual import load_individual


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default="saved_individuals/static_arch5.json")
    ap.add_argument("--epochs", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    ind = load_individual(args.file)
    exp = ind.experiment
    if exp.scenario.kind == "team":
        raise SystemExit("the vector env runs the static and evasive scenarios; see MavTeamEnv for teams")
    env_id = {"static": "mav/Static-v0", "evasive": "mav/Evasive-v0"}[exp.scenario.kind]
    E = args.epochs
    starts = evaluation_starts(exp, epochs=E, seed=args.seed)
    env = gymnasium.make_vec(env_id, num_envs=E, vectorization_mode="vector_entry_point",
                             arch=exp.architecture, scenario=exp.scenario)
    policy = ChampionPolicy(ind, batch=E)
    t = time.perf_counter()
    obs, _ = env.reset(options={"starts": starts})
    done = np.zeros(E, dtype=bool)
    ending = np.zeros(E, dtype=int)
    n_steps = 0
    while not done.all():
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        new = terminated & ~done
        ending[new] = info["ending"][new]
        done |= terminated
        n_steps += 1
    secs = time.perf_counter() - t
    env_rate = float(np.mean(ending == K.HIT))
    ev = evaluate_individual(ind, epochs=E, seed=args.seed)
    print(f"{args.file}: {E} epochs (seed {args.seed})")
    print(f"  through {env_id}: success {100 * env_rate:.1f}%  ({n_steps} vector steps, {secs:.2f} s)")
    print(f"  mav evaluate:          success {100 * ev.success_rate:.1f}%")
    return {"env_success_rate": env_rate, "evaluate_success_rate": ev.success_rate}


if __name__ == "__main__":
    main()
