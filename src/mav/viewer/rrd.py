"""`mav record FILE -o flight.rrd`: a replay as a Rerun recording, written with columnar sends.

Entity tree (world frame Y up, GU), one subtree per replayed epoch ``epoch_N`` (N from 1), all on
one ``step`` sequence timeline that starts at 0 in every epoch:

    /                           ViewCoordinates RIGHT_HAND_Y_UP (static)
    world/box                   the box's 12 edges (static)
    world/city                  the buildings of a city, as solid boxes (static; docs/model.md §11)
    epoch_N/mav_M               Transform3D per step (translation, quaternion xyzw) + aircraft Mesh3D
    epoch_N/path_M              the segment flown in each step (LineStrips3D per step)
    epoch_N/starts              start positions (Points3D, static)
    epoch_N/target              Transform3D per step + the target sphere (Ellipsoids3D, static)
    epoch_N/target/alert        a red sphere around it, scaled to 0 while not detected/damaged
    epoch_N/target_path         the target's step segments, when it moves (LineStrips3D per step)
    epoch_N/summary             how the epoch ended (TextDocument, static)
    epoch_N/distance/mav_M      distance to the target per step (Scalars)
    epoch_N/inputs/mav_M/NAME   each network input per step (Scalars, one colour per input)
    epoch_N/outputs/mav_M/NAME  each network output per step (Scalars, one colour per output)

Paths grow with time: each step's segment is logged at that step and the blueprint's 3D views show
the time range from the start to the cursor, so at step t the path flown so far is drawn, not the
future one. The run's metadata (architecture, seed, generation, fitness, validation, the whole
configuration as JSON) are recording properties (``__properties/run``); every recording has a
fresh id. The blueprint (a tab per epoch, each 3D view framed like the live viewer's overview) is
sent active, so Rerun opens on it rather than on its own heuristic layout.

Rerun quaternions are xyzw: ``quat_xyzw`` is the one conversion from the replay's wxyz.
"""

from __future__ import annotations

import shutil
import subprocess
import uuid
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mav.shared.errors import MavError
from mav.shared.files import atomic_write_bytes
from mav.viewer.camera import Window, overview_camera
from mav.viewer.replay import EpochReplay, Replay, steps_text
from mav.viewer.scene import (
    BOX_COLOR,
    CITY_COLOR,
    MAV_COLORS,
    SCENE_PER_GU,
    SIX_DOF_COLOR,
    START_COLOR,
    TARGET_ALERT_COLOR,
    TARGET_COLOR,
    aircraft_mesh,
    box_edges,
    series_color,
)

TIMELINE = "step"
RERUN_FOV_RAD = np.deg2rad(55.0)
"""Vertical field of view of Rerun's 3D eye (its default, ``Eye::DEFAULT_FOV_Y`` in re_view_spatial)."""


def run_properties(replay: Replay) -> rr.AnyValues:
    """The replayed individual's metadata, as one set of recording properties."""
    ind = replay.individual
    exp = ind.experiment
    val = ind.validation
    values = {
        "scenario": exp.scenario.kind,
        "architecture": exp.architecture.describe(),
        "architecture_number": exp.architecture.number or 0,
        "seed": exp.seed,
        "generation": ind.generation,
        "label": replay.label or "",
        "fitness": float("nan") if ind.fitness is None else float(ind.fitness),
        "validation_success_rate": float("nan") if val is None else float(val.success_rate),
        "replayed_epochs": len(replay.epochs),
        "replayed_successes": replay.successes,
        "mav_version": ind.mav_version,
        "config": exp.model_dump_json(),
    }
    return rr.AnyValues(**values)


def _segments(points: np.ndarray) -> np.ndarray:
    """Points (N, 3) as the segment ending at each row (N, 2, 3); row 0 is a point (zero length)."""
    p = np.asarray(points, dtype=np.float32)
    return np.stack([np.concatenate([p[:1], p[:-1]]), p], axis=1)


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
    b = sc.world.buildings()
    if len(b):  # the city's buildings, as 3D boxes (docs/model.md §11)
        half = np.stack([b[:, 2], b[:, 4], b[:, 3]], axis=1) / 2
        centers = np.stack([b[:, 0], np.zeros(len(b)), b[:, 1]], axis=1) + half
        rec.log("world/city", rr.Boxes3D(centers=centers, half_sizes=half, colors=[CITY_COLOR],
                                         fill_mode="solid"), static=True)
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
            rec.log(f"{root}/path_{m + 1}", rr.LineStrips3D.from_fields(colors=[color], radii=[1.0]),
                    static=True)
            rec.send_columns(f"{root}/path_{m + 1}", indexes=[rr.TimeColumn(TIMELINE, sequence=np.arange(last + 1))],
                             columns=rr.LineStrips3D.columns(strips=_segments(ep.pos_world[m, : last + 1])))
            rec.log(f"{root}/distance/mav_{m + 1}", rr.SeriesLines(colors=[color], names=[f"MAV {m + 1}"]),
                    static=True)
            rec.send_columns(f"{root}/distance/mav_{m + 1}", indexes=[steps],
                             columns=rr.Scalars.columns(scalars=ep.dist_gu[m]))
            for i, name in enumerate(replay.input_names):
                rec.log(f"{root}/inputs/mav_{m + 1}/{name}", rr.SeriesLines(
                    colors=[series_color(i)], names=[name]), static=True)
                rec.send_columns(f"{root}/inputs/mav_{m + 1}/{name}", indexes=[steps],
                                 columns=rr.Scalars.columns(scalars=ep.net[m, :, i]))
            for k, name in enumerate(replay.output_names):
                rec.log(f"{root}/outputs/mav_{m + 1}/{name}", rr.SeriesLines(
                    colors=[series_color(k)], names=[name]), static=True)
                rec.send_columns(f"{root}/outputs/mav_{m + 1}/{name}", indexes=[steps],
                                 columns=rr.Scalars.columns(scalars=ep.net[m, :, n_in + k]))
        r = sc.target_radius_gu
        rec.log(f"{root}/target", rr.Ellipsoids3D(half_sizes=[[r, r, r]], colors=[TARGET_COLOR],
                                                  fill_mode="solid"), static=True)
        rec.send_columns(f"{root}/target", indexes=[steps], columns=rr.Transform3D.columns(
            translation=ep.target_pos_world))
        # the alert sphere is always there, scaled to nothing while the target is not detected/damaged
        # (a transform is shown at the cursor, whatever the view's time range)
        rec.log(f"{root}/target/alert", rr.Ellipsoids3D(half_sizes=[[1.05 * r] * 3], colors=[TARGET_ALERT_COLOR],
                                                        fill_mode="solid"), static=True)
        scale = np.where(ep.target_state, 1.0, 1e-6).astype(np.float32)
        rec.send_columns(f"{root}/target/alert", indexes=[steps], columns=rr.Transform3D.columns(
            scale=np.repeat(scale[:, None], 3, axis=1)))
        if ep.target_moves():
            rec.log(f"{root}/target_path", rr.LineStrips3D.from_fields(colors=[TARGET_ALERT_COLOR], radii=[1.0]),
                    static=True)
            rec.send_columns(f"{root}/target_path", indexes=[steps], columns=rr.LineStrips3D.columns(
                strips=_segments(ep.target_pos_world)))
        endings = ", ".join(f"MAV {m + 1}: {ep.ending_name(m)} at step {ep.ended_at[m]}" for m in range(ep.n_mavs))
        six = replay.six_dof[ep.index] if replay.six_dof else None
        if six is not None:
            _log_six_dof(rec, root, six)
            endings += f"\n{six.summary}"
        rec.log(f"{root}/summary", rr.TextDocument(
            f"epoch {ep.index + 1}: {ep.outcome_name} after {steps_text(ep.length)}\n{endings}"), static=True)


def _log_six_dof(rec: rr.RecordingStream, root: str, six) -> None:
    """The epoch flown in the 6-DoF model (``viewer.six_dof``): each MAV's path growing with the
    step, in its own colour beside the kinematic paths, and each aircraft's bank as a series."""
    for m in range(six.pos_world.shape[0]):
        n = six.pos_world.shape[1]
        steps = rr.TimeColumn(TIMELINE, sequence=np.arange(n))
        rec.log(f"{root}/six_dof_path_{m + 1}", rr.LineStrips3D.from_fields(colors=[SIX_DOF_COLOR], radii=[1.0]),
                static=True)
        rec.send_columns(f"{root}/six_dof_path_{m + 1}", indexes=[steps],
                         columns=rr.LineStrips3D.columns(strips=_segments(six.pos_world[m])))
        rec.log(f"{root}/six_dof_bank/mav_{m + 1}", rr.SeriesLines(
            colors=[SIX_DOF_COLOR], names=[f"MAV {m + 1}: 6-DoF bank (deg)"]), static=True)
        rec.send_columns(f"{root}/six_dof_bank/mav_{m + 1}", indexes=[steps],
                         columns=rr.Scalars.columns(scalars=six.bank_deg[m]))


RERUN_VIEW = Window(width_px=900.0, height_px=900.0, right_px=0.0)
"""The window an epoch's 3D view is framed for: square, uncovered."""

SO_FAR = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                              end=rrb.TimeRangeBoundary.cursor_relative())
"""The 3D views show everything logged from the start to the cursor: the paths flown so far."""


def flight_eye(replay: Replay, ep: EpochReplay) -> rrb.EyeControls3D:
    """The eye of epoch ``ep``'s 3D view: the live viewer's overview of that epoch
    (``mav.viewer.camera.overview_camera``) in GU, framed for Rerun's field of view in a square
    view with nothing covering it (the blueprint's 3D view is about as wide as high); orbiting
    its centre, Y up."""
    pos, look = overview_camera(replay.experiment.scenario, [ep], window=RERUN_VIEW, fov_rad=RERUN_FOV_RAD)
    pos, look = pos / SCENE_PER_GU, look / SCENE_PER_GU
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=pos.tolist(), look_target=look.tolist(),
                             eye_up=[0.0, 1.0, 0.0])


def blueprint(replay: Replay) -> rrb.Blueprint:
    """One tab per epoch: the 3D scene (world and that epoch only) seen from that epoch's overview
    (``flight_eye``), its distance, inputs and outputs over the steps, and how it ended."""
    tabs = []
    for ep in replay.epochs:
        root = epoch_path(ep.index)
        tabs.append(rrb.Horizontal(
            rrb.Spatial3DView(origin="/", contents=["/world/**", f"/{root}/**",
                                                    f"- /{root}/distance/**", f"- /{root}/inputs/**",
                                                    f"- /{root}/outputs/**"], name="flight",
                              time_ranges=[SO_FAR], eye_controls=flight_eye(replay, ep)),
            rrb.Vertical(
                rrb.TimeSeriesView(origin=f"/{root}/distance", name="distance (GU)"),
                rrb.TimeSeriesView(origin=f"/{root}/outputs", name="outputs"),
                rrb.TimeSeriesView(origin=f"/{root}/inputs", name="inputs"),
                rrb.TextDocumentView(origin=f"/{root}/summary", name="ending"),
                row_shares=[3, 3, 3, 1]),
            column_shares=[3, 2], name=f"epoch {ep.index + 1}"))
    return rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=False)


def recording_bytes(replay: Replay, *, mav_scale: float = 8.0) -> bytes:
    """The whole recording as .rrd bytes, built in memory with a fresh recording id.

    In memory, not through Rerun's file sink: on a full disk that sink logs an error and then
    blocks forever, ignoring Ctrl-C; the bytes go through mav's own atomic writer."""
    ind = replay.individual
    rec = rr.RecordingStream("mav_replay", recording_id=str(uuid.uuid4()))
    mem = rec.memory_recording()
    rec.send_recording_name(f"{replay.label or 'individual'}: seed {ind.experiment.seed}, "
                            f"generation {ind.generation}")
    rec.send_property("run", run_properties(replay))
    # active: the viewer opens on mav's tabs, not on its own heuristic layout (default: what a reset returns to)
    rec.send_blueprint(blueprint(replay), make_active=True, make_default=True)
    log_replay(rec, replay, mav_scale=mav_scale)
    rec.flush()
    data = mem.drain_as_bytes()
    rec.disconnect()
    return data


def write_rrd(replay: Replay, path: Path | str, *, mav_scale: float = 8.0) -> Path:
    """Write the recording to ``path`` atomically; a failed write is one MavError line, no temporary."""
    return atomic_write_bytes(path, recording_bytes(replay, mav_scale=mav_scale))


def spawn_viewer(path: Path | str) -> None:
    """Open ``path`` in the Rerun viewer (the ``rerun`` command), without waiting for it."""
    exe = shutil.which("rerun")
    if exe is None:
        raise MavError("--spawn: no Rerun viewer found (the `rerun` command is not on PATH; "
                       "install rerun-sdk or open the file on a machine with the viewer)")
    subprocess.Popen([exe, str(path)], stdin=subprocess.DEVNULL, start_new_session=True)
