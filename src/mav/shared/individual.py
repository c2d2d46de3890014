"""The individual file: one self-describing, versioned JSON document (docs/model.md §9).

It is the only thing that passes between the evolver and the viewer: the full resolved experiment
(scenario, architecture, GA, seed), the genome, where it came from and how it measured. It alone is
enough to replay the individual exactly. Writes are atomic (temporary name, then rename).

Format 2 holds the scenario block of its kind only (``mav.shared.scenarios``); a format-1 file
(every kind's fields in one block) is read through :func:`upgrade_v1`, and
``python -m mav.shared.upgrade FILE...`` rewrites files in format 2 (byte-stable: a file already
in format 2 is left as it is).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, ValidationError, model_validator

from mav.shared import compat
from mav.shared.config import Experiment, Frozen
from mav.shared.errors import MavError, validation_line
from mav.shared.files import MAX_INDIVIDUAL_BYTES, atomic_write_text, json_document, read_user_file  # noqa: F401  (re-exported)
from mav.shared.scenarios import kind_fields
from mav.shared.version import __version__

FORMAT = "mav-individual"
VERSION = 2
READS = (1, 2)
"""Versions this mav reads (1 through the upgrader)."""


class Measurement(Frozen):
    """An individual measured on a set of epochs (docs/model.md §8)."""

    epochs: int = Field(ge=0)
    """How many epochs."""
    seed: int | None = None
    """Seed of the epoch set (None: the run's validation set)."""
    successes: int = Field(ge=0)
    """Successful epochs."""
    half_successes: int = Field(0, ge=0)
    """Half-successful epochs (team scenario)."""
    success_rate: float = Field(ge=0, le=1)
    """successes / epochs."""
    ci95: tuple[float, float]
    """95% Wilson interval of the success rate."""
    fitness: float
    """Expected fitness at the run's epochs per generation (see ``mav.shared.evaluate``)."""


class Individual(Frozen):
    """A saved controller with everything needed to replay it."""

    format: Literal["mav-individual"] = FORMAT
    version: Literal[2] = VERSION
    mav_version: str = __version__
    experiment: Experiment
    """The resolved experiment the individual was evolved in."""
    architecture_number: int | None = None
    """Table I number, for humans (the factors in ``experiment`` are authoritative)."""
    genome: list[float]
    """docs/model.md §4.4 layout."""
    generation: int = Field(0, ge=0)
    """The generation it was the best of."""
    fitness: float | None = None
    """Its fitness in that generation (on that generation's epochs)."""
    successes: int | None = None
    """Its successful epochs in that generation."""
    validation: Measurement | None = None
    """Its figures on the run's validation set."""

    @model_validator(mode="after")
    def _check_genome(self) -> Individual:
        number = self.experiment.architecture.number
        if self.architecture_number is not None and self.architecture_number != number:
            raise ValueError(f"architecture_number {self.architecture_number} contradicts the experiment's "
                             f"factors ({self.experiment.architecture.describe()})")
        need = self.experiment.genome_length
        if len(self.genome) != need:
            raise ValueError(
                f"genome has {len(self.genome)} genes, {self.experiment.architecture.describe()} needs {need}"
            )
        bad = [i for i, v in enumerate(self.genome) if not math.isfinite(v)]
        if bad:
            raise ValueError(f"genome has non-finite genes (first at index {bad[0]})")
        return self

    @property
    def genome_array(self) -> np.ndarray:
        """The genome as a float64 array (G,)."""
        return np.asarray(self.genome, dtype=np.float64)


def make_individual(experiment: Experiment, genome: np.ndarray, **fields: Any) -> Individual:
    """Build an individual of ``experiment`` from a genome (G,)."""
    return Individual(
        experiment=experiment,
        architecture_number=experiment.architecture.number,
        genome=[float(v) for v in np.asarray(genome, dtype=np.float64)],
        **fields,
    )


def save_individual(individual: Individual, path: Path | str) -> Path:
    """Write an individual file atomically; returns the path."""
    path = Path(path)
    atomic_write_text(path, individual.model_dump_json(indent=1) + "\n")
    return path


def parse_individual(text: str, source: str = "<string>") -> Individual:
    """Parse an individual document; any problem is a MavError with one line naming ``source``."""
    data = json_document(text, source, "a mav individual file", FORMAT)
    if data.get("version") not in READS or type(data.get("version")) is not int:
        raise MavError(f"{source}: individual file version {data.get('version')!r} is not supported "
                       f"(this mav reads versions {', '.join(map(str, READS))})")
    _check_embedded_city(data, source)
    if data["version"] == 1:
        text = json.dumps(upgrade_v1(data))
    try:  # strict: "1.5" is not a gene, true is not a count; JSON's NaN/Infinity are errors
        return Individual.model_validate_json(text, strict=True)
    except ValidationError as e:
        raise MavError(f"{source}: {validation_line(e, top='document')}") from None


def _check_embedded_city(data: dict, source: str) -> None:
    """An individual file carries its city's buildings (docs/model.md §11.1): a layout ``file``
    without them is an error, never a file read (a shared champion naming /dev/zero or a FIFO)."""
    exp = data.get("experiment")
    if not isinstance(exp, dict):
        return  # validation names it
    scenarios = [("experiment.scenario", exp.get("scenario"))]
    stages = exp.get("stages")
    if isinstance(stages, list):
        scenarios += [(f"experiment.stages.{i}.scenario", st.get("scenario"))
                      for i, st in enumerate(stages) if isinstance(st, dict)]
    for where, sc in scenarios:
        world = sc.get("world") if isinstance(sc, dict) else None
        city = world.get("city") if isinstance(world, dict) else None
        if isinstance(city, dict) and city.get("file") is not None and city.get("buildings") is None:
            raise MavError(f"{source}: {where}.world.city names the layout file {city['file']!r} without its "
                           f"buildings: an individual file carries them (docs/model.md §11.1)")


def upgrade_v1(doc: dict) -> dict:
    """A format-1 individual document as format 2 (:func:`mav.shared.compat.individual_from_v1`)."""
    return compat.individual_from_v1(doc, kind_fields())


def load_individual(path: Path | str) -> Individual:
    """Read an individual file (docs/model.md §9.2), of format 2 or 1."""
    return parse_individual(read_user_file(path, max_bytes=MAX_INDIVIDUAL_BYTES), str(path))


def upgrade_file(path: Path | str) -> bool:
    """Rewrite an individual file in format 2 (values unchanged); True when its bytes changed."""
    path = Path(path)
    old = read_user_file(path, max_bytes=MAX_INDIVIDUAL_BYTES)
    new = parse_individual(old, str(path)).model_dump_json(indent=1) + "\n"
    if new == old:
        return False
    atomic_write_text(path, new)
    return True

