"""``render_mode="rerun"``: the env's episodes logged to a Rerun recording, in memory.

Each episode is logged under ``world/episode_<k>`` on the ``step`` timeline: every MAV's position
(``mav_<m>``), the target and the distance series. ``env.render()`` returns the recording so far
as ``.rrd`` bytes (open them with ``rerun file.rrd``). In memory, as the viewer's own export does
(``mav.viewer.rrd``), not through Rerun's file sink.
"""

from __future__ import annotations

import uuid

import numpy as np
import rerun as rr

from mav.shared.config import Scenario

TIMELINE = "step"


class RerunLog:
    """One Rerun recording per env; episodes one after another."""

    def __init__(self, scenario: Scenario, name: str) -> None:
        self.rec = rr.RecordingStream("mav_envs", recording_id=str(uuid.uuid4()))
        self._mem = self.rec.memory_recording()
        self._bytes = bytearray()
        self.scenario = scenario
        self.episode = -1
        self.rec.send_recording_name(name)
        self.rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
        w = scenario.world
        self.rec.log("world/box", rr.Boxes3D(centers=[[w.size_x_gu / 2, w.size_y_gu / 2, w.size_z_gu / 2]],
                                             half_sizes=[[w.size_x_gu / 2, w.size_y_gu / 2, w.size_z_gu / 2]]),
                     static=True)

    def begin(self) -> None:
        self.episode += 1

    def log(self, t: int, pos_world: np.ndarray, target_pos: np.ndarray, distance_gu: np.ndarray) -> None:
        """Step t: MAV positions (M, 3) GU, the target (3,), distances (M,) GU."""
        root = f"world/episode_{self.episode}"
        self.rec.set_time(TIMELINE, sequence=t)
        for m in range(pos_world.shape[0]):
            self.rec.log(f"{root}/mav_{m}", rr.Points3D([pos_world[m]], radii=[4.0]))
            self.rec.log(f"{root}/distance/mav_{m}", rr.Scalars(float(distance_gu[m])))
        self.rec.log(f"{root}/target", rr.Points3D([target_pos], radii=[self.scenario.target_radius_gu]))

    def rrd_bytes(self) -> bytes:
        """Everything logged so far, as .rrd bytes."""
        self.rec.flush()
        self._bytes += self._mem.drain_as_bytes()
        return bytes(self._bytes)

    def close(self) -> None:
        """Stop the recording (what was not read with ``rrd_bytes`` is dropped)."""
        self._mem.drain_as_bytes()
        self.rec.disconnect()
