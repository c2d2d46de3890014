"""Exports that may replace a file: a run's files never, anything else only when mav wrote it as
that kind of output, or with ``--force`` (``mav view --html``, ``mav record -o``, ``mav evolve --rrd``).

mav knows its own earlier exports by their bytes: a Rerun recording starts with Rerun's file header
(``RRF`` and a version byte); an HTML replay holds mav's heads-up-display data block
(``<script type="application/json" id="mav-hud-data">``, ``mav.viewer.html.add_hud``).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from mav.shared.errors import MavError
from mav.shared.rundir import BESTS, is_run_dir

HTML_MARK = b'<script type="application/json" id="mav-hud-data">'
"""What every HTML replay mav writes holds, near its end."""
_TAIL = 4 << 20  # the HTML mark is in the page's last few kilobytes: read at most its last 4 MiB
KINDS = {"rrd": "a Rerun recording (.rrd)", "html": "an HTML replay written by mav view --html"}
FORCE_HELP = ("Replace an existing file that is not an earlier export of this kind (mav knows a .rrd by "
              "Rerun's file header, an HTML replay by the data block mav writes in it); never a file of "
              "a run directory.")


def run_dir_around(target: Path) -> Path | None:
    """The run directory ``target`` would be written in (its folder, or the run of a ``bests/``)."""
    target = target.resolve()
    folders = [target.parent] + ([target.parent.parent] if target.parent.name == BESTS else [])
    return next((f for f in folders if is_run_dir(f)), None)


def is_export(path: Path, kind: str) -> bool:
    """Whether the regular file ``path`` is an export of ``kind`` ("rrd" or "html") by its bytes."""
    try:
        with open(path, "rb") as f:
            if kind == "rrd":
                head = f.read(4)
                return len(head) == 4 and head.startswith(b"RRF")
            size = os.fstat(f.fileno()).st_size
            f.seek(max(0, size - _TAIL))
            return HTML_MARK in f.read()
    except OSError:
        return False


def check_replace(out: Path, kind: str, option: str, *, force: bool, noun: str = "export") -> None:
    """Refuse to write the export ``out`` over a file that is not one of mav's exports of ``kind``
    (unless ``force``), over a special file (a FIFO, a device: never), or inside a run directory."""
    run = run_dir_around(out)
    if run is not None:
        raise MavError(f"{option} {out}: inside the run directory {run}; write the {noun} elsewhere")
    try:
        st = os.stat(out)
    except FileNotFoundError:
        return
    except OSError:
        return  # the write names the problem in its own line
    if stat.S_ISDIR(st.st_mode):
        raise MavError(f"{option} {out}: is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise MavError(f"{option} {out}: not a regular file (a device, FIFO or socket); write the {noun} elsewhere")
    if not force and not is_export(out, kind):
        raise MavError(f"{option} {out}: exists and is not {KINDS[kind]}; mav replaces only its own "
                       f"exports: choose another file, or add --force to replace it")
