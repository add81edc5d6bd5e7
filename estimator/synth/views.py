"""Where the camera sees the hand from.

The camera sits at the origin of its own (OpenCV) frame. A view places the hand's palm centre
0.25-0.8 m away, anywhere the whole hand stays inside the image, and turns the hand so that the
direction from the hand to the camera, written in the hand frame (x radial, y distal, z palmar),
falls in the cone of the view kind:

| kind         | camera in the hand frame                 | cone half-angle |
|--------------|------------------------------------------|-----------------|
| egocentric   | behind and above: proximal and dorsal    | 40 deg          |
| third_person | in front: facing the palm or the back    | 55 deg          |

Then any roll of the hand about the viewing ray (uniform in [-pi, pi]).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from estimator.camera import Intrinsics
from estimator.geometry import perpendicular_basis


class ViewKind(IntEnum):
    EGOCENTRIC = 0
    THIRD_PERSON = 1


_EGO_DIRECTION = np.array([0.0, -1.0, -1.2]) / np.linalg.norm([0.0, -1.0, -1.2])


class View(NamedTuple):
    rotation: np.ndarray  # (3, 3) camera_from_hand
    palm_centre: np.ndarray  # (3,) camera frame, metres
    kind: ViewKind


def _random_in_cone(rng: np.random.Generator, axis: np.ndarray, half_angle: float) -> np.ndarray:
    """A unit vector uniform on the spherical cap of ``half_angle`` around ``axis``."""
    cos_t = rng.uniform(np.cos(half_angle), 1.0)
    sin_t = np.sqrt(1.0 - cos_t * cos_t)
    phi = rng.uniform(0.0, 2 * np.pi)
    e1, e2 = perpendicular_basis(axis)
    return cos_t * axis + sin_t * (np.cos(phi) * e1 + np.sin(phi) * e2)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b`` (3, 3)."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1.0 + 1e-9:  # opposite: a half turn about any axis orthogonal to a
        axis, _ = perpendicular_basis(a)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` about unit ``axis`` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


@dataclass(frozen=True)
class ViewSampler:
    """Random camera-from-hand poses (see the module docstring).

    Attributes:
        distance_range: camera to palm centre, metres.
        egocentric_probability: share of egocentric views; the rest are third person.
        egocentric_cone_deg / third_person_cone_deg: cone half-angles.
        hand_radius: how far (metres) the hand reaches from its palm centre, used to keep the
            whole hand inside the image when choosing where it appears.
    """

    distance_range: tuple[float, float] = (0.25, 0.8)
    egocentric_probability: float = 0.5
    egocentric_cone_deg: float = 40.0
    third_person_cone_deg: float = 55.0
    hand_radius: float = 0.12

    def sample(
        self, rng: np.random.Generator, camera: Intrinsics, kind: ViewKind | None = None
    ) -> View:
        if kind is None:
            kind = (
                ViewKind.EGOCENTRIC
                if rng.random() < self.egocentric_probability
                else ViewKind.THIRD_PERSON
            )
        if kind == ViewKind.EGOCENTRIC:
            to_camera_hand = _random_in_cone(
                rng, _EGO_DIRECTION, np.deg2rad(self.egocentric_cone_deg)
            )
        else:
            facing = np.array([0.0, 0.0, 1.0 if rng.random() < 0.5 else -1.0])
            to_camera_hand = _random_in_cone(rng, facing, np.deg2rad(self.third_person_cone_deg))

        distance = rng.uniform(*self.distance_range)
        # Where in the image: uniform over the part that keeps the hand inside.
        margin_u = camera.fx * self.hand_radius / distance
        margin_v = camera.fy * self.hand_radius / distance
        lo_u, hi_u = margin_u, camera.width - 1 - margin_u
        lo_v, hi_v = margin_v, camera.height - 1 - margin_v
        u = rng.uniform(lo_u, hi_u) if lo_u < hi_u else camera.cx
        v = rng.uniform(lo_v, hi_v) if lo_v < hi_v else camera.cy
        ray = camera.pixel_rays(u, v)
        centre = ray / np.linalg.norm(ray) * distance

        to_camera = -centre / np.linalg.norm(centre)
        rotation = rotation_between(to_camera_hand, to_camera)
        roll = rng.uniform(-np.pi, np.pi)
        rotation = axis_angle(to_camera, roll) @ rotation
        return View(rotation, centre, ViewKind(kind))


__all__ = ["View", "ViewKind", "ViewSampler", "axis_angle", "rotation_between"]
