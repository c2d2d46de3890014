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
    """The text of a file the user named; a missing or unreadable one is a one-line MavError."""
    from pathlib import Path

    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MavError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise MavError(f"{path}: is a directory, not a file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise MavError(f"{path}: cannot read ({e})") from None
