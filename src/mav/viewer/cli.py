"""`mav view` and `mav record` (issue 4): not built yet."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add the viewer's commands to the root app (none yet)."""
