"""The kernel's speed under each reading of the model (docs/model.md §10.8), against the default's.

    python3 benchmarks/readings_speed.py [--generations 40] [--rounds 5] [--json out.json]

For the static target (architecture 5, discrete inputs; architecture 11, continuous, for the input
scales) and the team (architecture 1), a population of random genomes (the benchmark's, as
``mav bench`` draws them) flies generation-shaped batches (population 30 x 4 epochs, new epochs
every generation) under the default readings and under each non-default choice of one reading, on
one thread; agent-steps per second of the kernel call, the best of ``--rounds`` rounds, the
readings interleaved round by round. Prints each reading's speed and its ratio to the default's.
"""

from __future__ import annotations

import argparse
import json
import time

import numba

from mav.shared import seeding
from mav.shared.config import Architecture, Scenario
from mav.shared.network import genome_length
from mav.shared.scenarios.base import READINGS
from mav.shared.simulate import sample_starts, simulate

CASES = (("static", 5, ("roll_coupling", "rotation_order", "yaw_axis", "discrete_roll")),
         ("static", 11, ("angle_scale", "distance_scale")),
         ("team", 1, ("rotation_order", "yaw_axis", "discrete_roll")))


def _rate(sc, arch, generations, seed):
    G = genome_length(arch, sc.n_inputs)
    steps, secs = 0, 0.0
    for g in range(generations):
        pop = seeding.stream(777, seeding.INIT, g).uniform(-10.0, 10.0, (30, G))
        starts = sample_starts(sc, arch, 4, seeding.stream(seed, seeding.EPOCHS, g))
        t = time.perf_counter()
        res, _ = simulate(pop, sc, arch, starts)
        secs += time.perf_counter() - t
        steps += res.agent_steps
    return steps / secs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json")
    a = ap.parse_args()
    numba.set_num_threads(1)
    report = {}
    for kind, n, names in CASES:
        arch = Architecture.from_number(n)
        variants = {"default": {}}
        for name in names:
            for choice in READINGS[name][1:]:
                variants[f"{name}={choice}"] = {name: choice}
        scs = {k: Scenario(kind=kind, **v) for k, v in variants.items()}
        for sc in scs.values():
            _rate(sc, arch, 1, 0)  # compile
        best = dict.fromkeys(scs, 0.0)
        for r in range(a.rounds):
            for k, sc in scs.items():
                best[k] = max(best[k], _rate(sc, arch, a.generations, 100 + r))
        case = f"{kind}/arch{n}"
        report[case] = {k: {"agent_steps_per_s": v, "vs_default": v / best["default"]} for k, v in best.items()}
        for k, v in best.items():
            print(f"{case:13s} {k:34s} {v / 1e6:6.2f} M agent-steps/s  {v / best['default']:5.2f}x", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
