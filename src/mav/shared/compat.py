"""Every old file format mav still reads, one function each, named by what it reads.

A leaf module: it imports nothing of mav, so the config, the individual file and the run directory
can all call it. Each function turns an old document into the current one (plain dicts and lists);
the checks of the current format then apply to the result. The format history:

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

from typing import Any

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
