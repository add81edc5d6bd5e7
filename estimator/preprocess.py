"""Depth frame -> hand point cloud, and the normalisation the network sees.

One implementation for training data and inference:

1. ``hand_points``: find the hand (a given centre, else the nearest blob), keep the pixels whose
   back-projected points fall in an axis-aligned 3-D box around it, return them in the camera
   frame (metres). Synthetic shards store these points.
2. ``normalize``: sample exactly N of them, centre them on their centroid, rotate the centroid's
   viewing ray onto the camera axis (so a hand in the image corner looks like one in the centre;
   Li & Lee's canonical view) and the cloud's principal image-plane direction onto x (so any roll
   looks alike; ``canonical_frames``), and express them in decimetres, the units the authors'
   network worked in. ``NormalizedCloud.to_camera`` maps predictions back. Training normalises
   whole batches with the same ``canonical_frames``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from estimator.camera import Intrinsics
from estimator.errors import EstimatorError
from estimator.geometry import sample_indices

UNITS_PER_METRE = 10.0  # decimetres inside the network


@dataclass(frozen=True)
class CropConfig:
    """How the hand is found and cut out of a depth frame.

    Attributes:
        half_extent: half the side of the 3-D box around the hand centre, metres. A large
            adult hand reaches 0.16 m from its centroid with the fingers stretched.
        seed_band: the nearest-blob search keeps pixels within this depth of the nearest
            valid reading to seed the hand centre.
        refine_steps: re-centre the box on the centroid of what it holds this many times.
        min_points: fewer points than this in the box means no hand.
    """

    half_extent: float = 0.16
    seed_band: float = 0.04
    refine_steps: int = 2
    min_points: int = 50


class HandPoints(NamedTuple):
    points: np.ndarray  # (M, 3) float32, camera frame, metres
    center: np.ndarray  # (3,) the box centre used
    pixels: np.ndarray  # (M, 2) int row, column of each point in the depth image


def crop_box(points: np.ndarray, center: np.ndarray, half_extent: float) -> np.ndarray:
    """Points (M, 3) inside the axis-aligned cube of ``half_extent`` around ``center``."""
    inside = np.all(np.abs(points - np.asarray(center, dtype=points.dtype)) <= half_extent, axis=1)
    return points[inside]


def find_hand_center(points: np.ndarray, config: CropConfig = CropConfig()) -> np.ndarray | None:
    """The centre of the nearest blob: seed at the points within ``seed_band`` of the nearest
    reading (robust to a few flying pixels through the 0.5th percentile), then re-centre the
    box on its centroid. None when nothing is in view."""
    if len(points) < config.min_points:
        return None
    z = points[:, 2]
    nearest = np.percentile(z, 0.5)
    seed = points[(z >= nearest) & (z <= nearest + config.seed_band)]
    if len(seed) == 0:
        return None
    center = np.median(seed, axis=0)
    center[2] += 0.02  # the seed is the surface; the hand's middle lies a little behind it
    for _ in range(config.refine_steps):
        inside = crop_box(points, center, config.half_extent)
        if len(inside) < config.min_points:
            return None
        center = inside.mean(axis=0)
    return center.astype(np.float64)


def hand_points(
    depth_m: np.ndarray,
    intrinsics: Intrinsics,
    center: np.ndarray | None = None,
    config: CropConfig = CropConfig(),
) -> HandPoints:
    """Back-project a depth frame (metres, 0 = no reading) and cut the hand out of it.

    Raises:
        EstimatorError: when no hand is found (fewer than ``config.min_points`` in the box).
    """
    points = intrinsics.backproject(depth_m)
    pixels = np.argwhere(np.asarray(depth_m) > 0)  # the same row-major order as the points
    if center is None:
        found = find_hand_center(points, config)
        if found is None:
            raise EstimatorError(f"no hand in view: {len(points)} valid depth pixels")
        center = found
    center = np.asarray(center, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(center)):
        raise EstimatorError(f"hand centre must be finite, got {center.tolist()}")
    inside = np.all(np.abs(points - center.astype(np.float32)) <= config.half_extent, axis=1)
    if inside.sum() < config.min_points:
        raise EstimatorError(
            f"no hand in view: {inside.sum()} points in the box around {np.round(center, 3)}"
        )
    return HandPoints(points[inside], center, pixels[inside])


class NormalizedCloud(NamedTuple):
    """A cloud in the network's frame, and the transform back to the camera frame.

    network = UNITS_PER_METRE * rotation @ (camera - centroid)
    """

    points: np.ndarray  # (N, 3) float32, network frame (decimetres)
    centroid: np.ndarray  # (3,) camera frame, metres
    rotation: np.ndarray  # (3, 3) network_from_camera rotation

    def to_camera(self, xyz: np.ndarray) -> np.ndarray:
        """Network-frame coordinates (..., 3) -> camera frame metres, float32."""
        xyz = np.asarray(xyz, dtype=np.float64)
        return (xyz / UNITS_PER_METRE @ self.rotation + self.centroid).astype(np.float32)


def canonical_frames(points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Centroids (B, 3) and network_from_camera rotations (B, 3, 3) of clouds (B, N, 3).

    The rotation first turns the centroid's viewing ray onto the camera z axis (Li & Lee), then
    turns the cloud about that axis so that its principal direction in the image plane is +x,
    the sign chosen so that the cloud's third moment along x is positive (HandPointNet's
    oriented-box idea, reduced to the one angle the camera cannot see): a hand seen at any roll
    arrives at the network in about the same orientation. Computed in float64; a single cloud
    on the CPU (the teleop loop's case) by ``canonical_frame``, the same frame in numpy.
    """
    if points.shape[0] == 1 and points.device.type == "cpu" and not points.requires_grad:
        frame = canonical_frame(points[0].numpy())
        centroid, rotation = (torch.from_numpy(a[None]).to(points.dtype) for a in frame)
        return centroid, rotation
    p = points.double()
    centroid = p.mean(dim=1)
    d = centroid / centroid.norm(dim=1, keepdim=True)
    z = torch.zeros_like(d)
    z[:, 2] = 1.0
    v = torch.linalg.cross(d, z)
    c = (d * z).sum(dim=1)
    zero = torch.zeros_like(c)
    vx = torch.stack(
        [zero, -v[:, 2], v[:, 1], v[:, 2], zero, -v[:, 0], -v[:, 1], v[:, 0], zero], dim=1
    ).reshape(-1, 3, 3)
    eye = torch.eye(3, dtype=p.dtype).expand_as(vx)
    to_axis = eye + vx + vx @ vx / (1.0 + c).clamp(min=1e-12)[:, None, None]
    q = (p - centroid[:, None]) @ to_axis.transpose(1, 2)
    xx, yy, xy = (q[..., 0] ** 2).mean(1), (q[..., 1] ** 2).mean(1), (q[..., 0] * q[..., 1]).mean(1)
    theta = 0.5 * torch.atan2(2 * xy, xx - yy)  # principal direction in the image plane
    along = q[..., 0] * torch.cos(theta)[:, None] + q[..., 1] * torch.sin(theta)[:, None]
    theta = torch.where((along**3).mean(1) < 0, theta + torch.pi, theta)
    cos, sin = torch.cos(theta), torch.sin(theta)
    one = torch.ones_like(cos)
    roll = torch.stack([cos, sin, zero, -sin, cos, zero, zero, zero, one], 1).reshape(-1, 3, 3)
    return centroid.to(points.dtype), (roll @ to_axis).to(points.dtype)


def canonical_frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``canonical_frames`` of one cloud (N, 3) in numpy: its centroid (3,) and rotation (3, 3),
    float64. The teleop loop normalises two clouds a frame (the mask's and the pose network's),
    and on one cloud this takes a sixth of the batched version's time."""
    p = np.asarray(points, dtype=np.float64)
    centroid = p.mean(axis=0)
    d = centroid / np.linalg.norm(centroid)
    v = np.array([d[1], -d[0], 0.0])  # d x z
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    to_axis = np.eye(3) + vx + vx @ vx / max(1.0 + d[2], 1e-12)
    q = (p - centroid) @ to_axis.T
    xx, yy, xy = (q[:, 0] ** 2).mean(), (q[:, 1] ** 2).mean(), (q[:, 0] * q[:, 1]).mean()
    theta = 0.5 * np.arctan2(2 * xy, xx - yy)  # principal direction in the image plane
    along = q[:, 0] * np.cos(theta) + q[:, 1] * np.sin(theta)
    if (along**3).mean() < 0:
        theta += np.pi
    cos, sin = np.cos(theta), np.sin(theta)
    roll = np.array([[cos, sin, 0.0], [-sin, cos, 0.0], [0.0, 0.0, 1.0]])
    return centroid, roll @ to_axis


def normalize_batch(points: torch.Tensor, *others: torch.Tensor | None):
    """Batched ``normalize`` (without sampling): the input's canonical frame
    (``canonical_frames``) applied to it and to ``others`` (joints, clean clouds)."""
    centroid, rot = canonical_frames(points)

    def apply(x: torch.Tensor) -> torch.Tensor:
        return UNITS_PER_METRE * (x - centroid[:, None]) @ rot.transpose(1, 2)

    return (apply(points), *(apply(o) if o is not None else None for o in others))


def normalize(
    points: np.ndarray,
    n: int | None = None,
    rng: np.random.Generator | None = None,
    canonical: bool = True,
) -> NormalizedCloud:
    """Sample ``n`` points (all when None), centre, canonicalise and scale them."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise EstimatorError(f"a point cloud is (M, 3), got {points.shape}")
    if n is not None:
        points = points[sample_indices(len(points), n, rng or np.random.default_rng(0))]
    if canonical:
        centroid, rotation = canonical_frame(points)
    else:
        centroid, rotation = points.mean(axis=0), np.eye(3)
    net = UNITS_PER_METRE * (points - centroid) @ rotation.T
    return NormalizedCloud(net.astype(np.float32), centroid, rotation)


__all__ = [
    "UNITS_PER_METRE",
    "CropConfig",
    "HandPoints",
    "NormalizedCloud",
    "canonical_frame",
    "canonical_frames",
    "crop_box",
    "find_hand_center",
    "hand_points",
    "normalize",
    "normalize_batch",
]
