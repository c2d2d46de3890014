"""A checkpoint is checked against what it can be checked with (audit defect 10), and a resume from
the command line rebuilds a CMA-ES state once (audit defect 5).

A value edited in ``checkpoint.json`` (a told fitness, an OpenAI-ES centre gene, Adam's moments, the
champion's success rate) no longer resumes to a different run: the checkpoint carries the sha256 of
its contents; the told fitness and the champion must give what ``history.csv`` recorded for their
generations, and OpenAI-ES's centre and moments what replaying the told fitness gives, so an edit
that also rewrites the digest is refused too.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mav.evolver import optimizers
from mav.evolver.run import _checkpoint_digest, evolve
from mav.shared.config import CMAES, Architecture, Experiment, OpenAIES
from mav.shared.errors import MavError

EXP = Experiment(architecture=Architecture.from_number(5), generations=12, validate_every=2,
                 validation_epochs=20, checkpoint_every_generations=4)


def _stopped(d: Path, optimizer) -> Path:
    calls = {"n": 0}

    def stop() -> bool:
        calls["n"] += 1
        return calls["n"] >= 6

    assert evolve(EXP.model_copy(update={"optimizer": optimizer}), d, should_stop=stop).status == "interrupted"
    return d


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("trust")
    return {"cma-es": _stopped(root / "cma", CMAES()), "openai-es": _stopped(root / "es", OpenAIES())}


def _told(v):
    return lambda doc: doc["optimizer"]["state"]["told_fitness"][0].__setitem__(0, v)


def _all_told_nan(doc):
    st = doc["optimizer"]["state"]
    st["told_fitness"] = [[float("nan")] * len(r) for r in st["told_fitness"]]


def _centre(doc):
    doc["optimizer"]["state"]["centre"][0] += 1e-9


def _adam_v(doc):
    st = doc["optimizer"]["state"]
    st["adam_v"] = [1e308] * len(st["adam_v"])


def _champion_rate(doc):
    doc["champion"]["validation"]["success_rate"] = 1.0


EDITS = {  # the audit's five edits: (run, edit, what names the damage once the digest is rewritten too)
    "a told fitness 1e9": ("cma-es", _told(1e9), "history.csv"),
    "every told fitness NaN": ("cma-es", _all_told_nan, "history.csv"),
    "an OpenAI-ES centre gene + 1e-9": ("openai-es", _centre, "centre is not what its told fitness gives"),
    "adam_v 1e308": ("openai-es", _adam_v, "adam_v is not what its told fitness gives"),
    "the champion's success rate 1": ("cma-es", _champion_rate, "history.csv"),
    "an OpenAI-ES told fitness": ("openai-es", _told(1e9), "history.csv"),
}
DIGEST_ONLY = {"agent_steps + 1": ("cma-es", lambda doc: doc.__setitem__("agent_steps", doc["agent_steps"] + 1),
                                   "sha256")}
"""A value nothing but the digest can tell (the run's figures for its reader)."""


CASES = [(case, redigest) for case in sorted(EDITS) for redigest in (False, True)] + [(c, False) for c in DIGEST_ONLY]
"""Every edit as made and with the digest rewritten too: the history or the replay of the told
fitness names it; what only the digest can tell, as made."""


@pytest.mark.parametrize(("case", "redigest"), CASES, ids=[f"{c}, {'digest rewritten' if r else 'as edited'}"
                                                             for c, r in CASES])
def test_an_edited_checkpoint_is_refused_in_one_line_and_the_run_is_unchanged(runs, tmp_path, case, redigest):
    name, edit, words = {**EDITS, **DIGEST_ONLY}[case]
    d = tmp_path / "run"
    shutil.copytree(runs[name], d)
    doc = json.loads((d / "checkpoint.json").read_text())
    edit(doc)
    if redigest:
        doc["sha256"] = _checkpoint_digest(doc)
    (d / "checkpoint.json").write_text(json.dumps(doc))
    before = {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()}
    opt = CMAES() if name == "cma-es" else OpenAIES()
    with pytest.raises(MavError) as e:
        evolve(EXP.model_copy(update={"optimizer": opt}), d, resume=True)
    msg = str(e.value)
    assert "\n" not in msg and "checkpoint.json: damaged" in msg, msg
    assert words in msg, msg
    assert {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()} == before


def test_an_untouched_checkpoint_resumes(runs, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(runs["cma-es"], d)
    assert evolve(EXP.model_copy(update={"optimizer": CMAES()}), d, resume=True).status == "finished"


def test_a_cli_resume_rebuilds_the_cma_es_state_once(runs, tmp_path, monkeypatch):
    from mav.cli import app

    d = tmp_path / "run"
    shutil.copytree(runs["cma-es"], d)
    calls = []
    real = optimizers.CMAESOptimizer.load_state

    def counted(self, doc, n_genes, seed):
        calls.append(doc["generation"])
        return real(self, doc, n_genes, seed)

    monkeypatch.setattr(optimizers.CMAESOptimizer, "load_state", counted)
    r = CliRunner().invoke(app, ["evolve", "--resume", str(d), "--quiet", "--threads", "1"])
    assert r.exit_code == 0, r.output
    assert calls == [6]
