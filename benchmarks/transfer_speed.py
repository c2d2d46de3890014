"""The 6-DoF flight model's speed (docs/model.md §13.5), on one core.

    taskset -c 0 python3 benchmarks/transfer_speed.py [--rounds 3] [--epochs 10] [--json out.json]

Three figures, each the best of ``--rounds``: JSBSim alone flying mav_wing at its trim (simulated
seconds per wall second); the same with mav's autopilot at every JSBSim step; whole static epochs
of the shipped ``static_arch5.json`` champion (sensors, network and mapping every tick) from starts
drawn with seed 1, as simulated seconds and epochs per wall second. Also the time to load and trim
the airframe.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from mav.shared.individual import load_individual
from mav.shared.simulate import sample_starts
from mav.transfer import Autopilot, AutopilotCommand, AutopilotConfig, Flight, fly_epoch
from mav.transfer.autopilot import fly_for

START = (500.0, 100.0, 500.0)
CHAMPION = Path(__file__).resolve().parent.parent / "saved_individuals" / "static_arch5.json"


def jsbsim_alone(seconds: float = 60.0) -> float:
    flight = Flight(START, (1.0, 0.0, 0.0))
    t = time.perf_counter()
    flight.run_steps(round(seconds / flight.config.fdm_dt_s))
    return seconds / (time.perf_counter() - t)


def with_autopilot(seconds: float = 60.0) -> float:
    flight = Flight(START, (1.0, 0.0, 0.0))
    ap = Autopilot(AutopilotConfig(), flight.trim, flight.config.cruise_mps)
    t = time.perf_counter()
    fly_for(flight, ap, AutopilotCommand(turn_rate_rad_s=math.radians(5.0)), seconds)
    return seconds / (time.perf_counter() - t)


def load_and_trim() -> float:
    t = time.perf_counter()
    Flight(START, (1.0, 0.0, 0.0))
    return time.perf_counter() - t


def epochs(n: int) -> tuple[float, float]:
    ind = load_individual(CHAMPION)
    sc, arch, g = ind.experiment.scenario, ind.experiment.architecture, ind.genome_array
    st = sample_starts(sc, arch, n, np.random.default_rng(1))
    fly_epoch(g, sc, arch, st.mav_pos[0, 0], st.mav_azimuth_rad[0, 0], st.target_pos[0])  # compile the sensors
    t, sim = time.perf_counter(), 0.0
    for e in range(n):
        sim += fly_epoch(g, sc, arch, st.mav_pos[e, 0], st.mav_azimuth_rad[e, 0], st.target_pos[e]).time_s
    wall = time.perf_counter() - t
    return sim / wall, n / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    runs = [epochs(args.epochs) for _ in range(args.rounds)]
    out = {
        "jsbsim_sim_s_per_wall_s": max(jsbsim_alone() for _ in range(args.rounds)),
        "autopilot_sim_s_per_wall_s": max(with_autopilot() for _ in range(args.rounds)),
        "load_and_trim_ms": 1000 * min(load_and_trim() for _ in range(args.rounds)),
        "epoch_sim_s_per_wall_s": max(r[0] for r in runs),
        "epochs_per_s": max(r[1] for r in runs),
    }
    for k, v in out.items():
        print(f"{k:28s} {v:10.1f}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
