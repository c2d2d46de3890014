"""One aircraft in JSBSim, in mav's frame and units (docs/model.md §13.1).

mav's world is right-handed with Y up (docs/model.md §1); the flight model's local frame is
north-east-down. mav's X is north, Y is up and Z is east, so mav's (forward, up, right) are JSBSim's
body (x, -z, y), and mav's ``r = f x u`` is the right wing. The world's origin (mav's box corner) sits
at ``FdmConfig.lat0_deg``/``lon0_deg`` on the ground (height 0 is mav's Y = 0).
"""

from __future__ import annotations

import math
import os
from importlib import resources
from pathlib import Path
from typing import NamedTuple
from xml.etree import ElementTree

import numpy as np

from mav.shared.errors import MavError
from mav.transfer.config import FdmConfig, Units

FT_M = 0.3048
"""Metres per foot."""
_A_WGS84 = 6378137.0
_E2_WGS84 = 6.69437999014e-3
_TRIM_TOL = (1e-5, 1e-5, 1e-6)  # udot, wdot (ft/s^2), qdot (rad/s^2)


class Sample(NamedTuple):
    """What the autopilot reads at one JSBSim step: airspeed (m/s), bank, pitch (rad), body rates
    p, q, r (rad/s) and the flight-path angle (rad)."""

    speed: float
    phi: float
    theta: float
    p: float
    q: float
    r: float
    gamma: float


class TransferError(MavError):
    """A problem with the flight model's input: aircraft file, trim, units or gains (one line)."""


def aircraft_root(config: FdmConfig) -> Path:
    """The folder of aircraft folders: the user's, or mav's own package data."""
    if config.aircraft is None:
        return Path(str(resources.files("mav.transfer") / "data" / "aircraft"))
    return Path(config.aircraft)


def _check_aircraft_file(config: FdmConfig) -> Path:
    """The model's XML file, checked to exist and to parse, or a one-line TransferError."""
    path = aircraft_root(config) / config.model / f"{config.model}.xml"
    if not path.is_file():
        raise TransferError(f"aircraft file not found: {path} (a JSBSim model is <folder>/<name>/<name>.xml)")
    try:
        tree = ElementTree.parse(path)
    except ElementTree.ParseError as err:
        raise TransferError(f"aircraft file {path} is not well-formed XML: {err}") from None
    if tree.getroot().tag != "fdm_config":
        raise TransferError(f"aircraft file {path} is not a JSBSim model: its root is <{tree.getroot().tag}>, "
                            "not <fdm_config>")
    return path


def _radii(lat0_rad: float) -> tuple[float, float]:
    """Metres per radian of latitude and of longitude at latitude lat0 (WGS84)."""
    s2 = math.sin(lat0_rad) ** 2
    w = math.sqrt(1.0 - _E2_WGS84 * s2)
    meridian = _A_WGS84 * (1.0 - _E2_WGS84) / w**3
    normal = _A_WGS84 / w
    return meridian, normal * math.cos(lat0_rad)


def body_axes_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """The body axes x (nose), y (right wing), z (down) as rows, in north-east-down: (3, 3)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [ct * cp, ct * sp, -st],
        [sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct],
        [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct],
    ])


def cross(a, b) -> np.ndarray:
    """a x b of two 3-vectors (numpy's ``cross`` costs ten times as much at this size)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def ned_to_mav(v) -> np.ndarray:
    """A north-east-down vector in mav's axes (X north, Y up, Z east)."""
    return np.array([v[0], -v[2], v[1]], dtype=np.float64)


def mav_to_ned(v) -> np.ndarray:
    """A vector in mav's axes (X north, Y up, Z east) in north-east-down."""
    return np.array([v[0], v[2], -v[1]], dtype=np.float64)


class Flight:
    """One aircraft flying in JSBSim from a mav start: position ``pos_gu`` (3,) and forward vector
    ``forward`` (3,) in mav's world, wings level, trimmed at ``config.cruise_mps``.

    ``run_steps(n)`` advances n JSBSim steps with the controls last set by ``set_controls``; the
    state is read through properties in mav's frame and units.
    """

    def __init__(self, pos_gu, forward, *, config: FdmConfig | None = None, units: Units | None = None) -> None:
        import jsbsim  # here: the rest of mav does not need it

        self.config = config or FdmConfig()
        self.units = units or Units()
        path = _check_aircraft_file(self.config)
        self._m_per_lat, self._m_per_lon = _radii(math.radians(self.config.lat0_deg))
        self.fdm = self._quiet(lambda: jsbsim.FGFDMExec(jsbsim.get_default_root_dir(), None))
        self.fdm.set_debug_level(0)
        self.fdm.set_aircraft_path(str(aircraft_root(self.config).resolve()))
        self.fdm.set_dt(self.config.fdm_dt_s)
        if not self._quiet(lambda: self.fdm.load_model(self.config.model)):
            raise TransferError(f"JSBSim could not load the aircraft {path}")
        self.name = self.config.model
        f = np.asarray(forward, dtype=np.float64)
        self.pos0_m = np.asarray(pos_gu, dtype=np.float64) * self.units.gu_m
        if f.shape != (3,) or not np.all(np.isfinite(f)) or not np.any(f):
            raise TransferError(f"the start's forward vector must be three finite numbers, not all 0: {forward!r}")
        if self.pos0_m.shape != (3,) or not np.all(np.isfinite(self.pos0_m)):
            raise TransferError(f"the start position must be three finite numbers (GU): {pos_gu!r}")
        f = f / np.linalg.norm(f)
        self.psi0 = math.atan2(f[2], f[0])
        self.gamma0 = math.asin(max(-1.0, min(1.0, f[1])))
        if self.pos0_m[1] <= 0:
            raise TransferError(f"the start altitude {self.pos0_m[1]:g} m is not above the ground")
        self.trim = self._trim()

    @staticmethod
    def _quiet(call):
        """Run ``call`` with JSBSim's console output (C++ stdout and stderr) sent to /dev/null: its
        problems reach the user as one TransferError line instead."""
        saved = [os.dup(1), os.dup(2)]
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, 1)
            os.dup2(null, 2)
            return call()
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in (*saved, null):
                os.close(fd)

    # --- start and trim ---

    def _set_ic(self, alpha: float, elevator: float, throttle: float) -> None:
        """Initial conditions at the start: wings level on the path (psi0, gamma0), angle of attack
        ``alpha``, body rates 0, controls as given; then JSBSim's run_ic."""
        fdm, v_fps = self.fdm, self.config.cruise_mps / FT_M
        north, up, east = self.pos0_m
        fdm["ic/lat-geod-rad"] = math.radians(self.config.lat0_deg) + north / self._m_per_lat
        fdm["ic/long-gc-rad"] = math.radians(self.config.lon0_deg) + east / self._m_per_lon
        fdm["ic/h-sl-ft"] = up / FT_M
        fdm["ic/terrain-elevation-ft"] = 0.0
        fdm["ic/phi-rad"] = 0.0
        fdm["ic/theta-rad"] = self.gamma0 + alpha
        fdm["ic/psi-true-rad"] = self.psi0
        fdm["ic/u-fps"] = v_fps * math.cos(alpha)
        fdm["ic/v-fps"] = 0.0
        fdm["ic/w-fps"] = v_fps * math.sin(alpha)
        for rate in ("p", "q", "r"):
            fdm[f"ic/{rate}-rad_sec"] = 0.0
        self.set_controls(elevator=elevator, aileron=0.0, throttle=throttle, rudder=0.0)
        self._quiet(fdm.run_ic)

    def _residual(self, x) -> np.ndarray:
        self._set_ic(*x)
        f = self.fdm
        r = [f["accelerations/udot-ft_sec2"], f["accelerations/wdot-ft_sec2"], f["accelerations/qdot-rad_sec2"]]
        return np.array(r) / np.array(_TRIM_TOL)

    def _trim(self) -> dict:
        """Trim at cruise on the start path; a TransferError if the airframe cannot."""
        if self.config.trim == "jsbsim":
            return self._trim_jsbsim()
        x = np.array([0.05, 0.0, 0.5])
        for _ in range(30):
            r = self._residual(x)
            if np.all(np.abs(r) < 1.0):
                break
            jac = np.empty((3, 3))
            for k, h in enumerate((1e-5, 1e-5, 1e-5)):
                xh = x.copy()
                xh[k] += h
                jac[:, k] = (self._residual(xh) - r) / h
            try:
                step = np.linalg.solve(jac, -r)
            except np.linalg.LinAlgError:
                break
            x = x + step * min(1.0, 0.3 / max(1e-12, float(np.max(np.abs(step)))))
            x[0] = min(max(x[0], -0.5), 1.0)
        else:
            r = self._residual(x)
        return self._check_trim(x, r)

    def _check_trim(self, x, r) -> dict:
        alpha, elevator, throttle = (float(v) for v in x)
        speed = f"{self.config.cruise_mps:g} m/s"
        if not np.all(np.abs(r) < 1.0):
            raise TransferError(f"aircraft {self.name} cannot trim at {speed}: no level flight found "
                                f"(angle of attack {math.degrees(alpha):.1f} deg, elevator {elevator:.2f}, "
                                f"throttle {throttle:.2f} after 30 steps)")
        if not 0.0 <= throttle <= 1.0:
            raise TransferError(f"aircraft {self.name} cannot trim at {speed}: it needs throttle "
                                f"{throttle:.2f} (limits 0 to 1)")
        if abs(elevator) > 1.0:
            raise TransferError(f"aircraft {self.name} cannot trim at {speed}: it needs elevator "
                                f"{elevator:.2f} (limits -1 to 1)")
        self._set_ic(alpha, elevator, throttle)
        return {"alpha_rad": alpha, "elevator": elevator, "throttle": throttle,
                "theta_rad": self.gamma0 + alpha}

    def _trim_jsbsim(self) -> dict:
        import jsbsim

        self._set_ic(0.05, 0.0, 0.5)
        self.fdm["propulsion/set-running"] = -1
        try:
            self._quiet(lambda: self.fdm.__setitem__("simulation/do_simple_trim", 1))
        except jsbsim.TrimFailureError:
            raise TransferError(f"aircraft {self.name} cannot trim at {self.config.cruise_mps:g} m/s "
                                "(JSBSim's trim failed)") from None
        f = self.fdm
        return {"alpha_rad": f["aero/alpha-rad"], "elevator": f["fcs/elevator-cmd-norm"],
                "throttle": f["fcs/throttle-cmd-norm"], "theta_rad": f["attitude/theta-rad"]}

    # --- controls and time ---

    def set_controls(self, *, elevator: float, aileron: float, throttle: float, rudder: float = 0.0) -> None:
        """Normalised commands: elevator and aileron in [-1, 1] (positive: nose down, roll right),
        throttle in [0, 1]."""
        f = self.fdm
        f["fcs/elevator-cmd-norm"] = elevator
        f["fcs/aileron-cmd-norm"] = aileron
        f["fcs/rudder-cmd-norm"] = rudder
        f["fcs/throttle-cmd-norm"] = throttle

    def run_steps(self, n: int) -> None:
        """Advance n JSBSim steps."""
        for _ in range(n):
            self.fdm.run()

    @property
    def time_s(self) -> float:
        return self.fdm["simulation/sim-time-sec"]

    # --- state in mav's frame ---

    @property
    def pos_m(self) -> np.ndarray:
        """Position (3,) in metres, mav's axes (X north, Y up, Z east), from mav's origin."""
        f = self.fdm
        north = (f["position/lat-geod-rad"] - math.radians(self.config.lat0_deg)) * self._m_per_lat
        east = (f["position/long-gc-rad"] - math.radians(self.config.lon0_deg)) * self._m_per_lon
        return np.array([north, f["position/h-sl-ft"] * FT_M, east])

    @property
    def pos_gu(self) -> np.ndarray:
        """Position (3,) in GU, mav's world."""
        return self.pos_m / self.units.gu_m

    @property
    def altitude_m(self) -> float:
        return self.fdm["position/h-sl-ft"] * FT_M

    @property
    def airspeed_mps(self) -> float:
        return self.fdm["velocities/vt-fps"] * FT_M

    @property
    def euler_rad(self) -> tuple[float, float, float]:
        """Bank phi (right wing down positive), pitch theta, heading psi (from north, clockwise)."""
        f = self.fdm
        return f["attitude/phi-rad"], f["attitude/theta-rad"], f["attitude/psi-rad"]

    @property
    def bank_deg(self) -> float:
        return math.degrees(self.fdm["attitude/phi-rad"])

    @property
    def body_frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The body's (forward, up, right) unit vectors in mav's axes, each (3,)."""
        x, y, z = body_axes_ned(*self.euler_rad)
        return ned_to_mav(x), ned_to_mav(-z), ned_to_mav(y)

    @property
    def velocity_mps(self) -> np.ndarray:
        """Inertial velocity (3,) in mav's axes, m/s."""
        f = self.fdm
        return ned_to_mav([f["velocities/v-north-fps"] * FT_M, f["velocities/v-east-fps"] * FT_M,
                           f["velocities/v-down-fps"] * FT_M])

    @property
    def path_frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The flight-path frame (forward, up, right) in mav's axes: forward along the velocity, right
        the body's right wing made normal to it, up = right x forward (docs/model.md §13.4). This is
        the frame mav's kinematic model flies (its nose is its velocity)."""
        fwd = self.velocity_mps
        fwd = fwd / math.sqrt(fwd @ fwd)
        _, up_b, _ = self.body_frame
        right = cross(fwd, up_b)
        right /= math.sqrt(right @ right)
        return fwd, cross(right, fwd), right

    @property
    def heading_rad(self) -> float:
        """Track heading of the path, from north (X) towards east (Z)."""
        v = self.velocity_mps
        return math.atan2(v[2], v[0])

    @property
    def gamma_rad(self) -> float:
        """Flight-path angle, positive climbing."""
        v = self.velocity_mps
        return math.atan2(v[1], math.hypot(v[0], v[2]))

    @property
    def rates_rad_s(self) -> tuple[float, float, float]:
        """Body rates p (roll), q (pitch), r (yaw), JSBSim's signs (right wing down, nose up, nose right)."""
        f = self.fdm
        return f["velocities/p-rad_sec"], f["velocities/q-rad_sec"], f["velocities/r-rad_sec"]

    def sample(self) -> Sample:
        """The autopilot's reading of this step (one read of each property, plain floats)."""
        f = self.fdm
        vn, ve, vd = f["velocities/v-north-fps"], f["velocities/v-east-fps"], f["velocities/v-down-fps"]
        return Sample(f["velocities/vt-fps"] * FT_M, f["attitude/phi-rad"], f["attitude/theta-rad"],
                      f["velocities/p-rad_sec"], f["velocities/q-rad_sec"], f["velocities/r-rad_sec"],
                      math.atan2(-vd, math.hypot(vn, ve)))

    @property
    def alpha_deg(self) -> float:
        return self.fdm["aero/alpha-deg"]
