"""Compare the numba kernel's per-core speed with a plain scalar C port compiled with gcc -O3.

    python benchmarks/compare_c.py [--epochs 2000] [--repeats 5]

Both run the static scenario on the same epochs, timed in process CPU time, with the shipped evolved arch-5 controller (and a
population of random genomes), one thread each; the outcomes must match exactly. Prints
agent-steps/s of each (best of the repeats) and the ratio numba / C.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from mav.evolver.bench import packaged_individual
from mav.shared import seeding
from mav.shared.individual import load_individual
from mav.shared.kernel import kernel_params
from mav.shared.simulate import sample_starts, simulate

HERE = Path(__file__).resolve().parent


def write_input(path: Path, genomes, exp, starts, repeats: int) -> None:
    p = kernel_params(exp.scenario, exp.architecture)
    header = np.array([genomes.shape[0], starts.n_epochs, genomes.shape[1], p.n_in, p.n_rot, p.n_hidden,
                       p.memory, p.discrete, p.pitch, p.roll, p.energy_steps, repeats], dtype="<i8")
    params = np.array([p.size_x_gu, p.size_y_gu, p.size_z_gu, p.diagonal_gu, p.target_radius_gu,
                       p.speed_gu_per_step, p.max_rotation_rad, p.yaw_roll_coupling, p.tan_deadband], dtype="<f8")
    with path.open("wb") as f:
        for arr in (header, params, genomes, starts.mav_pos[:, 0, :], starts.mav_azimuth_rad[:, 0], starts.target_pos):
            f.write(np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("<")).tobytes())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--epochs", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--individual", help="a static-scenario individual file (default: the shipped arch-5 one)")
    args = ap.parse_args()
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise SystemExit("no C compiler found")
    ind = load_individual(args.individual) if args.individual else packaged_individual("static")
    exp = ind.experiment
    if exp.scenario.kind != "static":
        raise SystemExit("the C port covers the static scenario only")
    starts = sample_starts(exp.scenario, exp.architecture, args.epochs, seeding.stream(2024, seeding.EVALUATION))
    rng = np.random.default_rng(0)
    cases = {"evolved": ind.genome_array[None, :],
             "random": rng.uniform(-10, 10, (30, exp.genome_length))}
    numba.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "ref"
        subprocess.run([cc, "-O3", "-o", str(exe), str(HERE / "reference_kernel.c"), "-lm"], check=True)
        for name, genomes in cases.items():
            st = starts if name == "evolved" else starts.subset(slice(0, max(4, args.epochs // 50)))
            inp, out = Path(tmp) / f"{name}.in", Path(tmp) / f"{name}.out"
            write_input(inp, genomes, exp, st, args.repeats)
            simulate(genomes, exp.scenario, exp.architecture, st)  # compile / load the cache
            nb_best, c_best = 0.0, 0.0
            for _ in range(args.repeats):  # interleave the two so both see the same machine load
                t = time.process_time()  # CPU time: both sides are timed alike on a busy machine
                res, _ = simulate(genomes, exp.scenario, exp.architecture, st)
                nb_best = max(nb_best, res.agent_steps / (time.process_time() - t))
                line = subprocess.run([str(exe), str(inp), str(out)], check=True, capture_output=True,
                                      text=True).stdout.split()
                c_best = max(c_best, float(line[2]))
            raw = out.read_bytes()
            n = genomes.shape[0] * st.n_epochs
            c_steps = np.frombuffer(raw[: 4 * n], dtype="<i4").reshape(genomes.shape[0], st.n_epochs)
            c_end = np.frombuffer(raw[4 * n :], dtype="i1").reshape(genomes.shape[0], st.n_epochs)
            same = np.array_equal(c_steps, res.steps[:, :, 0]) and np.array_equal(c_end, res.ending[:, :, 0])
            print(f"{name:8s} numba {nb_best / 1e6:6.2f} M agent-steps/s   C -O3 {c_best / 1e6:6.2f} M   "
                  f"ratio numba/C {nb_best / c_best:.2f}   outcomes identical: {same}")


if __name__ == "__main__":
    main()
