"""mav.shared.rundir.state: one reading of a run directory, quick (the sweep's planner) or in full
(evolve, ``mav evolve --resume``), with the same states."""

from __future__ import annotations

import shutil

import pytest

from mav.evolver.run import _state_loader, evolve
from mav.shared.config import Architecture, Experiment
from mav.shared.errors import MavError
from mav.shared.rundir.state import run_state
from tests.helpers import stop_after

EXP = Experiment(architecture=Architecture.from_number(1), generations=4, validate_every=2, validation_epochs=10)


@pytest.fixture(scope="module")
def stopped(tmp_path_factory):
    d = tmp_path_factory.mktemp("state") / "run"
    assert evolve(EXP, d, should_stop=stop_after(2)).generations_done == 2
    return d


def _both(run_dir, exp):
    return run_state(run_dir, exp), run_state(run_dir, exp, load_state=_state_loader(exp))


def test_new_resume_finished_and_restart_read_the_same_quick_or_in_full(stopped, tmp_path):
    quick, full = _both(tmp_path / "nothing", EXP)
    assert quick.kind == full.kind == "new"
    quick, full = _both(stopped, EXP)
    assert (quick.kind, quick.done) == (full.kind, full.done) == ("resume", 2)
    assert quick.checkpoint is None and full.checkpoint.generation == 2
    two = EXP.model_copy(update={"generations": 2})
    quick, full = _both(stopped, two)
    assert quick.kind == full.kind == "finished"
    d = tmp_path / "copy"
    shutil.copytree(stopped, d)
    (d / "checkpoint.json").unlink()
    quick, full = _both(d, EXP)
    assert quick.kind == full.kind == "restart"


def test_another_configuration_is_a_conflict_quick_and_an_error_in_full(stopped):
    other = EXP.model_copy(update={"seed": 7})
    quick = run_state(stopped, other)
    assert quick.kind == "conflict" and "another configuration" in quick.problem
    with pytest.raises(MavError, match="another configuration"):
        run_state(stopped, other, load_state=_state_loader(other))


def test_a_damaged_checkpoint_is_a_conflict_never_a_restart(stopped, tmp_path):
    d = tmp_path / "copy"
    shutil.copytree(stopped, d)
    (d / "checkpoint.json").write_text("{")
    quick = run_state(d, EXP)
    assert quick.kind == "conflict" and "checkpoint.json: damaged (not valid JSON" in quick.problem
    with pytest.raises(MavError, match="checkpoint.json: damaged"):
        run_state(d, EXP, load_state=_state_loader(EXP))
