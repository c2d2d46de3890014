"""Errors a user can cause: the CLI prints them as one line and exits non-zero."""

from __future__ import annotations

from collections.abc import Callable, Collection


class MavError(Exception):
    """A problem with the user's input (file, option, configuration), stated in one line."""


def loc_part(part) -> str:
    """One part of a field's location for a message: a name as it is, anything odd quoted."""
    text = str(part)
    return text if text.isprintable() and text.strip() == text and text else repr(part)


_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def printable(text: str) -> str:
    """``text`` with its control and other unprintable characters escaped (``\\n``, ``\\x1b``,
    ``\\u202e``), so that a file name cannot move the cursor, set the window title or break a line."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() or c == " " else _ESCAPES.get(c) or c.encode("unicode_escape").decode("ascii")
                   for c in text)


def one_line(err: BaseException) -> str:
    """The text of an error as one printable line: line breaks and terminal escapes escaped."""
    return printable(str(err))


def validation_line(err, *, top: str = "", tags: Collection[str] = (),
                    name_loc: Callable[[list], str] | None = None) -> str:
    """The first problem of a pydantic ``ValidationError`` as one line, ``where: message (and N more
    problems)``: the one converter of pydantic's errors to the line a user reads.

    ``where`` is the field's location without the scenario union's kind tag (``scenario.team.x``
    reads ``scenario.x``) or any other union tag in ``tags``; ``name_loc`` (a function of the
    location's parts) may name it in the document's own terms instead. ``top`` names a problem
    of the whole document (default: the message alone).
    """
    from mav.shared.scenarios import error_loc

    e = err.errors()[0]
    loc = [p for p in error_loc(tuple(e["loc"])) if p not in tags]
    place = name_loc(loc) if name_loc is not None else ".".join(loc_part(p) for p in loc)
    place = place or top
    msg = " ".join(e["msg"].removeprefix("Value error, ").split())
    n = err.error_count() - 1
    more = f" (and {n} more problem{'s' if n > 1 else ''})" if n else ""
    return (f"{place}: {msg}" if place else msg) + more


def report(err: MavError) -> int:
    """The one handler of a user error: ``error: <one line>`` on stderr; returns the exit status, 2."""
    import sys

    print(f"error: {one_line(err)}", file=sys.stderr)
    return 2


def one_line_errors(func):
    """Wrap a CLI command: a MavError prints ``error: ...`` on stderr and exits 2, no traceback."""
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except MavError as e:
            raise SystemExit(report(e)) from None

    return wrapper


def real_array(values, what: str, error: type[MavError] = MavError):
    """``values`` as a float64 array, refusing what is not real numbers: strings (even "1.5"),
    booleans, complex numbers (their imaginary part would be dropped) and other objects are a MavError."""
    import numpy as np

    def refuse(kind: str) -> MavError:
        return error(f"{what} must be real numbers (int or float), not {kind}")

    if isinstance(values, (list, tuple)) or np.isscalar(values):
        try:
            a = np.array(values, dtype=object)
        except (TypeError, ValueError):
            raise refuse("a ragged sequence") from None
        for v in a.flat:
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise refuse(f"{type(v).__name__} {v!r}"[:80])
    else:
        try:
            a = np.asarray(values)
        except (TypeError, ValueError):
            raise refuse(type(values).__name__) from None
        if a.dtype.kind not in "iuf":
            raise refuse(f"an array of {a.dtype}")
    try:
        return a.astype(np.float64)
    except (TypeError, ValueError, OverflowError):
        raise refuse("numbers beyond float64") from None
