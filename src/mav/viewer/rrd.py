"""`mav record FILE -o flight.rrd`: a replay as a Rerun recording, written with columnar sends.

Entity tree (world frame Y up, GU), one subtree per replayed epoch ``epoch_N`` (N from 1), all on
one ``step`` sequence timeline that starts at 0 in every epoch:

    /                           ViewCoordinates RIGHT_HAND_Y_UP (static)
    world/box                   the box's 12 edges (static)
    epoch_N/mav_M               Transform3D per step (translation, quaternion xyzw) + aircraft Mesh3D
    epoch_N/path_M              the MAV's whole flight path (LineStrips3D, static)
    epoch_N/starts              start positions (Points3D, static)
    epoch_N/target              target centre per step, coloured by state (Points3D, radius = target)
    epoch_N/target_path         the target's path, when it moves (LineStrips3D, static)
    epoch_N/summary             how the epoch ended (TextDocument, static)
    epoch_N/distance/mav_M      distance to the target per step (Scalars)
    epoch_N/inputs/mav_M/NAME   each network input per step (Scalars)
    epoch_N/outputs/mav_M/NAME  each network output per step (Scalars)

Rerun quaternions are xyzw: ``quat_xyzw`` is the one conversion from the replay's wxyz.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mav.shared.errors import MavError
from mav.viewer.files import atomic_output
from mav.viewer.replay import Replay
from mav.viewer.scene import (
    BOX_COLOR,
    MAV_COLORS,
    START_COLOR,
    TARGET_ALERT_COLOR,
    TARGET_COLOR,
    aircraft_mesh,
    box_edges,
)

TIMELINE = "step"


def quat_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) from w-first (the replay, viser) to w-last (Rerun)."""
    return np.roll(np.asarray(quat_wxyz), -1, axis=-1)


def epoch_path(e: int) -> str:
    """Entity path of replayed epoch ``e`` (0-based) in the recording."""
    return f"epoch_{e + 1}"


def log_replay(rec: rr.RecordingStream, replay: Replay, *, mav_scale: float = 8.0) -> None:
    """Send every epoch of ``replay`` to ``rec`` (columnar: one send per entity and component)."""
    exp = replay.experiment
    sc = exp.scenario
    rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)  # the whole recording is Y up
    rec.log("world/box", rr.LineStrips3D(box_edges(sc), colors=[BOX_COLOR], radii=[1.0]), static=True)
    verts, faces = aircraft_mesh()
    verts = verts * mav_scale
    n_in = len(replay.input_names)
    for ep in replay.epochs:
        root = epoch_path(ep.index)
        steps = rr.TimeColumn(TIMELINE, sequence=np.arange(ep.n_steps))
        rec.log(f"{root}/starts", rr.Points3D(ep.pos_world[:, 0], colors=[START_COLOR], radii=[4.0]),
                static=True)
        for m in range(ep.n_mavs):
            color = MAV_COLORS[m % len(MAV_COLORS)]
            rec.log(f"{root}/mav_{m + 1}", rr.Mesh3D(vertex_positions=verts, triangle_indices=faces,
                                                     albedo_factor=[*color, 255]), static=True)
            rec.send_columns(f"{root}/mav_{m + 1}", indexes=[steps], columns=rr.Transform3D.columns(
                translation=ep.pos_world[m], quaternion=quat_xyzw(ep.quat_wxyz[m])))
            last = int(min(ep.end_step[m], ep.length))
            rec.log(f"{root}/path_{m + 1}", rr.LineStrips3D([ep.pos_world[m, : last + 1]], colors=[color],
                                                           radii=[1.0]), static=True)
            rec.log(f"{root}/distance/mav_{m + 1}", rr.SeriesLines(colors=[color], names=[f"MAV {m + 1}"]),
                    static=True)
            rec.send_columns(f"{root}/distance/mav_{m + 1}", indexes=[steps],
                             columns=rr.Scalars.columns(scalars=ep.dist_gu[m]))
            for i, name in enumerate(replay.input_names):
                rec.send_columns(f"{root}/inputs/mav_{m + 1}/{name}", indexes=[steps],
                                 columns=rr.Scalars.columns(scalars=ep.net[m, :, i]))
            for k, name in enumerate(replay.output_names):
                rec.send_columns(f"{root}/outputs/mav_{m + 1}/{name}", indexes=[steps],
                                 columns=rr.Scalars.columns(scalars=ep.net[m, :, n_in + k]))
        colors = np.where(ep.target_state[:, None], np.array(TARGET_ALERT_COLOR), np.array(TARGET_COLOR))
        rec.send_columns(f"{root}/target", indexes=[steps], columns=rr.Points3D.columns(
            positions=ep.target_pos_world, colors=colors.astype(np.uint8),
            radii=np.full(ep.n_steps, sc.target_radius_gu, dtype=np.float32)))
        if ep.target_moves():
            rec.log(f"{root}/target_path", rr.LineStrips3D([ep.target_pos_world], colors=[TARGET_ALERT_COLOR],
                                                         radii=[1.0]), static=True)
        endings = ", ".join(f"MAV {m + 1}: {ep.ending_name(m)} at step {ep.end_step[m]}" for m in range(ep.n_mavs))
        rec.log(f"{root}/summary", rr.TextDocument(
            f"epoch {ep.index + 1}: {ep.outcome_name} after {ep.length} steps\n{endings}"), static=True)


def blueprint(replay: Replay) -> rrb.Blueprint:
    """One tab per epoch: the 3D scene (world and that epoch only), its distance, inputs and outputs
    over the steps, and how it ended."""
    tabs = []
    for ep in replay.epochs:
        root = epoch_path(ep.index)
        tabs.append(rrb.Horizontal(
            rrb.Spatial3DView(origin="/", contents=["/world/**", f"/{root}/**",
                                                    f"- /{root}/distance/**", f"- /{root}/inputs/**",
                                                    f"- /{root}/outputs/**"], name="flight"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin=f"/{root}/distance", name="distance (GU)"),
                rrb.TimeSeriesView(origin=f"/{root}/outputs", name="outputs"),
                rrb.TimeSeriesView(origin=f"/{root}/inputs", name="inputs"),
                rrb.TextDocumentView(origin=f"/{root}/summary", name="ending"),
                row_shares=[3, 3, 3, 1]),
            column_shares=[3, 2], name=f"epoch {ep.index + 1}"))
    return rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=False)


def write_rrd(replay: Replay, path: Path | str, *, mav_scale: float = 8.0) -> Path:
    """Write the recording to ``path`` atomically (a temporary file in the same folder, then rename)."""
    path = Path(path)
    ind = replay.individual
    with atomic_output(path) as tmp:
        rec = rr.RecordingStream("mav_replay", recording_id=f"replay-seed{ind.experiment.seed}-gen{ind.generation}")
        rec.save(str(tmp), default_blueprint=blueprint(replay))
        log_replay(rec, replay, mav_scale=mav_scale)
        rec.flush()
        rec.disconnect()
    return path


def spawn_viewer(path: Path | str) -> None:
    """Open ``path`` in the Rerun viewer (the ``rerun`` command), without waiting for it."""
    exe = shutil.which("rerun")
    if exe is None:
        raise MavError("--spawn: no Rerun viewer found (the `rerun` command is not on PATH; "
                       "install rerun-sdk or open the file on a machine with the viewer)")
    subprocess.Popen([exe, str(path)], stdin=subprocess.DEVNULL, start_new_session=True)
