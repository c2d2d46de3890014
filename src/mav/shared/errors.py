"""Errors a user can cause: the CLI prints them as one line and exits non-zero."""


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


def one_line_errors(func):
    """Wrap a CLI command: a MavError prints ``error: ...`` on stderr and exits 2, no traceback."""
    import functools
    import sys

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except MavError as e:
            print(f"error: {one_line(e)}", file=sys.stderr)
            raise SystemExit(2) from None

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


def read_user_file(path, **limits) -> str:
    """The text of a file the user named (see :func:`mav.shared.files.read_user_file`)."""
    from mav.shared.files import read_user_file as _read

    return _read(path, **limits)
