"""Faults of an evolution run and its run directory.

Kills at random moments resume to the uninterrupted run; a run directory is never a dead end;
damaged run files, full and read-only disks and a second process are one-line errors.
"""

from __future__ import annotations

import csv
import errno
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mav.evolver.run import LOCK, RunDirLock, evolve
from mav.shared.config import CMAES, GA, Architecture, Experiment, OpenAIES, Scenario
from mav.shared.errors import MavError

KILL_ARGS = ["--generations", "40", "--validate-every", "2", "--validation-epochs", "200",
             "--checkpoint-every", "10", "--threads", "1", "--quiet"]
KILL_CUTS = {  # history rows before the kill's random delay (checkpoints at rows 10, 20, 30)
    "before the first checkpoint": (1, 6),
    "just after a champion write (newer than the checkpoint)": None,
    "between later checkpoints": (21, 35),
}
"""The three cuts of a run. A trial waits for a row drawn from a seeded generator, then sleeps up to
two generations' time (the reference's), so the kill lands at a random moment of a validated
generation: mostly during validation, which is most of a generation here."""
EXP = Experiment(architecture=Architecture.from_number(5), generations=30, validate_every=5,
                 validation_epochs=30, checkpoint_every_generations=4, optimizer=GA())


def history(run_dir: Path) -> list[dict]:
    """The history without its wall-time column (the only column that may differ)."""
    with (Path(run_dir) / "history.csv").open() as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r.pop("wall_time_s")
    return rows


def _rows(run_dir: Path) -> int:
    try:
        return (run_dir / "history.csv").read_bytes().count(b"\n") - 1
    except FileNotFoundError:
        return -1


def _wait_for_champion_rates(run_dir: Path, n: int, t0: float) -> None:
    """Until champion.json has shown ``n`` distinct validation success rates."""
    seen: set[float] = set()
    while len(seen) < n and time.monotonic() - t0 < 60:
        try:
            seen.add(json.loads((run_dir / "champion.json").read_text())["validation"]["success_rate"])
        except (OSError, ValueError, KeyError, TypeError):
            pass
        time.sleep(0.001)


def _cli(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mav.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _tree(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): (p.read_bytes() if p.is_file() else b"<dir>")
            for p in sorted(d.rglob("*"))}


def _leftover_temporaries(d: Path) -> list[str]:
    return [p.name for p in d.rglob("*.tmp")]


# ----------------------------------------------------------------------------- 9.2 kills


@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume_gives_the_uninterrupted_history_and_champion(tmp_path):
    """Seeded kills in each cut of a run (``KILL_CUTS``: before the first checkpoint, just after a
    champion write, between later checkpoints; most land during validation): every resumed run, on
    1 or 2 threads, is byte-identical to the reference (wall time aside)."""
    ref = _cli("evolve", *KILL_ARGS, "--out", str(tmp_path / "ref"))
    _, err = ref.communicate(timeout=120)
    assert ref.returncode == 0, err
    with (tmp_path / "ref" / "history.csv").open() as f:
        run_s = float(list(csv.DictReader(f))[-1]["wall_time_s"])  # the run itself, not its start-up
    rng = random.Random(20261213)
    killed_rows = {}
    for trial, (cut, rows) in enumerate(KILL_CUTS.items()):
        d = tmp_path / f"kill{trial}"
        proc = _cli("evolve", *KILL_ARGS, "--out", str(d))
        t0 = time.monotonic()
        if rows is None:  # just after the champion's validation rate changed
            _wait_for_champion_rates(d, rng.choice([2, 3]), t0)
            time.sleep(rng.uniform(0.0, 0.01))
        else:
            at = rng.randint(*rows)
            while _rows(d) < at and proc.poll() is None and time.monotonic() - t0 < 60:
                time.sleep(0.001)
            time.sleep(rng.uniform(0.0, 2 * run_s / 40))
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
        assert proc.returncode == -signal.SIGKILL, f"{cut}: the run finished before its kill"
        killed_rows[cut] = len(history(d))
        checkpoint = json.loads((d / "checkpoint.json").read_text())["generation"] \
            if (d / "checkpoint.json").exists() else None
        if cut == "before the first checkpoint":
            assert checkpoint is None, (cut, killed_rows[cut], checkpoint)
        elif rows is not None:
            assert checkpoint is not None and checkpoint >= 20, (cut, killed_rows[cut], checkpoint)
        threads = str(1 + trial % min(2, os.cpu_count() or 1))  # the thread count changes nothing
        res = _cli("evolve", "--resume", str(d), "--threads", threads, "--quiet")
        _, err = res.communicate(timeout=120)
        assert res.returncode == 0 and "Traceback" not in err, err
        assert history(d) == history(tmp_path / "ref"), cut
        assert (d / "champion.json").read_bytes() == (tmp_path / "ref" / "champion.json").read_bytes(), cut
        assert sorted(os.listdir(d / "bests")) == sorted(os.listdir(tmp_path / "ref" / "bests")), cut
        assert not _leftover_temporaries(d) and not (d / LOCK).exists()
    print(f"kill-resume trials identical, killed at history rows {killed_rows} (a run of {run_s:.2f} s)")


def test_resumed_rows_report_the_champion_of_the_checkpoint_not_a_later_one(tmp_path):
    """A champion written after the last checkpoint (a kill between them) is not trusted."""
    exp = EXP.model_copy(update={"checkpoint_every_generations": 20, "validate_every": 2})
    full = evolve(exp, tmp_path / "full")
    calls = {"n": 0}

    def kill_at_17() -> bool:
        calls["n"] += 1
        if calls["n"] == 17:
            raise KeyboardInterrupt  # like a SIGKILL: no checkpoint at the stop
        return False

    cut = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        evolve(exp, cut, should_stop=kill_at_17)
    assert not (cut / "checkpoint.json").exists()
    evolve(exp, cut, resume=True)  # no checkpoint: starts again
    assert history(cut) == history(full.run_dir)
    # now a run killed between its checkpoint at generation 20 and the end
    calls["n"] = 0

    def kill_at_27() -> bool:
        calls["n"] += 1
        if calls["n"] == 27:
            raise KeyboardInterrupt
        return False

    cut2 = tmp_path / "cut2"
    with pytest.raises(KeyboardInterrupt):
        evolve(exp, cut2, should_stop=kill_at_27)
    assert json.loads((cut2 / "checkpoint.json").read_text())["generation"] == 20
    res = evolve(exp, cut2, resume=True)
    assert res.start_generation == 20
    assert history(cut2) == history(full.run_dir)
    strip = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in res.history]
    assert strip == [{k: v for k, v in r.items() if k != "wall_time_s"} for r in full.history]
    assert all(type(r["generation"]) is int for r in res.history) and len(res.history) == 30
    assert (cut2 / "champion.json").read_bytes() == (full.run_dir / "champion.json").read_bytes()


# ----------------------------------------------------------------------------- 9.3 dead ends


def test_resume_of_a_run_killed_before_its_first_checkpoint_starts_it_again(tmp_path):
    d = tmp_path / "r"
    d.mkdir()
    evolve(EXP.model_copy(update={"generations": 3}), tmp_path / "tmp")
    shutil.copy(tmp_path / "tmp" / "config.json", d / "config.json")  # as left by an early kill
    (d / "config.json").write_text((d / "config.json").read_text().replace('"generations": 3', '"generations": 30'))
    (d / "history.csv").write_text("generation,best_fitness\n0,1.0\n")
    r = CliRunner().invoke(_app(), ["evolve", "--resume", str(d), "--quiet", "--threads", "1"])
    assert r.exit_code == 0, r.output
    assert "no checkpoint yet" in " ".join(r.output.split())
    assert history(d) == history(evolve(EXP, tmp_path / "ref").run_dir)


def test_an_experiment_that_cannot_start_writes_no_run_directory(tmp_path):
    """A start distance no box can hold passes the config but fails at the first draw of epochs."""
    exp = Experiment(scenario=Scenario(min_start_distance_gu=5e5), generations=3, validation_epochs=5)
    with pytest.raises(MavError, match="cannot be met"):
        evolve(exp, tmp_path / "r")
    assert not (tmp_path / "r" / "config.json").exists()
    evolve(exp.model_copy(update={"scenario": Scenario()}), tmp_path / "r")  # the name is still free


# ----------------------------------------------------------------------------- 9.7 damage


def _app():
    from mav.cli import app

    return app


@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory) -> Path:
    """A run stopped cleanly at generation 13 of 30 (a checkpoint at the stop)."""
    d = tmp_path_factory.mktemp("stopped") / "run"
    calls = {"n": 0}

    def stop() -> bool:
        calls["n"] += 1
        return calls["n"] >= 13

    assert evolve(EXP, d, should_stop=stop).status == "interrupted"
    return d


def _ck_edit(**change):
    def edit(d: Path) -> None:
        doc = json.loads((d / "checkpoint.json").read_text())
        for k, v in change.items():
            where = doc["optimizer"]["state"] if k == "population" else doc  # the GA's state
            if v is _DELETE:
                del where[k]
            else:
                where[k] = v(where) if callable(v) else v
        (d / "checkpoint.json").write_text(json.dumps(doc))
    return edit


_DELETE = object()


def _replace_by_dir(name: str):
    def edit(d: Path) -> None:
        (d / name).unlink()
        (d / name).mkdir()
    return edit


def _write(name: str, data: bytes):
    return lambda d: (d / name).write_bytes(data)


def _history_line(i: int, text: str):
    def edit(d: Path) -> None:
        lines = (d / "history.csv").read_text().splitlines(keepends=True)
        lines[i] = text
        (d / "history.csv").write_text("".join(lines))
    return edit


def _long_field(i: int):
    """Line ``i`` of the history with 200,000 more characters in its last field (csv allows 131,072)."""
    def edit(d: Path) -> None:
        lines = (d / "history.csv").read_text().splitlines(keepends=True)
        lines[i] = lines[i].rstrip("\n") + "x" * 200_000 + "\n"
        (d / "history.csv").write_text("".join(lines))
    return edit


DAMAGE = {
    "checkpoint without population": (_ck_edit(population=_DELETE), "checkpoint.json", "population"),
    "ragged population": (_ck_edit(population=lambda c: [c["population"][0][:-1]] + c["population"][1:]),
                          "checkpoint.json", "population"),
    "string population": (_ck_edit(population=lambda c: [[str(v) for v in r] for r in c["population"]]),
                          "checkpoint.json", "population"),
    "all-NaN population": (_ck_edit(population=lambda c: [[float("nan")] * len(r) for r in c["population"]]),
                           "checkpoint.json", "non-finite"),
    "string generation": (_ck_edit(generation="13"), "checkpoint.json", "generation"),
    "negative generation": (_ck_edit(generation=-4), "checkpoint.json", "generation"),
    "generation beyond the run": (_ck_edit(generation=1000000), "checkpoint.json", "generation"),
    "checkpoint is garbage": (_write("checkpoint.json", b"{not json"), "checkpoint.json", "JSON"),
    "checkpoint is a directory": (_replace_by_dir("checkpoint.json"), "checkpoint.json", "directory"),
    "config is a directory": (_replace_by_dir("config.json"), "config.json", "directory"),
    "config is not UTF-8": (_write("config.json", b"\xff\xfe{"), "config.json", "UTF-8"),
    "hand-edited config": (lambda d: (d / "config.json").write_text(
        (d / "config.json").read_text().replace('"mutation_probability": 0.1', '"mutation_probability": 0.5')),
        "config.json", "changed"),
    "history deleted": (lambda d: (d / "history.csv").unlink(), "history.csv", "missing"),
    "history is a directory": (_replace_by_dir("history.csv"), "history.csv", "directory"),
    "history garbage row": (_history_line(5, "garbage,,\n"), "history.csv", "row 5"),
    "history non-numeric value": (_history_line(3, "2,abc,1,1,0,0,0,0,,,1,0.1,cma-es,0\n"), "history.csv", "not a number"),
    "history not UTF-8": (_write("history.csv", b"generation\xff\n"), "history.csv", "UTF-8"),
    "history cut short": (lambda d: (d / "history.csv").write_text(
        "".join((d / "history.csv").read_text().splitlines(keepends=True)[:6])), "history.csv", "expects 13"),
    "champion missing from checkpoint": (_ck_edit(champion=None), "checkpoint.json", "champion"),
    "history field over csv's limit": (_long_field(3), "history.csv", "field limit"),  # audit defect 7
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_resume_of_a_damaged_run_is_a_one_line_error_naming_the_file_and_changes_nothing(stopped_run, tmp_path, case):
    edit, file, words = DAMAGE[case]
    d = tmp_path / "run"
    shutil.copytree(stopped_run, d)
    edit(d)
    before = _tree(d)
    r = CliRunner().invoke(_app(), ["evolve", "--resume", str(d), "--quiet", "--threads", "1"])
    assert r.exit_code == 2, (case, r.output)
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), (case, r.output)
    assert file in lines[0] and words in lines[0], (case, lines[0])
    assert "Traceback" not in r.output
    assert _tree(d) == before


def test_resume_of_a_file_or_a_missing_directory_is_a_one_line_error(stopped_run, tmp_path):
    for target, words in ((stopped_run / "champion.json", "not a run directory"),
                          (tmp_path / "nowhere", "no such directory")):
        r = CliRunner().invoke(_app(), ["evolve", "--resume", str(target), "--quiet"])
        assert r.exit_code == 2 and words in r.output and len(r.output.strip().splitlines()) == 1, r.output


def test_resume_refuses_fewer_generations_than_done(stopped_run, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(stopped_run, d)
    before = _tree(d)
    r = CliRunner().invoke(_app(), ["evolve", "--resume", str(d), "--generations", "10", "--quiet"])
    assert r.exit_code == 2 and "has done 13 generations" in r.output, r.output
    assert _tree(d) == before


# ----------------------------------------------------------------------------- 8.7 finished


def test_resume_of_a_finished_run_says_it_is_finished_and_how_to_extend_it(tmp_path):
    evolve(EXP.model_copy(update={"generations": 5}), tmp_path / "done")
    before = _tree(tmp_path / "done")
    r = CliRunner().invoke(_app(), ["evolve", "--resume", str(tmp_path / "done"), "--quiet"])
    assert r.exit_code == 0, r.output
    text = " ".join(r.output.split())
    assert "is finished (5 generations)" in text and "--generations N" in text
    assert "gen 0/" not in text and "finished 5 generations in" not in text
    assert _tree(tmp_path / "done") == before


# ----------------------------------------------------------------------------- 8.10 the API


def test_api_history_is_numeric_and_resume_or_overwrite_make_a_rerun_safe(tmp_path):
    seen = []
    exp = EXP.model_copy(update={"generations": 6})
    a = evolve(exp, tmp_path / "r", on_progress=seen.append)
    assert [p.generation for p in seen] == list(range(6))
    row = a.history[1]
    assert isinstance(row["generation"], int) and isinstance(row["best_fitness"], float)
    assert isinstance(row["agent_steps"], int) and row["validation_success_rate"] is None
    assert isinstance(a.history[0]["validation_success_rate"], float)
    with pytest.raises(MavError, match="already holds a run"):
        evolve(exp, tmp_path / "r")
    b = evolve(exp, tmp_path / "r", resume=True)  # finished: returns at once
    assert b.status == "finished" and b.history == a.history and b.start_generation == 6
    c = evolve(exp.model_copy(update={"generations": 8}), tmp_path / "r", resume=True)  # extends
    assert c.start_generation == 6 and len(c.history) == 8 and c.history[:5] == a.history[:5]
    d = evolve(exp, tmp_path / "r", overwrite=True)
    assert len(d.history) == 6 and len(history(tmp_path / "r")) == 6
    assert sorted(os.listdir(tmp_path / "r" / "bests")) == ["gen_000000.json", "gen_000005.json"]
    e = evolve(exp, tmp_path / "fresh", resume=True)  # nothing to resume: starts it
    assert e.start_generation == 0 and e.status == "finished"
    with pytest.raises(MavError, match="another configuration"):
        evolve(exp.model_copy(update={"seed": 9}), tmp_path / "r", resume=True)


# ----------------------------------------------------------------------------- 9.10 lock


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_a_run_directory_in_use_by_another_live_process_is_refused_in_one_line(stopped_run, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(stopped_run, d)
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        import socket

        (d / LOCK).write_text(json.dumps({"host": socket.gethostname(), "pid": sleeper.pid}))
        before = _tree(d)
        r = CliRunner().invoke(_app(), ["evolve", "--resume", str(d), "--quiet"])
        assert r.exit_code == 2 and "in use by another mav process" in r.output, r.output
        assert len(r.output.strip().splitlines()) == 1
        with pytest.raises(MavError, match=f"pid {sleeper.pid}"):
            evolve(EXP, d, resume=True)
        assert _tree(d) == before
    finally:
        sleeper.kill()
        sleeper.wait()


def test_a_stale_lock_of_a_dead_process_is_taken_over_and_released(stopped_run, tmp_path):
    import socket

    d = tmp_path / "run"
    shutil.copytree(stopped_run, d)
    (d / LOCK).write_text(json.dumps({"host": socket.gethostname(), "pid": _dead_pid()}))
    assert evolve(EXP, d, resume=True).status == "finished"
    assert not (d / LOCK).exists()


def test_a_lock_held_by_this_process_is_shared_and_kept(stopped_run, tmp_path):
    """A sweep worker holds the run's lock and calls evolve() in the same process."""
    d = tmp_path / "run"
    shutil.copytree(stopped_run, d)
    outer = RunDirLock(d).acquire()
    evolve(EXP, d, resume=True)
    assert (d / LOCK).exists()
    outer.release()
    assert not (d / LOCK).exists()


def test_two_concurrent_resumes_one_runs_the_other_is_refused(stopped_run, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(stopped_run, d)
    first = _cli("evolve", "--resume", str(d), "--generations", "2000", "--threads", "1", "--quiet")
    t0 = time.monotonic()
    while not (d / LOCK).exists() and time.monotonic() - t0 < 60:
        time.sleep(0.01)
    second = _cli("evolve", "--resume", str(d), "--threads", "1", "--quiet")
    _, err2 = second.communicate(timeout=60)
    first.send_signal(signal.SIGTERM)
    _, err1 = first.communicate(timeout=60)
    assert second.returncode == 2 and "in use by another mav process" in err2, err2
    assert "Traceback" not in err2 and len(err2.strip().splitlines()) == 1
    assert first.returncode == 130, err1
    res = evolve(EXP.model_copy(update={"generations": 2000}), d, resume=True,
                 should_stop=lambda: True)  # the run is consistent: it resumes
    assert res.status == "interrupted"


# ----------------------------------------------------------------------------- 9.8 disks


def _mount_tmpfs(where: Path, size: str) -> bool:
    if os.geteuid() != 0 or not shutil.which("mount"):
        return False
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True)
    return r.returncode == 0


def _umount(where: Path) -> None:
    subprocess.run(["umount", "-l", str(where)], capture_output=True)


def _fail_writes(monkeypatch, code: int) -> None:
    """The fallback: every atomic write fails with ``code`` (ENOSPC, EROFS)."""
    import mav.shared.files as files

    def mkstemp(*a, **k):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(files.tempfile, "mkstemp", mkstemp)


def test_a_full_disk_is_a_one_line_error_leaves_no_temporary_and_the_run_resumes(tmp_path, monkeypatch):
    full = tmp_path / "full"
    args = ["--generations", "200", "--validate-every", "2", "--validation-epochs", "30",
            "--checkpoint-every", "5", "--threads", "1", "--quiet"]
    ref = tmp_path / "ref"
    assert CliRunner().invoke(_app(), ["evolve", *args, "--out", str(ref)]).exit_code == 0
    mounted = _mount_tmpfs(full, "256k")
    try:
        if not mounted:
            _fail_writes(monkeypatch, errno.ENOSPC)
            full.mkdir()
        r = CliRunner().invoke(_app(), ["evolve", *args, "--out", str(full / "run")])
        assert r.exit_code == 2, r.output
        assert r.output.strip().splitlines()[-1].startswith("error: cannot write "), r.output
        assert "no space left on device" in r.output and "Traceback" not in r.output
        assert not _leftover_temporaries(full)
        if mounted:  # free the space: the run resumes to the uninterrupted history
            copy = tmp_path / "copy"
            shutil.copytree(full / "run", copy)
            (copy / LOCK).unlink(missing_ok=True)
            r2 = CliRunner().invoke(_app(), ["evolve", "--resume", str(copy), "--quiet", "--threads", "1"])
            assert r2.exit_code == 0, r2.output
            assert history(copy) == history(ref)
            assert (copy / "champion.json").read_bytes() == (ref / "champion.json").read_bytes()
    finally:
        if mounted:
            _umount(full)


def test_a_read_only_disk_is_a_one_line_error_for_a_new_run_and_a_resume(stopped_run, tmp_path, monkeypatch):
    ro = tmp_path / "ro"
    mounted = _mount_tmpfs(ro, "4m")
    try:
        if mounted:
            shutil.copytree(stopped_run, ro / "run")
            assert subprocess.run(["mount", "-o", "remount,ro", str(ro)], capture_output=True).returncode == 0
        else:
            shutil.copytree(stopped_run, ro / "run")
            _fail_writes(monkeypatch, errno.EROFS)
            monkeypatch.setattr(os, "open", _erofs_open(os.open))
        before = _tree(ro / "run")
        for cmd in (["evolve", "--resume", str(ro / "run")], ["evolve", "--generations", "3", "--out", str(ro / "new")]):
            r = CliRunner().invoke(_app(), [*cmd, "--quiet", "--threads", "1"])
            assert r.exit_code == 2, (cmd, r.output)
            last = r.output.strip().splitlines()
            assert len(last) == 1 and "read-only file system" in last[0], (cmd, r.output)
            assert "Traceback" not in r.output
        assert _tree(ro / "run") == before
        if mounted:  # a finished run on a read-only disk: nothing to write, nothing refused
            subprocess.run(["mount", "-o", "remount,rw", str(ro)], capture_output=True)
            evolve(EXP, ro / "run", resume=True)
            subprocess.run(["mount", "-o", "remount,ro", str(ro)], capture_output=True)
            assert evolve(EXP, ro / "run", resume=True).status == "finished"
            r = CliRunner().invoke(_app(), ["evolve", "--resume", str(ro / "run"), "--quiet"])
            assert r.exit_code == 0 and "is finished" in " ".join(r.output.split()), r.output
    finally:
        if mounted:
            _umount(ro)


def _erofs_open(real):
    def fake(path, flags, *a, **k):
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real(path, flags, *a, **k)
    return fake


def test_a_run_writes_only_its_own_files_and_releases_its_lock(tmp_path):
    r = evolve(EXP.model_copy(update={"generations": 3}), tmp_path / "r")
    names = sorted(p.name for p in r.run_dir.iterdir())
    assert names == ["bests", "champion.json", "checkpoint.json", "config.json", "history.csv"]


def test_enospc_at_every_write_of_a_run_is_one_line_and_the_run_then_resumes_exactly(tmp_path, monkeypatch):
    """A writer that fails at the n-th atomic write, for every n a small run makes."""
    import mav.shared.files as files

    args = ["--generations", "6", "--validate-every", "2", "--validation-epochs", "20",
            "--checkpoint-every", "2", "--threads", "1", "--quiet"]
    real = files.tempfile.mkstemp
    calls = {"n": 0, "fail_at": 0}

    def mkstemp(*a, **k):
        calls["n"] += 1
        if calls["n"] == calls["fail_at"]:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(*a, **k)

    monkeypatch.setattr(files.tempfile, "mkstemp", mkstemp)
    assert CliRunner().invoke(_app(), ["evolve", *args, "--out", str(tmp_path / "ref")]).exit_code == 0
    writes = calls["n"]
    assert writes >= 10
    print(f"ENOSPC at each of {writes} writes")
    for n in range(1, writes + 1):
        d = tmp_path / f"w{n}"
        calls.update(n=0, fail_at=n)
        r = CliRunner().invoke(_app(), ["evolve", *args, "--out", str(d)])
        assert r.exit_code == 2, (n, r.output)
        lines = r.output.strip().splitlines()
        assert lines[-1].startswith("error: cannot write ") and "no space left on device" in lines[-1], (n, r.output)
        assert len(lines) <= 3 and "Traceback" not in r.output  # banner line(s), then the error
        assert not _leftover_temporaries(d) and not (d / LOCK).exists()
        calls.update(n=0, fail_at=0)  # space again: resume, or start again if no run was written
        again = ["--resume", str(d), "--quiet", "--threads", "1"] if (d / "config.json").exists() else [*args, "--out", str(d)]
        r = CliRunner().invoke(_app(), ["evolve", *again])
        assert r.exit_code == 0, (n, r.output)
        assert history(d) == history(tmp_path / "ref"), n
        assert (d / "champion.json").read_bytes() == (tmp_path / "ref" / "champion.json").read_bytes(), n


def test_an_experiment_that_cannot_start_leaves_no_directory_from_the_command_line(tmp_path):
    toml = tmp_path / "far.toml"
    toml.write_text("generations = 3\nvalidation_epochs = 5\n[scenario]\nmin_start_distance_gu = 500000.0\n")
    r = CliRunner().invoke(_app(), ["evolve", "--config", str(toml), "--out", str(tmp_path / "r"), "--quiet"])
    assert r.exit_code == 2 and "Traceback" not in r.output, r.output
    assert r.output.strip().splitlines()[-1].startswith("error: ")
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(("optimizer", "edit", "needle"), [
    (CMAES(), lambda st: st.update(told_fitness=st["told_fitness"][:-1]), "told_fitness"),
    (CMAES(), lambda st: st["told_fitness"][0].append(1.0), "told_fitness[0]"),
    (OpenAIES(), lambda st: st.update(centre=st["centre"][:-1]), "centre"),
    (OpenAIES(), lambda st: st.update(adam_v=[-1.0] * len(st["adam_v"])), "adam_v"),
], ids=["cma-es short", "cma-es ragged", "openai-es centre", "openai-es adam_v"])
def test_damaged_strategy_states_are_one_line_errors(tmp_path, optimizer, edit, needle):
    """The checkpoint of CMA-ES and OpenAI-ES runs is checked as the GA's is."""
    exp = EXP.model_copy(update={"optimizer": optimizer})
    d = tmp_path / "run"
    calls = {"n": 0}

    def stop() -> bool:
        calls["n"] += 1
        return calls["n"] >= 6

    assert evolve(exp, d, should_stop=stop).status == "interrupted"
    doc = json.loads((d / "checkpoint.json").read_text())
    assert doc["optimizer"]["name"] == optimizer.name
    edit(doc["optimizer"]["state"])
    (d / "checkpoint.json").write_text(json.dumps(doc))
    with pytest.raises(MavError) as e:
        evolve(exp, d, resume=True)
    assert "\n" not in str(e.value) and "checkpoint.json" in str(e.value) and needle in str(e.value)


STAGED_TOML = """
generations = 40
validate_every = 3
validation_epochs = 60
checkpoint_every_generations = 7
stages = [{ scenario = { target_radius_gu = 150.0 }, generations = 25, label = "large target" }]
"""  # architecture 5, mav's default


@pytest.mark.slow
def test_sigkill_of_a_staged_run_around_its_stage_switch_resumes_to_the_uninterrupted_run(tmp_path):
    """Incremental evolution: kills before, around and after the switch at generation 25 (checkpoints
    every 7 generations): at row 20 (the resume starts from 14 in stage 0), at 26 (between the switch
    and the next checkpoint: the resume from 21 crosses the switch) and at 29 (from the checkpoint at
    28, in stage 1)."""
    cfg = tmp_path / "staged.toml"
    cfg.write_text(STAGED_TOML)
    ref = _cli("evolve", "--config", str(cfg), "--out", str(tmp_path / "ref"), "--threads", "1", "--quiet")
    _, err = ref.communicate(timeout=120)
    assert ref.returncode == 0, err
    stages = [int(r["stage"]) for r in history(tmp_path / "ref")]
    assert stages.index(1) == 25
    rng = random.Random(7)
    tried = 0
    for trial, rows in enumerate((20, 26, 29)):  # history rows at the kill
        d = tmp_path / f"kill{trial}"
        proc = _cli("evolve", "--config", str(cfg), "--out", str(d), "--threads", "1", "--quiet")
        t0 = time.monotonic()
        while _rows(d) < rows and proc.poll() is None and time.monotonic() - t0 < 90:
            time.sleep(0.001)
        time.sleep(rng.uniform(0.0, 0.01))
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
        if proc.returncode != -signal.SIGKILL:
            continue
        tried += 1
        res = _cli("evolve", "--resume", str(d), "--threads", str(1 + trial % 2), "--quiet")
        _, err = res.communicate(timeout=120)
        assert res.returncode == 0 and "Traceback" not in err, err
        assert history(d) == history(tmp_path / "ref")
        assert (d / "champion.json").read_bytes() == (tmp_path / "ref" / "champion.json").read_bytes()
        assert sorted(os.listdir(d / "bests")) == sorted(os.listdir(tmp_path / "ref" / "bests"))
    assert tried == 3


# ----------------------------------------------------------------------------- issue 23


def test_a_lock_naming_a_live_unrelated_process_is_taken_over_by_its_start_time(stopped_run, tmp_path):
    """Audit defect 15: the pid is alive, but it started at another time than the lock's writer."""
    import socket

    from mav.evolver.run import process_start

    d = tmp_path / "run"
    shutil.copytree(stopped_run, d)
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        start = process_start(sleeper.pid)
        assert start is not None
        (d / LOCK).write_text(json.dumps({"host": socket.gethostname(), "pid": sleeper.pid, "start": start + 1}))
        assert evolve(EXP, d, resume=True).status == "finished"
        assert not (d / LOCK).exists()
    finally:
        sleeper.kill()
        sleeper.wait()


@pytest.mark.parametrize("stored", ["its own start time", "no start time (an older mav's lock)"])
def test_a_lock_of_a_live_process_is_refused_and_an_unsure_one_names_the_file_to_delete(stopped_run, tmp_path,
                                                                                        stored):
    import socket

    from mav.evolver.run import process_start

    d = tmp_path / "run"
    shutil.copytree(stopped_run, d)
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        doc = {"host": socket.gethostname(), "pid": sleeper.pid}
        if stored == "its own start time":
            doc["start"] = process_start(sleeper.pid)
        (d / LOCK).write_text(json.dumps(doc))
        r = CliRunner().invoke(_app(), ["evolve", "--resume", str(d), "--quiet"])
        line = r.output.strip()
        assert r.exit_code == 2 and "in use by another mav process" in line and len(line.splitlines()) == 1, r.output
        assert (f"delete {d / LOCK}" in line) == (stored != "its own start time"), line
    finally:
        sleeper.kill()
        sleeper.wait()


def test_a_new_lock_stores_the_process_start_time(tmp_path):
    from mav.evolver.run import process_start

    lock = RunDirLock(tmp_path).acquire()
    try:
        doc = json.loads((tmp_path / LOCK).read_text())
        assert doc["pid"] == os.getpid() and doc["start"] == process_start(os.getpid()) is not None
    finally:
        lock.release()


def test_a_resume_keeps_the_users_own_files_in_bests(stopped_run, tmp_path):
    """Audit defect 16: only generation-bests mav wrote (gen_NNNNNN.json) after the checkpoint go."""
    d = tmp_path / "run"
    shutil.copytree(stopped_run, d)
    (d / "bests" / "gen_notes.json").write_text('{"my": "notes"}')
    (d / "bests" / "gen_000099.json").write_text("{}")  # a generation-best after the checkpoint
    assert evolve(EXP.model_copy(update={"generations": 14}), d, resume=True).status == "finished"
    assert (d / "bests" / "gen_notes.json").read_text() == '{"my": "notes"}'
    assert not (d / "bests" / "gen_000099.json").exists()


def test_stage_labels_print_as_written_not_as_markup(tmp_path):
    """Audit defect 8: "[/red]" crashed every non-quiet run; "[easy] big target" lost its word."""
    cfg = tmp_path / "label.toml"
    cfg.write_text('generations = 3\nepochs = 1\nvalidation_epochs = 5\n[[stages]]\ngenerations = 1\n'
                   'label = "[/red]"\n[[stages]]\ngenerations = 1\nlabel = "[easy] big target"\n')
    r = CliRunner().invoke(_app(), ["evolve", "--config", str(cfg), "--out", str(tmp_path / "run"), "--threads", "1"])
    assert r.exit_code == 0, r.output
    assert "stage 0 ([/red]), 1 of 3" in r.output and "stage 1 ([easy] big target), 2 of 3" in r.output, r.output


def test_run_paths_print_as_written_not_as_markup(tmp_path):
    out = tmp_path / "[bold]x[/bold]"
    r = CliRunner().invoke(_app(), ["evolve", "--generations", "1", "--validation-epochs", "5", "--quiet",
                                    "--threads", "1", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert f"champion: {out / 'champion.json'}" in r.output, r.output


def test_evolve_out_refuses_a_folder_of_the_users_own_files(tmp_path):
    """Audit defect 1: files with run-file names in a folder that holds no run are the user's."""
    d = tmp_path / "notes"
    d.mkdir()
    (d / "history.csv").write_text("my,own,data\n")
    (d / "champion.json").write_text('{"my": "notes"}\n')
    r = CliRunner().invoke(_app(), ["evolve", "--generations", "2", "--validation-epochs", "5", "--quiet",
                                    "--out", str(d)])
    assert r.exit_code == 2 and "is not empty and holds no run" in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1
    assert (d / "history.csv").read_text() == "my,own,data\n" and sorted(os.listdir(d)) == ["champion.json",
                                                                                           "history.csv"]
    with pytest.raises(MavError, match="not empty"):
        evolve(EXP, d)


def test_evolve_out_may_be_a_folder_a_killed_run_left_before_its_configuration(tmp_path):
    d = tmp_path / "run"
    (d / "bests").mkdir(parents=True)
    (d / "bests" / "README").write_text("mine")  # not a generation-best: the run leaves it alone
    (d / LOCK).write_text(json.dumps({"host": "elsewhere", "pid": 1}))
    os.utime(d / LOCK, (0, 0))  # stale
    assert evolve(EXP.model_copy(update={"generations": 2}), d).status == "finished"
    assert (d / "bests" / "README").read_text() == "mine"


@pytest.mark.parametrize("case", ["a run's champion", "inside the new run", "a user's file", "a special file"])
def test_evolve_rrd_never_replaces_a_run_file_or_a_file_that_is_not_a_recording(stopped_run, tmp_path, case):
    """Audit defect 1: ``--rrd`` over a champion replaced it; now the viewer's checks apply."""
    notes = tmp_path / "notes.txt"
    notes.write_text("mine")
    os.mkfifo(tmp_path / "pipe.rrd")  # the test's own: a broken check must never replace /dev/null
    rrd, words = {
        "a run's champion": (stopped_run / "champion.json", "inside the run directory"),
        "inside the new run": (tmp_path / "new" / "fit.rrd", "does not exist"),
        "a user's file": (notes, "not a Rerun recording"),
        "a special file": (tmp_path / "pipe.rrd", "not a regular file"),
    }[case]
    before = _tree(stopped_run)
    r = CliRunner().invoke(_app(), ["evolve", "--generations", "2", "--validation-epochs", "5", "--quiet",
                                    "--out", str(tmp_path / "new"), "--rrd", str(rrd)])
    assert r.exit_code == 2 and words in r.output and len(r.output.strip().splitlines()) == 1, r.output
    assert _tree(stopped_run) == before and notes.read_text() == "mine" and (tmp_path / "pipe.rrd").is_fifo()
    assert not (tmp_path / "new").exists()
    r = CliRunner().invoke(_app(), ["evolve", "--resume", str(stopped_run), "--quiet", "--rrd",
                                    str(stopped_run / "champion.json")])
    assert r.exit_code == 2 and "inside the run directory" in r.output, r.output
    assert _tree(stopped_run) == before


def test_evolve_rrd_replaces_an_earlier_recording_and_a_users_file_only_with_force(tmp_path):
    notes = tmp_path / "notes.rrd"
    notes.write_text("mine")
    args = ["evolve", "--generations", "1", "--validation-epochs", "5", "--quiet", "--threads", "1"]
    r = CliRunner().invoke(_app(), [*args, "--out", str(tmp_path / "a"), "--rrd", str(notes), "--force"])
    assert r.exit_code == 0, r.output
    assert notes.read_bytes()[:3] == b"RRF"
    r = CliRunner().invoke(_app(), [*args, "--out", str(tmp_path / "b"), "--rrd", str(notes)])
    assert r.exit_code == 0, r.output  # an earlier recording: replaced without --force
