"""``config.json``: the run's resolved experiment (docs/model.md §9), its digest, and what "the same
run" means: two configurations are the same run when only ``generations`` differs (the one field a
resume may change). ``evolve``, the sweep and ``mav evolve --resume`` all ask ``same_run``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from pydantic import ValidationError

from mav.shared.config import Experiment
from mav.shared.errors import MavError
from mav.shared.files import atomic_write_text
from mav.shared.rundir import CONFIG, read_run_file
from mav.shared.scenarios import (
    error_loc,
    scenario_v1,
    upgrade_scenario_v1,
    without_default_readings,
)


def write_config(run_dir: Path | str, exp: Experiment) -> None:
    """Write ``config.json`` (atomically)."""
    atomic_write_text(Path(run_dir) / CONFIG, exp.model_dump_json(indent=1) + "\n")


def load_run_config(run_dir: Path | str) -> Experiment:
    """The resolved experiment of a run directory."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        what = "no such directory" if not run_dir.exists() else "a file, not a run directory"
        raise MavError(f"{run_dir}: {what}")
    path = run_dir / CONFIG
    if not path.exists():
        raise MavError(f"{run_dir} is not a run directory (no {CONFIG})")
    text = read_run_file(path, "the run's configuration")
    try:
        return Experiment.model_validate_json(_upgraded_config_text(text))
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(p) for p in error_loc(first["loc"])) or "document"
        raise MavError(f"{path}: invalid configuration ({where}: {first['msg']})") from None
    except ValueError as e:
        raise MavError(f"{path}: invalid configuration ({str(e).splitlines()[0]})") from None


def _upgraded_config_text(text: str) -> str:
    """config.json's text, its scenario block upgraded when a run begun before per-kind scenarios wrote it."""
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError):
        return text  # validation names the problem
    if not (isinstance(doc, dict) and isinstance(doc.get("scenario"), dict)):
        return text
    up = upgrade_scenario_v1(doc["scenario"])
    return text if up == doc["scenario"] else json.dumps({**doc, "scenario": up})


def config_digests(doc: dict) -> set[str]:
    """The digests a checkpoint may hold for config.json ``doc``: of the file as it is, and with its
    scenario block in the other format (format 1 stated every kind's fields: a run begun before
    per-kind scenarios, whose config.json a resume rewrites)."""
    out = {config_digest(doc)}
    if isinstance(doc.get("scenario"), dict):
        block = upgrade_scenario_v1(doc["scenario"])
        out |= {config_digest({**doc, "scenario": b}) for b in (block, scenario_v1(block))}
    return out


def config_digest(config: Experiment | dict) -> str:
    """SHA-256 of a configuration as its config.json holds it, without ``generations`` (the one
    field a resume may change); keys sorted, so only a change of a value changes the digest."""
    doc = json.loads(config.model_dump_json()) if isinstance(config, Experiment) else dict(config)
    doc.pop("generations", None)
    if isinstance(doc.get("scenario"), dict):  # a config.json from before the readings has none
        doc["scenario"] = without_default_readings(doc["scenario"])
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def config_doc(run_dir: Path) -> dict:
    """config.json as JSON (already validated by ``load_run_config``)."""
    return json.loads(read_run_file(run_dir / CONFIG, "the run's configuration"))


def same_run(a: Experiment | dict, b: Experiment | dict) -> bool:
    """Whether two configurations are one run: equal in everything but ``generations``."""
    return config_digest(a) == config_digest(b)
