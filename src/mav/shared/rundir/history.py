"""``history.csv``: one row per generation (docs/model.md §9); its schema, its writer and its readers.

The columns are ``HISTORY_COLUMNS``, then ``CITY_HISTORY_COLUMNS`` in a run whose world has a city
(``columns(exp)``). A value is written as Python's ``repr`` of its float (so a read gives it back bit
for bit), an int as an int, an empty cell for None, and the wall time with three decimals. The file
is appended one row per generation and cut back to the checkpoint's rows on resume; every reader
reads it by column name.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import IO, TYPE_CHECKING

from mav.shared import compat
from mav.shared.errors import MavError
from mav.shared.files import atomic_write_text, write_error
from mav.shared.rundir import HISTORY, read_run_file

if TYPE_CHECKING:
    from mav.shared.config import Experiment

HISTORY_COLUMNS = [*compat.OLD_HISTORY_COLUMNS, "optimizer", "stage"]
"""One row per generation; ``optimizer`` names the optimiser, ``stage`` the stage index (0 without stages)."""
CITY_HISTORY_COLUMNS = ["best_crashes", "mean_crashes"]
"""Added after HISTORY_COLUMNS in a run whose world has a city (docs/model.md §11): epochs the
generation-best crashed in, and the population's mean."""
INT_COLUMNS = frozenset({"generation", "best_successes", "best_half_successes", "agent_steps", "stage",
                         "best_crashes"})
STR_COLUMNS = frozenset({"optimizer"})
HistoryRow = dict[str, int | float | str | None]
"""One generation of the history: ints for counts and the stage, floats, the optimiser's name, None
where the value is empty."""


def columns(exp: Experiment) -> list[str]:
    """The history's columns for ``exp``: HISTORY_COLUMNS, then the crash counts in a city."""
    return HISTORY_COLUMNS + (CITY_HISTORY_COLUMNS if exp.scenario.world.city is not None else [])


def header(cols: list[str]) -> str:
    return ",".join(cols) + "\n"


def _cell(name: str, v: int | float | str | None) -> str:
    if v is None:
        return ""
    if name == "wall_time_s":
        return f"{v:.3f}"
    return v if isinstance(v, str) else str(v) if isinstance(v, int) else repr(float(v))


def row_text(cols: list[str], row: HistoryRow) -> str:
    """One line of the history for ``row`` (keyed by column name)."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_cell(c, row[c]) for c in cols])
    return buf.getvalue()


class HistoryWriter:
    """Appends the rows of a run to its ``history.csv``, one per generation, flushed at once."""

    def __init__(self, run_dir: Path | str, cols: list[str]) -> None:
        self.path = Path(run_dir) / HISTORY
        self.columns = cols
        self._file: IO[str] | None = None

    def start(self, text: str | None = None) -> HistoryWriter:
        """Write the history anew (``text``: a resume's header and rows; None: the header only) and open it."""
        atomic_write_text(self.path, header(self.columns) if text is None else text)
        try:
            self._file = self.path.open("a", encoding="utf-8", newline="")
        except OSError as e:
            raise write_error(self.path, e) from None
        return self

    def append(self, row: HistoryRow) -> None:
        try:
            self._file.write(row_text(self.columns, row))
            self._file.flush()
        except OSError as e:
            raise write_error(self.path, e) from None

    def close(self) -> None:
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                pass
            self._file = None


def read_history(run_dir: Path | str, rows: int, *, cols: list[str] = HISTORY_COLUMNS, old_header: bool = False,
                 optimizer: str = "ga") -> tuple[str, list[HistoryRow]]:
    """The header and first ``rows`` rows of the history (its text, and the rows parsed), strictly:
    the header must be ``cols``, every row complete and numbered; later rows are dropped.

    ``old_header``: the checkpoint predates the optimizer and stage columns, so the history may have
    the old header (``compat.history_without_optimizer_stage``).
    """
    path = Path(run_dir) / HISTORY
    if not path.exists():
        raise MavError(f"{path}: missing (the checkpoint expects {rows} rows)")
    lines = read_run_file(path, "the run's history").splitlines(keepends=True)
    first = lines[0].rstrip("\r\n") if lines else None
    old = old_header and first == ",".join(compat.OLD_HISTORY_COLUMNS)
    if first != ",".join(cols) and not old:
        raise MavError(f"{path}: damaged (the header is not mav's history columns)")
    if len(lines) - 1 < rows or (len(lines) - 1 == rows and not lines[-1].endswith("\n")):
        n = len(lines) - 1 - (0 if lines[-1].endswith("\n") else 1)
        raise MavError(f"{path}: has {max(n, 0)} complete rows, the checkpoint expects {rows}")
    kept = lines[: rows + 1]
    if old:
        kept = compat.history_without_optimizer_stage(kept, optimizer)
    out = []
    try:
        for i, fields in enumerate(csv.reader(io.StringIO("".join(kept[1:])))):
            out.append(_parse_row(fields, i, path, cols))
    except csv.Error as e:  # a field over csv's limit (128 KiB), a NUL byte
        raise MavError(f"{path}: damaged ({e})") from None
    if len(out) != rows:
        raise MavError(f"{path}: damaged (rows are not one per line)")
    return "".join(kept), out


def _parse_row(fields: list[str], i: int, path: Path, cols: list[str]) -> HistoryRow:
    if len(fields) != len(cols):
        raise MavError(f"{path}: damaged (row {i + 1} has {len(fields)} fields, not {len(cols)})")
    row: HistoryRow = {}
    for name, v in zip(cols, fields, strict=True):
        try:
            if name in STR_COLUMNS:
                row[name] = v
                continue
            row[name] = None if v == "" else (int(v) if name in INT_COLUMNS else float(v))
        except ValueError:
            raise MavError(f"{path}: damaged (row {i + 1}: {name} is {v[:20]!r}, not a number)") from None
    if row["generation"] != i:
        raise MavError(f"{path}: damaged (row {i + 1} is generation {row['generation']}, expected {i})")
    return row


def read_table(run_dir: Path | str) -> list[dict[str, str]]:
    """Every row of the history as written, keyed by the file's own header (any mav version's
    columns: a reader takes the columns it knows by name); damage is a one-line MavError."""
    path = Path(run_dir) / HISTORY
    text = read_run_file(path, "the run's history")  # missing, special, unreadable: one line
    try:
        rows = list(csv.DictReader(io.StringIO(text)))
    except csv.Error as e:  # a field over csv's limit (128 KiB), a NUL byte
        raise MavError(f"{path}: damaged ({e})") from None
    if not rows:
        raise MavError(f"{path}: empty history")
    if any(None in r or None in r.values() for r in rows):
        raise MavError(f"{path}: ragged rows")
    return rows


def stages_of(run_dir: Path | str) -> dict[int, int]:
    """Generation -> stage, from the history (empty: no stages, or no readable history)."""
    try:
        out = {int(r["generation"]): int(r["stage"]) for r in read_table(run_dir) if r.get("stage")}
    except (MavError, ValueError, KeyError):
        return {}
    return out if len(set(out.values())) > 1 else {}


def rows_written(run_dir: Path | str) -> int:
    """How many rows the history holds so far (a live run's progress; 0 without a history). Counts
    the lines only: it is read every half second while the run appends to it."""
    try:
        return max(0, (Path(run_dir) / HISTORY).read_bytes().count(b"\n") - 1)
    except OSError:
        return 0
