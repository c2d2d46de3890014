"""An optional dense reward for RL users: potential-based distance shaping.

``DistanceShaping(env, scale=1.0)`` adds ``scale * (d_prev - d)`` every step, d the distance to
the target in GU (``info["distance"]``): closing in pays as it happens instead of only at the end.
It is potential-based (potential -scale * d, no discount), so it does not change which policies
are optimal (Ng, Harada and Russell 1999); the shaped return is the fitness plus
``scale * (d_start - d_final)``. ``info["fitness"]`` at the end still carries mav's fitness.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np

from mav.envs.core import EnvOptionError


class DistanceShaping(gymnasium.Wrapper):
    """Adds ``scale * (previous distance - distance)`` to every step's reward."""

    def __init__(self, env: gymnasium.Env, scale: float = 1.0) -> None:
        super().__init__(env)
        if isinstance(scale, (bool, np.bool_)) or not isinstance(scale, (int, float, np.integer, np.floating)) \
                or not math.isfinite(scale):
            raise EnvOptionError(f"DistanceShaping scale must be a finite real number, not {scale!r}")
        self.scale = float(scale)
        self._d = 0.0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._d = info["distance"]
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        d = info["distance"]
        reward = float(reward) + self.scale * (self._d - d)
        self._d = d
        return obs, reward, terminated, truncated, info
