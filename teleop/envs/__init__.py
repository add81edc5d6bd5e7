"""Gymnasium environments of the teleop robot scenes.

Gymnasium 1.x loads no plugin entry points: an environment exists once the module that
registers it has been imported. Either name the module in the id, which gymnasium imports
first (a fresh interpreter needs nothing else)::

    env = gymnasium.make("teleop:teleop/GraspImitation-v0", hand="adroit")

or ``import teleop`` (which calls ``register_envs``) and then
``gymnasium.make("teleop/GraspImitation-v0")``. Both build a
``teleop.envs.grasp.GraspImitationEnv``.

Ids: ``teleop/GraspImitation-v0`` takes the hand as ``hand=`` (default ``"adroit"``); each
shipped hand (``assets/hands/*.toml``) has its own id besides, ``hand`` fixed:
``teleop/GraspImitationAdroit-v0``, ``teleop/GraspImitationHuman-v0``,
``teleop/GraspImitationQuad16-v0``, ``teleop/GraspImitationShadow-v0`` (``GRASP_HAND_IDS``).
An episode lasts ``EPISODE_SECONDS`` = 5 s of simulated time at any ``control_hz`` (150 steps at
the default 30 Hz; ``episode_seconds=`` changes it): the env's entry point wraps it in
gymnasium's
``TimeLimit`` of that many steps, which ``env.spec.max_episode_steps`` reports.
``python -m teleop.envs bench --json`` measures their speed.

This module imports only gymnasium (and the standard library): the environments' modules
(MuJoCo) load on ``make``.
"""

from __future__ import annotations

import re

import gymnasium

GRASP_ID = "teleop/GraspImitation-v0"
GRASP_ENTRY_POINT = "teleop.envs.grasp:make_grasp_env"
EPISODE_SECONDS = 5.0  # s of simulated time per episode
GRASP_MAX_EPISODE_STEPS = 150  # EPISODE_SECONDS at the default 30 Hz control


def hand_id(hand: str) -> str:
    """The registered id of a shipped hand: ``quad16`` -> ``teleop/GraspImitationQuad16-v0``."""
    name = "".join(part[:1].upper() + part[1:] for part in re.split(r"[^0-9A-Za-z]+", hand))
    return f"teleop/GraspImitation{name}-v0"


def _shipped_hands() -> list[str]:
    """The stems of ``assets/hands/*.toml`` (as ``teleop.hands.hand_names``, without MuJoCo)."""
    from estimator.errors import EstimatorError
    from estimator.resources import asset_path

    try:
        return sorted(p.stem for p in asset_path("hands").glob("*.toml"))
    except EstimatorError:  # no assets folder: the envs fail on make with its message
        return []


GRASP_HAND_IDS: dict[str, str] = {hand: hand_id(hand) for hand in _shipped_hands()}


def register_envs() -> None:
    """Register the teleop environments with gymnasium; calling it again does nothing."""
    for env_id, kwargs in [(GRASP_ID, {}), *((i, {"hand": h}) for h, i in GRASP_HAND_IDS.items())]:
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=GRASP_ENTRY_POINT, kwargs=kwargs)


__all__ = [
    "EPISODE_SECONDS",
    "GRASP_HAND_IDS",
    "GRASP_ID",
    "GRASP_MAX_EPISODE_STEPS",
    "hand_id",
    "register_envs",
]
