"""Compare the numba kernel's per-core speed with a plain scalar C port compiled with gcc -O3.

    python benchmarks/compare_c.py [--scenario static|evasive|team] [--epochs N] [--repeats 5]
        [--arch N] [--individual FILE] [--libm] [--cflags FLAGS] [--json]

For each scenario (default: all three in turn), both run the same epochs, timed in process CPU
time, one thread each, with the scenario's shipped evolved controller and with a population of
random genomes (``--arch N``: the random population only, of architecture N). The outcomes must
match exactly: every MAV's steps, ending and final distance to the target (bit for bit), and
every episode's outcome. Prints agent-steps/s of each (best of the repeats), the ratio numba / C
and whether the outcomes are identical; exits 1 if any differ. ``--libm`` compiles the C port
with libm's sin, cos, tanh and atan2 in place of its copy of ``kernel.fmath``, to check it
against a kernel from before the switch to fmath.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from mav.evolver.bench import packaged_individual
from mav.shared import seeding
from mav.shared.config import Architecture
from mav.shared.individual import load_individual
from mav.shared.kernel import kernel_params
from mav.shared.kernel.params import KIND_CODES
from mav.shared.simulate import flee_directions, sample_starts, simulate

HERE = Path(__file__).resolve().parent
SCENARIOS = ("static", "evasive", "team")
# epochs of the evolved controller per scenario by default (the random population gets 1/50 of
# them, at least 4): each C run takes some 0.1-0.5 s, the three scenarios together ~20 s
DEFAULT_EPOCHS = {"static": 5000, "evasive": 5000, "team": 1000}


def write_input(path: Path, genomes, exp, starts, repeats: int) -> None:
    sc, arch = exp.scenario, exp.architecture
    p = kernel_params(sc, arch)
    dirs = flee_directions(not arch.pitch)  # the kernel's candidates (simulate passes the same)
    header = np.array([p.kind, genomes.shape[0], starts.n_epochs, p.team_size, genomes.shape[1], dirs.shape[0],
                       p.n_in, p.n_rot, p.n_hidden, p.memory, p.discrete, p.pitch, p.roll, p.energy_steps,
                       p.damage_duration_steps, repeats], dtype="<i8")
    params = np.array([p.size_x_gu, p.size_y_gu, p.size_z_gu, p.diagonal_gu, p.target_radius_gu,
                       p.speed_gu_per_step, p.max_rotation_rad, p.yaw_roll_coupling, p.tan_deadband,
                       p.angle_divisor, p.distance_divisor, p.target_speed_gu_per_step, p.detection_radius_gu,
                       p.detection_probability, p.teammate_radius_gu], dtype="<f8")
    with path.open("wb") as f:
        for arr in (header, params, genomes, dirs, starts.mav_pos, starts.mav_azimuth_rad, starts.target_pos,
                    starts.target_seed.astype(np.uint64)):
            f.write(np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("<")).tobytes())


def check_supported(exp) -> None:
    """The C port has the default readings and no city only."""
    sc = exp.scenario
    p = kernel_params(sc, exp.architecture)
    if sc.kind not in SCENARIOS:
        raise SystemExit(f"the C port covers the {', '.join(SCENARIOS)} scenarios, not {sc.kind}")
    if sc.world.city is not None or not p.default_kinematics or p.discrete_roll != 0:
        raise SystemExit("the C port covers the default readings without a city only")


def run_scenario(kind: str, exe: Path, tmp: Path, args) -> list[dict]:
    """Time and check one scenario's cases; one result dict per case."""
    ind = load_individual(args.individual) if args.individual else packaged_individual(kind)
    exp = ind.experiment
    if exp.scenario.kind != kind:
        raise SystemExit(f"{args.individual} is a {exp.scenario.kind}-scenario individual, not {kind}")
    if args.arch:  # the random population only, of another architecture
        exp = exp.model_copy(update={"architecture": Architecture.from_number(args.arch)})
    check_supported(exp)
    sc, arch = exp.scenario, exp.architecture
    n_epochs = args.epochs or DEFAULT_EPOCHS[kind]
    starts = sample_starts(sc, arch, n_epochs, seeding.stream(2024, seeding.EVALUATION))
    rng = np.random.default_rng(0)
    cases = {"evolved": (ind.genome_array[None, :], starts),
             "random": (rng.uniform(-10, 10, (30, exp.genome_length)),
                        starts.subset(slice(0, max(4, n_epochs // 50))))}
    if args.arch:
        del cases["evolved"]
    rows = []
    for name, (genomes, st) in cases.items():
        inp, out = tmp / f"{kind}-{name}.in", tmp / f"{kind}-{name}.out"
        write_input(inp, genomes, exp, st, 1)  # one run per call: the repeats interleave below
        simulate(genomes, sc, arch, st)  # compile / load the cache
        nb_best, c_best = 0.0, 0.0
        for _ in range(args.repeats):  # interleave the two so both see the same machine load
            t = time.process_time()  # CPU time: both sides are timed alike on a busy machine
            res, _ = simulate(genomes, sc, arch, st)
            nb_best = max(nb_best, res.agent_steps / max(time.process_time() - t, 1e-9))
            line = subprocess.run([str(exe), str(inp), str(out)], check=True, capture_output=True,
                                  text=True).stdout.split()
            c_best = max(c_best, float(line[2]))
        raw = out.read_bytes()
        P, E, M = res.steps.shape
        n = P * E * M
        c_dist = np.frombuffer(raw[: 8 * n], dtype="<f8").reshape(P, E, M)
        c_steps = np.frombuffer(raw[8 * n : 12 * n], dtype="<i4").reshape(P, E, M)
        c_end = np.frombuffer(raw[12 * n : 13 * n], dtype="i1").reshape(P, E, M)
        c_out = np.frombuffer(raw[13 * n :], dtype="i1").reshape(P, E)
        differ = (c_steps != res.steps).any(axis=2) | (c_end != res.ending).any(axis=2) | (c_out != res.outcome)
        # the final distances bit for bit: the same trajectories, not merely the same endings
        dist_differ = (c_dist.view("<i8") != res.d_end.view(np.int64)).any(axis=2)
        rows.append({"scenario": kind, "case": name, "architecture": arch.number, "individuals": P, "epochs": E, "team_size": M,
                     "agent_steps": res.agent_steps, "numba_steps_per_s": nb_best, "c_steps_per_s": c_best,
                     "ratio": nb_best / c_best, "identical": not (differ | dist_differ).any(),
                     "episodes_differing": int(differ.sum()), "final_distances_differing": int(dist_differ.sum())})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", choices=SCENARIOS, help="one scenario (default: all three in turn)")
    ap.add_argument("--epochs", type=int, help="epochs of the evolved controller (default per scenario: "
                    + ", ".join(f"{k} {v}" for k, v in DEFAULT_EPOCHS.items()) + ")")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--individual", help="an individual file of the --scenario (default: the shipped one)")
    ap.add_argument("--arch", type=int, choices=range(1, 25), metavar="1-24",
                    help="only the random population, of this architecture (covers the other code paths)")
    ap.add_argument("--libm", action="store_true", help="compile the C port with libm's sin/cos/tanh/atan2 (-DLIBM)")
    ap.add_argument("--cflags", default="", help="extra compiler flags, e.g. -march=native (numba compiles for the host CPU)")
    ap.add_argument("--json", action="store_true", help="print the results as one JSON list")
    args = ap.parse_args()
    if args.individual and not args.scenario:
        ap.error("--individual needs --scenario")
    if [KIND_CODES[k] for k in SCENARIOS] != [0, 1, 2]:
        raise SystemExit("the kernel's scenario codes changed: update KIND_* in reference_kernel.c")
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise SystemExit("no C compiler found")
    numba.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "ref"
        # -ffp-contract=off: no fused multiply-adds (gcc contracts a * b + c where the target has
        # FMA; numba's LLVM does not without fastmath), so C and numba round every operation alike.
        # libm (-lm) serves floor and sqrt only, unless --libm.
        subprocess.run([cc, "-O3", "-ffp-contract=off", *(["-DLIBM"] if args.libm else []), *args.cflags.split(),
                        "-o", str(exe), str(HERE / "reference_kernel.c"), "-lm"], check=True)
        for kind in [args.scenario] if args.scenario else SCENARIOS:
            for row in run_scenario(kind, exe, Path(tmp), args):
                rows.append(row)
                if not args.json:
                    print(f"{kind:8s} {row['case']:8s} arch {row['architecture']:2d}  numba {row['numba_steps_per_s'] / 1e6:6.2f} M agent-steps/s   "
                          f"C -O3 {row['c_steps_per_s'] / 1e6:6.2f} M   ratio numba/C {row['ratio']:.2f}   "
                          f"outcomes identical: {row['identical']}"
                          + ("" if row["identical"] else f" ({row['episodes_differing']} episodes' endings and "
                                                          f"{row['final_distances_differing']} final distances differ)"),
                          flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))
    if not all(r["identical"] for r in rows):
        sys.exit(1)


if __name__ == "__main__":
    main()
