"""Fault injection: `mav sweep` SIGKILLed at random moments, then rerun, equals a sweep never killed.

The whole process group dies (the sweep, its scheduler and its worker processes) at moments drawn
from a seeded generator: a number of history rows written across the study (0 = during start-up
or the warm-up), then a random extra delay, so the kill lands between checkpoints, during
validation or during a champion write whatever the machine's load. After each rerun, every run's
``history.csv`` (the wall-time column aside) and ``champion.json`` must be byte-identical to the
uninterrupted sweep's.
"""

from __future__ import annotations

import csv
import io
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mav.studies.sweep import MANIFEST

STUDY = """
name = "kill"
[experiment]
generations = 40
validation_epochs = 16
validate_every = 5
epochs = 4
checkpoint_every_generations = 5
[[grid]]
architectures = [5]
seeds = 2
"""
TRIALS = 3
WALL_COLUMNS = {"wall_time_s"}


def _sweep(study: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "mav.cli", "sweep", str(study), "--out", str(out), "--workers", "1", "--quiet"]


def _fingerprint(out: Path) -> dict[str, tuple[str, bytes]]:
    """run name -> (history without wall-time columns, champion bytes)."""
    doc = json.loads((out / MANIFEST).read_text())
    prints = {}
    for r in doc["runs"]:
        run = out / r["name"]
        rows = list(csv.reader(io.StringIO((run / "history.csv").read_text())))
        keep = [i for i, c in enumerate(rows[0]) if c not in WALL_COLUMNS]
        prints[r["name"]] = ("\n".join(",".join(row[i] for i in keep) for row in rows),
                             (run / "champion.json").read_bytes())
    return prints


def _rows(out: Path) -> int:
    total = 0
    for h in out.glob("*/history.csv"):
        try:
            total += max(0, h.read_bytes().count(b"\n") - 1)
        except OSError:
            pass
    return total


def _wait_for_exit(pgid: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)


@pytest.mark.slow
def test_sigkilled_sweeps_rerun_to_exactly_the_uninterrupted_results(tmp_path):
    study = tmp_path / "kill.toml"
    study.write_text(STUDY)
    r = subprocess.run(_sweep(study, tmp_path / "ref"), capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    want = _fingerprint(tmp_path / "ref")
    assert len(want) == 2

    rng = random.Random(20261213)
    outcomes = []
    for trial in range(TRIALS):
        out = tmp_path / f"trial{trial}"
        kill_rows, delay = rng.randrange(0, 80), rng.uniform(0.0, 0.05)
        kill_at = (kill_rows, round(delay, 3))
        proc = subprocess.Popen(_sweep(study, out), start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 120
        while _rows(out) < kill_rows and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(delay)
        finished_first = proc.poll() is not None
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
        _wait_for_exit(proc.pid)
        rows_at_kill = {d.name: (d / "history.csv").read_text().count("\n") - 1
                        for d in out.glob("*") if (d / "history.csv").exists()}
        rerun = subprocess.run(_sweep(study, out), capture_output=True, text=True, timeout=180)
        assert rerun.returncode == 0, (trial, kill_at, rerun.stderr)
        assert "Traceback" not in rerun.stderr
        got = _fingerprint(out)
        assert got.keys() == want.keys()
        for name in want:
            assert got[name][0] == want[name][0], (trial, kill_at, name, "history differs")
            assert got[name][1] == want[name][1], (trial, kill_at, name, "champion differs")
        doc = json.loads((out / MANIFEST).read_text())
        assert doc["counts"]["finished"] == 2
        outcomes.append((kill_at, finished_first, rows_at_kill))
    # the kills must have hit the sweep while it worked, not only before or after it
    assert any(rows and not done for _, done, rows in outcomes), outcomes
    print(f"{TRIALS} kill trials identical; ((rows, delay s), finished first, rows at kill): {outcomes}")
