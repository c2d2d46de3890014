"""Errors a user can cause: the CLI prints them as one line and exits non-zero."""


class MavError(Exception):
    """A problem with the user's input (file, option, configuration), stated in one line."""


def one_line_errors(func):
    """Wrap a CLI command: a MavError prints ``error: ...`` on stderr and exits 2, no traceback."""
    import functools
    import sys

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except MavError as e:
            print(f"error: {e}", file=sys.stderr)
            raise SystemExit(2) from None

    return wrapper


def read_user_file(path) -> str:
    """The text of a file the user named (see :func:`mav.shared.files.read_user_file`)."""
    from mav.shared.files import read_user_file as _read

    return _read(path)
