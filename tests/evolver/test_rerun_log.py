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
