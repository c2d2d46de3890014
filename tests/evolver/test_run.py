"""Evolution runs: determinism, interruption and resume, champion files (docs/model.md §7-§9)."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np
import pytest

from mav.evolver.run import evolve
from mav.shared.config import GA, Architecture, Experiment, Scenario
from mav.shared.evaluate import GenerationStarts, evaluate, validation_starts
from mav.shared.individual import load_individual

EXP = Experiment(architecture=Architecture.from_number(5), generations=60, validate_every=10,
                 validation_epochs=50, checkpoint_every_generations=7)


def history(run_dir: Path) -> list[dict]:
    """The history without its wall-time column (the only column that may differ)."""
    with (Path(run_dir) / "history.csv").open() as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r.pop("wall_time_s")
    return rows


def test_same_seed_same_history_with_1_and_2_threads(tmp_path):
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        a = evolve(EXP, tmp_path / "one")
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        b = evolve(EXP, tmp_path / "two")
    finally:
        numba.set_num_threads(before)
    assert history(a.run_dir) == history(b.run_dir)
    assert len(history(a.run_dir)) == 60
    assert a.champion.genome == b.champion.genome
    c = evolve(EXP.model_copy(update={"seed": 1}), tmp_path / "other")
    assert history(c.run_dir) != history(a.run_dir)


def test_an_interpreted_run_has_the_compiled_history(tmp_path):
    """With NUMBA_DISABLE_JIT=1 (every kernel function plain Python, the lanes included) a tiny run
    writes the compiled run's history and champion, byte for byte (wall time aside)."""
    exp = Experiment(architecture=Architecture.from_number(11), generations=3, epochs=4, optimizer=GA(population=12, parents=2, offspring_per_parent=5, immigrants=2),
                     validate_every=3, validation_epochs=8, scenario=Scenario(kind="static", energy_steps=120))
    compiled = evolve(exp, tmp_path / "compiled")
    code = ("import sys; from mav.evolver.run import evolve; from mav.shared.config import Experiment; "
            "exp = Experiment.model_validate_json(sys.argv[1]); evolve(exp, sys.argv[2])")
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    subprocess.run([sys.executable, "-c", code, exp.model_dump_json(), str(tmp_path / "interpreted")],
                   check=True, env=env, timeout=600)
    assert history(tmp_path / "interpreted") == history(compiled.run_dir)
    assert len(history(compiled.run_dir)) == 3
    assert ((tmp_path / "interpreted" / "champion.json").read_text()
            == (compiled.run_dir / "champion.json").read_text())


def test_interrupted_and_resumed_equals_uninterrupted(tmp_path):
    full = evolve(EXP, tmp_path / "full")
    calls = {"n": 0}

    def stop_after_23():
        calls["n"] += 1
        return calls["n"] >= 23

    part = evolve(EXP, tmp_path / "part", should_stop=stop_after_23)
    assert part.status == "interrupted" and part.generations_done == 23
    assert len(history(tmp_path / "part")) == 23
    rest = evolve(EXP, tmp_path / "part", resume=True)
    assert rest.status == "finished"
    assert history(tmp_path / "part") == history(full.run_dir)
    assert load_individual(tmp_path / "part" / "champion.json").genome == full.champion.genome
    ck = json.loads((tmp_path / "part" / "checkpoint.json").read_text())
    assert ck["generation"] == 60


def test_champion_file_reproduces_its_stored_fitness_and_validation(tmp_path):
    res = evolve(EXP, tmp_path / "run")
    champ = load_individual(res.champion_path)
    exp = champ.experiment
    from mav.shared.simulate import fitness, simulate

    r, _ = simulate(champ.genome_array, exp.scenario, exp.architecture, GenerationStarts(exp).get(champ.generation))
    assert r.fitness[0] == champ.fitness
    assert fitness(r, exp.scenario)[0] == pytest.approx(champ.fitness, rel=1e-12)  # the numpy reference
    v = evaluate(champ.genome_array, exp, validation_starts(exp))
    assert v.success_rate == champ.validation.success_rate
    assert v.mean_fitness == champ.validation.fitness
    # every validated generation-best is saved for the viewer
    assert sorted(p.name for p in (tmp_path / "run" / "bests").iterdir()) == [
        f"gen_{g:06d}.json" for g in (0, 10, 20, 30, 40, 50, 59)]


def _cli(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "mav.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _wait_for_rows(run_dir: Path, rows: int, timeout: float = 60.0) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        ck = run_dir / "checkpoint.json"
        if ck.exists() and json.loads(ck.read_text())["generation"] >= rows:
            return
        time.sleep(0.05)
    raise AssertionError("the run made no checkpoint in time")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_signalled_run_resumes_to_the_uninterrupted_history(tmp_path, sig):
    """SIGTERM stops cleanly with a checkpoint (exit 130); SIGKILL resumes from the last one. The
    signal comes after the checkpoint at generation 40 of 120 (checkpoints every 20)."""
    args = ["--generations", "120", "--checkpoint-every", "20", "--validation-epochs", "50", "--quiet"]
    full = _cli("evolve", *args, "--out", str(tmp_path / "full"))
    proc = _cli("evolve", *args, "--out", str(tmp_path / "cut"))
    _wait_for_rows(tmp_path / "cut", 40)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    if sig == signal.SIGTERM:
        assert proc.returncode == 130, err
        assert "--resume" in err and "Traceback" not in err
    else:
        assert proc.returncode == -signal.SIGKILL
    assert len(history(tmp_path / "cut")) < 120
    resumed = _cli("evolve", "--resume", str(tmp_path / "cut"), "--quiet")
    _, err2 = resumed.communicate(timeout=120)
    assert resumed.returncode == 0, err2
    full.communicate(timeout=120)
    assert full.returncode == 0
    assert history(tmp_path / "cut") == history(tmp_path / "full")
    assert (tmp_path / "cut" / "champion.json").read_text() == (tmp_path / "full" / "champion.json").read_text()


def test_team_and_evasive_runs_are_deterministic(tmp_path):
    for kind in ("team", "evasive"):
        exp = Experiment(scenario=Scenario(kind=kind), architecture=Architecture.from_number(1),
                         generations=8, validate_every=4, validation_epochs=20)
        a = evolve(exp, tmp_path / f"{kind}-a")
        b = evolve(exp, tmp_path / f"{kind}-b")
        assert history(a.run_dir) == history(b.run_dir)
        assert np.array_equal(a.champion.genome_array, b.champion.genome_array)


