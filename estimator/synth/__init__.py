"""The synthetic human hand: model, pose prior, views, depth rendering, grasps of objects, data.

Rendering is headless: MuJoCo reads ``MUJOCO_GL`` when it is first imported, so the default
(OSMesa) is set here, before any module of this package imports it. ``MUJOCO_GL=egl`` selects EGL.
"""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
