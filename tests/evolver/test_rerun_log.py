"""`mav evolve --rrd FILE` logs the fitness curves of the run as it evolves."""

from __future__ import annotations

import re

from rerun.chunk import RrdReader
from typer.testing import CliRunner

from mav.cli import app


def test_fitness_curves_read_back_with_one_row_per_generation(tmp_path):
    rrd = tmp_path / "fit.rrd"
    r = CliRunner().invoke(app, ["evolve", "--generations", "15", "--validation-epochs", "10",
                                 "--out", str(tmp_path / "run"), "--rrd", str(rrd), "--quiet"])
    assert r.exit_code == 0, r.output
    summary = str(RrdReader(str(rrd)).store().summary())
    rows = {}
    for entity, n, static in re.findall(r"^(\S+) rows=(\d+) static=(\w+)", summary, flags=re.M):
        if static == "False":
            rows[entity] = rows.get(entity, 0) + int(n)
    assert rows["/fitness/best"] == 15
    assert rows["/successes/best"] == 15
    assert rows["/validation/champion_success_rate"] == 15


def _entity_rows(path) -> dict[str, int]:
    summary = str(RrdReader(str(path)).store().summary())
    rows: dict[str, int] = {}
    for entity, n, static in re.findall(r"^(\S+) rows=(\d+) static=(\w+)", summary, flags=re.M):
        if static == "False":
            rows[entity] = rows.get(entity, 0) + int(n)
    return rows


def test_mean_worst_and_validation_curves_are_logged_with_run_properties(tmp_path):
    """Whatever the loop reports of mean and worst fitness and validation becomes a curve; the run's
    architecture, seed and configuration are recording properties; ids differ between runs."""
    from types import SimpleNamespace

    from mav.evolver.rerun_log import FitnessLog
    from mav.shared.config import Experiment

    exp = Experiment(seed=3)
    logs = []
    for name in ("a.rrd", "b.rrd"):
        log = FitnessLog(tmp_path / name, exp)
        for g in range(6):
            log.log(SimpleNamespace(generation=g, best_fitness=10.0 + g, mean_fitness=5.0 + g, worst_fitness=1.0,
                                    best_successes=g % 3, champion_success_rate=0.1 * g if g % 2 else None,
                                    validation_success_rate=0.05 * g if g % 2 else None))
        log.close()
        logs.append(log)
    rows = _entity_rows(tmp_path / "a.rrd")
    for entity in ("/fitness/best", "/fitness/mean", "/fitness/worst", "/successes/best"):
        assert rows[entity] == 6, rows
    assert rows["/validation/champion_success_rate"] == 3
    assert rows["/validation/best_success_rate"] == 3
    ids = [r.recording_id for n in ("a.rrd", "b.rrd") for r in RrdReader(str(tmp_path / n)).recordings()]
    assert ids[0] != ids[1]
    chunk = next(c for c in RrdReader(str(tmp_path / "a.rrd")).stream() if c.entity_path == "/__properties/run")
    rb = chunk.to_record_batch()
    assert rb.column("seed").to_pylist() == [[3]]
    assert '"seed":3' in rb.column("config").to_pylist()[0][0].replace(" ", "")


def test_an_unwritable_rrd_is_one_line_at_once(tmp_path):
    import pytest

    from mav.evolver.rerun_log import FitnessLog
    from mav.shared.config import Experiment
    from mav.shared.errors import MavError

    with pytest.raises(MavError, match="does not exist"):
        FitnessLog(tmp_path / "missing" / "fit.rrd", Experiment())
    assert not list(tmp_path.rglob("*.tmp"))
