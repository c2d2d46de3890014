"""The `mav` command: the typer root, composed from the evolver's and the viewer's commands."""

from __future__ import annotations

from typing import Annotated

import typer

from mav.evolver import cli as evolver_cli
from mav.shared.errors import one_line_errors
from mav.shared.version import __version__
from mav.studies import cli as study_cli
from mav.transfer import cli as transfer_cli
from mav.viewer import cli as viewer_cli

app = typer.Typer(
    name="mav",
    help="Evolutionary robotics for fixed-wing micro aerial vehicles: evolve, evaluate, replay, study.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
)


def _show_version(value: bool) -> None:
    if value:
        typer.echo(f"mav {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_show_version, is_eager=True,
                                          help="Print the mav version and exit.")] = False,
) -> None:
    """Evolutionary robotics for fixed-wing micro aerial vehicles: evolve, evaluate, replay, study."""


def _plain_help_types() -> None:
    """Help without typer's ``<bool>`` for flags, ``{file}`` in usage lines or ``<list[str]>``.

    Flags show no type; an option or argument with a metavar shows the metavar; a list shows its
    element type followed by "..."; a required argument is FILE in the usage line.
    """
    core = typer.core
    param = getattr(core, "_TyperParameter", None)
    if param is None or not hasattr(param, "display_type") or getattr(param, "_mav_plain", False):
        return
    original = param.display_type

    def display_type(self, ctx):
        if getattr(self, "is_flag", False):
            return ""
        if isinstance(self, core.TyperOption) and self.metavar:
            return self.metavar
        if isinstance(self, core.TyperArgument) and self.metavar:
            return ""
        text = original(self, ctx)
        if text.startswith("<list[") and text.endswith("]>"):
            return f"<{text[6:-2]}> ..."
        return text

    param.display_type = display_type
    if hasattr(core.TyperArgument, "_usage_display_name"):
        def usage_name(self):
            name = self.metavar or self.name.upper()
            name = name if self.required else f"[{name}]"
            return name + ("..." if self.nargs != 1 else "")

        core.TyperArgument._usage_display_name = usage_name
    param._mav_plain = True


_plain_help_types()
evolver_cli.register(app)
viewer_cli.register(app)
study_cli.register(app)
transfer_cli.register(app)
for _info in app.registered_commands:  # the one handler: every command reports user errors as one line
    _info.callback = one_line_errors(_info.callback)


def main() -> None:
    """Console entry point (``mav`` and ``python -m mav``): every command says when the kernel
    compiles, and what it waits for when a wait lasts over two seconds (``mav.shared.waits``)."""
    from numba.core import event

    from mav.shared import waits

    with event.install_listener("numba:compile", evolver_cli.NOTICE), waits.listen(evolver_cli.notice):
        app(prog_name="mav")


if __name__ == "__main__":
    main()
