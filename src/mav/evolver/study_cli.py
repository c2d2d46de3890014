"""`mav sweep` and `mav report` (issue 5): not built yet."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add the study commands to the root app (none yet)."""
