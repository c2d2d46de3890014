"""The kernel interpreted (NUMBA_DISABLE_JIT=1) gives exactly the compiled kernel's results.

With the JIT disabled every kernel function runs as plain Python and the LLVM intrinsics are
replaced by their pure-Python twins (``mav.shared.kernel.intrinsics``), so a debugger can step
through an episode. A subprocess runs a small batch of every scenario that way; this process
runs the same batches compiled and compares every output bit for bit.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mav.shared.config import Architecture, Scenario
from mav.shared.individual import load_individual
from mav.shared.network import genome_length
from mav.shared.seeding import stream
from mav.shared.simulate import sample_starts, simulate
from tests.helpers import OTHER_READINGS, OTHER_UNITS, pursuit_genome

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "src" / "mav" / "shared" / "data"
FIELDS = ("ending", "d_start", "d_end", "steps", "outcome", "length", "hits", "fitness", "successes",
          "half_successes")


def _cases():
    """(name, genomes, scenario, architecture, starts): short epochs of every scenario and driver."""
    out = []
    for kind, n in (("static", 5), ("static", 23), ("evasive", 6), ("evasive", 14), ("team", 1), ("team", 11)):
        sc = Scenario(kind=kind, energy_steps=150, **({"target_speed_fraction": 0.5} if kind == "evasive" else {}))
        arch = Architecture.from_number(n)
        rng = np.random.default_rng(n)
        g = rng.uniform(-3, 3, (3, genome_length(arch, sc.n_inputs)))
        g[0, -1] = -30.0  # one genome whose end unit stays quiet: a full-length flight
        if kind != "team" and n == 5:
            g[1] = pursuit_genome(arch)  # hits the target
        out.append((f"{kind}{n}", g, sc, arch, sample_starts(sc, arch, 3, stream(3, n))))
    # every other reading (docs/model.md §10.8), in both drivers
    for kind, n, extra in (("static", 5, OTHER_READINGS), ("team", 11, OTHER_READINGS), ("static", 6, OTHER_UNITS)):
        sc = Scenario(kind=kind, energy_steps=150, **extra)
        arch = Architecture.from_number(n)
        g = np.random.default_rng(100 + n).uniform(-3, 3, (3, genome_length(arch, sc.n_inputs)))
        g[0, -1] = -30.0
        out.append((f"{kind}{n}_readings", g, sc, arch, sample_starts(sc, arch, 3, stream(5, n))))
    for kind, arch_n in (("static", 5), ("evasive", 5), ("team", 1), ("city", 5)):  # the shipped champions: hits
        ind = load_individual(DATA / f"evolved_{kind}_arch{arch_n}.json")
        sc, arch = ind.experiment.scenario, ind.experiment.architecture
        out.append((f"{kind}_champion", ind.genome_array[None, :], sc, arch, sample_starts(sc, arch, 3, stream(4, 0))))
    return out


def _results() -> dict[str, np.ndarray]:
    arrays = {}
    for name, g, sc, arch, st in _cases():
        res, rec = simulate(g, sc, arch, st, record=True)
        for f in FIELDS:
            arrays[f"{name}.{f}"] = np.asarray(getattr(res, f))
        arrays[f"{name}.best"] = np.asarray(res.best)
        arrays[f"{name}.rec_mav"], arrays[f"{name}.rec_net"], arrays[f"{name}.rec_target"] = rec.mav, rec.net, rec.target
        res2, _ = simulate(g, sc, arch, st)  # and without recording
        arrays[f"{name}.fitness_norec"] = res2.fitness
    return arrays


def _dump(path: str) -> None:
    """Subprocess side: run the cases interpreted and save the results."""
    from numba import config

    from mav.shared.kernel.batch import lanes_entry

    assert config.DISABLE_JIT and not hasattr(lanes_entry(True, 0, 0), "py_func"), "the kernel is still compiled"
    np.savez(path, **_results())


@pytest.mark.slow
def test_interpreted_kernel_gives_the_compiled_results(tmp_path):
    out = tmp_path / "nojit.npz"
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    code = f"from tests.shared.test_kernel_nojit import _dump; _dump({str(out)!r})"
    proc = subprocess.run([sys.executable, "-W", "error", "-c", code], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    interpreted = np.load(out)
    compiled = _results()
    assert sorted(interpreted.files) == sorted(compiled)
    for key, value in compiled.items():
        assert np.array_equal(interpreted[key], value), key
    # the cases exercise what they are meant to: hits, full-length flights, a fleeing target
    assert compiled["evasive6.length"].max() == 150
    assert all(compiled[f"{kind}_champion.outcome"].max() == 2 for kind in ("static", "evasive", "team", "city"))
    assert (compiled["evasive6.rec_target"][:, 1:, :3] != compiled["evasive6.rec_target"][:, :1, :3]).any()
