"""Gymnasium environments of the teleop robot scenes.

``import teleop`` registers them; ``gymnasium.make("teleop/GraspImitation-v0", hand="adroit")``
then builds one (``teleop.envs.grasp.GraspImitationEnv``). ``python -m teleop.envs bench --json``
measures their speed.

This module imports only gymnasium: the environments' modules (MuJoCo) load on ``make``.
"""

from __future__ import annotations

import gymnasium

GRASP_ID = "teleop/GraspImitation-v0"
GRASP_MAX_EPISODE_STEPS = 150  # 5 s at the default 30 Hz control


def register_envs() -> None:
    """Register the teleop environments with gymnasium; calling it again does nothing.

    Also the ``gymnasium.envs`` entry point of the package (``pyproject.toml``)."""
    if GRASP_ID not in gymnasium.registry:
        gymnasium.register(id=GRASP_ID, entry_point="teleop.envs.grasp:GraspImitationEnv",
                           max_episode_steps=GRASP_MAX_EPISODE_STEPS)


__all__ = ["GRASP_ID", "GRASP_MAX_EPISODE_STEPS", "register_envs"]
