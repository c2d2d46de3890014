"""`mav view` and `mav record` against faults and hostile input: a full disk, outputs that
would replace their inputs, a hand-edited energy too large to record, file names that are HTML."""

from __future__ import annotations

import builtins
import contextlib
import errno
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import viser
from typer.testing import CliRunner

import mav.shared.files
from mav.cli import app
from mav.viewer.app import ViewerApp
from mav.viewer.replay import open_source
from tests.viewer.conftest import free_port

runner = CliRunner()


def _one_line(result) -> str:
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert "Traceback" not in result.output
    assert len(lines) == 1, result.output
    return lines[0]


# --- a full disk -----------------------------------------------------------------------------

@contextlib.contextmanager
def _small_disk(tmp_path: Path, monkeypatch):
    """A 256 KiB tmpfs (as root); where mounting is not allowed, a writer whose every write raises
    ENOSPC. Yields (folder, how)."""
    folder = tmp_path / "small"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(folder)],
                             capture_output=True).returncode == 0
    try:
        if mounted:
            yield folder, "tmpfs"
        else:
            _patch_enospc(monkeypatch)
            yield folder, "patched"
    finally:
        if mounted:
            subprocess.run(["umount", str(folder)], check=False)


def _patch_enospc(monkeypatch) -> None:
    """Every file mav.shared.files opens for writing fails with ENOSPC at its first write."""

    class Full(io.RawIOBase):
        def writable(self):
            return True

        def write(self, b):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def fake_open(file, mode="r", *args, **kwargs):
        if any(c in mode for c in "wax"):
            builtins.open(file, mode, *args, **kwargs).close()  # the temporary exists, as in life
            return Full()
        return builtins.open(file, mode, *args, **kwargs)

    monkeypatch.setattr(mav.shared.files, "open", fake_open, raising=False)


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name != "filler")


@pytest.mark.parametrize("how", ["tmpfs", "patched"])
@pytest.mark.parametrize("command", ["record", "html"])
def test_a_full_disk_is_one_line_non_zero_exit_and_no_temporary(command, how, static_file, tmp_path, monkeypatch,
                                                                 compiled_kernel):
    """Both ways of filling the disk run in CI: a real small file system (as root), and a writer that
    raises ENOSPC (always; also the fallback when mounting is not allowed). The time limit is the
    command's own (the kernel compiled before it)."""
    if how == "patched":
        folder = tmp_path / "small"
        folder.mkdir()
        _patch_enospc(monkeypatch)
        ctx = contextlib.nullcontext((folder, "patched"))
    else:
        ctx = _small_disk(tmp_path, monkeypatch)
    with ctx as (folder, got):
        out = folder / ("x.rrd" if command == "record" else "x.html")
        opt = ["-o", str(out)] if command == "record" else ["--html", str(out)]
        verb = "record" if command == "record" else "view"
        t0 = time.monotonic()
        result = runner.invoke(app, [verb, str(static_file), "--epochs", "4", *opt])
        assert time.monotonic() - t0 < 120
        assert result.exit_code == 2, (got, result.output)
        line = _one_line(result)
        assert line == f"error: cannot write {out}: no space left on device", (got, line)
        assert _leftovers(folder) == []


def test_record_on_a_full_disk_in_a_real_process_ends_and_ctrl_c_stops_it(static_file, tmp_path):
    """As a user runs it: no hang (it ends by itself with exit 2), and SIGINT during a recording stops
    it at once with no temporary file left."""
    folder = tmp_path / "small"
    folder.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(folder)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (not root); the patched writer covers the full disk")
    try:
        cmd = [sys.executable, "-m", "mav.cli", "record", str(static_file), "--epochs", "4", "-o", str(folder / "x.rrd")]
        # the test run's numba cache, which the suite fills before a process starts (tests/conftest.py)
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
        assert p.returncode == 2, p.stderr
        assert "no space left on device" in p.stderr + p.stdout and "Traceback" not in p.stderr
        assert _leftovers(folder) == []
        q = subprocess.Popen([*cmd[:-1], str(folder / "y.rrd"), "--epochs", "64", "--seed", "1"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(3.0)
        q.send_signal(signal.SIGINT)
        try:
            _, err = q.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            q.kill()
            raise AssertionError("Ctrl-C did not stop mav record") from None
        assert q.returncode != 0
        assert _leftovers(folder) == []
    finally:
        subprocess.run(["umount", str(folder)], check=False)


# --- outputs that are inputs -----------------------------------------------------------------

@pytest.mark.parametrize("case", ["view-onto-itself", "record-onto-itself", "html-into-run", "rrd-into-bests",
                                  "html-onto-run-dir"])
def test_an_output_that_is_an_input_or_inside_a_run_is_refused(case, run_dir, static_file, tmp_path):
    champion = run_dir / "champion.json"
    before = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}
    args = {
        "view-onto-itself": ["view", str(champion), "--html", str(champion)],
        "record-onto-itself": ["record", str(champion), "-o", str(champion)],
        "html-into-run": ["view", str(run_dir), "--html", str(run_dir / "history.csv")],
        "rrd-into-bests": ["record", str(static_file), "-o", str(run_dir / "bests" / "gen_000000.json")],
        "html-onto-run-dir": ["view", str(run_dir), "--html", str(run_dir)],
    }[case]
    result = runner.invoke(app, [*args, "--epochs", "1"])
    assert result.exit_code == 2, result.output
    line = _one_line(result)
    assert "write the replay elsewhere" in line
    assert {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()} == before
    assert not (run_dir / "history.csv").exists() or (run_dir / "history.csv") in before


def test_an_output_beside_the_run_is_written(run_dir, tmp_path):
    result = runner.invoke(app, ["record", str(run_dir), "-o", str(tmp_path / "flight.rrd"), "--epochs", "1"])
    assert result.exit_code == 0, result.output


# --- sizes -----------------------------------------------------------------------------------

@pytest.mark.parametrize("command", ["record", "html", "serve"])
def test_a_huge_hand_edited_energy_is_one_line_before_any_allocation(command, static_file, tmp_path):
    doc = json.loads(static_file.read_text())
    doc["experiment"]["scenario"]["energy_steps"] = 10**12
    bad = tmp_path / "huge.json"
    bad.write_text(json.dumps(doc))
    args = {"record": ["record", str(bad), "-o", str(tmp_path / "x.rrd")],
            "html": ["view", str(bad), "--html", str(tmp_path / "x.html")],
            "serve": ["view", str(bad), "--no-browser", "--port", "0"]}[command]
    result = runner.invoke(app, args)
    assert result.exit_code == 2
    line = _one_line(result)
    assert "energy_steps" in line  # the config's own bound, or the replay's memory check below
    assert sorted(p.name for p in tmp_path.iterdir()) == ["huge.json"]


@pytest.mark.parametrize("command", ["record", "html"])
def test_a_recording_larger_than_the_memory_bound_is_refused_before_allocation(command, static_file, tmp_path,
                                                                               monkeypatch):
    """The replay sizes its recording buffers from energy_steps: their size is checked first."""
    import mav.viewer.replay as replay_mod

    monkeypatch.setattr(replay_mod, "MAX_RECORDING_BYTES", 1024**2)
    doc = json.loads(static_file.read_text())
    doc["experiment"]["scenario"]["energy_steps"] = 100_000
    bad = tmp_path / "long.json"
    bad.write_text(json.dumps(doc))
    args = {"record": ["record", str(bad), "-o", str(tmp_path / "x.rrd")],
            "html": ["view", str(bad), "--html", str(tmp_path / "x.html")]}[command]
    result = runner.invoke(app, [*args, "--seed", "1"])
    assert result.exit_code == 2, result.output
    line = _one_line(result)
    assert "energy_steps 100000: recording one epoch would need 18.3 MiB of memory" in line, line
    assert "at most 1.0 MiB" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.json"]


def test_long_energies_replay_in_smaller_batches_within_the_bound(static_file, monkeypatch):
    import mav.viewer.replay as replay_mod
    from mav.shared.individual import load_individual

    exp = load_individual(static_file).experiment
    per_epoch = replay_mod.recording_bytes_per_epoch(exp)
    monkeypatch.setattr(replay_mod, "MAX_RECORDING_BYTES", 3 * per_epoch)
    assert replay_mod.epochs_per_call(exp) == 3


# --- hostile names ---------------------------------------------------------------------------

HOSTILE = '<img src=x onerror=alert(1)>'


def test_file_and_directory_names_reach_the_gui_escaped(run_dir, tmp_path):
    """viser renders Markdown's raw HTML unsanitised: no name may arrive as markup."""
    hostile_dir = tmp_path / f"{HOSTILE}run"
    run_dir.rename(hostile_dir)
    single = tmp_path / f"{HOSTILE}.json"
    single.write_bytes((hostile_dir / "champion.json").read_bytes())
    for path in (hostile_dir, single):
        with contextlib.redirect_stdout(io.StringIO()):
            server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
        try:
            viewer = ViewerApp(server, open_source(path), epochs=1)
            assert HOSTILE not in viewer.legend.content
            for text in (viewer.title.content, viewer.panel.content):
                # only the viewer's own markup: a name never opens a tag
                tags = set(re.findall(r"<\s*/?\s*([A-Za-z][A-Za-z0-9]*)", text))
                assert tags <= {"span", "div", "b", "table", "tr", "td", "th", "br"}, (tags, text)
            assert "&lt;img src=x onerror=alert" in viewer.title.content
        finally:
            with contextlib.redirect_stdout(io.StringIO()):
                server.stop()


# --- issue 23: outputs replace only mav's own exports of their kind ---------------------------

def _study_files(tmp_path: Path) -> dict[str, Path]:
    """A study directory's manifest and study file (no config.json: not a run directory)."""
    study = tmp_path / "study"
    study.mkdir()
    files = {"study.json": study / "study.json", "study.toml": study / "study.toml"}
    files["study.json"].write_text('{"format": "mav-study"}\n')
    files["study.toml"].write_text('name = "tiny"\n')
    return files


@pytest.mark.parametrize("command, name", [("html", "study.json"), ("html", "study.toml"),
                                           ("record", "study.json"), ("record", "study.toml")])
def test_an_export_over_a_file_mav_did_not_write_is_refused_unless_forced(command, name, static_file, tmp_path):
    """Audit defect 1: ``--html`` and ``-o`` replaced a study's manifest and study file."""
    target = _study_files(tmp_path)[name]
    before = target.read_bytes()
    args = (["view", str(static_file), "--html", str(target)] if command == "html"
            else ["record", str(static_file), "-o", str(target)])
    result = runner.invoke(app, [*args, "--epochs", "1"])
    assert result.exit_code == 2, result.output
    line = _one_line(result)
    assert "exists and is not" in line and "--force" in line, line
    assert target.read_bytes() == before
    assert runner.invoke(app, [*args, "--epochs", "1", "--force"]).exit_code == 0
    assert target.read_bytes() != before


@pytest.mark.parametrize("command", ["html", "record"])
def test_an_earlier_export_of_the_same_kind_is_replaced_and_one_of_the_other_kind_is_not(command, static_file,
                                                                                           tmp_path):
    html, rrd = tmp_path / "replay.html", tmp_path / "flight.rrd"
    assert runner.invoke(app, ["view", str(static_file), "--html", str(html), "--epochs", "1"]).exit_code == 0
    assert runner.invoke(app, ["record", str(static_file), "-o", str(rrd), "--epochs", "1"]).exit_code == 0
    same, other = (html, rrd) if command == "html" else (rrd, html)
    args = ["view", str(static_file), "--html"] if command == "html" else ["record", str(static_file), "-o"]
    assert runner.invoke(app, [*args, str(same), "--epochs", "1", "--seed", "3"]).exit_code == 0
    kept = other.read_bytes()
    result = runner.invoke(app, [*args, str(other), "--epochs", "1"])
    assert result.exit_code == 2 and "exists and is not" in _one_line(result)
    assert other.read_bytes() == kept


def test_an_export_onto_a_special_file_is_refused_even_with_force(static_file, tmp_path):
    fifo = tmp_path / "pipe.rrd"  # a FIFO of the test's own: a broken check must not replace /dev/null
    os.mkfifo(fifo)
    result = runner.invoke(app, ["record", str(static_file), "-o", str(fifo), "--epochs", "1", "--force"])
    assert result.exit_code == 2 and "not a regular file" in _one_line(result)
    assert fifo.is_fifo()


def test_the_force_help_says_how_mav_knows_its_own_exports():
    for command in ("view", "record", "evolve"):
        out = runner.invoke(app, [command, "--help"], terminal_width=400, env={"COLUMNS": "400"}).output
        text = " ".join(out.replace("│", " ").split())
        assert "--force" in text and "Rerun's file header" in text, (command, text)


@pytest.mark.parametrize("host, url", [("::1", "http://[::1]:8080"), ("127.0.0.1", "http://127.0.0.1:8080"),
                                       ("fe80::1%eth0", "http://[fe80::1%25eth0]:8080"),
                                       ("localhost", "http://localhost:8080")])
def test_the_viewer_address_of_an_ipv6_host_is_a_url_a_browser_opens(host, url):
    """Audit defect 12: ``http://::1:8080`` is not a URL (no port for urlsplit, curl refuses it)."""
    from urllib.parse import urlsplit

    from mav.viewer.app import viewer_url

    assert viewer_url(host, 8080) == url
    assert urlsplit(viewer_url(host, 8080)).port == 8080


def test_the_viewer_on_ipv6_loopback_prints_and_opens_the_bracketed_address(static_file, monkeypatch):
    import threading
    import webbrowser

    from mav.viewer import app as viewer_app

    probe = __import__("socket").socket(__import__("socket").AF_INET6)
    try:
        probe.bind(("::1", 0))
    except OSError:
        pytest.skip("this machine has no IPv6 loopback (viewer_url's own test still runs)")
    finally:
        probe.close()
    stop, lines, opened = threading.Event(), [], []
    monkeypatch.setattr(webbrowser, "open", opened.append)

    def echo(line: str) -> None:
        lines.append(line)
        if line.startswith("mav viewer:"):
            stop.set()

    viewer_app._serve(open_source(static_file), stop, host="::1", port=free_port(), open_browser=True,
                      epochs=1, seed=None, speed=30, mav_scale=20.0, echo=echo)
    url = next(ln for ln in lines if ln.startswith("mav viewer:")).split()[2]
    assert url.startswith("http://[::1]:") and opened == [url], lines
