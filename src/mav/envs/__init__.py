"""mav's scenarios as standard environments, on the batch kernel's own step code.

``import mav.envs`` registers the Gymnasium ids ``mav/Static-v0`` and ``mav/Evasive-v0``
(``gymnasium.make("mav/Static-v0", arch=5)``; ``gymnasium.make_vec(..., num_envs=N)`` gives the
compiled ``MavVectorEnv``); the team scenario is the PettingZoo ``ParallelEnv`` ``MavTeamEnv``.
Every env is stepped by ``mav.shared.kernel.stepper``, which inlines the very step functions of
the kernel evolution runs (``mav.shared.kernel.step``), so returns equal mav's fitness.
"""

from __future__ import annotations

import gymnasium

from mav.envs.core import EnvOptionError, EpisodeBatch
from mav.envs.policy import ChampionPolicy
from mav.envs.single import EvasiveEnv, MavEnv, StaticEnv
from mav.envs.team import MavTeamEnv
from mav.envs.vector import MavVectorEnv
from mav.envs.wrappers import DistanceShaping

__all__ = ["ENV_IDS", "ChampionPolicy", "DistanceShaping", "EnvOptionError", "EpisodeBatch", "EvasiveEnv",
           "MavEnv", "MavTeamEnv", "MavVectorEnv", "StaticEnv", "parallel_env"]

ENV_IDS = ("mav/Static-v0", "mav/Evasive-v0")


def parallel_env(**kwargs) -> MavTeamEnv:
    """The team env (PettingZoo's ``parallel_env`` convention)."""
    return MavTeamEnv(**kwargs)


def _vector(kind: str):
    def make(num_envs: int = 1, **kwargs) -> MavVectorEnv:
        return MavVectorEnv(kind, num_envs, **kwargs)

    return make


def _register() -> None:
    for env_id, cls, kind in (("mav/Static-v0", StaticEnv, "static"), ("mav/Evasive-v0", EvasiveEnv, "evasive")):
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=cls, vector_entry_point=_vector(kind),
                               disable_env_checker=False)


_register()
