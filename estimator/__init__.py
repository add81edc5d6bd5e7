"""Hand pose from depth: synthetic data, preprocessing and the Augmented Autoencoder.

Rendering is headless: MuJoCo reads ``MUJOCO_GL`` when it is first imported, so the default
(OSMesa) is set here, before any module of this package imports it. ``MUJOCO_GL=egl`` selects EGL.
"""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")

from estimator.errors import EstimatorError

__all__ = ["EstimatorError"]
