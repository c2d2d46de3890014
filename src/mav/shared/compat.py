"""Every old file format mav still reads, one function each; its docstring is that format's history.

A leaf module: it imports nothing of mav, so any reader can call it. What a function needs to
know of today's model (a kind's fields, the readings' defaults) it is handed; what it knows itself
is what the old writers wrote, which never changes. Each function returns the document in today's
form (never mutating its argument) and leaves anything it does not recognise to the validation
that follows, so that validation names the problem.

The format history, by the files it is about:

Run directory (``mav.shared.rundir``, docs/model.md §9):
    checkpoint 1   the GA's population; the champion named by ``champion_generation`` (a file of bests/)
    checkpoint 2   the champion embedded; ``config_sha256``, the digest of config.json
    checkpoint 3   ``optimizer``: {name, state}, any optimiser's state
    checkpoint 4   ``stage``: the stage index, validations held, its first generation and every stage's;
                   the history gains the ``optimizer`` and ``stage`` columns (a run checkpointed by
                   versions 1-3 may have the old header: ``history_without_optimizer_stage``)
    checkpoint 5   ``sha256``: the digest of the checkpoint's own contents (current)
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from typing import Any

# experiment and individual formats

SCENARIO_V1_FIELDS: dict[str, Any] = {
    "target_speed_fraction": 0.2, "detection_radius_gu": 35.0, "detection_probability": 0.5, "team_size": 1,
    "damage_duration_steps": 200, "teammate_radius_gu": 60.0, "half_success_bonus": 50.0,
}
"""The fields of format 1's single scenario class that now belong to some kinds only, at the values
format 1 wrote for the kinds without them (a format-1 document states every field)."""


def scenario_from_v1(doc: Any, kind_fields: Mapping[str, Collection[str]]) -> Any:
    """A format-1 scenario block as its kind's block (format 2).

    History: in format 1 (mav 0.1) one Scenario class held the fields of every kind, and a file (an
    individual file of version 1, a run's ``config.json``) stated all of them, the other kinds' at
    :data:`SCENARIO_V1_FIELDS`. Format 2 gave each kind its own class (``mav.shared.scenarios``,
    each kind's version history v2).

    The fields ``kind`` does not have (``kind_fields``: kind -> its field names) are dropped when they
    hold format 1's value; any other value stays, so that validation names it. A block of an unknown
    kind, or not a table, is returned as it is.
    """
    if not isinstance(doc, dict):
        return doc
    kind = doc.get("kind", "static")
    if not isinstance(kind, str) or kind not in kind_fields:
        return doc
    own = kind_fields[kind]
    return {k: v for k, v in doc.items()
            if k in own or k not in SCENARIO_V1_FIELDS or isinstance(v, bool) or v != SCENARIO_V1_FIELDS[k]}


def scenario_as_v1(doc: dict) -> dict:
    """A scenario block as format 1 stated it: the fields its kind lacks at their format-1 values
    (the reverse of :func:`scenario_from_v1`, for the digest a format-1 run directory recorded)."""
    return {**doc, **{k: v for k, v in SCENARIO_V1_FIELDS.items() if k not in doc}}


def individual_from_v1(doc: dict, kind_fields: Mapping[str, Collection[str]]) -> dict:
    """A version-1 individual document as version 2 (docs/model.md §9.2).

    History: version 1 (mav 0.1) embedded a format-1 scenario block, every kind's fields; version 2
    embeds its kind's block only (:func:`scenario_from_v1`). Nothing else changed: the genome, the
    measurements and the rest of the experiment are read as they are.
    """
    doc = {**doc, "version": 2}
    exp = doc.get("experiment")
    if isinstance(exp, dict) and isinstance(exp.get("scenario"), dict):
        doc["experiment"] = {**exp, "scenario": scenario_from_v1(exp["scenario"], kind_fields)}
    return doc


GA_BLOCK_AND_OPTIMIZER = ('give the GA\'s settings inside optimizer (optimizer = {name = "ga", ...}), '
                          'not in a separate ga block')


def optimizer_from_ga_block(data: Any) -> Any:
    """An experiment table with mav 0.1's ``ga`` block as today's ``optimizer`` table.

    History: mav 0.1 had one optimiser, the paper's GA, and wrote its settings in a ``ga`` block
    (``[ga]`` in TOML). Since then the ``optimizer`` table names the optimiser (``name``) and holds
    its settings, so a ``ga`` block means ``optimizer = {name = "ga", ...those settings}``.
    A table with both is a ValueError (:data:`GA_BLOCK_AND_OPTIMIZER`): one would be ignored.
    """
    if not isinstance(data, dict) or "ga" not in data:
        return data
    if "optimizer" in data:
        raise ValueError(GA_BLOCK_AND_OPTIMIZER)
    data = dict(data)
    ga = data.pop("ga")
    data["optimizer"] = {"name": "ga", **ga} if isinstance(ga, dict) else ga
    return data


def scenario_without_default_readings(doc: Any, readings: Mapping[str, Any]) -> Any:
    """A scenario block without the reading fields that hold their defaults (docs/model.md §10.8).

    History: the readings (``readings``: field -> its default) were added after run directories had
    been written; a block of a mav before them states none, and a run's config digest must be the
    same whichever mav wrote the block, so the digest is of the block without default readings.
    """
    if not isinstance(doc, dict):
        return doc
    return {k: v for k, v in doc.items() if not (k in readings and v == readings[k])}


# ----------------------------------------------------------------------------- run directory formats

OLD_HISTORY_COLUMNS = [
    "generation", "best_fitness", "mean_fitness", "worst_fitness", "best_successes", "mean_successes",
    "best_half_successes", "mean_half_successes", "validation_success_rate", "champion_success_rate",
    "agent_steps", "wall_time_s",
]
"""The history of checkpoint versions 1-3: the current columns but ``optimizer`` and ``stage``."""


def history_without_optimizer_stage(lines: list[str], optimizer: str) -> list[str]:
    """A history of checkpoint versions 1-3 (header and rows, each line ending in a newline) with the
    two columns added: every row flew ``optimizer`` (the GA before version 3) in stage 0."""
    head = ",".join([*OLD_HISTORY_COLUMNS, "optimizer", "stage"]) + "\n"
    return [head] + [f"{ln.rstrip(chr(13) + chr(10))},{optimizer},0\n" for ln in lines[1:]]


def checkpoint_v1(doc: dict[str, Any]) -> dict[str, Any]:
    """A version-1 checkpoint as version 2: its champion is still only named by generation
    (``champion_generation``, a file of bests/), which the reader loads; the rest is version 2's."""
    return {**doc, "version": 2}


def checkpoint_v2(doc: dict[str, Any]) -> dict[str, Any]:
    """A version-2 checkpoint as version 3: the GA's population becomes the optimiser block
    ``{"name": "ga", "state": {"generation", "population"}}`` (a missing population stays missing)."""
    out = {k: v for k, v in doc.items() if k != "population"}
    state = {"generation": doc.get("generation")}
    if doc.get("population") is not None:
        state["population"] = doc["population"]
    return {**out, "version": 3, "optimizer": {"name": "ga", "state": state}}


def checkpoint_v3(doc: dict[str, Any]) -> dict[str, Any]:
    """A version-3 checkpoint as version 4: every generation so far flew stage 0."""
    return {**doc, "version": 4, "stage": {"index": 0, "held": 0, "start_generation": 0, "starts": [0]}}


def checkpoint_v4(doc: dict[str, Any]) -> dict[str, Any]:
    """A version-4 checkpoint as version 5: without a digest of its own contents (nothing to check)."""
    return {**doc, "version": 5}
