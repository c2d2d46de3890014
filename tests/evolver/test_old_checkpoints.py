"""A run checkpointed by an older mav (checkpoint versions 1, 2 and 4; version 3 is in test_stages,
version 4 with format-1 scenarios in test_resume_old_run_dir) resumes to the uninterrupted history."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mav.evolver.run import evolve
from mav.shared import compat
from mav.shared.config import GA, Architecture, Experiment, Scenario
from tests.helpers import history_rows, stop_after

EXP = Experiment(scenario=Scenario(energy_steps=500), architecture=Architecture.from_number(1), generations=6,
                 validate_every=2, validation_epochs=10, optimizer=GA())


def _as_version(run_dir: Path, version: int) -> None:
    """Rewrite the checkpoint (and, before version 4, the history's header) as mav wrote them then."""
    path = run_dir / "checkpoint.json"
    ck = json.loads(path.read_text())
    del ck["sha256"]
    if version < 4:
        del ck["stage"]
        lines = (run_dir / "history.csv").read_text().splitlines()
        (run_dir / "history.csv").write_text("".join(",".join(ln.split(",")[:-2]) + "\n" for ln in lines))
        assert (run_dir / "history.csv").read_text().startswith(",".join(compat.OLD_HISTORY_COLUMNS) + "\n")
    if version < 3:
        ck["population"] = ck.pop("optimizer")["state"]["population"]
    if version < 2:
        ck["champion_generation"] = ck.pop("champion")["generation"]
        del ck["config_sha256"]
    ck["version"] = version
    path.write_text(json.dumps(ck))


@pytest.mark.parametrize("version", [1, 2, 4])
def test_an_old_checkpoint_resumes_to_the_uninterrupted_run(tmp_path, version):
    full = evolve(EXP, tmp_path / "full")
    part = tmp_path / "part"
    assert evolve(EXP, part, should_stop=stop_after(3)).generations_done == 3
    _as_version(part, version)
    res = evolve(EXP, part, resume=True)
    assert res.status == "finished" and res.start_generation == 3
    assert history_rows(part) == history_rows(full.run_dir)
    assert (part / "champion.json").read_bytes() == (full.run_dir / "champion.json").read_bytes()
