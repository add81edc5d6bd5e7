"""Teleoperation of dexterous robot hands from estimated human hand joints.

Rendering is headless: MuJoCo reads ``MUJOCO_GL`` when it is first imported, so the default
(OSMesa) is set here, before any teleop module imports it; ``MUJOCO_GL=egl`` selects EGL.
"""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")


import math


class TeleopError(Exception):
    """A user-facing error of the teleop package: its message names the file, key or frame at
    fault. Command-line entry points print it as one line and exit non-zero."""


def is_finite_number(value) -> bool:
    """A finite int or float, as read from TOML, JSON or a keyword argument (a boolean is not a
    number here, and an integer beyond float's range is not finite)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


__all__ = ["TeleopError", "is_finite_number"]

# gymnasium environments (teleop.envs imports only gymnasium; MuJoCo loads on make)
from teleop.envs import register_envs  # noqa: E402

register_envs()
