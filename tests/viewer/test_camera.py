"""The overview camera (camera.py), by geometry: every point an epoch draws lies inside the view
frustum's free part (left of the live viewer's panel, above the HTML player's bar) in any window, and
the flight fills that part on one axis at least (D9: the city's target was cut off at the top, and in
a tall window off the left; D11: the HTML export framed the whole box)."""

from __future__ import annotations

import numpy as np
import pytest

from mav.shared.individual import load_individual
from mav.viewer.camera import (
    HTML_WINDOW,
    LIVE_WINDOW,
    PANEL_PX,
    Window,
    camera_basis,
    framed_points,
    overview_camera,
    project,
)
from mav.viewer.replay import Replay, choose_starts
from tests.viewer.conftest import SAVED

WINDOWS = [LIVE_WINDOW, Window(1440, 1600), Window(800, 600), Window(1920, 1080), Window(1024, 1366),
           Window(2560, 1080), HTML_WINDOW, Window(900, 1600, right_px=0.0, bottom_px=56)]


@pytest.fixture(scope="module")
def replays() -> dict[str, Replay]:
    out = {}
    for name in ("city_arch5", "static_arch5", "team_arch1", "city_quarter_arch10"):
        ind = load_individual(SAVED / f"{name}.json")
        out[name] = Replay.build(ind, choose_starts(ind.experiment, epochs=2))
    return out


def _sphere_ndc(scenario, epochs, pos, look, window, mav_scale):
    """NDC extremes (N, 2, 2) of every framed sphere, [point, (min, max), (x, y)]: the tangents from
    the camera to each sphere in the camera's xz and yz planes (the frustum's side planes hold the
    camera's y and x axis)."""
    from mav.viewer.scene import SCENE_PER_GU

    pts, rho = framed_points(scenario, epochs, mav_scale=mav_scale)
    B = camera_basis(np.asarray(pos) - np.asarray(look))
    q = (pts - np.asarray(pos) / SCENE_PER_GU) @ B.T
    ty = np.tan(np.deg2rad(75.0) / 2)
    out = np.empty((len(pts), 2, 2))
    for axis, scale in ((0, ty * window.aspect), (1, ty)):
        d = np.hypot(q[:, axis], q[:, 2])
        assert (d > rho).all()  # the camera is outside every sphere
        angle, half = np.arctan2(q[:, axis], q[:, 2]), np.arcsin(rho / d)
        assert (np.abs(angle) + half < np.pi / 2).all()  # in front
        out[:, 0, axis] = np.tan(angle - half) / scale
        out[:, 1, axis] = np.tan(angle + half) / scale
    return out


@pytest.mark.parametrize("name", ["city_arch5", "static_arch5", "team_arch1", "city_quarter_arch10"])
def test_overview_shows_start_path_and_target_in_the_free_part_of_any_window(replays, name):
    replay = replays[name]
    sc = replay.experiment.scenario
    for ep in replay.epochs:
        for window in WINDOWS:
            pos, look = overview_camera(sc, [ep], window=window)
            ext = _sphere_ndc(sc, [ep], pos, look, window, 20.0)
            left, right, bottom, top = window.free_ndc()
            lo, hi = ext[:, 0].min(axis=0), ext[:, 1].max(axis=0)
            eps = 1e-6
            assert lo[0] >= left - eps and hi[0] <= right + eps, (name, window, lo, hi)
            assert lo[1] >= bottom - eps and hi[1] <= top + eps, (name, window, lo, hi)
            # tight: on one axis the drawn spheres span the whole free interval
            span = (hi - lo) / np.array([right - left, top - bottom])
            assert span.max() > 0.999, (name, window, span)
            # the target's centre and the start, named: in view
            for p in (ep.target_pos_world[-1], ep.pos_world[0, 0]):
                x, y = project(p[None], pos, look, aspect=window.aspect)[0]
                assert left <= x <= right and bottom <= y <= top


def test_the_live_window_keeps_the_flight_clear_of_the_control_panel(replays):
    """In a 1440-pixel window the panel covers 400 pixels on the right: nothing is framed under it."""
    ep = replays["city_arch5"].epochs[0]
    sc = replays["city_arch5"].experiment.scenario
    pos, look = overview_camera(sc, [ep], window=Window(1440, 900))
    ext = _sphere_ndc(sc, [ep], pos, look, Window(1440, 900), 20.0)
    px = (ext[:, 1, 0] + 1) / 2 * 1440
    assert px.max() <= 1440 - PANEL_PX


def test_a_larger_aircraft_is_framed_with_room_for_its_wings(replays):
    ep = replays["static_arch5"].epochs[0]
    sc = replays["static_arch5"].experiment.scenario
    small = overview_camera(sc, [ep], mav_scale=1.0)
    large = overview_camera(sc, [ep], mav_scale=30.0)
    assert np.linalg.norm(large[0] - large[1]) > np.linalg.norm(small[0] - small[1])
    ext = _sphere_ndc(sc, [ep], *large, LIVE_WINDOW, 30.0)
    left, right, bottom, top = LIVE_WINDOW.free_ndc()
    assert ext[:, 1, 0].max() <= right + 1e-6 and ext[:, 1, 1].max() <= top + 1e-6
    assert ext[:, 0, 0].min() >= left - 1e-6 and ext[:, 0, 1].min() >= bottom - 1e-6


def test_the_flight_is_framed_much_closer_than_the_whole_box(replays):
    """What the HTML export used to show (every epoch at once, nearly the whole box) against one
    epoch's overview: the flight's projected extent grows several times."""
    replay = replays["static_arch5"]
    sc = replay.experiment.scenario
    ep = replay.epochs[0]
    box = overview_camera(sc, window=HTML_WINDOW)
    one = overview_camera(sc, [ep], window=HTML_WINDOW)
    pts = ep.pos_world[0]

    def extent(cam):
        ndc = project(pts, *cam, aspect=HTML_WINDOW.aspect)
        return np.ptp(ndc[:, 0]) * np.ptp(ndc[:, 1])

    assert extent(one) > 4 * extent(box)


def test_the_projection_matches_viser_s_camera_convention():
    """A point straight ahead projects to the centre, one to the camera's right to positive x, one
    above to positive y; looking along +Z with +Y up, the camera's right is world -X (right-handed)."""
    pos, look = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    ahead, right, up = project(np.array([[0.0, 0.0, 500.0], [-100.0, 0.0, 500.0], [0.0, 100.0, 500.0]]),
                               pos, look, aspect=1.0)
    np.testing.assert_allclose(ahead, [0.0, 0.0], atol=1e-12)
    assert right[0] > 0 and abs(right[1]) < 1e-12
    assert up[1] > 0 and abs(up[0]) < 1e-12
