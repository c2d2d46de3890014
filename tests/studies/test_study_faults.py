"""Studies and reports against faults and bad input.

Full and read-only disks are real small tmpfs mounts when the test may mount one (root), and a
writer that raises ENOSPC / EROFS at every atomic write otherwise; both kinds run in CI.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import socket
import subprocess
import sys
import time
import warnings
from contextlib import contextmanager
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mav.cli import app
from mav.evolver.run import evolve
from mav.shared.errors import MavError
from mav.shared.files import atomic_write_text
from mav.studies import report as report_mod
from mav.studies.report import build_report
from mav.studies.sweep import (
    MANIFEST,
    MAX_RUNS,
    jobqueue_cluster,
    local_cluster,
    parse_study,
    run_study,
)

FINISHED = """
name = "faults"
[experiment]
generations = 3
validation_epochs = 4
validate_every = 3
epochs = 2
[[grid]]
architectures = [1, 5]
seeds = 1
"""


def _one_error_line(output: str) -> str:
    lines = [ln for ln in output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), output
    assert "Traceback" not in output
    return lines[0]


@pytest.fixture(scope="module")
def finished_study(tmp_path_factory) -> Path:
    """Two finished runs and their manifest, made without Dask (evolve, then a sweep with nothing to do)."""
    out = tmp_path_factory.mktemp("finished") / "faults"
    study = parse_study(FINISHED)
    for p in study.plan(out):
        evolve(p.experiment, p.run_dir)
    run_study(study, out, None)
    (out.parent / "faults.toml").write_text(FINISHED)
    return out


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, symlinks=True)
    return dst


# ----------------------------------------------------------------------------- real small disks


def _can_mount() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("mount") is not None


@contextmanager
def tmpfs(path: Path, size: str = "256k"):
    path.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.decode().strip()}); the ENOSPC writer tests cover it")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def _remount(path: Path, opts: str) -> None:
    subprocess.run(["mount", "-o", f"remount,{opts}", str(path)], check=True, capture_output=True)


def _fill(path: Path) -> None:
    """Fill the file system of ``path`` to the last byte."""
    fd = os.open(path / "filler", os.O_CREAT | os.O_WRONLY | os.O_APPEND)
    try:
        for size in (1 << 20, 4096, 1):
            try:
                while True:
                    os.write(fd, b"\0" * size)
            except OSError as e:
                assert e.errno == errno.ENOSPC
    finally:
        os.close(fd)


def _no_temporaries(root: Path) -> list[Path]:
    return [p for p in root.rglob("*") if p.name.endswith((".tmp", ".old"))]


needs_mount = pytest.mark.skipif(not _can_mount(), reason="mounting a tmpfs needs root (CI runs as root; the ENOSPC writer tests cover the same paths without it)")


@needs_mount
def test_report_on_a_full_disk_is_one_line_and_leaves_no_temporary_files(finished_study, tmp_path):
    with tmpfs(tmp_path / "fs", "16m") as fs:
        study = _copy(finished_study, fs / "faults")
        _fill(fs)
        r = CliRunner().invoke(app, ["report", str(study)])
        assert r.exit_code == 2
        line = _one_error_line(r.output)
        assert "cannot write" in line and "no space left on device" in line, line
        assert not _no_temporaries(study) and not (study / "report").exists()


@needs_mount
def test_report_on_a_read_only_disk_is_one_line(finished_study, tmp_path):
    with tmpfs(tmp_path / "fs", "16m") as fs:
        study = _copy(finished_study, fs / "faults")
        _remount(fs, "ro")
        r = CliRunner().invoke(app, ["report", str(study)])
        assert r.exit_code == 2
        assert "read-only file system" in _one_error_line(r.output)


@needs_mount
def test_sweeping_a_finished_study_on_a_read_only_disk_writes_nothing_and_succeeds(finished_study, tmp_path):
    with tmpfs(tmp_path / "fs", "16m") as fs:
        study = _copy(finished_study, fs / "faults")
        before = {p: p.stat().st_mtime_ns for p in study.rglob("*")}
        _remount(fs, "ro")
        r = CliRunner().invoke(app, ["sweep", str(finished_study.parent / "faults.toml"), "--out", str(study)])
        assert r.exit_code == 0, r.output
        assert "2/2 runs finished" in r.output
        _remount(fs, "rw")
        assert {p: p.stat().st_mtime_ns for p in study.rglob("*")} == before


@needs_mount
def test_sweeping_an_unfinished_study_on_a_read_only_disk_is_one_line(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text(FINISHED)
    with tmpfs(tmp_path / "fs", "16m") as fs:
        (fs / "out").mkdir()
        _remount(fs, "ro")
        r = CliRunner().invoke(app, ["sweep", str(toml), "--out", str(fs / "out"), "--workers", "1", "--quiet"])
        assert r.exit_code == 2
        assert "read-only file system" in _one_error_line(r.output)


FULL = """
name = "full"
[experiment]
generations = 12
validation_epochs = 4
validate_every = 4
epochs = 2
checkpoint_every_generations = 2
[[grid]]
architectures = [5, 11]
seeds = 2
"""


@pytest.mark.slow
@needs_mount
def test_a_sweep_that_fills_the_disk_fails_in_one_line_and_its_manifest_never_says_running(tmp_path):
    """The disk fills in the middle of a sweep: runs fail with the reason, the sweep says so in
    lines without a traceback, study.json says no run is running; with room again, the rerun finishes."""
    toml = tmp_path / "full.toml"
    toml.write_text(FULL)
    with tmpfs(tmp_path / "fs", "128k") as fs:  # the four runs need about 160k
        out = fs / "out"
        cmd = [sys.executable, "-m", "mav.cli", "sweep", str(toml), "--out", str(out), "--workers", "1", "--quiet"]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
        assert r.returncode != 0, r.stderr
        assert "Traceback" not in r.stderr + r.stdout and "no space left on device" in r.stderr + r.stdout, r.stderr
        doc = json.loads((out / MANIFEST).read_text())
        assert all(run["status"] != "running" for run in doc["runs"]) and doc["counts"]["running"] == 0
        assert not [p for p in _no_temporaries(out) if p.name.endswith(".tmp")]
        _remount(fs, "size=64m")
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
        assert r.returncode == 0, r.stderr
        assert json.loads((out / MANIFEST).read_text())["counts"]["finished"] == 4


# ----------------------------------------------------------------------------- a writer that fails


def _failing_writes(monkeypatch, err: int) -> None:
    """Every atomic write (mkstemp beside the target) and folder creation fails with ``err``."""
    import mav.shared.files as files

    def fail(*a, **k):
        raise OSError(err, os.strerror(err))

    monkeypatch.setattr(files.tempfile, "mkstemp", fail)
    monkeypatch.setattr(report_mod.Path, "mkdir", fail)


@pytest.mark.parametrize("err, words", [(errno.ENOSPC, "no space left on device"),
                                        (errno.EROFS, "read-only file system"),
                                        (errno.EACCES, "permission denied")])
def test_report_write_failures_are_one_line(finished_study, tmp_path, monkeypatch, err, words):
    study = _copy(finished_study, tmp_path / "faults")
    _failing_writes(monkeypatch, err)
    r = CliRunner().invoke(app, ["report", str(study)])
    assert r.exit_code == 2
    assert words in _one_error_line(r.output).lower()
    assert not _no_temporaries(study)


def test_report_figure_write_failure_midway_leaves_the_old_report(finished_study, tmp_path, monkeypatch):
    """ENOSPC at the 3rd figure: one line, the earlier report intact, no temporary folder."""
    study = _copy(finished_study, tmp_path / "faults")
    build_report(study)
    old = (study / "report" / "report.md").read_bytes()
    real = report_mod._save
    calls = []

    def flaky(fig, path, fmt, dpi):
        calls.append(path)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fig, path, fmt, dpi)

    monkeypatch.setattr(report_mod, "_save", flaky)
    with pytest.raises(MavError, match="no space left on device"):
        build_report(study)
    assert (study / "report" / "report.md").read_bytes() == old
    assert not _no_temporaries(study)


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EROFS])
def test_sweep_manifest_write_failure_is_one_line(finished_study, tmp_path, monkeypatch, err):
    """A sweep that must write its manifest (here: a changed study file) and cannot: one line."""
    study = _copy(finished_study, tmp_path / "faults")
    toml = tmp_path / "changed.toml"
    toml.write_text(FINISHED + "# a comment changes the study copy\n")
    _failing_writes(monkeypatch, err)
    r = CliRunner().invoke(app, ["sweep", str(toml), "--out", str(study)])
    assert r.exit_code == 2
    assert os.strerror(err).lower() in _one_error_line(r.output).lower()


# ----------------------------------------------------------------------------- oversized grids


@pytest.mark.parametrize("grid", [
    "seeds = 1000000000000",
    "architectures = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24]\n"
    "seeds = 100000",
    "seeds = 1000\nscenario = { kind = \"evasive\", target_speed_fraction = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, "
    "0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0, 2.1] }",
    "seeds = [0, 99999999999999]",
])
def test_oversized_study_grids_are_one_line_before_planning(grid, tmp_path):
    text = 'name = "big"\n[[grid]]\n' + (grid if grid.startswith("architectures") else "architectures = [1]\n" + grid)
    toml = tmp_path / "big.toml"
    toml.write_text(text)
    t = time.perf_counter()
    r = CliRunner().invoke(app, ["sweep", str(toml), "--out", str(tmp_path / "o"), "--dry-run"])
    assert time.perf_counter() - t < 5
    assert r.exit_code == 2
    line = _one_error_line(r.output)
    assert f"{MAX_RUNS:,}" in line or "seeds" in line, line


def test_the_largest_allowed_grid_plans_quickly(tmp_path):
    study = parse_study(f'name = "edge"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = [1, 2]\n'
                        f'seeds = {MAX_RUNS // 2}\n')
    t = time.perf_counter()
    assert len(study.plan(tmp_path)) == MAX_RUNS
    assert time.perf_counter() - t < 30


@pytest.mark.parametrize("grid, words", [
    ("architectures = [5, 5]", "lists 5 twice"),
    ("architectures = [5]\nscenario = { kind = \"evasive\", target_speed_fraction = [0.5, 0.5] }", "0.5 twice"),
    ("architectures = [5]\nseeds = [true, false]", "'seeds'"),
    ("architectures = [5]\ngenerations = [10, 10]", "generations lists 10 twice"),
])
def test_repeated_grid_values_are_named_in_the_error(grid, words):
    with pytest.raises(MavError, match=words):
        parse_study(f'name = "x"\n[[grid]]\n{grid}\n', "s.toml")


def test_close_axis_values_get_distinct_run_names(tmp_path):
    """0.33333 and 0.333333 both fit %.4g as 0.3333: the tokens take more digits for that axis only."""
    study = parse_study('name = "x"\n[[grid]]\narchitectures = [5]\n'
                        'scenario = { kind = "evasive", target_speed_fraction = [0.33333, 0.333333, 0.5] }\n')
    names = [p.name for p in study.plan(tmp_path)]
    assert names == ["evasive-ts0.33333-arch05-seed000", "evasive-ts0.333333-arch05-seed000",
                     "evasive-ts0.5-arch05-seed000"]
    shipped = parse_study(Path("studies/evasive-quick.toml").read_text())
    assert "evasive-ts0.3333-arch05-seed000" in [p.name for p in shipped.plan(tmp_path)]


# ----------------------------------------------------------------------------- study.json trusted no more


@pytest.mark.parametrize("edit, words", [
    (lambda d: d.pop("runs"), "'runs' is not a list"),
    (lambda d: d.__setitem__("runs", "abc"), "'runs' is not a list"),
    (lambda d: d["runs"][0].pop("name"), "runs[0]: name None"),
    (lambda d: d["runs"][0].__setitem__("name", "../../OTHER/static-arch05-seed000"), "not a run name"),
    (lambda d: d["runs"][0].__setitem__("name", "/etc"), "not a run name"),
    (lambda d: d["runs"][0]["params"].__setitem__("architecture", "five"), "architecture 'five'"),
    (lambda d: d["runs"][0]["params"].__setitem__("architecture", 99), "architecture 99"),
    (lambda d: d["runs"][0]["params"].__setitem__("group", "a/b"), "group 'a/b'"),
    (lambda d: d["runs"][0]["params"].__setitem__("seed", -1), "seed -1"),
    (lambda d: d["runs"][0].__setitem__("status", "done"), "status 'done'"),
    (lambda d: d["runs"][0].__setitem__("params", [1]), "'params' is not a table"),
    (lambda d: d["runs"].append(dict(d["runs"][0])), "listed twice"),
    (lambda d: d["runs"].__setitem__(0, 7), "runs[0] is not a table"),
    (lambda d: d.__setitem__("study", 3), "'study'"),
    (lambda d: d["runs"][0].__setitem__("attempts", "x"), "attempts"),
])
def test_report_and_sweep_refuse_a_hand_edited_manifest_in_one_line(finished_study, tmp_path, edit, words):
    study = _copy(finished_study, tmp_path / "faults")
    doc = json.loads((study / MANIFEST).read_text())
    edit(doc)
    (study / MANIFEST).write_text(json.dumps(doc))
    for args in (["report", str(study)], ["sweep", str(finished_study.parent / "faults.toml"), "--out", str(study)]):
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 2, (args, r.output)
        line = _one_error_line(r.output)
        assert "study.json: damaged" in line and words in line, line


@pytest.mark.parametrize("text", ["", "{", "\xff\xfe", "[]", '{"format": "other"}', "1e999999"])
def test_a_garbage_manifest_is_one_line(finished_study, tmp_path, text):
    study = _copy(finished_study, tmp_path / "faults")
    (study / MANIFEST).write_bytes(text.encode("latin-1"))
    r = CliRunner().invoke(app, ["report", str(study)])
    assert r.exit_code == 2
    assert "study.json" in _one_error_line(r.output)


def test_report_never_reads_a_run_outside_the_study(finished_study, tmp_path):
    """A run directory that is a link out of the study is left out, not read."""
    study = _copy(finished_study, tmp_path / "faults")
    outside = tmp_path / "elsewhere"
    name = "static-arch05-seed000"
    shutil.move(study / name, outside)
    (study / name).symlink_to(outside)
    rep = build_report(study)
    assert rep.runs_used == 1 and rep.runs_missing[0][0] == name and "outside" in rep.runs_missing[0][1]


def test_report_refuses_to_replace_a_users_file_named_report(finished_study, tmp_path):
    study = _copy(finished_study, tmp_path / "faults")
    (study / "report").write_text("my notes")
    with pytest.raises(MavError, match="not a report folder"):
        build_report(study)
    assert (study / "report").read_text() == "my notes"


# ----------------------------------------------------------------------------- sweep options


def test_sweep_out_must_be_a_study_or_a_new_or_empty_folder(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text(FINISHED)
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "thesis.tex").write_text("x")
    r = CliRunner().invoke(app, ["sweep", str(toml), "--out", str(busy)])
    assert r.exit_code == 2 and "not a study directory" in _one_error_line(r.output)
    assert sorted(p.name for p in busy.iterdir()) == ["thesis.tex"]


@pytest.mark.parametrize("args, words", [
    (["--workers", "0"], "--workers must be at least 1"),
    (["--numba-cache-dir", "FILE"], "is a file"),
])
def test_sweep_option_mistakes_are_one_line(tmp_path, args, words):
    toml = tmp_path / "s.toml"
    toml.write_text(FINISHED)
    (tmp_path / "FILE").write_text("")
    args = [str(tmp_path / a) if a == "FILE" else a for a in args]
    r = CliRunner().invoke(app, ["sweep", str(toml), "--out", str(tmp_path / "o"), *args])
    assert r.exit_code == 2 and words in _one_error_line(r.output)


def test_local_cluster_beside_a_busy_port_8787_gives_no_warning():
    """Another sweep (or anything) on 8787: no raw Dask UserWarning; Dask's HTTP server stays on localhost."""
    s = socket.socket()
    try:
        s.bind(("127.0.0.1", 8787))
        s.listen()
    except OSError:
        pass  # already busy: just as good
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with local_cluster(1) as cl:
                link = cl.dashboard_link
    finally:
        s.close()
    assert not [w for w in caught if "already in use" in str(w.message)], [str(w.message) for w in caught]
    assert "127.0.0.1" in link


@pytest.mark.slow  # a real sweep process: 5 s
def test_a_one_worker_sweep_says_worker_not_workers(finished_study, tmp_path):
    toml = tmp_path / "t.toml"
    toml.write_text(FINISHED.replace("generations = 3", "generations = 2"))
    r = subprocess.run([sys.executable, "-m", "mav.cli", "sweep", str(toml), "--out", str(tmp_path / "o"),
                        "--workers", "1", "--quiet"], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    assert "cluster: local, 1 single-threaded worker\n" in r.stderr, r.stderr
    assert "UserWarning" not in r.stderr and "site-packages" not in r.stderr


# ----------------------------------------------------------------------------- batch clusters


@pytest.mark.parametrize("kind", ["sge", "slurm"])
def test_batch_cluster_scheduler_and_jobs_speak_tls_with_the_studys_certificates(kind, tmp_path):
    from distributed.security import Security

    tls = tmp_path / "study" / ".dask-tls"
    cl = jobqueue_cluster(kind, tls_dir=tls, numba_cache_dir="/shared/my cache;touch marker")
    try:
        script = cl.job_script()
        assert cl.scheduler_address.startswith("tls://"), cl.scheduler_address
        assert isinstance(cl.security, Security) and cl.security.require_encryption
        assert cl.security.tls_ca_file and cl.security.tls_scheduler_cert
        assert "tls://" in script and "--tls-ca-file" in script and "--tls-key" in script
        certs = sorted(tls.iterdir())
        assert certs and str(tls) in script
        assert all((p.stat().st_mode & 0o077) == 0 for p in certs)  # the key is the user's alone
        assert (tls.stat().st_mode & 0o077) == 0
        assert "export NUMBA_CACHE_DIR='/shared/my cache;touch marker'" in script
    finally:
        cl.close()


def test_a_client_without_the_certificates_cannot_join_the_batch_scheduler(tmp_path):
    from distributed import Client

    cl = jobqueue_cluster("slurm", tls_dir=tmp_path / "tls")
    try:
        port = cl.scheduler_address.rsplit(":", 1)[1]
        with pytest.raises((OSError, TimeoutError)):
            Client(f"tcp://127.0.0.1:{port}", timeout="2s")
        from distributed.security import Security

        with pytest.raises((OSError, TimeoutError)):  # TLS, but certificates of another authority
            Client(f"tls://127.0.0.1:{port}", security=Security.temporary(), timeout="3s")
        with Client(cl, timeout="10s") as c:  # the sweep's own client: the cluster's security
            assert c.scheduler_info()["address"].startswith("tls://")
    finally:
        cl.close()


def test_a_print_only_cluster_listens_on_localhost(tmp_path):
    cl = jobqueue_cluster("sge", tls_dir=tmp_path / "tls", listen_host="127.0.0.1")
    try:
        assert cl.scheduler_address.startswith("tls://127.0.0.1:")
    finally:
        cl.close()


def test_print_job_script_leaves_no_certificates_and_no_study_folder(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text(FINISHED)
    r = CliRunner().invoke(app, ["sweep", str(toml), "--out", str(tmp_path / "o"), "--cluster", "sge",
                                 "--print-job-script"])
    assert r.exit_code == 0, r.output
    assert "tls://" in r.output and "--tls-key" in r.output
    assert not (tmp_path / "o").exists()


def test_sweep_help_says_the_batch_scheduler_uses_tls():
    r = CliRunner().invoke(app, ["sweep", "--help"], env={"COLUMNS": "200"})
    assert "TLS" in r.output and "mutual authentication" in r.output


def test_atomic_helper_is_what_the_study_writes_with():
    """The study and report modules write through mav.shared.files (no own tempfile/os.replace code)."""
    import mav.studies.sweep as study_mod

    assert study_mod.atomic_write_text is atomic_write_text
    assert report_mod.atomic_write_text is atomic_write_text


# ----------------------------------------------------------------------------- the study's own files


@pytest.mark.parametrize("damage", ["garbage", "directory", "no generation", "not utf-8"])
def test_a_damaged_checkpoint_is_a_conflict_and_the_run_is_kept(finished_study, tmp_path, damage):
    """Never "restart" (which clears the run's files) on a checkpoint that exists but cannot be read."""
    from mav.studies.sweep import run_state

    study = _copy(finished_study, tmp_path / "faults")
    plan = parse_study(FINISHED).plan(study)[0]
    ck = plan.run_dir / "checkpoint.json"
    ck.unlink()
    if damage == "directory":
        ck.mkdir()
    else:
        ck.write_bytes({"garbage": b"{", "no generation": b"{}", "not utf-8": b"\xff\xfe"}[damage])
    state, _, problem = run_state(plan.run_dir, plan.experiment)
    assert state == "conflict" and "checkpoint.json: damaged" in problem
    r = CliRunner().invoke(app, ["sweep", str(finished_study.parent / "faults.toml"), "--out", str(study),
                                 "--dry-run"])
    assert r.exit_code == 0 and "Traceback" not in r.output
    assert (plan.run_dir / "history.csv").exists() and (plan.run_dir / "champion.json").exists()


@pytest.mark.parametrize("content", [b"", b"{", b"[]", b'{"pid": "x"}', b'{"host": "HOST"}', b"\xff"])
def test_a_garbage_lock_is_held_while_fresh_and_stale_when_old(tmp_path, content):
    from mav.studies.sweep import LOCK, RunLock

    content = content.replace(b"HOST", socket.gethostname().encode())
    (tmp_path / LOCK).write_bytes(content)
    with pytest.raises(MavError, match="is in use"):
        with RunLock(tmp_path, wait_s=0.0, stale_s=60):
            pass
    old = time.time() - 120
    os.utime(tmp_path / LOCK, (old, old))
    with RunLock(tmp_path, wait_s=0.0, stale_s=60):
        assert json.loads((tmp_path / LOCK).read_text())["pid"] == os.getpid()


def test_a_kind_axis_names_each_run_by_the_kind_it_flies(tmp_path):
    """Audit defect 14: the evasive run of a kind axis was named and recorded as static."""
    from mav.studies.sweep import load_study

    toml = tmp_path / "k.toml"
    toml.write_text('name = "k"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = [5]\n'
                    'scenario = { kind = ["static", "evasive"] }\n'
                    '[[grid]]\nname = "g"\narchitectures = [5]\nscenario = { kind = ["team"] }\n')
    plan = load_study(toml).plan(tmp_path / "out")
    got = [(p.name, p.params["scenario"], p.params["group"], p.experiment.scenario.kind) for p in plan]
    assert got == [("static-arch05-seed000", "static", "static", "static"),
                   ("evasive-arch05-seed000", "evasive", "evasive", "evasive"),
                   ("g-kindteam-arch05-seed000", "team", "g", "team")]


@pytest.mark.parametrize("optimizer", ['optimizer = { name = "cma-es", sigma0 = 1.0 }', 'optimizer = "openai-es"'])
def test_a_grids_ga_table_never_replaces_another_optimiser(optimizer):
    """Audit defect 14: a grid's ga = {...} replaced an [experiment] optimizer that is not the GA;
    now an error, as in a config file. With no optimiser named, or the GA's, ga sets the GA."""
    study = (f'name = "g"\n[experiment]\ngenerations = 2\n{optimizer}\n[[grid]]\narchitectures = [5]\n'
             'ga = { mutation_probability = [0.1, 0.2] }\n')
    with pytest.raises(MavError, match=r"grid 1: ga = \{\.\.\.\} sets the GA's settings, but the optimiser is"):
        parse_study(study)
    for fine in ('optimizer = { name = "ga" }', 'ga = { population = 30 }', ""):
        plan = parse_study(study.replace(optimizer, fine)).plan("/tmp/unused")
        assert {p.experiment.optimizer.name for p in plan} == {"ga"}
        assert [p.experiment.optimizer.mutation_probability for p in plan] == [0.1, 0.2]


def test_a_studys_layout_files_are_named_from_the_study_files_folder(tmp_path, monkeypatch):
    """Audit defect 14: a layout file in a study was read from the working directory; now from the
    study file's folder (base experiment and grid axis alike), stored absolute, names unchanged."""
    from mav.studies.sweep import load_study

    sub = tmp_path / "sub"
    (sub / "cities").mkdir(parents=True)
    for name, b in (("a", [300, 300, 80, 80, 200]), ("b", [500, 700, 60, 90, 150])):
        (sub / "cities" / f"{name}.json").write_text(json.dumps({"format": "mav-city", "buildings": [b]}))
    (sub / "s.toml").write_text(
        'name = "c"\n[experiment]\ngenerations = 2\nscenario = { world = { city = { file = "cities/a.json" } } }\n'
        '[[grid]]\narchitectures = [5]\n'
        '[[grid]]\nname = "axis"\narchitectures = [5]\ncity = { file = ["cities/a.json", "cities/b.json"] }\n')
    monkeypatch.chdir(tmp_path)  # not the study's folder
    plan = load_study("sub/s.toml").plan(tmp_path / "out")
    assert [p.error for p in plan] == [None] * 3
    files = [p.experiment.scenario.world.city.file for p in plan]
    assert files == [str(sub / "cities" / "a.json")] * 2 + [str(sub / "cities" / "b.json")]
    assert [p.experiment.scenario.world.city.buildings[0][0] for p in plan] == [300, 300, 500]
    assert plan[2].name == "axis-filecities_b.json-arch05-seed000" and plan[2].params["file"] == "cities/b.json"


# ----------------------------------------------------------------------------- issue 23: the report

ARCH1, ARCH5 = "static-arch01-seed000", "static-arch05-seed000"


def test_report_never_deletes_a_users_file_in_report(finished_study, tmp_path):
    """Audit defect 1: the report replaced the whole folder, the user's notes with it. A report/
    holding a file no report wrote is refused (the swap stays atomic: old report or new, never mixed)."""
    study = _copy(finished_study, tmp_path / "faults")
    build_report(study)
    notes = study / "report" / "my_notes.md"
    notes.write_text("my notes")
    before = sorted(p.name for p in (study / "report").iterdir())
    r = CliRunner().invoke(app, ["report", str(study)])
    assert r.exit_code == 2 and "my_notes.md" in r.output and "did not write" in _one_error_line(r.output)
    assert notes.read_text() == "my notes" and sorted(p.name for p in (study / "report").iterdir()) == before
    notes.unlink()
    assert build_report(study).runs_used == 2  # its own files only: replaced


def test_report_of_an_earlier_mav_without_a_listing_is_replaced_by_its_file_names(finished_study, tmp_path):
    study = _copy(finished_study, tmp_path / "faults")
    build_report(study)
    (study / "report" / report_mod.LISTING).unlink()
    assert build_report(study).runs_used == 2
    (study / "report" / report_mod.LISTING).unlink()
    (study / "report" / "fitness" / "notes.txt").write_text("mine")
    with pytest.raises(MavError, match="fitness/notes.txt"):
        build_report(study)


def test_report_removes_the_stale_temporary_folders_of_killed_reports_and_keeps_live_ones(finished_study,
                                                                                          tmp_path):
    """Audit defect 16: a SIGKILLed report left DIR/.report-XXXXXXXX.tmp/ behind for good."""
    from mav.evolver.run import process_start

    study = _copy(finished_study, tmp_path / "faults")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        host = socket.gethostname()
        for name, owner in ((".report-0000dead.tmp", {"host": host, "pid": dead.pid, "start": 1}),
                            (".report-00000001.tmp", {"host": host, "pid": live.pid,
                                                      "start": process_start(live.pid)})):
            (study / name).mkdir()
            (study / name / "table2.md").write_text("half a report")
            (study / name / ".owner.json").write_text(json.dumps(owner))
        (study / ".report-0000beef.old").mkdir()  # a kill between the two renames, an hour ago
        os.utime(study / ".report-0000beef.old", (0, 0))
        (study / ".report-notmine.tmp").mkdir()  # not a name a report uses
        build_report(study)
        left = sorted(p.name for p in study.iterdir() if p.name.startswith(".report-"))
        assert left == [".report-00000001.tmp", ".report-notmine.tmp"], left
        assert not (study / "report" / ".owner.json").exists()
    finally:
        live.kill()
        live.wait()


def _history_edit(change):
    def edit(d: Path) -> None:
        lines = (d / "history.csv").read_text().splitlines(keepends=True)
        (d / "history.csv").write_text("".join(change(lines)))
    return edit


def _best_fitness(value: str):
    """The first row's best_fitness set to ``value``."""
    def change(lines: list[str]) -> list[str]:
        cols = lines[1].split(",")
        cols[1] = value
        return [lines[0], ",".join(cols), *lines[2:]]
    return _history_edit(change)


REPORT_DAMAGE = {
    "history field over csv's limit": (_history_edit(lambda ls: [*ls[:2], ls[2].rstrip("\n") + "x" * 200_000 + "\n",
                                                                 *ls[3:]]), "field limit"),
    "history truncated to one row": (_history_edit(lambda ls: ls[:2]), "1 rows, not one per generation"),
    "history with a row repeated": (_history_edit(lambda ls: [*ls[:2], ls[1], *ls[2:3]]), "rows repeated"),
    "history with nan fitness": (_best_fitness("nan"), "non-finite best_fitness"),
    "history with inf fitness": (_best_fitness("inf"), "non-finite best_fitness"),
    "another run's champion": (lambda d: shutil.copy(d.parent / ARCH1 / "champion.json", d / "champion.json"),
                               "not of this run"),
}


@pytest.mark.parametrize("case", sorted(REPORT_DAMAGE))
def test_report_leaves_out_a_run_whose_files_do_not_make_one_run_with_a_note(finished_study, tmp_path, case):
    """Audit defects 7 and 16: a csv error was a traceback; a truncated, repeated or non-finite
    history, or another run's champion (reported under the wrong architecture), went in silently."""
    edit, words = REPORT_DAMAGE[case]
    study = _copy(finished_study, tmp_path / "faults")
    edit(study / ARCH5)
    rep = build_report(study)
    assert rep.runs_used == 1 and [n for n, _ in rep.runs_missing] == [ARCH5], rep.runs_missing
    assert words in rep.runs_missing[0][1], rep.runs_missing
    md = (study / "report" / "report.md").read_text()
    assert "## Runs left out" in md and ARCH5 in md.split("## Runs left out")[1]
    assert "| static | 5 |" not in (study / "report" / "table2.md").read_text()


def test_mav_report_says_each_run_it_left_out_and_why(finished_study, tmp_path):
    """A run left out is named on the terminal with its reason, not only in report.md (the audit's
    copied champion: the line said only "1 runs left out (not finished or failed)")."""
    study = _copy(finished_study, tmp_path / "faults")
    REPORT_DAMAGE["another run's champion"][0](study / ARCH5)
    r = CliRunner().invoke(app, ["report", str(study)])
    assert r.exit_code == 0, r.output
    assert f"  {ARCH5}: left out: its champion.json is not of this run" in r.output, r.output


def test_report_markdown_carries_no_raw_html_from_names_and_values(finished_study, tmp_path):
    """Audit defect 9: grid values, params keys and the study directory's name reached report.md raw."""
    evil = "<img src=x onerror=alert(1)>"
    study = _copy(finished_study, tmp_path / "faults")
    doc = json.loads((study / "study.json").read_text())
    for i, run in enumerate(doc["runs"]):
        run["params"]["file"] = f"cities/{evil}{i}.json"
        run["params"][f"{evil}|key"] = f"<b>{i}</b>"
    (study / "study.json").write_text(json.dumps(doc))
    build_report(study)
    named = tmp_path / evil.replace("/", "_")
    shutil.copytree(study, named)
    (named / "study.json").unlink()
    shutil.rmtree(named / "report")
    build_report(named)  # the title is the folder's name
    for d in (study, named):
        for md in (d / "report").glob("*.md"):
            text = md.read_text()
            assert "<img" not in text and "<b>" not in text, (md, [ln for ln in text.splitlines() if "<" in ln])
    assert "&lt;img src=x onerror=alert(1)&gt;" in (study / "report" / "report.md").read_text()
    assert "# Study &lt;img src=x onerror=alert(1)&gt;: report" in (named / "report" / "report.md").read_text()


def test_markdown_text_escapes_html_and_markup_and_keeps_plain_names():
    from mav.studies.markdown import md_link, md_text

    assert md_text("static-ts0.5 arch_05") == "static-ts0.5 arch_05"
    assert md_text("<a href='x'>&</a>") == "&lt;a href='x'&gt;&amp;&lt;/a&gt;"
    assert md_text("a|b *c* [d](e) `f`\nnew") == "a\\|b \\*c\\* \\[d\\](e) \\`f\\` new"
    assert md_link("fitness/a b<c>.png") == "fitness/a%20b%3Cc%3E.png"
