"""`mav view --html` without a browser: the page's camera is the live viewer's overview, per epoch."""

from __future__ import annotations

import base64
import re

import numpy as np
import pytest

from mav.shared.individual import load_individual
from mav.viewer.camera import HTML_WINDOW, overview_camera
from mav.viewer.html import replay_html
from mav.viewer.replay import Replay, choose_starts


def embedded_recording(page: str) -> dict:
    """The serialized scene viser's ``as_html`` embeds: durationSeconds, messages [(time, message)]."""
    import msgspec
    import zstandard

    data = base64.b64decode(re.search(r'__VISER_EMBED_DATA__="([^"]+)"', page).group(1))
    size = int.from_bytes(data[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=size)
    n = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8 : 8 + n])


def test_the_page_frames_each_epoch_with_the_live_viewer_s_overview(static_file):
    """D11: the page opened on a camera framing every epoch at once, nearly the whole box; now it
    opens on the first epoch's overview (camera.overview_camera, shared with the live viewer, for a
    window without its panel) and the recording moves the camera to each epoch's as that epoch starts."""
    import json

    ind = load_individual(static_file)
    replay = Replay.build(ind, choose_starts(ind.experiment, epochs=3))
    page = replay_html(replay, speed=400.0)
    doc = embedded_recording(page)
    hud = json.loads(re.search(r'<script type="application/json" id="mav-hud-data">(.*?)</script>', page).group(1))
    sc = replay.experiment.scenario
    msgs = doc["messages"]
    for kind, key in (("SetCameraPositionMessage", "position"), ("SetCameraLookAtMessage", "look_at")):
        initial = [m for _, m in msgs if m["type"] == kind and m["initial"]]
        moves = [(t, m) for t, m in msgs if m["type"] == kind and not m["initial"]]
        first = overview_camera(sc, replay.epochs[:1], window=HTML_WINDOW)[0 if key == "position" else 1]
        assert len(initial) == 1 and initial[0][key] == pytest.approx(tuple(first))
        assert [t for t, _ in moves] == pytest.approx([e["start"] for e in hud["epochs"]], abs=1e-6)
        for (_, m), ep in zip(moves, replay.epochs, strict=True):
            cam = overview_camera(sc, [ep], window=HTML_WINDOW)
            assert m[key] == pytest.approx(tuple(cam[0 if key == "position" else 1]))
    # each epoch's camera is nearer than one framing all three would be
    all_three = overview_camera(sc, replay.epochs, window=HTML_WINDOW)
    one = overview_camera(sc, replay.epochs[:1], window=HTML_WINDOW)
    assert np.linalg.norm(one[0] - one[1]) < np.linalg.norm(all_three[0] - all_three[1])


def test_the_hud_counts_steps_as_the_live_viewer(static_file):
    """The HUD's MAV is flying up to the step before its ending step, ``ended_at``."""
    import json

    ind = load_individual(static_file)
    replay = Replay.build(ind, choose_starts(ind.experiment, epochs=1))
    page = replay_html(replay, speed=800.0)
    hud = json.loads(re.search(r'<script type="application/json" id="mav-hud-data">(.*?)</script>', page).group(1))
    ep = replay.epochs[0]
    assert hud["epochs"][0]["ended_at"] == [ep.length] and hud["epochs"][0]["label"] == f"success after {ep.length} steps"
    assert "step < ep.ended_at[m]" in page
