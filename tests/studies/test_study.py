"""Studies: grid expansion, isolated failures, resuming a killed sweep, job scripts, CLI errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mav.cli import app
from mav.evolver.run import CONFIG, HISTORY, evolve
from mav.shared.errors import MavError
from mav.studies.sweep import (
    MANIFEST,
    jobqueue_cluster,
    load_manifest,
    parse_study,
    run_state,
    run_task,
)

GRID = """
name = "grid"
[experiment]
generations = 20
validation_epochs = 20
[[grid]]
architectures = [5, 11]
seeds = 3
scenario = { kind = "evasive", target_speed_fraction = [0.2, 0.5] }
[[grid]]
name = "pop"
architectures = [1]
seeds = [4]
ga = { population = [30, 31] }
"""


def test_grid_expands_to_every_combination_with_readable_names(tmp_path):
    """Axes x architectures x seeds; list values are axes; names carry every coordinate."""
    plan = parse_study(GRID).plan(tmp_path)
    assert len(plan) == 2 * 2 * 3 + 2
    names = [p.name for p in plan]
    assert names[0] == "evasive-ts0.2-arch05-seed000"
    assert "evasive-ts0.5-arch11-seed002" in names
    first = plan[0].experiment
    assert first.scenario.kind == "evasive" and first.scenario.target_speed_fraction == 0.2
    assert first.architecture.number == 5 and first.seed == 0 and first.generations == 20
    assert all(p.run_dir == tmp_path / p.name for p in plan)


def test_a_bad_value_in_the_grid_fails_that_run_only(tmp_path):
    """population 31 does not add up (5 x 5 + 5): that run carries the error, its sibling is fine."""
    plan = {p.name: p for p in parse_study(GRID).plan(tmp_path)}
    ok, bad = plan["pop-pop30-arch01-seed004"], plan["pop-pop31-arch01-seed004"]
    assert ok.experiment is not None and ok.error is None
    assert bad.experiment is None and "population is 31" in bad.error


@pytest.mark.parametrize("text, words", [
    ('name = "x"\n[[grid]]\narchitecturs = [1]\n', "unknown field 'architecturs'"),
    ('name = "x"\nfoo = 1\n[[grid]]\narchitectures = [1]\n', "unknown field 'foo'"),
    ('name = "x"\n[[grid]]\narchitectures = [1]\nscenario = { speed = [1, 2] }\n', "unknown scenario field 'speed'"),
    ('name = "x"\n[experiment]\ngenerashuns = 3\n[[grid]]\narchitectures = [1]\n', "generashuns"),
    ('name = "x"\n', "at least one [[grid]]"),
    ('name = "x"\n[[grid]\narchitectures = [1]\n', "cannot parse TOML"),
    ('name = "a b"\n[[grid]]\narchitectures = [1]\n', "'name'"),
    ('name = "x"\n[[grid]]\narchitectures = [1]\nseeds = 0\n', "'seeds'"),
])
def test_study_file_problems_are_one_line_errors(text, words):
    with pytest.raises(MavError) as e:
        parse_study(text, "s.toml")
    assert words in str(e.value) and "\n" not in str(e.value)


def test_run_task_reports_errors_instead_of_raising(tmp_path):
    """A run whose directory holds another configuration comes back failed, with the reason."""
    plan = parse_study(GRID).plan(tmp_path)
    a, b = plan[0], plan[1]
    evolve(b.experiment.model_copy(update={"generations": 2}), a.run_dir)  # a's dir, b's config
    out = run_task({"name": a.name, "run_dir": str(a.run_dir), "experiment": a.experiment.model_dump(mode="json"),
                    "stop_event": None})
    assert out["status"] == "failed" and "another configuration" in out["error"]
    assert json.dumps(out)  # a plain dict
    out = run_task({"name": "x", "run_dir": str(tmp_path / "y"), "experiment": {"generations": -1}})
    assert out["status"] == "failed" and out["error"]


def test_run_state_tells_new_resumable_and_finished_apart(tmp_path):
    exp = parse_study(GRID).plan(tmp_path)[0].experiment.model_copy(update={"checkpoint_every_generations": 5})
    d = tmp_path / "r"
    assert run_state(d, exp)[0] == "new"
    evolve(exp.model_copy(update={"generations": 10}), d)
    assert run_state(d, exp)[:2] == ("resume", 10)
    run_task({"name": "r", "run_dir": str(d), "experiment": exp.model_dump(mode="json")})
    assert run_state(d, exp)[:2] == ("finished", 20)
    more = exp.model_copy(update={"generations": 25})  # a longer study extends a finished run
    assert run_state(d, more)[:2] == ("resume", 20)
    out = run_task({"name": "r", "run_dir": str(d), "experiment": more.model_dump(mode="json")})
    assert out["status"] == "finished" and out["start_state"] == "resume" and out["generations_done"] == 25
    assert len((d / HISTORY).read_text().splitlines()) == 26
    (d / "checkpoint.json").unlink()  # as if killed before its first checkpoint
    assert run_state(d, more)[0] == "restart"
    out = run_task({"name": "r", "run_dir": str(d), "experiment": more.model_dump(mode="json")})
    assert out["status"] == "finished" and out["start_state"] == "restart"
    assert len((d / HISTORY).read_text().splitlines()) == 26


KILL_STUDY = """
name = "killme"
[experiment]
generations = 60
validation_epochs = 20
checkpoint_every_generations = 4
[[grid]]
architectures = [5, 11]
seeds = 3
"""


def _sweep_cmd(study: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "mav.cli", "sweep", str(study), "--out", str(out), "--workers", "2", "--quiet"]


def _checkpointed_unfinished(out: Path) -> bool:
    done = set(_finished(out))
    return any(d.name not in done for d in out.glob("*/checkpoint.json") for d in [d.parent])


def _finished(out: Path) -> list[str]:
    try:
        doc = json.loads((out / MANIFEST).read_text())
    except (FileNotFoundError, ValueError):
        return []
    return [r["name"] for r in doc["runs"] if r["status"] == "finished"]


@pytest.mark.slow
def test_a_killed_sweep_finishes_on_rerun_without_redoing_finished_runs(tmp_path):
    """SIGKILL the sweep (and its workers) once two runs finished and another has a checkpoint.

    The rerun skips the finished runs (their files untouched) and resumes the others from checkpoints.
    """
    study = tmp_path / "kill.toml"
    study.write_text(KILL_STUDY)
    out = tmp_path / "out"
    proc = subprocess.Popen(_sweep_cmd(study, out), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 90
    while (len(_finished(out)) < 2 or not _checkpointed_unfinished(out)) and time.monotonic() < deadline \
            and proc.poll() is None:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = _finished(out)
    assert 2 <= len(done_before) < 6, f"timing: {done_before} {proc.stderr.read().decode()[-2000:]}"
    seen = {n: ((out / n / HISTORY).stat().st_mtime_ns, (out / n / HISTORY).read_bytes()) for n in done_before}
    time.sleep(0.05)
    rerun = subprocess.run(_sweep_cmd(study, out), capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    doc = load_manifest(out)
    assert doc["counts"]["finished"] == 6
    for n, (mtime, text) in seen.items():
        assert (out / n / HISTORY).stat().st_mtime_ns == mtime and (out / n / HISTORY).read_bytes() == text
    runs = {r["name"]: r for r in doc["runs"]}
    redone = [n for n in runs if n not in done_before]
    assert all(runs[n]["attempts"] >= 1 and runs[n]["generations_done"] == 60 for n in redone)
    # the runs that were flying when killed had checkpoints: at least one of them resumed from one
    assert any(runs[n].get("start_state") == "resume" for n in redone), [runs[n].get("start_state") for n in redone]
    for n in runs:
        lines = (out / n / HISTORY).read_text().splitlines()
        assert len(lines) == 61 and [int(x.split(",")[0]) for x in lines[1:]] == list(range(60))
    assert len(doc["sessions"]) == 2


def test_sge_and_slurm_job_scripts_carry_the_resources(tmp_path):
    sge = jobqueue_cluster("sge", tls_dir=tmp_path / "tls", queue="all.q", cores=8, memory="16GB", walltime="48:00:00", pe="smp",
                           prologue=["module load python"], numba_cache_dir="/shared/numba")
    try:
        s = sge.job_script()
    finally:
        sge.close()
    for part in ("#$ -q all.q", "#$ -l h_rt=48:00:00", "h_vmem=16GB", "#$ -pe smp 8", "--nworkers 8",
                 "--nthreads 1", "module load python", "export NUMBA_CACHE_DIR=/shared/numba",
                 "export NUMBA_NUM_THREADS=1"):
        assert part in s, (part, s)
    slurm = jobqueue_cluster("slurm", tls_dir=tmp_path / "tls", queue="compute", cores=4, memory="8GB", walltime="02:00:00", project="abc")
    try:
        s = slurm.job_script()
    finally:
        slurm.close()
    for part in ("#SBATCH -p compute", "#SBATCH -t 02:00:00", "#SBATCH --cpus-per-task=4", "#SBATCH --mem=8G",
                 "#SBATCH -A abc", "--nworkers 4", "--nthreads 1"):
        assert part in s, (part, s)


def test_cli_prints_the_job_script(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text('name = "s"\n[[grid]]\narchitectures = [1]\n')
    r = CliRunner().invoke(app, ["sweep", str(study), "--out", str(tmp_path / "o"), "--cluster", "slurm",
                                 "--queue", "gpu", "--cores", "2", "--walltime", "1:00:00", "--print-job-script"])
    assert r.exit_code == 0, r.output
    assert "#SBATCH -p gpu" in r.output and "--nworkers 2" in r.output
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("content, args, words", [
    ('name = "x"\n[[grid]\n', [], "cannot parse TOML"),
    ('name = "x"\n[[grid]]\narchitectures = [1]\ncolour = "red"\n', [], "unknown field 'colour'"),
    (None, [], "no such file"),
    ('name = "x"\n[[grid]]\narchitectures = [1]\n', ["--scheduler", "tcp://127.0.0.1:1", "--cluster", "sge"], "exclude"),
    ('name = "x"\n[[grid]]\narchitectures = [1]\n', ["--queue", "q"], "need --cluster"),
    ('name = "x"\n[[grid]]\narchitectures = [1]\n', ["--cluster", "pbs", "--print-job-script"], "choose sge or slurm"),
])
def test_cli_bad_input_is_one_clear_line(tmp_path, content, args, words):
    study = tmp_path / "s.toml"
    if content is not None:
        study.write_text(content)
    r = CliRunner().invoke(app, ["sweep", str(study), "--out", str(tmp_path / "o"), *args])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], r.output
    assert "Traceback" not in r.output


def test_cli_report_of_a_directory_without_runs_is_one_line(tmp_path):
    r = CliRunner().invoke(app, ["report", str(tmp_path)])
    assert r.exit_code == 2 and r.output.startswith("error: ") and len(r.output.strip().splitlines()) == 1


def test_dry_run_lists_runs_and_states(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text(GRID)
    (tmp_path / "o").mkdir()
    r = CliRunner().invoke(app, ["sweep", str(study), "--out", str(tmp_path / "o"), "--dry-run"])
    assert r.exit_code == 0, r.output
    assert "evasive-ts0.2-arch05-seed000" in r.output and "invalid" in r.output
    assert not any((tmp_path / "o").iterdir())


def test_a_run_dir_with_another_config_is_not_overwritten(tmp_path):
    plan = parse_study(GRID).plan(tmp_path)
    a = plan[0]
    evolve(plan[1].experiment.model_copy(update={"generations": 2}), a.run_dir)
    before = (a.run_dir / CONFIG).read_text()
    run_task({"name": a.name, "run_dir": str(a.run_dir), "experiment": a.experiment.model_dump(mode="json")})
    assert (a.run_dir / CONFIG).read_text() == before


def test_live_display_shows_done_running_failed_and_time_left():
    import io

    from rich.console import Console

    from mav.studies.cli import _render
    from mav.studies.sweep import RunRecord, SweepStatus

    recs = [RunRecord("a", {}, 10, status="finished"), RunRecord("b", {}, 10, status="running"),
            RunRecord("c", {}, 10, status="failed", error="x"), RunRecord("d", {}, 10)]
    st = SweepStatus(recs, {"b": 4}, time.time() - 10, generations_this_session=14, generations_left=16)
    buf = io.StringIO()
    Console(file=buf, width=120).print(_render(st, "s", {"b": 10}))
    text = buf.getvalue()
    for part in ("1/4 done", "1 running", "1 failed", "1 waiting", "time left ~0m1", "b", "gen 4/10"):
        assert part in text, (part, text)


STOP_STUDY = """
name = "stopme"
[experiment]
generations = 400
validation_epochs = 20
validate_every = 50
checkpoint_every_generations = 5
[[grid]]
architectures = [5]
seeds = 2
"""


@pytest.mark.slow
def test_sigterm_stops_running_runs_at_a_checkpoint_and_the_rerun_resumes_them(tmp_path):
    """SIGTERM to the sweep: the workers' runs checkpoint and return 'interrupted'; exit code 130."""
    study = tmp_path / "stop.toml"
    study.write_text(STOP_STUDY)
    out = tmp_path / "out"
    proc = subprocess.Popen(_sweep_cmd(study, out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 90
    while not list(out.glob("*/checkpoint.json")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    doc = load_manifest(out)
    # the signal comes at the first checkpoint (generation 5 of 400): no run can have finished
    assert doc["counts"]["finished"] < 2, doc["counts"]
    assert proc.returncode == 130, err
    stopped = [r for r in doc["runs"] if r["status"] == "interrupted"]
    assert stopped and all(0 < r["generations_done"] < 400 for r in stopped)
    for r in stopped:
        ck = json.loads((out / r["name"] / "checkpoint.json").read_text())
        assert ck["generation"] == r["generations_done"]
        assert not (out / r["name"] / ".mav-run.lock").exists()
    rerun = subprocess.run(_sweep_cmd(study, out), capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    runs = {r["name"]: r for r in load_manifest(out)["runs"]}
    assert all(r["status"] == "finished" for r in runs.values())
    assert all(runs[r["name"]]["start_state"] == "resume" for r in stopped)


@pytest.mark.parametrize("name", ["static", "evasive", "team", "static-quick", "evasive-quick", "team-quick",
                                  "throughput"])
def test_shipped_studies_parse_and_have_the_paper_grids(name, tmp_path):
    from mav.studies.sweep import load_study

    plan = load_study(Path(__file__).parents[2] / "studies" / f"{name}.toml").plan(tmp_path)
    assert plan and all(p.experiment is not None for p in plan)
    want = {"static": 240, "evasive": 200, "team": 50}
    if name in want:
        assert len(plan) == want[name]
    if name == "evasive":
        assert {p.experiment.generations for p in plan} == {20000}
        assert sorted({round(p.experiment.scenario.target_speed_fraction, 4) for p in plan}) == [0.2, 0.25, 0.3333, 0.5, 1.0]
        assert {p.experiment.architecture.number for p in plan} == {5, 11}
    if name == "team":
        assert {p.experiment.architecture.number for p in plan} == {1, 2, 5, 7, 8}


def test_a_live_lock_keeps_a_second_writer_out_and_a_stale_one_does_not(tmp_path):
    from mav.studies.sweep import LOCK, RunLock

    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (tmp_path / LOCK).write_text(json.dumps({"host": __import__("socket").gethostname(), "pid": holder.pid}))
        with pytest.raises(MavError, match="in use by pid"):
            with RunLock(tmp_path, wait_s=0.2):
                pass
    finally:
        holder.kill()
        holder.wait()
    with RunLock(tmp_path, wait_s=0.2):  # its process is gone: stale
        assert json.loads((tmp_path / LOCK).read_text())["pid"] == os.getpid()
    assert not (tmp_path / LOCK).exists()


def test_cli_batch_cluster_without_its_submit_command_is_an_error(tmp_path, monkeypatch):
    import mav.studies.cli as study_cli

    monkeypatch.setattr(study_cli.shutil, "which", lambda _name: None)
    study = tmp_path / "s.toml"
    study.write_text('name = "s"\n[experiment]\ngenerations = 1\n[[grid]]\narchitectures = [1]\n')
    r = CliRunner().invoke(app, ["sweep", str(study), "--out", str(tmp_path / "o"), "--cluster", "sge"])
    assert r.exit_code == 2 and "no qsub on this machine" in r.output


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parents[2] / "studies").glob("*.toml")),
                         ids=lambda p: p.name)
def test_every_shipped_study_file_loads_and_plans_valid_runs(path, tmp_path):
    """The study files the project ships (and its README measures) parse, and every run they plan is
    a valid experiment, so `mav sweep studies/X.toml` starts."""
    from mav.studies.sweep import load_study

    plan = load_study(path).plan(tmp_path)
    assert plan, path.name
    assert all(p.error is None for p in plan), [(p.name, p.error) for p in plan if p.error][:3]
