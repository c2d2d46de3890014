"""`mav view FILE --html out.html`: one self-contained HTML replay that plays without a server.

The scene is built on a private viser server (127.0.0.1, a free port, nobody connects), its
scene serializer records the epochs one after the other (``ReplayScene.set_step`` per frame, then
``insert_sleep``), and ``as_html()`` embeds the recording in viser's client page. GUI elements are
not serialized, so a 3D label above the target carries the step, distances and endings.
"""

from __future__ import annotations

import contextlib
import io
import math
import socket
from pathlib import Path

import viser

from mav.viewer.app import overview_camera
from mav.viewer.files import write_text_atomic
from mav.viewer.replay import Replay
from mav.viewer.scene import ReplayScene

FPS = 30.0
MAX_FRAMES_PER_EPOCH = 900
"""At most 30 s per epoch at 30 frames/s: longer epochs skip more steps per frame."""
PAUSE_S = 1.5
"""Time the last step of an epoch stays on screen before the next epoch."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def replay_html(replay: Replay, *, speed: float = 200.0, mav_scale: float = 12.0) -> str:
    """The HTML text of a replay of every epoch of ``replay``, at ``speed`` steps per second."""
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner even when not verbose
        server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        exp = replay.experiment
        pos, look = overview_camera(exp.scenario, replay.epochs)
        server.initial_camera.position, server.initial_camera.look_at = tuple(pos), tuple(look)
        scene = ReplayScene(server.scene, exp.scenario, mav_scale=mav_scale, label=True)
        scene.set_epoch(replay.epochs[0])
        rec = server.get_scene_serializer()
        for i, ep in enumerate(replay.epochs):
            if i > 0:
                scene.set_epoch(ep)
            stride = max(1, math.ceil(speed / FPS), math.ceil(ep.length / MAX_FRAMES_PER_EPOCH))
            dt = stride / speed if speed > 0 else 1.0 / FPS
            steps = list(range(0, ep.length, stride)) + [ep.length]
            for t in steps:
                scene.set_step(t)
                rec.insert_sleep(dt)
            rec.insert_sleep(PAUSE_S)
        return rec.as_html()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def write_html(replay: Replay, path: Path | str, **kwargs) -> Path:
    """Write ``replay_html`` to ``path`` atomically; returns the path."""
    return write_text_atomic(path, replay_html(replay, **kwargs))
