"""The overview camera, shared by the live viewer (``app.py``) and the HTML export (``html.py``).

``overview_camera`` places a camera above a corner of the world, looking down at the flights of the
given epochs, and fits it so that every point the scene draws for them is in view: each MAV's path
(with the aircraft drawn around any of its points, at the drawing scale), its shadow on the floor,
the start markers and the target sphere. The fit is exact for a perspective camera of viser's
vertical field of view and a window of the given size, minus what covers the window: the control
panel on the right in the live viewer, the player's bar at the bottom of the HTML page.

Fit: in the camera's frame (x right, y up, z forward) the four side planes of the view frustum must
have every point's sphere on their inner side; for a fixed direction of view this is one linear
condition on the camera's position per plane, solved in closed form (``_fit``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mav.viewer.replay import EpochReplay
from mav.viewer.scene import DEFAULT_SCALE, SCENE_PER_GU, aircraft_mesh

CAMERA_FOV_RAD = 75.0 * np.pi / 180.0
"""viser's default vertical field of view."""
VIEW_DIRECTION = np.array([-0.55, 0.6, -0.58]) / np.linalg.norm([-0.55, 0.6, -0.58])
"""From what the overview looks at towards its camera: above the corner at the origin."""
PANEL_PX = 24 * 16 + 16
"""Width the live viewer's control panel covers on the right: viser's "large" control width
(24 em of 16 px, client ``controlWidth.ts``) and its margin."""
PLAYER_BAR_PX = 56
"""Height the HTML player's bar covers at the bottom of the page."""
MARGIN = 0.06
"""Share of the free part of the window left empty on each side."""


@dataclass(frozen=True)
class Window:
    """A browser window an overview is framed for, in CSS pixels, and what covers its edges."""

    width_px: float = 1440.0
    height_px: float = 900.0
    right_px: float = PANEL_PX
    """Covered on the right (the live viewer's control panel)."""
    bottom_px: float = 0.0
    """Covered at the bottom (the HTML player's bar)."""

    @property
    def aspect(self) -> float:
        return self.width_px / self.height_px

    def free_ndc(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) of the uncovered part in normalised device coordinates (-1..1),
        shrunk by ``MARGIN``; at least a fifth of each axis stays free in a tiny window."""
        right = 1.0 - 2.0 * min(self.right_px / self.width_px, 0.8)
        bottom = -1.0 + 2.0 * min(self.bottom_px / self.height_px, 0.8)
        mx, my = MARGIN * (right + 1.0), MARGIN * (1.0 - bottom)
        return -1.0 + mx, right - mx, bottom + my, 1.0 - my


LIVE_WINDOW = Window()
"""The live viewer before a browser reports its size: a 1440 x 900 window with the panel."""
HTML_WINDOW = Window(right_px=0.0, bottom_px=PLAYER_BAR_PX)
"""The HTML export: no panel, the player's bar at the bottom (its window's size is unknown)."""


def aircraft_radius_gu(mav_scale: float) -> float:
    """Radius of the sphere around the drawn aircraft (nose to wing tip) at ``mav_scale``."""
    verts, _ = aircraft_mesh()
    return float(np.linalg.norm(verts, axis=1).max()) * mav_scale


def framed_points(scenario, epochs: list[EpochReplay] | None = None, *,
                  mav_scale: float = DEFAULT_SCALE) -> tuple[np.ndarray, np.ndarray]:
    """What an overview must show, in GU: points (N, 3) and the radius (N,) of the sphere drawn around
    each: every MAV's path (the aircraft at any of its points), the path's shadow on the floor, the
    target at every step. Without epochs: the corners of the world box."""
    w = scenario.world
    if not epochs:
        corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.float64)
        return corners * [w.size_x_gu, w.size_y_gu, w.size_z_gu], np.zeros(8)
    paths = np.concatenate([ep.pos_world.reshape(-1, 3) for ep in epochs])
    paths = paths[np.all(np.isfinite(paths), axis=1)]
    shadows = paths * [1.0, 0.0, 1.0]
    targets = np.concatenate([ep.target_pos_world for ep in epochs])
    targets = targets[np.all(np.isfinite(targets), axis=1)]
    if not len(paths) and not len(targets):
        return framed_points(scenario, mav_scale=mav_scale)
    pts = np.concatenate([paths, shadows, targets])
    radii = np.concatenate([np.full(len(paths), aircraft_radius_gu(mav_scale)), np.zeros(len(shadows)),
                            np.full(len(targets), scenario.target_radius_gu)])
    return pts, radii


def camera_basis(direction: np.ndarray) -> np.ndarray:
    """Rows right, up, forward of a camera looking along ``-direction`` with the world's +Y up
    (how viser orients a camera from its position, look-at point and up direction)."""
    f = -np.asarray(direction, dtype=np.float64)
    f /= np.linalg.norm(f)
    r = np.cross(f, [0.0, 1.0, 0.0])
    r /= np.linalg.norm(r)
    return np.stack([r, np.cross(r, f), f])


def _fit(p: np.ndarray, rho: np.ndarray, lo: float, hi: float) -> tuple[float, float]:
    """Along one axis of the camera frame, the bounds (a, b) on the camera's coordinate c and depth cz
    that keep every point (coordinate ``p[:, 0]``, depth ``p[:, 1]``, sphere radius ``rho``) between
    the side planes of slopes ``lo`` < ``hi`` through the camera: c - hi cz >= a and c - lo cz <= b."""
    x, z = p[:, 0], p[:, 1]
    # a sphere inside the upper plane: x - hi z + rho sqrt(1 + hi^2) <= c - hi cz; the lower alike
    a = np.max(x - hi * z + rho * np.hypot(1.0, hi))
    b = np.min(x - lo * z - rho * np.hypot(1.0, lo))
    return a, b


def overview_camera(scenario, epochs: list[EpochReplay] | None = None, *, window: Window = LIVE_WINDOW,
                    mav_scale: float = DEFAULT_SCALE, fov_rad: float = CAMERA_FOV_RAD,
                    direction: np.ndarray = VIEW_DIRECTION) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) in scene units of the camera that frames ``epochs`` (the whole box without
    epochs) in the free part of ``window``, looking along ``-direction``."""
    pts, rho = framed_points(scenario, epochs, mav_scale=mav_scale)
    B = camera_basis(direction)
    q = pts @ B.T  # camera-frame coordinates (about the world origin)
    ty = np.tan(fov_rad / 2.0)
    tx = ty * window.aspect
    left, right, bottom, top = window.free_ndc()
    ax, bx = _fit(q[:, [0, 2]], rho, left * tx, right * tx)
    ay, by = _fit(q[:, [1, 2]], rho, bottom * ty, top * ty)
    # the farthest forward camera both axes allow (equality in a and b), then each axis centred
    cz = min((bx - ax) / (right * tx - left * tx), (by - ay) / (top * ty - bottom * ty))
    cx = 0.5 * ((ax + right * tx * cz) + (bx + left * tx * cz))
    cy = 0.5 * ((ay + top * ty * cz) + (by + bottom * ty * cz))
    cam = np.array([cx, cy, cz])
    depth = float(np.mean(q[:, 2]) - cz)  # look at the subject's mean depth, on the optical axis
    pos = cam @ B
    look = pos + depth * B[2]
    return pos * SCENE_PER_GU, look * SCENE_PER_GU


def project(points_gu: np.ndarray, position: np.ndarray, look_at: np.ndarray, *, aspect: float,
            fov_rad: float = CAMERA_FOV_RAD) -> np.ndarray:
    """Normalised device coordinates (N, 2) of world points (GU) seen by a viser camera at
    ``position`` looking at ``look_at`` (scene units), world +Y up; for tests and checks."""
    B = camera_basis(np.asarray(position) - np.asarray(look_at))
    v = (np.asarray(points_gu, dtype=np.float64) * SCENE_PER_GU - position) @ B.T
    ty = np.tan(fov_rad / 2.0)
    return np.stack([v[:, 0] / v[:, 2] / (ty * aspect), v[:, 1] / v[:, 2] / ty], axis=1)
