"""Experiment configuration: frozen pydantic models, one field per default of docs/model.md §1-§8.

Every number the model (docs/model.md) calls a "default" is a field here. The scenario is one class per kind
(``mav.shared.scenarios``: the team flies slower, longer and turns wider by its own defaults), so a
resolved configuration always states every value of its kind explicitly.

Every number is finite (``inf`` and ``nan`` are errors) except ``checkpoint_every_seconds``, whose
"never" is written as the string ``"never"`` (``inf`` is read as "never" too). A ``null`` is never
read as "use the default". Sizes have upper bounds (``MAX_*`` below) so that an impossible request
is one clear error before anything is allocated; :func:`check_memory` compares what a run needs with
what the machine has.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import (
    Field,
    ValidationError,
    field_serializer,
    field_validator,
    model_validator,
)

from mav.shared import compat
from mav.shared.errors import validation_line
from mav.shared.scenarios import (  # noqa: F401  (re-exported: the scenarios' home is mav.shared.scenarios)
    SCENARIO_FIELDS,
    SCENARIO_KINDS,
    SCENARIOS,
    EvasiveScenario,
    Scenario,
    ScenarioConfig,
    StaticScenario,
    TeamScenario,
)
from mav.shared.scenarios.base import MAX_ENERGY_STEPS, MAX_SIZE_GU, Frozen, World  # noqa: F401

ScenarioKind = Literal[SCENARIO_KINDS]  # type: ignore[valid-type]
"""A scenario kind of the registry, as a field type."""
MemoryKind = Literal["none", "jordan", "elman"]
InputEncoding = Literal["discrete", "continuous"]


# Upper bounds: far above any use, low enough that a typo cannot ask for terabytes or years.
MAX_AGENT_STEPS_PER_GENERATION = 2_000_000_000
"""population x epochs x team size x energy: about 10 minutes of kernel time per generation."""
MAX_POPULATION = 100_000
MAX_EPOCHS = 100_000
MAX_VALIDATION_EPOCHS = 100_000
MAX_GENERATIONS = 10_000_000
MAX_SEED = 2**63 - 1
MAX_GENE = 1e6
"""Largest ``init_range`` and ``mutation_range``."""


# docs/model.md §4.1: factors of architectures 1..24, in table order (odd discrete, even continuous).
_ROTATIONS = [(False, False), (True, False), (True, True)]


class Architecture(Frozen):
    """A controller architecture by its factors (docs/model.md §4.1); ``number`` maps to Table I."""

    pitch: bool = True
    """The network has a pitch output."""
    roll: bool = True
    """The network has a roll output (needs pitch; docs/model.md §4.1 has no roll-without-pitch row)."""
    hidden: bool = False
    """A hidden layer of ``hidden_units`` tanh units."""
    memory: bool = False
    """Jordan memory without a hidden layer, Elman memory with one (docs/model.md §4.3)."""
    input: InputEncoding = "discrete"
    """Sensor encoding (docs/model.md §3)."""
    hidden_units: int = Field(10, ge=1, le=256)
    """Size of the hidden layer (docs/model.md §4.1: 10)."""

    @model_validator(mode="after")
    def _check(self) -> Architecture:
        if self.roll and not self.pitch:
            raise ValueError("an architecture with roll must also have pitch (docs/model.md §4.1)")
        return self

    @classmethod
    def from_number(cls, number: int) -> Architecture:
        """Architecture ``number`` (1-24) of docs/model.md §4.1."""
        if not isinstance(number, int) or not 1 <= number <= 24:
            raise ValueError(f"unknown architecture {number!r}: choose 1-24 (docs/model.md §4.1)")
        i = number - 1
        pitch, roll = _ROTATIONS[(i // 2) % 3]
        hidden = (i // 6) % 2 == 1
        memory = i >= 12
        return cls(pitch=pitch, roll=roll, hidden=hidden, memory=memory,
                   input="discrete" if i % 2 == 0 else "continuous")

    @property
    def number(self) -> int | None:
        """Table I number, or None for a hidden size other than 10."""
        if self.hidden_units != 10 and self.hidden:
            return None
        rot = _ROTATIONS.index((self.pitch, self.roll))
        return 1 + (12 if self.memory else 0) + (6 if self.hidden else 0) + 2 * rot + (self.input == "continuous")

    @property
    def memory_kind(self) -> MemoryKind:
        """none, jordan (no hidden layer) or elman (hidden layer) (docs/model.md §4.3)."""
        if not self.memory:
            return "none"
        return "elman" if self.hidden else "jordan"

    @property
    def n_rotations(self) -> int:
        """Rotation outputs: yaw, then pitch, then roll when present."""
        return 1 + int(self.pitch) + int(self.roll)

    def describe(self) -> str:
        """A one-line human description."""
        dof = "yaw" + ("+pitch" if self.pitch else "") + ("+roll" if self.roll else "")
        layer = f"hidden {self.hidden_units}" if self.hidden else "no hidden"
        num = self.number
        head = f"arch {num}: " if num is not None else ""
        return f"{head}{dof}, {layer}, memory {self.memory_kind}, {self.input} input"


class GA(Frozen):
    """The paper's genetic algorithm and its hyperparameters (docs/model.md §7): ``optimizer = {name = "ga"}``."""

    label: ClassVar[str] = "GA"

    name: Literal["ga"] = "ga"
    """The paper's simple genetic algorithm."""
    population: int = Field(30, ge=2, le=MAX_POPULATION)
    """Individuals per generation."""
    parents: int = Field(5, ge=1)
    """The best individuals that reproduce."""
    offspring_per_parent: int = Field(5, ge=1)
    """Copies of each parent in the next generation."""
    immigrants: int = Field(5, ge=0)
    """New random individuals per generation."""
    init_range: float = Field(10.0, gt=0, le=MAX_GENE)
    """Initial and immigrant genes are uniform in [-init_range, init_range]."""
    mutation_probability: float = Field(0.1, ge=0, le=1)
    """Chance that a gene of a mutated offspring is perturbed."""
    mutation_range: float = Field(0.05, ge=0, le=MAX_GENE)
    """Perturbations are uniform in [-mutation_range, mutation_range]."""
    elitism: bool = True
    """Exactly one unmutated copy of the best parent."""

    @model_validator(mode="after")
    def _check(self) -> GA:
        total = self.parents * self.offspring_per_parent + self.immigrants
        if total != self.population:
            raise ValueError(
                f"parents x offspring_per_parent + immigrants = {total}, but population is {self.population}"
            )
        if self.parents > self.population:
            raise ValueError("more parents than individuals")
        return self


class CMAES(Frozen):
    """CMA-ES (Hansen), the reference implementation pycma, through ask/tell (docs/model.md §7)."""

    OMITTED_AT_DEFAULT = ("restart_after",)
    label: ClassVar[str] = "CMA-ES"

    name: Literal["cma-es"] = "cma-es"
    """Covariance matrix adaptation evolution strategy."""
    population: int = Field(30, ge=2, le=MAX_POPULATION)
    """Samples a generation (pycma's ``popsize``, lambda)."""
    sigma0: float = Field(3.0, gt=0, le=MAX_GENE)
    """Initial step size, in gene units."""
    mean0: float = Field(0.0, ge=-MAX_GENE, le=MAX_GENE)
    """Every gene of the initial mean."""
    diagonal: bool = False
    """Diagonal covariance only (sep-CMA-ES): cheaper for long genomes."""
    restart_after: int = Field(0, ge=0, le=MAX_GENERATIONS)
    """Restart after this many generations without a better generation-best fitness: a new search
    from ``mean0`` and ``sigma0`` with fresh noise, the population unchanged (0: never restart).
    The run's champion is kept across restarts (docs/model.md §7.2)."""



class OpenAIES(Frozen):
    """OpenAI-ES (Salimans et al. 2017) as evorobotpy2 runs it (docs/model.md §7)."""

    label: ClassVar[str] = "OpenAI-ES"

    name: Literal["openai-es"] = "openai-es"
    """Evolution-strategy gradient with antithetic pairs, centred ranks, Adam and weight decay."""
    pairs: int = Field(15, ge=1, le=MAX_POPULATION // 2)
    """Antithetic pairs a generation; the population is 2 x pairs + 1 (the centre is tested too)."""
    sigma: float = Field(0.5, gt=0, le=MAX_GENE)
    """Standard deviation of the perturbations, in gene units."""
    learning_rate: float = Field(0.1, gt=0, le=MAX_GENE)
    """Adam's step size."""
    weight_decay: float = Field(0.005, ge=0, le=1)
    """L2 coefficient added to the gradient (evorobotpy2's ``wdecay``)."""
    beta1: float = Field(0.9, ge=0, lt=1)
    """Adam's first-moment decay."""
    beta2: float = Field(0.999, ge=0, lt=1)
    """Adam's second-moment decay."""
    epsilon: float = Field(1e-8, gt=0, le=1)
    """Adam's denominator guard."""
    init_range: float = Field(0.0, ge=0, le=MAX_GENE)
    """Initial centre: genes uniform in [-init_range, init_range] (0: the origin)."""

    @property
    def population(self) -> int:
        """Individuals tested a generation: the pairs and the centre."""
        return 2 * self.pairs + 1


OPTIMIZERS: dict[str, type[GA | CMAES | OpenAIES]] = {c.model_fields["name"].default: c for c in (GA, CMAES, OpenAIES)}
"""The optimisers' registry: name -> its settings. Every list of optimisers derives from it: the
``optimizer`` union below, the implementations (mav.evolver.optimizers), the CLI's choices, the
settings per name and the report's labels."""

OptimizerConfig = Annotated[Union[tuple(OPTIMIZERS.values())], Field(discriminator="name")]  # noqa: UP007
"""An optimiser and its hyperparameters, chosen by ``name``."""


class Stage(Frozen):
    """One stage of incremental evolution (mav.evolver.run): a scenario override and a rule for moving on.

    The stage lasts ``generations`` generations, or until the validation success rate reaches
    ``success_rate`` at ``held`` consecutive validations of the stage, whichever comes first. The
    last stage is the experiment's own scenario and lasts to the experiment's ``generations``.
    """

    scenario: dict[str, Any] = Field(default_factory=dict)
    """Scenario fields that differ in this stage (e.g. ``target_speed_fraction = 0.5``); never ``kind``."""
    generations: int | None = Field(None, ge=1, le=MAX_GENERATIONS)
    """Move on after this many generations of the stage."""
    success_rate: float | None = Field(None, gt=0, le=1)
    """Move on when a validation of the stage reaches this success rate ``held`` times in a row."""
    held: int = Field(1, ge=1, le=MAX_GENERATIONS)
    """Consecutive validations at ``success_rate`` or above that end the stage."""
    label: str | None = Field(None, max_length=80)
    """A name for humans (default: ``stage N``)."""

    @model_validator(mode="after")
    def _check(self) -> Stage:
        if self.generations is None and self.success_rate is None:
            raise ValueError("a stage needs a rule for moving on: generations, success_rate (and held), or both")
        if self.held != 1 and self.success_rate is None:
            raise ValueError("held counts validations at success_rate: give success_rate too")
        if "kind" in self.scenario:
            raise ValueError("a stage cannot change the scenario's kind (the genome would change)")
        return self


class Experiment(Frozen):
    """One evolutionary run: scenario, architecture, optimiser and budget (docs/model.md §5, §7, §8).

    The optimiser defaults to CMA-ES, which solves the paper's tasks in a few hundred generations;
    the paper's studies set ``optimizer = {name = "ga"}``. A ``ga`` block without an ``optimizer``
    (the form of files written by mav 0.1) means the paper's GA with those settings.
    """

    OMITTED_AT_DEFAULT = ("stages",)

    scenario: ScenarioConfig = StaticScenario()
    """What is flown and how it is scored: a scenario of one kind (mav.shared.scenarios)."""
    architecture: Architecture = Architecture.from_number(5)
    """The controller (default: architecture 5)."""
    optimizer: OptimizerConfig = CMAES()
    """The optimiser and its hyperparameters (``name``: ga, cma-es or openai-es)."""
    generations: int = Field(300, ge=1, le=MAX_GENERATIONS)
    """Generations to run."""
    seed: int = Field(0, ge=0, le=MAX_SEED)
    """The evolutionary seed: determines the whole run (docs/model.md §7)."""
    epochs: int = Field(4, ge=1, le=MAX_EPOCHS)
    """Epochs per individual per generation (docs/model.md §5)."""
    validation_epochs: int = Field(200, ge=1, le=MAX_VALIDATION_EPOCHS)
    """Size of the fixed validation set (docs/model.md §8)."""
    validate_every: int = Field(25, ge=1, le=MAX_GENERATIONS)
    """Validate the generation-best every this many generations, and at the last (docs/model.md §8)."""
    checkpoint_every_generations: int = Field(50, ge=1, le=MAX_GENERATIONS)
    """Write a checkpoint at least this often (generations)."""
    checkpoint_every_seconds: float = Field(60.0, gt=0, allow_inf_nan=True)
    """... and at least this often (seconds of wall time); ``"never"`` (or ``inf``): by generations only."""
    stages: tuple[Stage, ...] = ()
    """Incremental evolution: stages flown before this scenario, each with its rule for moving on
    (mav.evolver.run); the population or search distribution carries over from stage to stage."""

    @model_validator(mode="before")
    @classmethod
    def _legacy_ga(cls, data: Any) -> Any:
        return compat.optimizer_from_ga_block(data)  # mav 0.1's ga block

    @property
    def population(self) -> int:
        """Individuals tested a generation, whichever the optimiser."""
        return self.optimizer.population

    @property
    def ga(self) -> GA:
        """The GA's settings (only when the optimiser is the paper's GA)."""
        if not isinstance(self.optimizer, GA):
            raise AttributeError(f"the optimiser is {self.optimizer.name}, not the GA")
        return self.optimizer

    @field_validator("checkpoint_every_seconds", mode="before")
    @classmethod
    def _never(cls, v: Any) -> Any:
        if v == "never":
            return math.inf
        if isinstance(v, float) and math.isnan(v):
            raise ValueError('a number of seconds or "never", not nan')
        return v

    @field_validator("stages", mode="before")
    @classmethod
    def _stage_list(cls, v: Any) -> Any:
        return tuple(v) if isinstance(v, list) else v  # TOML's [[stages]] is a list, even in strict mode

    @field_serializer("checkpoint_every_seconds", when_used="json")
    def _write_never(self, v: float) -> float | str:
        return "never" if math.isinf(v) else v

    @model_validator(mode="after")
    def _check_work(self) -> Experiment:
        sc = self.scenario
        work = self.population * self.epochs * sc.team_size * sc.energy_steps
        if work > MAX_AGENT_STEPS_PER_GENERATION:
            raise ValueError(
                f"a generation could take {work:.3g} agent-steps (population x epochs x team x energy_steps); "
                f"the limit is {MAX_AGENT_STEPS_PER_GENERATION:.0e}"
            )
        check_work(sc, self.validation_epochs, "validation_epochs")
        return self

    @model_validator(mode="after")
    def _check_stages(self) -> Experiment:
        for i in range(len(self.stages)):
            try:
                stage_exp = self.stage_experiment(i)
            except ValidationError as e:
                raise ValueError(f"stages.{i}.scenario.{validation_line(e)}") from None
            except ValueError as e:
                raise ValueError(f"stages.{i}.scenario.{' '.join(str(e).split())}") from None
            if stage_exp.genome_length != self.genome_length:
                raise ValueError(f"stages.{i} changes the genome length ({stage_exp.genome_length}, "
                                 f"not {self.genome_length})")
        return self


    def stage_experiment(self, stage: int) -> Experiment:
        """The experiment stage ``stage`` flies: its scenario override applied, no stages of its own.

        ``stage`` runs over 0 .. len(stages); the last index is the experiment's own scenario.
        """
        if stage == len(self.stages):
            return self if not self.stages else self.model_copy(update={"stages": ()})
        base = self.scenario.model_dump()
        over = dict(self.stages[stage].scenario)
        if isinstance(over.get("world"), dict):
            over["world"] = {**base["world"], **over["world"]}
        scenario = Scenario.model_validate({**base, **over}, strict=True)
        doc = {name: getattr(self, name) for name in type(self).model_fields}
        return Experiment.model_validate({**doc, "scenario": scenario, "stages": ()})

    def memory_bytes(self, *, evaluation_epochs: int = 0) -> int:
        """An upper estimate of the memory an evolution (or an evaluation on that many epochs) needs."""
        sc = self.scenario
        M = sc.team_size
        per_epoch = 8 * (3 + 4 * M) * 4 + 32 * M  # start draws and their copies, per-episode results
        G = self.genome_length
        genomes = 4 * self.population * G * 8  # population, offspring, draws
        opt = self.optimizer
        if getattr(opt, "name", None) == "cma-es" and not getattr(opt, "diagonal", True):
            genomes += 4 * G * G * 8  # covariance, its eigenvectors and the update's copies
        generation = self.population * self.epochs * 32 * M + 4096 * per_epoch
        epochs = max(self.validation_epochs, evaluation_epochs)
        return genomes + generation + epochs * per_epoch

    @property
    def unused_readings(self) -> tuple[str, ...]:
        """Readings set away from their default (here or in a stage) that change nothing for this
        architecture (docs/model.md §10.8): ``angle_scale`` and ``distance_scale`` read only the
        continuous inputs, ``discrete_roll`` only the discrete ones. They are allowed (a study of a
        reading runs every architecture, and those it does not affect repeat the default's runs)."""
        names = ("angle_scale", "distance_scale") if self.architecture.input == "discrete" else ("discrete_roll",)
        scenarios = [self.scenario] + [self.stage_experiment(i).scenario for i in range(len(self.stages))]
        return tuple(n for n in names if any(getattr(sc, n) != type(sc).model_fields[n].default for sc in scenarios))

    @property
    def genome_length(self) -> int:
        """Genes per individual for this architecture and scenario (docs/model.md §4.4)."""
        from mav.shared.network import genome_length

        return genome_length(self.architecture, self.scenario.n_inputs)


def check_work(scenario: Scenario, epochs: int, what: str = "epochs") -> None:
    """Raise ValueError when ``epochs`` epochs of ``scenario`` could take more agent-steps than the limit."""
    work = epochs * scenario.team_size * scenario.energy_steps
    if work > MAX_AGENT_STEPS_PER_GENERATION:
        raise ValueError(f"{what} {epochs} could take {work:.3g} agent-steps (x team x energy_steps); "
                         f"the limit is {MAX_AGENT_STEPS_PER_GENERATION:.0e}")


def available_memory_bytes() -> int | None:
    """Memory this machine can still give (``MemAvailable``), or None when unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        import os

        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(experiment: Experiment, *, evaluation_epochs: int = 0) -> None:
    """Raise a one-line MavError when the request needs more memory than the machine has."""
    from mav.shared.errors import MavError

    need = experiment.memory_bytes(evaluation_epochs=evaluation_epochs)
    have = available_memory_bytes()
    if have is not None and need > have:
        raise MavError(f"this would need about {need / 2**30:.1f} GiB of memory; "
                       f"{have / 2**30:.1f} GiB is available (fewer individuals, genes or epochs; "
                       f"for CMA-ES, diagonal = true)")
