"""The `mav` command: the typer root, composed from the evolver's and the viewer's commands."""

from __future__ import annotations

import sys

import typer

from mav.evolver import cli as evolver_cli
from mav.evolver import study_cli
from mav.shared.errors import MavError, one_line_errors
from mav.viewer import cli as viewer_cli


class _App(typer.Typer):
    """A typer app whose user errors (MavError) print one line and exit 2, without a traceback."""

    def __call__(self, *args, **kwargs):
        try:
            return super().__call__(*args, **kwargs)
        except MavError as e:
            typer.echo(f"error: {e}", err=True)
            sys.exit(2)


app = _App(
    name="mav",
    help="Evolutionary robotics for fixed-wing micro aerial vehicles: evolve, evaluate, replay, study.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
evolver_cli.register(app)
viewer_cli.register(app)
study_cli.register(app)
for _info in app.registered_commands:  # every command reports user errors as one line
    _info.callback = one_line_errors(_info.callback)


def main() -> None:
    """Console entry point."""
    app()


if __name__ == "__main__":
    main()
