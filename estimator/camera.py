"""Pinhole camera model: intrinsics, projection, back-projection, OpenCV <-> MuJoCo frames.

This is the one place where camera conventions live. The camera frame of every API is
OpenCV's: x right, y down, z forward, pixel (u, v) with the centre of pixel column j at u = j:

    u = fx * x / z + cx,    v = fy * y / z + cy.

MuJoCo cameras look along their -z axis with y up, so a point in MuJoCo's camera frame maps to
OpenCV's by ``OPENCV_FROM_MUJOCO_CAMERA`` = diag(1, -1, -1). MuJoCo's ``principalpixel`` is an
offset of the principal point from the image centre measured at pixel *edges*; with ``sensorsize``
set to the resolution (one length unit per pixel) a camera of intrinsics (fx, fy, cx, cy) at W x H
is ``focal = (fx, fy)``, ``principal = (W/2 - cx - 1/2, H/2 - cy - 1/2)`` (checked against renders
in tests/estimator/test_camera.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimator.errors import EstimatorError

# Maps MuJoCo camera-frame coordinates to OpenCV camera-frame coordinates (and back: it is
# its own inverse).
OPENCV_FROM_MUJOCO_CAMERA = np.diag([1.0, -1.0, -1.0])

# MuJoCo camera quaternion (w, x, y, z) whose OpenCV frame coincides with its parent frame:
# a half turn about x.
MUJOCO_CAMERA_QUAT_FOR_OPENCV_IDENTITY = np.array([0.0, 1.0, 0.0, 0.0])


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels, for an image of ``width`` x ``height``."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(np.isfinite(values)):
            raise EstimatorError(f"intrinsics must be finite, got fx, fy, cx, cy = {values}")
        if self.fx <= 0 or self.fy <= 0:
            raise EstimatorError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if self.width <= 0 or self.height <= 0:
            raise EstimatorError(f"image size must be positive, got {self.width}x{self.height}")

    @classmethod
    def from_array(cls, fxfycxcy: np.ndarray, width: int, height: int) -> Intrinsics:
        """From the recording/shard layout: a (4,) array fx, fy, cx, cy."""
        arr = np.asarray(fxfycxcy, dtype=np.float64).reshape(-1)
        if arr.shape != (4,):
            raise EstimatorError(f"intrinsics must have 4 values fx, fy, cx, cy, got {arr.size}")
        return cls(*(float(a) for a in arr), width=int(width), height=int(height))

    def as_array(self) -> np.ndarray:
        """(4,) float64: fx, fy, cx, cy."""
        return np.array([self.fx, self.fy, self.cx, self.cy], dtype=np.float64)

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def project(self, points: np.ndarray) -> np.ndarray:
        """Camera-frame points (..., 3) -> pixel coordinates (..., 2) (u, v)."""
        p = np.asarray(points, dtype=np.float64)
        z = p[..., 2]
        return np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], -1)

    def pixel_rays(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Rays (..., 3) through pixels (u, v) with z = 1."""
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        return np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], -1)

    def backproject(self, depth_m: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Depth image (H, W) in metres (0 = no reading) -> camera-frame points (M, 3) float32.

        Only pixels with depth > 0 (and inside ``mask`` where given) are returned, in row-major
        order.
        """
        depth_m = np.asarray(depth_m)
        if depth_m.shape != (self.height, self.width):
            raise EstimatorError(
                f"depth image is {depth_m.shape[::-1]} (W, H) but intrinsics are for "
                f"{self.width}x{self.height}"
            )
        valid = depth_m > 0
        if mask is not None:
            valid &= mask
        v, u = np.nonzero(valid)
        z = depth_m[v, u].astype(np.float64)
        rays = self.pixel_rays(u, v)
        return (rays * z[:, None]).astype(np.float32)

    def window(
        self, u0: float, v0: float, size_u: float, size_v: float, out_width: int, out_height: int
    ) -> Intrinsics:
        """Intrinsics of a virtual camera that sees the window of this image whose top-left
        pixel *edge* is at (u0 - 1/2, v0 - 1/2) and whose extent is ``size_u`` x ``size_v``
        pixels, resampled to ``out_width`` x ``out_height``.

        Same optical centre and geometry: a point projects into the window where it would
        project into the full image, up to the crop offset and the resampling scale.
        """
        su = out_width / size_u
        sv = out_height / size_v
        return Intrinsics(
            fx=self.fx * su,
            fy=self.fy * sv,
            cx=(self.cx - u0 + 0.5) * su - 0.5,
            cy=(self.cy - v0 + 0.5) * sv - 0.5,
            width=int(out_width),
            height=int(out_height),
        )

    def mujoco_camera(self) -> dict[str, np.ndarray]:
        """MuJoCo camera attributes (pixel length units) that reproduce these intrinsics:
        ``sensorsize``, ``intrinsic`` (focal x, focal y, principal x, principal y) and
        ``resolution``."""
        return {
            "resolution": np.array([self.width, self.height]),
            "sensorsize": np.array([self.width, self.height], dtype=np.float64),
            "intrinsic": np.array(
                [
                    self.fx,
                    self.fy,
                    self.width / 2 - self.cx - 0.5,
                    self.height / 2 - self.cy - 0.5,
                ]
            ),
        }

    def apply_to_mujoco(self, model, camera_id: int) -> None:
        """Set camera ``camera_id`` of a compiled ``mujoco.MjModel`` to these intrinsics.

        Takes effect at the next render; the renderer's own size must be width x height.
        """
        params = self.mujoco_camera()
        model.cam_resolution[camera_id] = params["resolution"]
        model.cam_sensorsize[camera_id] = params["sensorsize"]
        model.cam_intrinsic[camera_id] = params["intrinsic"]


# SynthHands' depth camera (docs/conventions.md): the default synthetic camera, so that models and
# numbers carry over to the real dataset.
SYNTHHANDS = Intrinsics(fx=475.62, fy=475.62, cx=311.125, cy=245.965, width=640, height=480)


def depth_mm_to_m(depth_mm: np.ndarray) -> np.ndarray:
    """uint16 millimetres (0 = no reading) -> float32 metres (0 = no reading), each the float32
    nearest to millimetres / 1000."""
    return np.asarray(depth_mm).astype(np.float32) / np.float32(1000.0)


def depth_m_to_mm(depth_m: np.ndarray) -> np.ndarray:
    """float metres (0 or non-finite = no reading) -> uint16 millimetres, rounded to the nearest
    (half to even) after scaling in the input's precision (float32 stays float32)."""
    d = np.asarray(depth_m)
    d = np.nan_to_num(
        d.astype(np.result_type(d.dtype, np.float32)), nan=0.0, posinf=0.0, neginf=0.0
    )
    mm = np.rint(d * 1000.0)
    return np.clip(mm, 0, np.iinfo(np.uint16).max).astype(np.uint16)


def transform_points(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 rigid transform to points (..., 3)."""
    t = np.asarray(transform, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    return (p @ t[:3, :3].T + t[:3, 3]).astype(np.asarray(points).dtype)


__all__ = [
    "MUJOCO_CAMERA_QUAT_FOR_OPENCV_IDENTITY",
    "OPENCV_FROM_MUJOCO_CAMERA",
    "SYNTHHANDS",
    "Intrinsics",
    "depth_m_to_mm",
    "depth_mm_to_m",
    "transform_points",
]
