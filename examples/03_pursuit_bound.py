"""A hand-written pursuit controller against the evasive target: how fast a target can be caught.

    python examples/03_pursuit_bound.py [--speeds 0.9,0.95,1.0] [--epochs 1000] [--seed 1]

Not evolved: the MAV (architecture 4's sensors and rotations: yaw and pitch, continuous input)
turns at its full rate towards the target whenever the target is off its nose (proportional
pursuit, saturated at 1 degree per step) and fires exactly when the target is within its radius.
It is the best a pursuer without foresight can do with these sensors, and it bounds what evolution
can expect from a pursuing controller: for each target speed (as a fraction of the MAV's) it prints
the success rate, how the epochs end and the closest approach. The vector env (``mav/Evasive-v0``)
steps the kernel's own code, so the target flees exactly as in evolution (docs/model.md §6.2).
"""

from __future__ import annotations

import argparse

import gymnasium
import numpy as np

import mav.envs  # noqa: F401 -- registers the ids
from mav.shared import kernel as K


def pursue(obs: np.ndarray, fire_at: float, gain: float = 60.0) -> np.ndarray:
    """Actions (N, 3): yaw and pitch towards the target (saturated), fire within ``fire_at`` (a
    distance input, d over the box diagonal)."""
    act = np.empty((obs.shape[0], 3))
    act[:, 0] = np.clip(gain * obs[:, 0], -1.0, 1.0)
    act[:, 1] = np.clip(gain * obs[:, 1], -1.0, 1.0)
    act[:, 2] = np.where(obs[:, 3] <= fire_at, 1.0, -1.0)
    return act


def run(speed: float, epochs: int, seed: int) -> dict:
    env = gymnasium.make_vec("mav/Evasive-v0", num_envs=epochs, vectorization_mode="vector_entry_point",
                             arch=4, target_speed_fraction=speed)
    obs, info = env.reset(seed=seed)
    diag = float(np.median(info["distance"] / obs[:, 3]))  # the distance input is d / diagonal
    radius = env.unwrapped.scenario.target_radius_gu
    ending = np.full(epochs, -1)
    closest = np.asarray(info["distance"], dtype=float).copy()
    while (ending < 0).any():
        obs, _r, term, trunc, info = env.step(pursue(obs, radius / diag))
        live = ending < 0
        done = (term | trunc) & live
        closest[live] = np.minimum(closest[live], np.asarray(info["distance"])[live])
        ending[done] = np.asarray(info["ending"])[done]  # the first episode of each env counts
    env.close()
    kinds, counts = np.unique(ending, return_counts=True)
    return {"speed": speed, "success_rate": float(np.mean(ending == K.HIT)),
            "endings": {K.ENDING_NAMES[k]: int(c) for k, c in zip(kinds, counts, strict=True)},
            "closest_median_gu": float(np.median(closest)), "closest_p10_gu": float(np.percentile(closest, 10))}


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", default="0.9,0.95,1.0", help="target speeds, fractions of the MAV's")
    ap.add_argument("--epochs", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    out = []
    for s in (float(x) for x in args.speeds.split(",")):
        r = run(s, args.epochs, args.seed)
        out.append(r)
        print(f"target at {s:g} x the MAV's speed: success {100 * r['success_rate']:.1f}%  endings {r['endings']}  "
              f"closest approach median {r['closest_median_gu']:.1f} GU (10th percentile {r['closest_p10_gu']:.1f})")
    return out


if __name__ == "__main__":
    main()
