"""The kernel's cold compile, per path: seconds and peak memory, each in a fresh process and cache.

    python3 benchmarks/compile_cost.py                  # every path, one process each, then all in one
    python3 benchmarks/compile_cost.py --paths static team --no-all
    python3 benchmarks/compile_cost.py --json out.json

A path is what one kind of run compiles: the main job (static target on the lanes), the evasive
target and the team on the lanes, the scalar drivers (``simulate(lanes=False)``), a replay
(recording), the city, a non-default reading, the perturbations (docs/model.md §14), and the envs'
stepper. Each runs in a child process
with an empty ``NUMBA_CACHE_DIR``; the figures are the wall time of the path's first call (its
compile, and a batch of a few episodes), numba's own compile time from its event API
(``numba.core.event``, the ``numba:compile`` events of top-level calls), and the child's peak
resident memory (``ru_maxrss``). ``--all`` (the default) adds one process that runs every path in
turn: the cost of ``mav warm``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

PATHS = ("static", "evasive", "team", "static-scalar", "team-scalar", "record", "record-team", "city",
         "team-city", "reading", "perturbed", "env")


def _run_path(name: str) -> None:
    """In the child: run path ``name`` once (a few episodes)."""
    import numpy as np

    from mav.evolver.bench import packaged_individual
    from mav.shared import seeding
    from mav.shared.simulate import sample_starts, simulate

    if name == "env":
        from mav.envs import MavVectorEnv

        env = MavVectorEnv("static", 4)
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape))
        return
    kind = {"static-scalar": "static", "team-scalar": "team", "record": "static", "record-team": "team",
            "reading": "static", "team-city": "team", "perturbed": "static"}.get(name, name)
    ind = packaged_individual(kind)
    exp = ind.experiment
    sc, arch = exp.scenario, exp.architecture
    if name == "team-city":
        from mav.shared.scenarios.base import World
        from mav.shared.scenarios.city import City

        sc = sc.model_copy(update={"world": World(city=City())})  # a team in the default city: two more inputs
        sc = type(sc).model_validate(sc.model_dump())
        ind = None
    if name == "reading":
        sc = sc.model_copy(update={"yaw_axis": "world"})
    if name == "perturbed":  # every perturbation on (docs/model.md §14)
        sc = type(sc).model_validate({**sc.model_dump(), "perturb_sensor_noise_deg": 2.0, "perturb_sensor_noise_gu": 2.0,
                                      "perturb_rotation_lag_steps": 3.0, "perturb_turn_rate_spread": 0.2,
                                      "perturb_speed_spread": 0.1, "perturb_wind_gu_per_step": 0.2,
                                      "perturb_gust_gu_per_step": 0.1})
    starts = sample_starts(sc, arch, 4, seeding.stream(1, 0))
    if ind is None:
        from mav.shared.network import genome_length

        g = seeding.stream(1, 1).uniform(-1.0, 1.0, (2, genome_length(arch, sc.n_inputs)))
    else:
        g = np.tile(ind.genome_array, (2, 1))
    simulate(g, sc, arch, starts, record=name.startswith("record"), lanes=not name.endswith("scalar"))


def child(names: list[str]) -> None:
    import resource

    from numba.core import event

    t0 = time.perf_counter()
    import mav.shared.simulate  # noqa: F401 -- the import's own cost, apart

    out = {"import_s": time.perf_counter() - t0, "paths": {}}
    for name in names:
        with event.install_recorder("numba:compile") as rec:
            t = time.perf_counter()
            _run_path(name)
            wall = time.perf_counter() - t
        # numba:compile events nest (a callee compiles inside its caller): the outermost ones' sum is
        # numba's compile time; each function's own time is its span less its callees'
        stack, numba_s, own = [], 0.0, {}
        for ts, ev in rec.buffer:
            if ev.is_start:
                stack.append([ts, 0.0])
            else:
                start, inner = stack.pop()
                span = ts - start
                fn = ev.data["dispatcher"].py_func
                key = f"{fn.__module__.rsplit('.', 1)[-1]}.{fn.__qualname__}"
                own[key] = own.get(key, 0.0) + span - inner
                if stack:
                    stack[-1][1] += span
                else:
                    numba_s += span
        top = dict(sorted(own.items(), key=lambda kv: -kv[1])[:int(os.environ.get("MAV_COMPILE_TOP", 8))])
        out["paths"][name] = {"wall_s": wall, "numba_compile_s": numba_s, "own_s": top}
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def measure(names: list[str]) -> dict:
    with tempfile.TemporaryDirectory(prefix="mav-compile-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        t = time.perf_counter()
        r = subprocess.run([sys.executable, __file__, "--child", *names], env=env, capture_output=True, text=True)
        total = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"compile_cost: path {' '.join(names)} failed:\n{r.stderr[-3000:]}")
    res = json.loads(r.stdout.strip().splitlines()[-1])
    res["process_s"] = total
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", nargs="+", choices=PATHS, default=list(PATHS))
    ap.add_argument("--no-all", action="store_true", help="skip the one process that runs every path")
    ap.add_argument("--json", help="write the figures to this file")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child(a.child)
        return
    report: dict = {"paths": {}}
    print(f"{'path':14s} {'first call s':>12s} {'numba s':>8s} {'process s':>9s} {'peak MB':>8s}", flush=True)
    for name in a.paths:
        r = measure([name])
        p = r["paths"][name]
        report["paths"][name] = {**p, "process_s": r["process_s"], "peak_rss_mb": r["peak_rss_mb"]}
        print(f"{name:14s} {p['wall_s']:12.1f} {p['numba_compile_s']:8.1f} {r['process_s']:9.1f} "
              f"{r['peak_rss_mb']:8.0f}   " + ", ".join(f"{k} {v:.1f}" for k, v in p["own_s"].items() if v >= 0.5),
              flush=True)
    if not a.no_all:
        r = measure(list(a.paths))
        wall = sum(p["wall_s"] for p in r["paths"].values())
        report["all"] = {"wall_s": wall, "process_s": r["process_s"], "peak_rss_mb": r["peak_rss_mb"],
                         "paths": r["paths"]}
        print(f"{'all, one proc':14s} {wall:12.1f} {'':8s} {r['process_s']:9.1f} {r['peak_rss_mb']:8.0f}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
