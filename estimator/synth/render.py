"""Metric depth from MuJoCo's off-screen renderer, for a full frame or a window around the hand.

A window is a virtual camera with the full camera's optical centre and geometry
(``Intrinsics.window``) rendered at a fixed small resolution: pixels are sampled more sparsely (or
densely) than the real sensor but every depth value is exact, and rendering a 160 x 160 window
costs a tenth of a 640 x 480 frame. Depth is linearised by MuJoCo to metres along the optical
axis, i.e. the OpenCV z coordinate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from estimator.camera import MUJOCO_CAMERA_QUAT_FOR_OPENCV_IDENTITY, SYNTHHANDS, Intrinsics

DEPTH_CAMERA = "depth"


def add_depth_camera(
    spec: mujoco.MjSpec, intrinsics: Intrinsics = SYNTHHANDS, name: str = DEPTH_CAMERA
) -> None:
    """Add a camera at the world origin whose OpenCV frame is the world frame."""
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, intrinsics.width)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, intrinsics.height)
    spec.visual.map.znear = 0.01  # fractions of the model extent: sharp depth near the camera
    spec.visual.map.zfar = 50.0
    # Depth wants no multisampling: a resolved MSAA depth blends hand and background into
    # points floating between them at every silhouette. 16 slices keep capsule facets within
    # 0.2 mm of the true surface at half the triangles of the default.
    spec.visual.quality.offsamples = 0
    spec.visual.quality.numslices = 16
    spec.visual.quality.numstacks = 8
    params = intrinsics.mujoco_camera()
    spec.worldbody.add_camera(
        name=name,
        pos=[0.0, 0.0, 0.0],
        quat=MUJOCO_CAMERA_QUAT_FOR_OPENCV_IDENTITY,
        resolution=params["resolution"],
        sensor_size=params["sensorsize"],
        focal_pixel=params["intrinsic"][:2],
        principal_pixel=params["intrinsic"][2:],
    )


class DepthRenderer:
    """Renders metric depth (float32 metres, 0 where nothing is seen) from one model camera.

    Use as a context manager or call ``close()``: an OSMesa renderer left to the interpreter's
    exit raises.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int,
        height: int,
        camera: str = DEPTH_CAMERA,
        max_depth: float = 10.0,
    ):
        self.model = model
        self.camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self.camera_id < 0:
            raise ValueError(f"model has no camera named {camera!r}")
        self.width, self.height = int(width), int(height)
        self.max_depth = max_depth
        self._renderer = mujoco.Renderer(model, height=self.height, width=self.width)
        self._renderer.enable_depth_rendering()
        self.scene_option = mujoco.MjvOption()

    def render(self, data: mujoco.MjData, intrinsics: Intrinsics) -> np.ndarray:
        """Depth (height, width) for ``intrinsics`` (whose size must match the renderer)."""
        if (intrinsics.width, intrinsics.height) != (self.width, self.height):
            raise ValueError(
                f"intrinsics are {intrinsics.width}x{intrinsics.height}, renderer is "
                f"{self.width}x{self.height}"
            )
        intrinsics.apply_to_mujoco(self.model, self.camera_id)
        self._renderer.update_scene(data, camera=self.camera_id, scene_option=self.scene_option)
        depth = np.array(self._renderer.render(), dtype=np.float32)
        # Nothing seen reads as the far plane: that, and anything beyond max_depth, is 0.
        far = self.model.vis.map.zfar * self.model.stat.extent
        depth[depth >= min(self.max_depth, 0.999 * far)] = 0.0
        return depth

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> DepthRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Window(NamedTuple):
    """A window of the full image and the virtual camera that renders it."""

    u0: float
    v0: float
    size_u: float
    size_v: float
    intrinsics: Intrinsics


def hand_window(
    camera: Intrinsics, center: np.ndarray, half_extent: float, keypoints: np.ndarray, out_size: int
) -> Window | None:
    """The window of the image that holds everything of the crop cube (``half_extent``
    around ``center``, as ``estimator.preprocess.crop_box`` cuts it) and the keypoints, clipped
    to the image; rendered at ``out_size`` x ``out_size``. None when nothing is in the image.

    Corners of the cube closer than 1 cm to the camera plane are moved to 1 cm: the window then
    reaches the image border, which it is clipped to anyway.
    """
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = np.asarray(center, dtype=np.float64) + half_extent * signs
    corners[:, 2] = np.maximum(corners[:, 2], 0.01)
    uv = np.concatenate([camera.project(corners), camera.project(keypoints)])
    lo = np.maximum(uv.min(axis=0) - 1.0, -0.5)  # pixel-edge coordinates of the image
    hi = np.minimum(uv.max(axis=0) + 1.0, [camera.width - 0.5, camera.height - 0.5])
    if np.any(hi - lo < 2.0):
        return None
    u0, v0 = lo + 0.5
    size_u, size_v = hi - lo
    return Window(
        float(u0),
        float(v0),
        float(size_u),
        float(size_v),
        camera.window(u0, v0, size_u, size_v, out_size, out_size),
    )


@dataclass(frozen=True)
class DepthNoise:
    """A structured-light / stereo depth sensor, applied to metric depth.

    - axial noise: Gaussian with sigma = ``sigma_at_1m`` * z^2 (metres);
    - edge dropout: pixels at a depth discontinuity larger than ``edge_jump`` to a 4-neighbour
      (or next to no reading) are lost with probability ``edge_dropout``;
    - random dropout of ``dropout`` of all pixels;
    - quantisation to ``quantum`` (1 mm: what uint16 millimetre recordings store).
    """

    sigma_at_1m: float = 0.004
    edge_jump: float = 0.015
    edge_dropout: float = 0.5
    dropout: float = 0.005
    quantum: float = 0.001

    def apply(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        d = depth.astype(np.float32, copy=True)
        valid = d > 0
        big = np.float32(1e3)
        padded = np.pad(np.where(valid, d, big), 1, mode="edge")
        centre = padded[1:-1, 1:-1]
        jump = np.zeros_like(d)
        for dv, du in ((0, 1), (2, 1), (1, 0), (1, 2)):
            neighbour = padded[dv : dv + d.shape[0], du : du + d.shape[1]]
            jump = np.maximum(jump, np.abs(neighbour - centre))
        edge = valid & (jump > self.edge_jump)
        u = rng.random(d.shape, dtype=np.float32)
        lost = u < np.where(edge, max(self.edge_dropout, self.dropout), self.dropout)
        noise = rng.standard_normal(d.shape, dtype=np.float32) * (self.sigma_at_1m * d * d)
        d = np.where(valid & ~lost, d + noise, 0.0)
        if self.quantum > 0:
            d = np.round(d / self.quantum) * self.quantum
        return np.maximum(d, 0.0).astype(np.float32)


__all__ = [
    "DEPTH_CAMERA",
    "DepthNoise",
    "DepthRenderer",
    "Window",
    "add_depth_camera",
    "hand_window",
]
