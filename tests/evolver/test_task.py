"""mav.Task: the public batch evaluation measures exactly what the evolution loop measures; the
README's "Your own optimiser" example runs."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import mav
from mav import Task
from mav.evolver.run import evolve
from mav.shared.config import Architecture, Experiment, Scenario
from mav.shared.errors import MavError
from mav.shared.individual import load_individual
from mav.shared.simulate import simulate

README = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
EXP = Experiment(scenario=Scenario(energy_steps=800), architecture=Architecture.from_number(1), generations=5,
                 validate_every=2, validation_epochs=20)


def test_task_scores_the_generation_bests_as_the_run_did(tmp_path):
    run = evolve(EXP, tmp_path / "run")
    task = Task(EXP)
    assert task.n_genes == EXP.genome_length and mav.__all__.count("Task") == 1
    for path in sorted((tmp_path / "run" / "bests").glob("gen_*.json")):
        ind = load_individual(path)
        genomes = np.stack([ind.genome_array, np.zeros(task.n_genes)])
        scores = task.evaluate(genomes, generation=ind.generation)
        assert scores.fitness.shape == scores.successes.shape == (2,)
        assert scores.fitness[0] == ind.fitness and scores.successes[0] == ind.successes
        assert sum(v[0] for v in scores.endings.values()) == EXP.epochs
        assert task.validate(ind.genome_array).success_rate == ind.validation.success_rate
    pop0 = np.stack([load_individual(tmp_path / "run" / "bests" / "gen_000000.json").genome_array])
    assert run.history[0]["best_fitness"] == task.evaluate(pop0, generation=0).fitness[0]


def test_task_of_a_stage_flies_its_scenario():
    exp = EXP.model_copy(update={"stages": ()})
    staged = Experiment.model_validate({**exp.model_dump(), "stages": [
        {"scenario": {"target_radius_gu": 150.0}, "generations": 2}]})
    assert Task(staged, stage=0).experiment.scenario.target_radius_gu == 150.0
    assert Task(staged).experiment.scenario.target_radius_gu == 15.0
    with pytest.raises(MavError, match="stages 0-1"):
        Task(staged, stage=2)


@pytest.mark.parametrize(("genomes", "needle"), [
    (np.zeros(3), "shape \\(P, "), (np.zeros((2, 3)), "shape \\(P, "), (np.zeros((0, 1)), "shape \\(P, "),
    ([["a"]], "must be real numbers"), ("nan", "NaN"),
])
def test_wrong_shapes_and_nan_genes_are_one_line_errors(genomes, needle):
    task = Task(EXP)
    if isinstance(genomes, str):
        genomes = np.full((2, task.n_genes), np.nan)
    with pytest.raises(MavError, match=needle) as e:
        task.evaluate(genomes, generation=0)
    assert "\n" not in str(e.value)
    with pytest.raises(MavError, match="generation must be"):
        task.evaluate(np.zeros((1, task.n_genes)), generation=-1)
    with pytest.raises(MavError, match="a genome must have shape"):
        task.validate(np.zeros((1, task.n_genes)))


@pytest.mark.parametrize("gene", ["1.5", True, 0.5 + 1j, np.complex128(1), np.bool_(True)])
def test_genes_must_be_real_numbers(gene):
    """Audit defect 14: a numeric string, a boolean or a complex gene (its imaginary part used to be
    dropped) is one line, in a list or in an array of that dtype; ints and floats are genes."""
    task = Task(EXP)
    row = [0.0] * (task.n_genes - 1)
    for genomes in ([[gene, *row]], np.full((1, task.n_genes), gene)):
        with pytest.raises(MavError, match="genomes must be real numbers") as e:
            task.evaluate(genomes)
        assert "\n" not in str(e.value)
    assert task.evaluate([[1, *row]]).fitness.shape == (1,)


def test_a_batch_larger_than_memory_is_one_line_before_anything_is_allocated():
    """A broadcast view of 10**8 genomes holds no memory of its own; copying it asked numpy for
    14.9 GiB (a MemoryError traceback). The bound comes first, in Task and in simulate alike."""
    task = Task(EXP)
    huge = np.broadcast_to(np.zeros(task.n_genes), (10**9, task.n_genes))
    with pytest.raises(MavError, match=r"a batch of 1,000,000,000 genomes x \d+ epochs needs about") as e:
        task.evaluate(huge)
    assert "\n" not in str(e.value)
    exp = task.experiment
    with pytest.raises(MavError, match="GiB is available"):
        simulate(huge, exp.scenario, exp.architecture, task._epochs.get(0))


def test_the_readme_example_with_pycma_runs_on_a_tiny_budget(capsys):
    block = README.split("## Your own optimiser", 1)[1]
    code = re.findall(r"```python\n(.*?)```", block, flags=re.S)[0]
    assert "import cma" in code and "Task(" in code and len(code.strip().splitlines()) <= 10
    tiny = code.replace("generations=25", "generations=2, validation_epochs=10")
    assert tiny != code
    exec(compile(tiny, "README.md", "exec"), {})
    assert capsys.readouterr().out.strip().endswith("of the validation set")
