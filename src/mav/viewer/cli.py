"""`mav view` and `mav record`: thin typer commands over ``mav.viewer``.

Both replay an individual file or a run directory by re-simulating it with the shared kernel
(``mav.viewer.replay``); ``view`` serves it in the browser (``app``) or writes one HTML file
(``html``), ``record`` writes a Rerun .rrd file (``rrd``).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from mav.shared.errors import MavError
from mav.shared.outputs import FORCE_HELP, check_replace
from mav.viewer.replay import Replay, Source, generation_label, open_source
from mav.viewer.scene import DEFAULT_SCALE, DEFAULT_SPEED

FileArg = Annotated[Path, typer.Argument(
    help="An individual file (champion.json) or a run directory (its champion and bests/).")]
EpochsOpt = Annotated[int | None, typer.Option(
    help="Epochs to replay: the first N of the run's validation set, or N fresh ones with --seed (default 4).")]
SeedOpt = Annotated[int | None, typer.Option(help="Replay fresh epochs drawn from this seed instead.")]
GenerationOpt = Annotated[int | None, typer.Option(
    help="For a run directory: start with the best individual of this saved generation (default: the champion).")]
ScaleOpt = Annotated[float, typer.Option(
    "--scale", help="Drawing scale of the 3.5 GU aircraft (it would be invisible in the box at 1).")]
ForceOpt = Annotated[bool, typer.Option("--force", help=FORCE_HELP)]
SixDofOpt = Annotated[bool, typer.Option(
    "--six-dof", help="Fly each epoch again in the 6-DoF flight model (docs/model.md §13) and draw its path "
                      "beside the kinematic one (one MAV, static target).")]
AircraftOpt = Annotated[Path | None, typer.Option(
    metavar="PATH", help="With --six-dof: a JSBSim aircraft folder (<name>/<name>.xml) instead of mav's own "
                         "airframe.")]


def _source(file: Path, generation: int | None) -> Source:
    src = open_source(file)
    if generation is None:
        return src
    plain = generation_label(generation)
    label = next((k for k in src.choices if k == plain or k.startswith(plain + " (stage ")), None)
    if label is None:
        saved = ", ".join(str(k.split()[1]) for k in src.choices if k.startswith("generation")) or "none"
        raise MavError(f"{file}: no saved generation {generation} (saved: {saved})")
    return Source(path=src.path, choices=src.choices, default=label)


def _six_dof(six_dof: bool, aircraft: Path | None) -> str | None:
    """The viewer's ``six_dof`` option from the command line's: None (off), "" (mav's airframe), a folder."""
    if aircraft is not None and not six_dof:
        raise MavError("--aircraft is for the 6-DoF flight: add --six-dof")
    return None if not six_dof else ("" if aircraft is None else str(aircraft))


def _replay(src: Source, epochs: int | None, seed: int | None, six_dof: str | None = None) -> Replay:
    from mav.viewer.app import build_replay

    return build_replay(src, epochs=epochs, seed=seed, six_dof=six_dof)


def _say_six_dof(replay: Replay) -> None:
    if replay.six_dof:
        from mav.viewer.six_dof import six_dof_summary

        typer.echo(six_dof_summary(replay))


def check_output(out: Path, src: Source, option: str, kind: str, *, force: bool = False) -> None:
    """Refuse an output that is one of the replayed files, the source itself, or lies inside a run
    directory (its own files or bests/): an export must never replace what it replays; and an
    existing file that is not an earlier export of ``kind`` unless ``force`` (``mav.shared.outputs``)."""
    target = out.resolve()
    inputs = {src.path.resolve(), *(p.resolve() for p in src.choices.values())}
    if target in inputs:
        raise MavError(f"{option} {out}: that is the file being replayed; write the replay elsewhere")
    if src.is_run:
        run = src.path.resolve()
        if target == run or run in target.parents:
            raise MavError(f"{option} {out}: inside the run directory {src.path}; write the replay elsewhere")
    check_replace(out, kind, option, force=force, noun="replay")


def _check_scale(scale: float) -> None:
    if not 0 < scale <= 100:
        raise MavError(f"--scale must be in (0, 100] (got {scale})")


def view_command(
    file: FileArg,
    html: Annotated[Path | None, typer.Option(
        help="Write one self-contained HTML replay to this file instead of serving; an existing file "
             "is replaced only if it is an HTML replay mav wrote (or with --force).")] = None,
    epochs: EpochsOpt = None,
    seed: SeedOpt = None,
    generation: GenerationOpt = None,
    host: Annotated[str, typer.Option(help="Address to bind (default 127.0.0.1: this machine only); an address of every interface exposes the viewer to the network.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port; when busy, the next free one is used and printed.")] = 8080,
    browser: Annotated[bool, typer.Option("--browser/--no-browser", help="Open the page in a browser.")] = True,
    speed: Annotated[int, typer.Option(help="Playback speed, steps per second.")] = DEFAULT_SPEED,
    scale: ScaleOpt = DEFAULT_SCALE,
    force: ForceOpt = False,
    six_dof: SixDofOpt = False,
    aircraft: AircraftOpt = None,
) -> None:
    """Replay an individual in a browser 3D view (or write it as one HTML file)."""
    _check_scale(scale)
    if speed < 1:
        raise MavError(f"--speed must be at least 1 (got {speed})")
    if not 0 <= port <= 65535:
        raise MavError(f"--port must be in 0-65535 (got {port})")
    six = _six_dof(six_dof, aircraft)
    src = _source(file, generation)
    if html is not None:
        from mav.viewer.html import write_html

        check_output(html, src, "--html", "html", force=force)
        replay = _replay(src, epochs, seed, six)
        t0 = time.perf_counter()
        path = write_html(replay, html, speed=float(speed), mav_scale=scale)
        typer.echo(f"{path}: {path.stat().st_size / 1e6:.2f} MB, {len(replay.epochs)} epochs "
                   f"({replay.summary()}), written in {time.perf_counter() - t0:.1f} s")
        _say_six_dof(replay)
        return
    from mav.viewer.app import serve

    serve(src, host=host, port=port, open_browser=browser, epochs=epochs, seed=seed, speed=speed,
          mav_scale=scale, six_dof=six, echo=typer.echo)


def record_command(
    file: FileArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="The .rrd file to write; an existing file is "
                                      "replaced only if it is a Rerun recording (or with --force).")],
    epochs: EpochsOpt = None,
    seed: SeedOpt = None,
    generation: GenerationOpt = None,
    spawn: Annotated[bool, typer.Option("--spawn", help="Open the recording in the Rerun viewer.")] = False,
    scale: ScaleOpt = 8.0,
    force: ForceOpt = False,
    six_dof: SixDofOpt = False,
    aircraft: AircraftOpt = None,
) -> None:
    """Replay an individual into a Rerun recording (.rrd)."""
    from mav.viewer.rrd import spawn_viewer, write_rrd

    _check_scale(scale)
    six = _six_dof(six_dof, aircraft)
    src = _source(file, generation)
    check_output(out, src, "--out", "rrd", force=force)
    replay = _replay(src, epochs, seed, six)
    t0 = time.perf_counter()
    path = write_rrd(replay, out, mav_scale=scale)
    typer.echo(f"{path}: {path.stat().st_size / 1e6:.2f} MB, {len(replay.epochs)} epochs "
               f"({replay.summary()}), written in {time.perf_counter() - t0:.2f} s")
    _say_six_dof(replay)
    if spawn:
        spawn_viewer(path)


def register(app: typer.Typer) -> None:
    """Add `mav view` and `mav record` to the root app."""
    app.command("view")(view_command)
    app.command("record")(record_command)
