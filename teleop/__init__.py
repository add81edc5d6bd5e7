"""Teleoperation of dexterous robot hands from estimated human hand joints.

Rendering is headless: MuJoCo reads ``MUJOCO_GL`` when it is first imported, so the default
(OSMesa) is set here, before any teleop module imports it; ``MUJOCO_GL=egl`` selects EGL.
"""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")


class TeleopError(Exception):
    """A user-facing error of the teleop package: its message names the file, key or frame at
    fault. Command-line entry points print it as one line and exit non-zero."""


__all__ = ["TeleopError"]

# gymnasium environments (teleop.envs imports only gymnasium; MuJoCo loads on make)
from teleop.envs import register_envs  # noqa: E402

register_envs()
