"""The study directory's own files: the manifest ``study.json`` (one line per run, rebuilt from the
run directories if it is lost) and the study file's copy ``study.toml``. Both are JSON or text,
written atomically; nothing is pickled to disk.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mav.shared.errors import MavError
from mav.shared.files import (
    MAX_RUN_FILE_BYTES,
    atomic_write_text,
    read_user_file,
)
from mav.studies.study import NAME_RE, Study, is_int

MANIFEST = "study.json"
STUDY_COPY = "study.toml"
MANIFEST_FORMAT = "mav-study-manifest"


@dataclass
class RunRecord:
    """A run's line in the manifest."""

    name: str
    params: dict[str, Any]
    generations: int | None
    status: str = "pending"  # pending, running, finished, interrupted, failed
    generations_done: int = 0
    error: str | None = None
    attempts: int = 0
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The manifest line. "running" is shown live but never written: the file must stay true
        if the sweep dies, so a running run is written as it would be found after a crash."""
        status = self.status
        if status == "running":
            status = "interrupted" if self.generations_done > 0 else "pending"
        return {"name": self.name, "status": status, "params": self.params,
                "generations": self.generations, "generations_done": self.generations_done,
                "error": self.error, "attempts": self.attempts, **self.info}


_STATUSES = ("pending", "running", "finished", "interrupted", "failed")


def read_manifest(out: Path) -> dict[str, Any] | None:
    """The checked manifest of ``out``, or None if there is none; damage is one MavError line."""
    path = out / MANIFEST
    if not path.exists() and not path.is_symlink():
        return None
    try:
        doc = json.loads(read_user_file(path, max_bytes=MAX_RUN_FILE_BYTES))
    except MavError as e:
        raise MavError(f"{path}: damaged ({str(e).removeprefix(f'{path}: ')})") from None
    except (ValueError, RecursionError) as e:
        raise MavError(f"{path}: damaged (not valid JSON: {e})") from None
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT:
        raise MavError(f"{path}: not a mav study manifest")
    problem = _manifest_problem(doc)
    if problem:
        raise MavError(f"{path}: damaged ({problem}); move it away and rerun mav sweep: it is rebuilt "
                       f"from the run directories")
    return doc


def _manifest_problem(doc: dict[str, Any]) -> str | None:
    """What is wrong with a manifest's fields (hand edits), or None."""
    if not isinstance(doc.get("study"), str) or not NAME_RE.match(doc["study"]):
        return "'study' is not a study name"
    runs = doc.get("runs")
    if not isinstance(runs, list):
        return "'runs' is not a list"
    seen: set[str] = set()
    for i, r in enumerate(runs):
        problem = _run_problem(r, seen)
        if problem:
            return f"runs[{i}]{problem}"
    if not isinstance(doc.get("sessions", []), list):
        return "'sessions' is not a list"
    return None


def _run_problem(r: Any, seen: set[str]) -> str | None:
    """What is wrong with one of a manifest's runs (the text after ``runs[i]``), or None; adds its name
    to ``seen``."""
    if not isinstance(r, dict):
        return " is not a table"
    name = r.get("name")
    if not isinstance(name, str) or not NAME_RE.match(name):  # no '/', no '..': stays in DIR
        return f": name {name!r} is not a run name (letters, digits, '.', '_', '-')"
    if name in seen:
        return f": the run {name!r} is listed twice"
    seen.add(name)
    if r.get("status") not in _STATUSES:
        return f" ({name}): status {r.get('status')!r} is not one of {', '.join(_STATUSES)}"
    params = r.get("params")
    if not isinstance(params, dict):
        return f" ({name}): 'params' is not a table"
    problem = _params_problem(params)
    if problem is None:
        for key in ("attempts", "generations_done"):
            if key in r and not (is_int(r[key]) and r[key] >= 0):
                problem = f"{key} {r[key]!r} is not a non-negative integer"
                break
    if problem is None and r.get("error") is not None and not isinstance(r["error"], str):
        problem = "'error' is not a string"
    return None if problem is None else f" ({name}): {problem}"


def _params_problem(params: dict[str, Any]) -> str | None:
    """What is wrong with a manifest run's parameters, or None."""
    arch = params.get("architecture")
    if arch is not None and not (is_int(arch) and 1 <= arch <= 24):
        return f"architecture {arch!r} is not a number from 1 to 24"
    seed = params.get("seed")
    if seed is not None and not (is_int(seed) and seed >= 0):
        return f"seed {seed!r} is not a non-negative integer"
    for key in ("group", "scenario"):
        v = params.get(key)
        if v is not None and not (isinstance(v, str) and NAME_RE.match(v)):
            return f"{key} {v!r} is not a name (letters, digits, '.', '_', '-')"
    return None


def load_manifest(out_dir: Path | str) -> dict[str, Any]:
    """The manifest of a study directory."""
    doc = read_manifest(Path(out_dir))
    if doc is None:
        raise MavError(f"{out_dir} is not a study directory (no {MANIFEST})")
    return doc


class Manifest:
    def __init__(self, study: Study, out: Path, old: dict[str, Any] | None) -> None:
        self.study, self.out = study, out
        self.created = (old or {}).get("created", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
        self.sessions: list[dict[str, Any]] = list((old or {}).get("sessions", []))
        self.old_runs = {r["name"]: r for r in (old or {}).get("runs", [])}

    def write(self, records: list[RunRecord], session: dict[str, Any] | None = None) -> None:
        runs = [r.to_dict() for r in records]
        counts = {s: sum(r["status"] == s for r in runs)
                  for s in ("pending", "running", "finished", "interrupted", "failed")}
        doc = {"format": MANIFEST_FORMAT, "version": 1, "study": self.study.name,
               "description": self.study.description, "created": self.created,
               "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "counts": counts,
               "sessions": self.sessions + ([session] if session else []),
               "runs": runs}
        atomic_write_text(self.out / MANIFEST, json.dumps(doc, indent=1) + "\n")

    def unchanged(self, records: list[RunRecord]) -> bool:
        """True when the runs on disk already say what ``records`` say (nothing to write)."""
        return [r.to_dict() for r in records] == list(self.old_runs.values())


