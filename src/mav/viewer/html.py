"""`mav view FILE --html out.html`: one self-contained HTML replay that plays without a server.

The scene is built on a private viser server (127.0.0.1, a free port, nobody connects), its
scene serializer records the epochs one after the other (``ReplayScene.set_step`` per frame, then
``insert_sleep``), and ``as_html()`` embeds the recording in viser's client page.

GUI elements are not serialized, so the page gets a small overlay of its own (``HUD_SCRIPT``): a
screen-space heads-up display (epoch, step, each MAV's distance and status, how the epoch ended)
and one button per epoch that jumps the player to it (paused there, as any seek in viser's player). It reads the player's clock and maps it to
(epoch, step) with a table of frame times embedded as JSON (numbers and mav's own words only, no
user string); the player's seconds field is replaced by the step. Nothing is drawn over the target.

The camera is the live viewer's overview (``camera.overview_camera``), framed for a window without
the panel: the page opens on the first epoch's, and the recording moves the camera to each epoch's
overview where that epoch starts (a seek or a loop replays those moves, as every recorded message).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import socket
from pathlib import Path

import numpy as np
import viser
from viser import _messages

from mav.shared.files import atomic_write_text
from mav.viewer.app import legend_text
from mav.viewer.camera import HTML_WINDOW, overview_camera
from mav.viewer.replay import ENDING_WORDS, Replay, steps_text
from mav.viewer.scene import DEFAULT_SCALE, DEFAULT_SPEED, ReplayScene

FPS = 30.0
MAX_FRAMES_PER_EPOCH = 900
"""At most 30 s per epoch at 30 frames/s: longer epochs skip more steps per frame."""
PAUSE_S = 1.5
"""Time the last step of an epoch stays on screen before the next epoch."""

HUD_STYLE = """
#mav-hud{position:fixed;left:12px;top:12px;z-index:1000;max-width:24em;padding:8px 10px;
 background:rgba(255,255,255,.92);border:1px solid #bbb;border-radius:6px;
 font:13px/1.35 ui-monospace,SFMono-Regular,Menlo,monospace;color:#222;pointer-events:auto}
#mav-hud .mav-title{font-weight:600;margin-bottom:4px}
#mav-hud button{font:12px ui-monospace,monospace;margin:2px 3px 2px 0;padding:1px 6px;cursor:pointer;
 border:1px solid #999;border-radius:4px;background:#f4f4f4}
#mav-hud button.mav-on{background:#2a6ee6;color:#fff;border-color:#2a6ee6}
#mav-hud .mav-legend{margin-top:6px;font-size:11px;color:#444}
"""

HUD_SCRIPT = r"""
(function () {
  const D = JSON.parse(document.getElementById("mav-hud-data").textContent);
  const hud = document.createElement("div");
  hud.id = "mav-hud";
  const title = document.createElement("div"); title.className = "mav-title";
  const buttons = document.createElement("div");
  const body = document.createElement("div"); body.style.whiteSpace = "pre";
  const legend = document.createElement("details"); legend.className = "mav-legend";
  const summary = document.createElement("summary"); summary.textContent = "legend";
  const legendText = document.createElement("div"); legendText.style.whiteSpace = "pre-line";
  legendText.textContent = D.legend;
  legend.append(summary, legendText);
  hud.append(title, buttons, body, legend);
  const btns = D.epochs.map((ep, i) => {
    const b = document.createElement("button");
    b.textContent = "epoch " + (i + 1); b.title = ep.label;
    b.addEventListener("click", () => seek(ep.start + 1e-3));
    buttons.appendChild(b); return b;
  });
  function ready() { document.body.appendChild(hud); }
  if (document.body) ready(); else document.addEventListener("DOMContentLoaded", ready);
  function clockInput() {
    for (const el of document.querySelectorAll(".mantine-NumberInput-root input, input")) {
      if (el.closest("#mav-hud")) continue;
      if (Number.isFinite(parseFloat(el.value))) return el;
    }
    return null;
  }
  function seek(t) {
    const el = clockInput(); if (!el) return;
    const setter = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set;
    setter.call(el, t.toFixed(2));
    el.dispatchEvent(new Event("input", { bubbles: true }));
  }
  function frameAt(t) {  // last frame starting at or before t
    const ts = D.frames.t; let lo = 0, hi = ts.length - 1;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (ts[mid] <= t) lo = mid; else hi = mid - 1; }
    return lo;
  }
  let hidden = false, last = -1;
  function update() {
    const el = clockInput();
    if (!el) return;
    if (!hidden) {  // the player counts seconds; the HUD counts steps
      const root = el.closest(".mantine-NumberInput-root");
      if (root) { root.style.visibility = "hidden"; root.style.width = "0"; hidden = true; }
    }
    const t = parseFloat(el.value);
    if (!Number.isFinite(t)) return;
    const i = frameAt(t);
    if (i === last) return;
    last = i;
    const e = D.frames.epoch[i], step = D.frames.step[i], ep = D.epochs[e];
    title.textContent = "epoch " + (e + 1) + " of " + D.epochs.length + "   step " + step + " / " + ep.length;
    btns.forEach((b, k) => b.classList.toggle("mav-on", k === e));
    const lines = [];
    for (let m = 0; m < ep.n_mavs; m++) {
      const flying = step < ep.ended_at[m] || ep.ending[m] === "flying";
      lines.push("MAV " + (m + 1) + ": " + D.frames.dist[i][m] + " GU, " + (flying ? "flying" : ep.ending[m]));
    }
    if (step === ep.length) lines.push("epoch ended: " + ep.outcome);
    body.textContent = lines.join("\n");
  }
  setInterval(update, 100);
  window.mavHud = { data: D, seek: seek };  // for tests and the curious: mavHud.seek(seconds)
})();
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _plain_legend(scenario, six_dof: bool = False) -> str:
    """The legend as plain text (the HUD sets it with textContent)."""
    import re

    text = re.sub(r"<[^>]+>", "", legend_text(scenario, six_dof)).replace("**Legend**", "").replace("  \n", "\n")
    return text.strip()


def record_camera(rec, position: np.ndarray, look_at: np.ndarray) -> None:
    """Move the player's camera at the recording's current time.

    viser 1.1.1 (pinned) has no public call for it: a client's camera is not recorded, and the
    initial camera moves nobody once the page is open; the serializer records the same messages a
    server sends a client's camera (``CameraHandle.position``, ``.look_at``), which the player applies.
    """
    rec._insert_message(_messages.SetCameraLookAtMessage(tuple(float(v) for v in look_at)))
    rec._insert_message(_messages.SetCameraPositionMessage(tuple(float(v) for v in position)))


def replay_html(replay: Replay, *, speed: float = DEFAULT_SPEED, mav_scale: float = DEFAULT_SCALE) -> str:
    """The HTML text of a replay of every epoch of ``replay``, at ``speed`` steps per second."""
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner even when not verbose
        server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        exp = replay.experiment
        cameras = [overview_camera(exp.scenario, [ep], window=HTML_WINDOW, mav_scale=mav_scale)
                   for ep in replay.epochs]
        pos, look = cameras[0]
        server.initial_camera.position, server.initial_camera.look_at = tuple(pos), tuple(look)
        scene = ReplayScene(server.scene, exp.scenario, mav_scale=mav_scale)
        six = replay.six_dof or (None,) * len(replay.epochs)
        scene.set_epoch(replay.epochs[0], six[0])
        rec = server.get_scene_serializer()
        hud = {"frames": {"t": [], "epoch": [], "step": [], "dist": []}, "epochs": [],
               "legend": _plain_legend(exp.scenario, bool(replay.six_dof))}
        clock = 0.0
        for i, ep in enumerate(replay.epochs):
            if i > 0:
                scene.set_epoch(ep, six[i])
            record_camera(rec, *cameras[i])
            stride = max(1, math.ceil(speed / FPS), math.ceil(ep.length / MAX_FRAMES_PER_EPOCH))
            dt = stride / speed if speed > 0 else 1.0 / FPS
            steps = list(range(0, ep.length, stride)) + [ep.length]
            hud["epochs"].append(epoch_info(ep, start=clock))
            for t in steps:
                scene.set_step(t)
                f = hud["frames"]
                f["t"].append(round(clock, 4))
                f["epoch"].append(i)
                f["step"].append(t)
                f["dist"].append([int(d) for d in np.nan_to_num(np.round(ep.dist_gu[:, t]), nan=-1)])
                rec.insert_sleep(dt)
                clock += dt
            rec.insert_sleep(PAUSE_S)
            clock += PAUSE_S
        return add_hud(rec.as_html(), hud)
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def epoch_info(ep, *, start: float) -> dict:
    """What the HUD needs of one epoch (numbers and mav's words only)."""
    return {"start": round(start, 4), "length": ep.length, "n_mavs": ep.n_mavs,
            "ended_at": [int(s) for s in ep.ended_at],
            "ending": [ENDING_WORDS[ep.ending_name(m)] for m in range(ep.n_mavs)],
            "outcome": ep.outcome_words,
            "label": f"{ep.outcome_words} after {steps_text(ep.length)}"}


def add_hud(page: str, hud: dict) -> str:
    """``page`` with the HUD's data, style and script added at the end of its body."""
    data = json.dumps(hud, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")
    block = (f'<style>{HUD_STYLE}</style>\n<script type="application/json" id="mav-hud-data">{data}</script>\n'
             f"<script>{HUD_SCRIPT}</script>\n")
    head, sep, tail = page.rpartition("</body>")
    return head + block + sep + tail if sep else page + block


def write_html(replay: Replay, path: Path | str, **kwargs) -> Path:
    """Write ``replay_html`` to ``path`` atomically; returns the path."""
    return atomic_write_text(path, replay_html(replay, **kwargs))

