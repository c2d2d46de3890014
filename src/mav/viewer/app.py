"""`mav view FILE`: the live browser viewer (viser), built on ``Replay`` and ``ReplayScene``.

Controls: which individual (for a run directory: the champion and the best of every saved
generation), which epoch (it opens on the first successful one), play/pause, speed, a step slider,
the camera (free, overview, or following a MAV), the aircraft's drawing scale. A panel shows the
step, each MAV's distance, energy, status and its network's inputs and outputs (each with a hint of
what it means), and how the epoch ended; two uPlot charts show distance and outputs over the epoch.
Steps are numbered as in ``replay`` (docs/model.md §10.4): step t is the state after t steps.

Threading: viser runs GUI callbacks on its thread pool while ``ViewerApp.run`` plays on the
calling thread; every change of what is shown goes through ``_lock``.
"""

from __future__ import annotations

import contextlib
import errno
import html
import io
import ipaddress
import logging
import re
import signal
import socket
import sys
import threading
import time
import webbrowser
from collections.abc import Callable

import numpy as np
import viser
import viser.uplot as uplot

from mav.shared import kernel as K
from mav.shared.errors import MavError
from mav.viewer.camera import LIVE_WINDOW, PANEL_PX, Window, overview_camera
from mav.viewer.replay import (
    Replay,
    Source,
    choose_starts,
    input_meanings,
    open_source,
    output_meanings,
    steps_text,
)
from mav.viewer.scene import (
    AIRCRAFT_LENGTH_GU,
    BOX_COLOR,
    DEFAULT_SCALE,
    DEFAULT_SPEED,
    MAV_COLORS,
    SCENE_PER_GU,
    SHADOW_COLOR,
    SIX_DOF_COLOR,
    START_COLOR,
    TARGET_ALERT_COLOR,
    TARGET_COLOR,
    ReplayScene,
    series_color,
    to_scene,
)

FPS = 30.0
"""Playback updates per second."""
SPEEDS = (10, 25, 50, 100, 200, 400, 800, 1600)
"""Offered playback speeds, steps per second."""
PLOT_EVERY_S = 0.2
"""While playing, the charts' current-step marker moves at most this often (each move resends the data)."""
MIN_PANEL_SHARE = 0.25
"""The panel's share of the width assumed at least: a browser reports its canvas in device pixels,
which a high-density screen doubles against the panel's CSS pixels."""
_FREE, _OVERVIEW = "free", "overview"
_CELL = "padding:1px 6px;white-space:nowrap"
_NUM = _CELL + ";text-align:right;font-variant-numeric:tabular-nums"
_MD_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+\-.!|~>])")


def md_text(text: str) -> str:
    """``text`` safe to put in viser Markdown: HTML-escaped (viser renders raw HTML unsanitised)
    and with Markdown's punctuation backslash-escaped, so a file name shows as itself."""
    return _MD_SPECIAL.sub(r"\\\1", html.escape(str(text), quote=True))


def _rgb_css(rgb: tuple[int, int, int]) -> str:
    return f"rgb({rgb[0]}, {rgb[1]}, {rgb[2]})"


def _rgba_css(rgb: tuple[int, int, int], alpha: float) -> str:
    return f"rgba({rgb[0]}, {rgb[1]}, {rgb[2]}, {alpha:g})"


def client_window(client: viser.ClientHandle) -> Window:
    """The window a connected browser reports (its canvas), with the control panel on the right."""
    w, h = float(client.camera.image_width), float(client.camera.image_height)
    if w <= 0 or h <= 0:
        return LIVE_WINDOW
    return Window(width_px=w, height_px=h, right_px=max(PANEL_PX, MIN_PANEL_SHARE * w))


def _hint(text: str, hint: str) -> str:
    """HTML: ``text`` with ``hint`` as its tooltip, dotted-underlined so it invites a hover."""
    return (f'<span title="{html.escape(hint, quote=True)}" style="text-decoration:underline dotted;'
            f'cursor:help">{html.escape(text)}</span>')


def meanings_html(replay: Replay) -> str:
    """HTML: what each input and output of the network means (docs/model.md §3, §4, §11.3)."""
    exp = replay.experiment
    items = [("in", n, t) for n, t in zip(replay.input_names, input_meanings(exp), strict=True)]
    items += [("out", n, t) for n, t in zip(replay.output_names, output_meanings(exp), strict=True)]
    enc = exp.architecture.input
    lines = [f"<b>{kind}: {html.escape(n)}</b>: {html.escape(t)}" for kind, n, t in items]
    return (f'<div style="font-size:0.85em;line-height:1.35">Inputs as this {enc}-input network reads '
            "them, outputs as it acts; a dash in the panel: the MAV no longer flies.<br>"
            + "<br>".join(lines) + "</div>")


def legend_text(scenario, six_dof: bool = False) -> str:
    """Markdown: what the colours and markers of the scene mean (``six_dof``: the 6-DoF path too)."""
    def sw(rgb, mark="■"):
        return f'<span style="color:{_rgb_css(rgb)}">{mark}</span>'

    alert = scenario.spec.target_alert
    lines = [f"{sw(MAV_COLORS[0], '✈')} aircraft (drawn larger than life) and its path so far"
             + (", one colour per MAV" if scenario.team_size > 1 else ""),
             f"{sw(START_COLOR, '●')} start", f"{sw(TARGET_COLOR, '●')} target"
             + (f", {sw(TARGET_ALERT_COLOR, '●')} once it has {alert}" if alert else ""),
             f"{sw(SHADOW_COLOR, '┆')} height: shadow on the floor, drop lines to it",
             f"{sw(BOX_COLOR, '□')} the world box; grid cells 50 GU"]
    if six_dof:
        lines.insert(1, f"{sw(SIX_DOF_COLOR, '━')} the same epoch flown in the 6-DoF flight model")
    return "**Legend**  \n" + "  \n".join(lines)


def build_replay(source: Source, label: str | None = None, *, epochs: int | None = None,
                 seed: int | None = None, six_dof: SixDofOption = None) -> Replay:
    """The replay of one of ``source``'s individuals (default: its default one); with ``six_dof``
    (the aircraft folder, or "" for mav's own), each epoch flown in the 6-DoF model too."""
    label = source.default if label is None else label
    ind = source.load(label)
    if six_dof is not None:
        from mav.transfer.compare import nominal
        from mav.viewer.six_dof import check_flies

        check_flies(ind.experiment)  # before the replay's compile
        # both paths in the paper's model, as mav transfer compares them (docs/model.md §14.5)
        exp = ind.experiment
        ind = ind.model_copy(update={"experiment": exp.model_copy(update={"scenario": nominal(exp.scenario)})})
    replay = Replay.build(ind, choose_starts(ind.experiment, epochs=epochs, seed=seed), label=label)
    if six_dof is None:
        return replay
    from mav.viewer.six_dof import fly_replay

    return fly_replay(replay, aircraft=six_dof or None)


SixDofOption = str | None
"""``--six-dof``: None (off), "" (mav's own airframe) or a JSBSim aircraft folder (``--aircraft``)."""


class ViewerApp:
    """The GUI and playback of one viser server showing a Source's replays."""

    def __init__(self, server: viser.ViserServer, source: Source, *, epochs: int | None = None,
                 seed: int | None = None, speed: int = DEFAULT_SPEED, mav_scale: float = DEFAULT_SCALE,
                 replay: Replay | None = None, six_dof: SixDofOption = None) -> None:
        self.server = server
        self.source = source
        self._epochs_arg, self._seed_arg, self._six_dof = epochs, seed, six_dof
        self._lock = threading.RLock()
        self._replays: dict[str, Replay] = {}
        self.playing = False
        self._acc = 0.0
        self.stop_event = threading.Event()
        if replay is not None:
            self._replays[source.default] = replay
        self.replay = self._replay_for(source.default)
        exp = self.replay.experiment
        self.scene = ReplayScene(server.scene, exp.scenario, mav_scale=mav_scale)
        self._plot_time = 0.0
        first = self.replay.first_success()
        # the epoch shown first, framed for a typical window until a browser reports its own
        cam_pos, cam_look = overview_camera(exp.scenario, self.replay.epochs[first : first + 1], mav_scale=mav_scale)
        ic = server.initial_camera
        ic.position, ic.look_at = tuple(cam_pos), tuple(cam_look)
        self._build_gui(speed, mav_scale, first)
        self._select_epoch(first)
        server.on_client_connect(self._on_connect)

    # --- data ---
    def _replay_for(self, label: str) -> Replay:
        if label not in self._replays:
            self._replays[label] = build_replay(self.source, label, epochs=self._epochs_arg,
                                                seed=self._seed_arg, six_dof=self._six_dof)
        return self._replays[label]

    @property
    def epoch(self):
        return self.scene.epoch

    # --- GUI ---
    def _build_gui(self, speed: int, mav_scale: float, first: int) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large")
        self.title = gui.add_markdown("")
        labels = list(self.source.choices)
        self.individual_dd = gui.add_dropdown("Individual", labels, initial_value=self.source.default,
                                              visible=len(labels) > 1)
        self.reload_btn = gui.add_button("Look for new generations", icon=viser.Icon.REFRESH,
                                         visible=self.source.is_run)
        self.epoch_dd = gui.add_dropdown("Epoch", self._epoch_options(),
                                         initial_value=self._epoch_options()[first])
        self.epoch_note = gui.add_markdown("", visible=False)
        self.play_btn = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
        self.step_slider = gui.add_slider(
            "Step", min=0, max=max(1, self.replay.epochs[first].length), step=1, initial_value=0,
            hint="Step t is the state after t steps of the epoch: 0 is the start, the last its end "
                 "(docs/model.md §10.4).")
        speed = min(SPEEDS, key=lambda s: abs(s - speed))
        self.speed_dd = gui.add_dropdown("Steps/s", [str(s) for s in SPEEDS], initial_value=str(speed),
                                         hint="Playback speed, simulation steps per second.")
        self.camera_dd = gui.add_dropdown("Camera", self._camera_options())
        self.scale_slider = gui.add_slider("Aircraft scale", min=1.0, max=30.0, step=1.0,
                                           initial_value=float(mav_scale))
        self.panel = gui.add_html("")
        with gui.add_folder("What the inputs and outputs mean", expand_by_default=False):
            self.meanings = gui.add_html(meanings_html(self.replay))
        # x is the step, not Unix time (uPlot's default); a marker shows the current step. The marker
        # series is NaN but at one step, which breaks uPlot's automatic y-range: both charts have a fixed one.
        ep = self.replay.epochs[first]
        self.dist_plot = gui.add_uplot(*self._dist_plot_data(ep), title="distance to target (GU)",
                                       aspect=1.6, scales=self._dist_scales(ep),
                                       axes=({"label": "step"}, {"label": "GU"}))
        self.out_plot = gui.add_uplot(*self._out_plot_data(0, ep), title="MAV 1: outputs", aspect=1.6,
                                      scales={"x": {"time": False},
                                              "y": {"auto": False, "range": (-1.05, 1.05)}},
                                      axes=({"label": "step"}, {}))
        self.legend = gui.add_markdown(legend_text(self.replay.experiment.scenario, bool(self.replay.six_dof)))

        self.individual_dd.on_update(lambda _: self._select_individual(self.individual_dd.value))
        self.epoch_dd.on_update(lambda _: self._select_epoch(self._epoch_options().index(self.epoch_dd.value)))
        self.reload_btn.on_click(lambda _: self.reload_source())
        self.play_btn.on_click(lambda _: self.toggle_play())
        self.step_slider.on_update(lambda _: self.show_step(int(self.step_slider.value)))
        self.camera_dd.on_update(lambda _: self._on_camera())
        self.scale_slider.on_update(lambda _: self._on_scale())

    def _epoch_options(self) -> list[str]:
        out = []
        for ep in self.replay.epochs:
            how = f" ({ep.ending_words(0)})" if ep.n_mavs == 1 and ep.outcome != K.SUCCESS else ""
            out.append(f"{ep.index + 1}: {ep.outcome_words}{how} after {steps_text(ep.length)}")
        return out

    def _epoch_note(self) -> str:
        """Markdown: why the viewer opened on a later epoch than the first ('' when it did not)."""
        first = self.replay.first_success()
        if first == 0:
            return ""
        if first == 1:
            ep = self.replay.epochs[0]
            how = f" ({ep.ending_words(0)})" if ep.n_mavs == 1 else ""
            earlier = f"epoch 1 {ep.outcome_words}{how} after {steps_text(ep.length)}"
        else:
            earlier = f"epochs 1 to {first} did not succeed"
        return md_text(f"Opened on epoch {first + 1}, the first successful one: {earlier}. "
                       "The Epoch list has every epoch.")

    def _camera_options(self) -> list[str]:
        M = self.replay.experiment.scenario.team_size
        return [_FREE, _OVERVIEW] + [f"follow MAV {m + 1}" for m in range(M)]

    def _step_marker(self, values: np.ndarray) -> np.ndarray:
        """A series that is NaN (not drawn) except at the current step, where it equals ``values``."""
        marker = np.full(values.shape[0], np.nan)
        t = min(max(self.scene.step, 0), values.shape[0] - 1)
        marker[t] = values[t]
        return marker

    @staticmethod
    def _marker_series() -> uplot.Series:
        return uplot.Series(label="now", stroke="rgb(0, 0, 0)", width=0,
                            points={"show": True, "size": 9, "stroke": "rgb(0, 0, 0)", "fill": "rgb(255, 255, 255)"})

    @staticmethod
    def _dist_scales(ep) -> dict:
        """The distance chart's scales: steps on x, and 0 to a little above the epoch's largest distance."""
        d = ep.dist_gu[np.isfinite(ep.dist_gu)]
        top = max(1.0, 1.05 * float(d.max())) if d.size else 1.0
        return {"x": {"time": False}, "y": {"auto": False, "range": (0.0, top)}}

    def _dist_plot_data(self, ep=None):
        ep = ep if ep is not None else self.scene.epoch
        x = np.arange(ep.n_steps, dtype=np.float64)
        data = (x, *[ep.dist_gu[m] for m in range(ep.n_mavs)], self._step_marker(ep.dist_gu[0]))
        series = (uplot.Series(label="step"),) + tuple(
            uplot.Series(label=f"MAV {m + 1}", stroke=_rgb_css(MAV_COLORS[m % len(MAV_COLORS)]), width=1.5)
            for m in range(ep.n_mavs)) + (self._marker_series(),)
        return data, series

    def _out_plot_data(self, m: int, ep=None):
        ep = ep if ep is not None else self.scene.epoch
        n_in = len(self.replay.input_names)
        x = np.arange(ep.n_steps, dtype=np.float64)
        names = self.replay.output_names
        data = (x, *[ep.net[m, :, n_in + k] for k in range(len(names))], self._step_marker(ep.net[m, :, n_in]))
        series = (uplot.Series(label="step"),) + tuple(
            uplot.Series(label=n, stroke=_rgba_css(series_color(k), 0.3), width=1.0,
                         points={"show": True, "size": 3, "width": 0, "fill": _rgb_css(series_color(k))})
            for k, n in enumerate(names)) + (self._marker_series(),)
        return data, series

    def _move_markers(self, *, force: bool = False) -> None:
        """Move the charts' current-step markers (at most every PLOT_EVERY_S while playing)."""
        now = time.monotonic()
        if not force and self.playing and now - self._plot_time < PLOT_EVERY_S:
            return
        self._plot_time = now
        self.dist_plot.data, self.dist_plot.series = self._dist_plot_data()
        self._update_out_plot()

    def _followed(self) -> int | None:
        v = self.camera_dd.value
        return int(v.rsplit(" ", 1)[1]) - 1 if v.startswith("follow") else None

    # --- actions ---
    def _select_individual(self, label: str) -> None:
        with self._lock:
            self.playing = False
            self.replay = self._replay_for(label)
            self.meanings.content = meanings_html(self.replay)
            first = self.replay.first_success()
            self.epoch_dd.options = self._epoch_options()
            self.epoch_dd.value = self._epoch_options()[first]
            self._select_epoch(first)

    def reload_source(self) -> None:
        """Re-read the run directory's saved generations (a run that is still evolving adds more)."""
        with self._lock:
            fresh = open_source(self.source.path)
            self.source = Source(path=fresh.path, choices=fresh.choices, default=self.source.default)
            self._replays.pop("champion", None)  # the champion file may have been replaced
            current = self.individual_dd.value
            self.individual_dd.options = list(fresh.choices)
            if current == "champion":
                self._select_individual("champion")

    def _select_epoch(self, e: int) -> None:
        with self._lock:
            self.playing = False
            self._set_play_label()
            ep = self.replay.epochs[e]
            self.scene.set_epoch(ep, self.replay.six_dof[e] if self.replay.six_dof else None)
            if self.camera_dd.value == _OVERVIEW:
                self._overview()
            self.step_slider.max = max(1, ep.length)
            self.dist_plot.scales = self._dist_scales(ep)
            # the outcome's clauses do not break inside ("0 half-successes" stays on one line)
            clauses = ", ".join(f'<span style="white-space:nowrap">{md_text(c)}</span>'
                                for c in self.replay.outcome_clauses())
            self.title.content = (f"**{md_text(self.source.path.name)}**: {md_text(self.replay.label)}  \n"
                                  f"{md_text(self.replay.description())}: {clauses}")
            note = self._epoch_note()
            self.epoch_note.content, self.epoch_note.visible = note, bool(note)
            if int(self.step_slider.value) != 0:
                self.step_slider.value = 0  # runs show_step(0)
            else:
                self.show_step(0)

    def _update_out_plot(self) -> None:
        m = self._followed() or 0
        self.out_plot.data, self.out_plot.series = self._out_plot_data(m)
        self.out_plot.title = f"MAV {m + 1}: outputs"

    def toggle_play(self) -> None:
        with self._lock:
            if not self.playing and self.scene.step >= self.scene.epoch.length:
                self.step_slider.value = 0
            self.playing = not self.playing
            self._set_play_label()

    def _set_play_label(self) -> None:
        self.play_btn.label = "Pause" if self.playing else "Play"
        self.play_btn.icon = viser.Icon.PLAYER_PAUSE if self.playing else viser.Icon.PLAYER_PLAY

    def _on_scale(self) -> None:
        with self._lock:
            self.scene.mav_scale = float(self.scale_slider.value)
            t = self.scene.step
            self.scene.set_epoch(self.scene.epoch, self.scene.six_dof)  # redraws the aircraft at the new scale
            self.show_step(t)

    def _on_camera(self) -> None:
        with self._lock:
            self._update_out_plot()
            if self.camera_dd.value == _OVERVIEW:
                self._overview()
            self._follow()

    def _on_connect(self, client: viser.ClientHandle) -> None:
        """A new browser: frame the overview for its window (the initial camera assumed one)."""
        with self._lock:
            if self._followed() is None:
                self._frame_overview(client)

    def _frame_overview(self, client: viser.ClientHandle) -> None:
        pos, look = overview_camera(self.replay.experiment.scenario, [self.scene.epoch],
                                    window=client_window(client), mav_scale=self.scene.mav_scale)
        with client.atomic():
            client.camera.position = tuple(pos)
            client.camera.look_at = tuple(look)

    def _overview(self) -> None:
        """Point every client's camera at the overview of the current epoch, framed for its window."""
        for client in self.server.get_clients().values():
            self._frame_overview(client)

    def _follow(self) -> None:
        m = self._followed()
        ep = self.scene.epoch
        if m is None or ep is None:
            return
        t = self.scene.step
        p, f, u = to_scene(ep.pos_world[m, t]), ep.fwd_world[m, t], ep.up_world[m, t]
        back = 4.0 * AIRCRAFT_LENGTH_GU * self.scene.mav_scale * SCENE_PER_GU
        # behind and above, with the world's up: a chase view that does not roll with the aircraft
        cam = p - back * f + 0.4 * back * np.array([0.0, 1.0, 0.0]) + 0.1 * back * u
        for client in self.server.get_clients().values():
            with client.atomic():
                client.camera.position = tuple(cam)
                client.camera.look_at = tuple(p)

    def show_step(self, t: int) -> None:
        """Show row ``t`` of the current epoch: scene, panel, followed camera."""
        with self._lock:
            self.scene.set_step(t)
            self.panel.content = self.panel_text()
            self._move_markers(force=not self.playing or t >= self.scene.epoch.length)
            self._follow()

    def panel_text(self) -> str:
        """HTML: step, and per MAV distance, energy, status, inputs and outputs (each name with its
        meaning as a tooltip); how the epoch ended."""
        ep, t = self.scene.epoch, self.scene.step
        M = ep.n_mavs
        exp = self.replay.experiment
        n_in = len(self.replay.input_names)
        thinks = [ep.thinks(m, t) for m in range(M)]

        def net(i: int) -> list[str]:
            return [f"{ep.net[m, t, i]:+.3f}" if thinks[m] else "–" for m in range(M)]

        rows = [("distance (GU)", [f"{ep.dist_gu[m, t]:.1f}" for m in range(M)], _NUM),
                ("energy", [f"{ep.energy[m, t]:.0f}" for m in range(M)], _NUM),
                ("status", [html.escape(ep.status(m, t)) for m in range(M)], "padding:1px 6px;text-align:right")]
        for i, (name, meaning) in enumerate(zip(self.replay.input_names, input_meanings(exp), strict=True)):
            rows.append((_hint(f"in: {name}", f"{name}: {meaning}"), net(i), _NUM))
        for k, (name, meaning) in enumerate(zip(self.replay.output_names, output_meanings(exp), strict=True)):
            rows.append((_hint(f"out: {name}", f"{name}: {meaning}"), net(n_in + k), _NUM))
        head = "".join(f'<th style="{_NUM}"><span style="color:{_rgb_css(MAV_COLORS[m % len(MAV_COLORS)])}">'
                       f"■</span>&nbsp;MAV&nbsp;{m + 1}</th>" for m in range(M))
        body = "".join(f'<tr><td style="{_CELL}">{label}</td>' + "".join(f'<td style="{style}">{v}</td>' for v in vals)
                       + "</tr>" for label, vals, style in rows)
        table = (f'<table style="border-collapse:collapse;font-size:0.85em;margin:4px 0">'
                 f'<tr><th style="{_CELL}"></th>{head}</tr>{body}</table>')
        state = exp.scenario.spec.target_state
        tgt = f", target {state}: {'yes' if ep.target_state[t] else 'no'}" if state else ""
        endings = ", ".join(f"MAV {m + 1} {ep.ending_words(m)} at step {ep.ended_at[m]}"
                            if ep.ending[m] != K.FLYING else f"MAV {m + 1} still flying" for m in range(M))
        return (f'<div style="padding:0 0.6em"><div><b>Step {t} / {ep.length}</b>{html.escape(tgt)}</div>{table}'
                f"<div>Epoch {ep.index + 1} ended: <b>{html.escape(ep.outcome_words)}</b> "
                f"({html.escape(endings)})</div></div>")

    # --- playback ---
    def tick(self, dt: float) -> None:
        """Advance playback by ``dt`` seconds of wall time."""
        with self._lock:
            if not self.playing:
                return
            self._acc += dt * float(self.speed_dd.value)
            n = int(self._acc)
            if n < 1:
                return
            self._acc -= n
            t = min(self.scene.epoch.length, self.scene.step + n)
            self.step_slider.value = t  # runs show_step(t)
            if t >= self.scene.epoch.length:
                self.playing = False
                self._set_play_label()

    def run(self) -> None:
        """Play until ``stop_event`` is set."""
        last = time.monotonic()
        while not self.stop_event.wait(1.0 / FPS):
            now = time.monotonic()
            self.tick(now - last)
            last = now


class _NoHandshakeNoise(logging.Filter):
    """Drop websockets' "opening handshake failed" tracebacks: browsers open spare sockets (preconnect)
    and close them without a request, which is not an error of the viewer."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "opening handshake failed" not in record.getMessage()


def find_port(host: str, port: int, *, tries: int = 100) -> int:
    """The first port from ``port`` on that ``host`` can bind (0: let the OS choose).

    viser does this search itself, but it retries forever on any OSError, so an address that can
    never be bound (a typo in --host) would hang it; here it is a MavError.
    """
    if port == 0:
        return 0
    last = None
    for p in range(port, min(port + tries, 65536)):
        try:
            infos = socket.getaddrinfo(host, p, type=socket.SOCK_STREAM)
        except socket.gaierror as e:
            raise MavError(f"--host {host}: not an address of this machine ({e.strerror})") from None
        family, _, _, _, addr = infos[0]
        with socket.socket(family, socket.SOCK_STREAM) as s:
            try:
                s.bind(addr)
                return p
            except OSError as e:
                if e.errno != errno.EADDRINUSE:
                    raise MavError(f"--host {host} --port {p}: cannot listen there ({e.strerror})") from None
                last = e
    raise MavError(f"no free port in {port}-{port + tries - 1} on {host} ({last.strerror if last else ''})")


def serve(source: Source, *, host: str = "127.0.0.1", port: int = 8080, open_browser: bool = True,
          epochs: int | None = None, seed: int | None = None, speed: int = DEFAULT_SPEED,
          mav_scale: float = DEFAULT_SCALE, six_dof: SixDofOption = None,
          echo: Callable[[str], None] = print) -> None:
    """Run the viewer until Ctrl-C or SIGTERM; prints the address (the next free port if busy)."""
    logging.getLogger("websockets.server").addFilter(_NoHandshakeNoise())
    stop_event = threading.Event()
    old = signal.signal(signal.SIGTERM, lambda signum, frame: stop_event.set())
    try:
        _serve(source, stop_event, host=host, port=port, open_browser=open_browser, epochs=epochs,
               seed=seed, speed=speed, mav_scale=mav_scale, six_dof=six_dof, echo=echo)
    finally:
        signal.signal(signal.SIGTERM, old)


def _serve(source: Source, stop_event: threading.Event, *, host: str, port: int, open_browser: bool,
           epochs: int | None, seed: int | None, speed: int, mav_scale: float,
           echo: Callable[[str], None], six_dof: SixDofOption = None) -> None:
    # user errors surface before the server starts
    replay = build_replay(source, epochs=epochs, seed=seed, six_dof=six_dof)
    free = find_port(host, port)
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints its own banner even when not verbose
        server = viser.ViserServer(host=host, port=free, verbose=False)
    try:
        app = ViewerApp(server, source, epochs=epochs, seed=seed, speed=speed, mav_scale=mav_scale,
                        replay=replay, six_dof=six_dof)
        real_port = server.get_port()
        shown = "127.0.0.1" if _every_interface(host) else host  # a URL a browser here can open
        url = viewer_url(shown, real_port)
        if port != 0 and real_port != port:
            echo(f"port {port} is busy, using {real_port}")
        where = f" (listening on {host})" if shown != host else ""
        echo(f"mav viewer: {url}{where}  ({app.replay.summary()})")
        echo("press Ctrl-C to stop")
        sys.stdout.flush()  # the address must reach a log or a pipe now, not at exit
        if open_browser:
            webbrowser.open(url)
        app.stop_event = stop_event
        try:
            app.run()
        except KeyboardInterrupt:
            pass
        echo("mav viewer stopped")
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def viewer_url(host: str, port: int) -> str:
    """The page's address: ``http://host:port``, an IPv6 address in brackets (``http://[::1]:8080``)."""
    if ":" in host and not host.startswith("["):
        host = f"[{host.replace('%', '%25')}]"  # a zone index (fe80::1%eth0) is %25 in a URL
    return f"http://{host}:{port}"


def _every_interface(host: str) -> bool:
    """True for a wildcard bind address (all IPv4 or IPv6 interfaces, or empty)."""
    try:
        return host == "" or ipaddress.ip_address(host).is_unspecified
    except ValueError:  # a host name
        return False
