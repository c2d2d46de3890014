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


def read_user_file(path) -> str:
    """The text of a file the user named (see :func:`mav.shared.files.read_user_file`)."""
    from mav.shared.files import read_user_file as _read

    return _read(path)
