"""The 3D scene of a replay in viser: world box, ground grid, target, aircraft, paths (docs/model.md §1, §2).

``ReplayScene`` draws one epoch at one step on a viser scene. The live app (``app.py``) and the
self-contained HTML export (``html.py``) both drive it, so they look the same. Poses come from
``EpochReplay.quat_wxyz``, which is already viser's w-first convention.

All positions are drawn in scene units (``SCENE_PER_GU``); ``to_scene`` converts.

Paths grow with the step: they are cut into chunks of ``chunk_steps`` steps, each a line-segment
node shown once the aircraft has flown past it, plus one short "tail" node re-sent per update. A
step change therefore costs a few small messages, not the whole path (which matters in the HTML
file, where every message is stored).

Altitude cues: each chunk also carries the path's shadow on the floor (y = 0) and a drop line from
its end down to the floor; the tail carries a drop line from the aircraft itself, so a dive through
the floor reads as one.
"""

from __future__ import annotations

import numpy as np
import viser

from mav.shared.config import Scenario
from mav.viewer.replay import EpochReplay

AIRCRAFT_LENGTH_GU = 3.5
"""Length of the drawn aircraft (docs/model.md §1: the model treats it as a point)."""
MAV_COLORS = ((40, 110, 230), (230, 120, 20), (30, 160, 70), (170, 50, 190), (200, 40, 60),
              (20, 160, 170), (120, 120, 20), (90, 90, 90))
BOX_COLOR = (60, 60, 60)
TARGET_COLOR = (245, 170, 0)
"""Target when sane / not detected."""
TARGET_ALERT_COLOR = (220, 20, 20)
"""Target when detected (evasive) or damaged (team)."""
START_COLOR = (20, 170, 20)
SIX_DOF_COLOR = (220, 40, 170)
"""The epoch flown again in the 6-DoF flight model (``--six-dof``, docs/model.md §13)."""
SHADOW_COLOR = (150, 150, 160)
"""The path's shadow on the floor and the drop lines from the path to it (the altitude cue)."""
DROP_LINE_COLOR = (190, 190, 200)
SERIES_COLORS = ((40, 110, 230), (230, 120, 20), (30, 160, 70), (200, 40, 60), (150, 60, 200),
                 (20, 160, 170), (140, 90, 40), (90, 90, 90))
"""Colours of the network's inputs and of its outputs in charts, by position in their list."""
DEFAULT_SCALE = 20.0
"""Default drawing scale of the aircraft: 70 GU long, readable in the overview of a 1000 GU box."""
DEFAULT_SPEED = 50
"""Default playback speed of the live viewer and the HTML export, steps per second: a typical
300-step epoch plays in 6 s."""
SCENE_PER_GU = 0.01
"""Scene units per GU: the world box is 10 x 6 x 15 scene units. viser's defaults (camera near 0.01
and far 1000, and ``get_render``'s fixed far plane of 1000) are made for scenes of this size."""


def aircraft_mesh(length_gu: float = AIRCRAFT_LENGTH_GU) -> tuple[np.ndarray, np.ndarray]:
    """A small fixed-wing aircraft as (vertices (V, 3), faces (F, 3)) in the body frame.

    Body frame: x forward (nose at +length/2), y up (the fin), z right (the right wing).
    """
    s = length_gu / 3.5
    v = np.array([
        [1.75, 0.0, 0.0],     # 0 nose
        [-1.75, 0.25, 0.0],   # 1 tail top
        [-1.75, -0.15, 0.0],  # 2 tail bottom
        [-1.75, 0.0, 0.2],    # 3 tail right
        [-1.75, 0.0, -0.2],   # 4 tail left
        [0.4, 0.0, 0.0],      # 5 wing root front
        [-0.6, 0.0, 2.2],     # 6 right wing tip
        [-0.6, 0.0, -2.2],    # 7 left wing tip
        [-0.9, 0.0, 0.0],     # 8 wing root back
        [-1.1, 0.0, 0.0],     # 9 fin front
        [-1.75, 0.9, 0.0],    # 10 fin top
    ]) * s
    f = np.array([
        # fuselage: a thin pyramid from the nose to a diamond at the tail
        [0, 1, 3], [0, 3, 2], [0, 2, 4], [0, 4, 1], [1, 4, 2], [1, 2, 3],
        # wings (double-sided)
        [5, 6, 8], [5, 8, 7], [5, 8, 6], [5, 7, 8],
        # fin (double-sided)
        [9, 10, 1], [9, 1, 10],
    ], dtype=np.int32)
    return v.astype(np.float32), f


def series_color(k: int) -> tuple[int, int, int]:
    """Colour of the k-th input (or output) series: distinct within the inputs, and the outputs."""
    return SERIES_COLORS[k % len(SERIES_COLORS)]


def box_edges(scenario: Scenario) -> np.ndarray:
    """The 12 edges of the world box as segments (12, 2, 3)."""
    w = scenario.world
    size = np.array([w.size_x_gu, w.size_y_gu, w.size_z_gu])
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.float64)
    edges = []
    for a in range(8):
        for b in range(a + 1, 8):
            if np.abs(corners[a] - corners[b]).sum() == 1:
                edges.append((corners[a] * size, corners[b] * size))
    return np.array(edges)


CITY_COLOR = (150, 160, 175)
"""The buildings of a city (docs/model.md §11)."""


def city_mesh(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The city's buildings as one mesh in GU: vertices (8 B, 3) and triangles (12 B, 3), outward."""
    b = scenario.world.buildings()
    lo = np.stack([b[:, 0], np.zeros(len(b)), b[:, 1]], axis=1)
    size = np.stack([b[:, 2], b[:, 4], b[:, 3]], axis=1)
    corner = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.float64)
    verts = (lo[:, None, :] + corner[None] * size[:, None, :]).reshape(-1, 3)
    # corner index = 4 i + 2 j + k (x, y, z); two triangles a face, counter-clockwise seen from outside
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tri = np.array([t for a, b_, c, d in quads for t in ((a, b_, c), (a, c, d))], dtype=np.int64)
    faces = (tri[None] + 8 * np.arange(len(b))[:, None, None]).reshape(-1, 3)
    return verts, faces


def to_scene(p_gu: np.ndarray) -> np.ndarray:
    """World positions in GU to scene units (float32)."""
    return (np.asarray(p_gu, dtype=np.float64) * SCENE_PER_GU).astype(np.float32)


def with_altitude_cues(points: np.ndarray, color: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Segments and per-segment colours (N, 2, 3) of a path piece (scene units): the path in
    ``color``, its shadow on the floor, and a drop line from its last point to the floor."""
    path = segments(points)
    shadow = path.copy()
    shadow[..., 1] = 0.0
    end = path[-1, 1]
    drop = np.stack([end, end * np.array([1.0, 0.0, 1.0], dtype=np.float32)])[None]
    segs = np.concatenate([path, shadow, drop]).astype(np.float32)
    n = len(path)
    cols = np.concatenate([np.tile(np.array(color, np.uint8), (n, 1)), np.tile(np.array(SHADOW_COLOR, np.uint8), (n, 1)),
                           np.array([DROP_LINE_COLOR], np.uint8)])
    return segs, np.repeat(cols[:, None, :], 2, axis=1)


def segments(points: np.ndarray) -> np.ndarray:
    """Consecutive points (N, 3) as segments (N-1, 2, 3); one degenerate segment for N < 2."""
    p = np.asarray(points, dtype=np.float32)
    if p.shape[0] < 2:
        p = np.repeat(p[:1], 2, axis=0) if p.shape[0] else np.zeros((2, 3), np.float32)
    return np.stack([p[:-1], p[1:]], axis=1)


class ReplayScene:
    """Draws an EpochReplay on a viser scene; ``set_epoch`` then ``set_step`` as often as needed."""

    def __init__(self, scene: viser.SceneApi, scenario: Scenario, *, mav_scale: float = 8.0,
                 chunk_steps: int = 20, label: bool = False) -> None:
        self.scene = scene
        self.scenario = scenario
        self.mav_scale = mav_scale
        self.chunk_steps = chunk_steps
        self.label = label
        self.epoch: EpochReplay | None = None
        self.step = 0
        self._chunk = chunk_steps
        self._mavs: list = []
        self._chunks: list[list] = []
        self._tails: list = []
        self._target_chunks: list = []
        self._label = None
        self._target = None
        self._target_tail = None
        self._starts = None
        self.six_dof = None
        self._six_chunks: list[list] = []
        self._six_tails: list = []
        self._add_world()

    # --- the static world ---
    def _add_world(self) -> None:
        sc = self.scene
        sc.set_up_direction("+y")
        # No HDRI environment map: in a software-rendered browser (SwiftShader, as in CI) processing
        # it stalls the page for about 10 s. A hemisphere light keeps the meshes readable instead.
        sc.configure_environment_map(hdri=None)
        sc.add_light_hemisphere("/world/sky_light", sky_color=(255, 255, 255), ground_color=(120, 120, 130),
                                intensity=2.0)
        w = self.scenario.world
        sc.add_line_segments("/world/box", to_scene(box_edges(self.scenario)), BOX_COLOR, thickness=2.0,
                             thickness_units="screen")
        k = SCENE_PER_GU
        sc.add_grid("/world/grid", width=w.size_x_gu * k, height=w.size_z_gu * k, plane="xz",
                    position=(w.size_x_gu * k / 2, 0.0, w.size_z_gu * k / 2), cell_size=50.0 * k,
                    section_size=250.0 * k,
                    cell_color=(200, 200, 200), section_color=(150, 150, 150),
                    fade_distance=4.0 * w.diagonal_gu * k, shadow_opacity=0.0)
        sc.add_frame("/world/axes", axes_length=100.0 * k, axes_radius=3.0 * k)
        if w.city is not None and len(w.buildings()):  # one batched mesh for every building
            verts, faces = city_mesh(self.scenario)
            sc.add_mesh_simple("/world/city", to_scene(verts), faces.astype(np.uint32), color=CITY_COLOR,
                               flat_shading=True, opacity=0.85)

    # --- one epoch ---
    def set_epoch(self, epoch: EpochReplay, six_dof=None) -> None:
        """Replace the drawn epoch (target, aircraft, paths, start markers) and show step 0;
        ``six_dof`` (``viewer.six_dof.SixDofFlight``): the epoch flown in the 6-DoF model, whose path
        is drawn beside the kinematic one."""
        sc = self.scene
        if self.epoch is not None:
            for h in self._all_epoch_handles():
                h.remove()
        self.epoch = epoch
        r = self.scenario.target_radius_gu * SCENE_PER_GU
        p0 = to_scene(epoch.target_pos_world[0])
        self._target = sc.add_icosphere("/epoch/target", radius=r, color=TARGET_COLOR, subdivisions=3,
                                        position=tuple(p0), cast_shadow=False)
        starts = to_scene(epoch.pos_world[:, 0])
        self._starts = sc.add_point_cloud("/epoch/starts", starts, START_COLOR,
                                          point_size=12.0 * SCENE_PER_GU, point_shape="circle")
        verts, faces = aircraft_mesh()
        self._mavs, self._chunks, self._tails = [], [], []
        # at most about 100 path nodes per MAV, however long the epoch
        C = self._chunk = max(self.chunk_steps, epoch.length // 100)
        for m in range(epoch.n_mavs):
            color = MAV_COLORS[m % len(MAV_COLORS)]
            frame = sc.add_frame(f"/epoch/mav_{m}", show_axes=False, position=tuple(starts[m]),
                                 wxyz=tuple(epoch.quat_wxyz[m, 0]))
            sc.add_mesh_simple(f"/epoch/mav_{m}/body", verts, faces, color=color, flat_shading=True,
                               side="double", scale=self.mav_scale * SCENE_PER_GU, cast_shadow=False)
            self._mavs.append(frame)
            path = to_scene(epoch.pos_world[m])
            chunks = []
            for i in range(epoch.length // C):
                segs, cols = with_altitude_cues(path[i * C : (i + 1) * C + 1], color)
                chunks.append(sc.add_line_segments(
                    f"/epoch/path_{m}/c{i:05d}", segs, cols,
                    thickness=2.0, thickness_units="screen", visible=False))
            self._chunks.append(chunks)
            self._tails.append(None)
        self._target_chunks = []
        if epoch.target_moves():
            tp = to_scene(epoch.target_pos_world)
            for i in range(epoch.length // C):
                self._target_chunks.append(sc.add_line_segments(
                    f"/epoch/target_trail/c{i:05d}", segments(tp[i * C : (i + 1) * C + 1]),
                    TARGET_ALERT_COLOR, thickness=2.0, thickness_units="screen", visible=False))
        self._target_tail = None
        self.six_dof, self._six_chunks, self._six_tails = six_dof, [], []
        if six_dof is not None:
            for m in range(six_dof.pos_world.shape[0]):
                sp = to_scene(six_dof.pos_world[m])
                chunks = []
                for i in range((len(sp) - 1) // C):
                    segs, cols = with_altitude_cues(sp[i * C : (i + 1) * C + 1], SIX_DOF_COLOR)
                    chunks.append(sc.add_line_segments(
                        f"/epoch/six_dof_path_{m}/c{i:05d}", segs, cols, thickness=2.0, thickness_units="screen",
                        visible=False))
                self._six_chunks.append(chunks)
                self._six_tails.append(None)
        if self.label:
            self._label = sc.add_label("/epoch/label", "", position=tuple(p0 + np.array([0, 3 * r, 0])),
                                       font_screen_scale=1.2)
        self.step = -1
        self.set_step(0)

    def _all_epoch_handles(self) -> list:
        hs = [self._target, self._starts, *self._mavs, *self._target_chunks]
        for c in self._chunks:
            hs.extend(c)
        hs.extend(h for h in self._tails if h is not None)
        for c in self._six_chunks:
            hs.extend(c)
        hs.extend(h for h in self._six_tails if h is not None)
        if self._target_tail is not None:
            hs.append(self._target_tail)
        if self._label is not None:
            hs.append(self._label)
        return hs

    def set_step(self, t: int) -> None:
        """Pose everything at row ``t`` of the epoch (clipped to 0..length)."""
        ep = self.epoch
        if ep is None:
            return
        t = int(np.clip(t, 0, ep.length))
        prev, self.step = self.step, t
        C = self._chunk
        sc = self.scene
        for m in range(ep.n_mavs):
            self._mavs[m].position = tuple(to_scene(ep.pos_world[m, t]))
            self._mavs[m].wxyz = tuple(ep.quat_wxyz[m, t])
            self._show_chunks(self._chunks[m], prev, t)
            lo = (t // C) * C
            if self._tails[m] is not None:
                self._tails[m].remove()
            segs, cols = with_altitude_cues(to_scene(ep.pos_world[m, lo : t + 1]), MAV_COLORS[m % len(MAV_COLORS)])
            self._tails[m] = sc.add_line_segments(
                f"/epoch/path_{m}/tail", segs, cols, thickness=2.0, thickness_units="screen")
        tp = to_scene(ep.target_pos_world[t])
        self._target.position = tuple(tp)
        alert = bool(ep.target_state[t])
        self._target.color = TARGET_ALERT_COLOR if alert else TARGET_COLOR
        if self._target_chunks:
            self._show_chunks(self._target_chunks, prev, t)
            lo = (t // C) * C
            if self._target_tail is not None:
                self._target_tail.remove()
            self._target_tail = sc.add_line_segments(
                "/epoch/target_trail/tail", segments(to_scene(ep.target_pos_world[lo : t + 1])), TARGET_ALERT_COLOR,
                thickness=2.0, thickness_units="screen")
        if self.six_dof is not None:
            self._show_six_dof(prev, t)
        if self._label is not None:
            self._label.text = self.status_line(t)

    def six_dof_rows(self, t: int) -> int:
        """Rows of the 6-DoF paths drawn at step ``t``: those flown by then, and at the kinematic
        epoch's last step all of them (a 6-DoF flight may outlast the kinematic one)."""
        n = self.six_dof.pos_world.shape[1]
        return n if t >= self.epoch.length else min(n, t + 1)

    def _show_six_dof(self, prev: int, t: int) -> None:
        """The 6-DoF paths' chunks by ``_show_chunks`` (only those whose visibility changes), at the
        last row drawn; the tail from the last whole chunk to it, drawn again."""
        C = self._chunk
        rows = self.six_dof_rows(t)
        last_prev = -1 if prev < 0 else self.six_dof_rows(prev) - 1
        for m, chunks in enumerate(self._six_chunks):
            self._show_chunks(chunks, last_prev, rows - 1)
            if self._six_tails[m] is not None:
                self._six_tails[m].remove()
            lo = min(len(chunks) * C, ((rows - 1) // C) * C)
            segs, cols = with_altitude_cues(to_scene(self.six_dof.pos_world[m, lo:rows]), SIX_DOF_COLOR)
            self._six_tails[m] = self.scene.add_line_segments(f"/epoch/six_dof_path_{m}/tail", segs, cols,
                                                              thickness=2.0, thickness_units="screen")

    def _show_chunks(self, chunks: list, prev: int, t: int) -> None:
        """Chunk i is visible iff the aircraft has passed its end, (i + 1) * C <= t."""
        C = self._chunk
        n_prev = 0 if prev < 0 else min(len(chunks), prev // C)
        n_now = min(len(chunks), t // C)
        if prev < 0:
            for i, h in enumerate(chunks):
                h.visible = i < n_now
            return
        for i in range(min(n_prev, n_now), max(n_prev, n_now)):
            chunks[i].visible = i < n_now

    def status_line(self, t: int) -> str:
        """A short text for the step: step, distances, how the MAVs are doing."""
        ep = self.epoch
        parts = [f"epoch {ep.index + 1}  step {t}/{ep.length}"]
        for m in range(ep.n_mavs):
            parts.append(f"MAV {m + 1}: {ep.dist_gu[m, t]:.0f} GU, {ep.status(m, t)}")
        if t == ep.length:
            parts.append(f"epoch: {ep.outcome_name}")
        if self.six_dof is not None and (t == ep.length or t >= self.six_dof.length):
            parts.append(self.six_dof.summary)
        return "\n".join(parts)
