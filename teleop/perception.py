"""Perception: a depth frame and the camera's pose in, the hand's 21 joints in the world out.

Per frame (``Perception.see``), as a calibrated tabletop rig does:

1. the table plane (world z below ``TABLE_CUT``, known from ``camera_to_world``) is cut from the
   depth;
2. the Augmented Autoencoder (``estimator.infer``) finds the hand, cropping around the last
   estimate's centroid when there is one, and looking again from scratch when it lost it there;
   with a ``separation`` (``estimator.separation``; ``DEFAULT_SEPARATION``, ``"grow-mask"``,
   unless told ``"none"``), a crop around the last estimate keeps only the surfaces
   depth-connected to that estimate's seed joints (its palm, ``estimator.skeleton.PALM``, unless
   the settings say otherwise) before the network sees it, so that an object standing apart
   from the hand does not reach it, and the learned hand mask (``estimator.handmask``) then
   drops the points of what remains that it reads as the object's (a held object, which touches
   the fingers);
3. the joints move from the camera frame to the world (``camera_to_world``).

``Perception.given`` takes joints already known in the camera frame (a recording's truth): step
3 only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from estimator.camera import Intrinsics, depth_mm_to_m, transform_points
from estimator.errors import EstimatorError
from teleop import TeleopError
from teleop.carry import TAU as CARRY_TAU
from teleop.carry import check_carry
from teleop.snap import MAX_SHIFT

if TYPE_CHECKING:
    from estimator.infer import HandPose, HandPoseEstimator, Separation

TABLE_CUT = 0.008  # m above the table top: depth below this is the table
# The separation teleop.run, perception_eval and transfer use unless told otherwise: growth,
# then the learned hand mask. On the seeded set's version 3, with the shipped checkpoint, the
# recordings' mean error is 14.9 mm against 17.6 with growth alone (the wrist in lift and hold
# 9.8 / 11.3 against 17.1 / 20.1), and the estimate-driven Adroit lifts 64 of 96 objects against
# 61 while it pushes 2% of them before the grasp against 4% (RESULTS.md; before teleop.run
# brought the robot to the hand's first pose, 61 against 52 and 6% against 12%). Growth alone,
# against none, on version 2: 13 of 96 lifted against 4, 12% pushed against 46%.
DEFAULT_SEPARATION = "grow-mask"
SEPARATION_HELP = (
    "hand-object separation before the network: grow-mask (default: grow, then the "
    "learned hand mask), grow, none, grow-tight or grow-loose (estimator.separation, "
    "estimator.handmask)"
)
# Below this confidence teleop.run keeps the hand's shape from the last frame at or above it
# (ShapeHold): on the seeded set's version 3 the estimate-driven Adroit lifts 64 of 96 objects
# with it and 65 without, with the robot brought to the hand's first pose and Adroit's press
# waiting for its thumb; before those, 61 against 64, with the grip waiting for the hand to
# close and the snap keeping the fingertips out of the object until it does; before those, 59
# against 57 (with the mask, the contact snap, the carry smoothing and Adroit's grip, finger
# torque limit and skin; with the MJCF's skin 53 against 48, and 45 against 38 without the carry
# smoothing; 24 against 19 with growth alone, no snap and no limit, on an earlier make of the
# set). On a second set of 96 (seed 200), before the robot's start, 58 with it and 56 without:
# over both sets the hold makes no measurable difference. Chosen on the first 24 train-split
# ones: 0.4 lifted 7, 0.3 8, none 6 (RESULTS.md).
SHAPE_CONFIDENCE = 0.3
# Draws of the input points per frame that the estimator averages (HandPoseEstimator.resamples).
DEFAULT_RESAMPLES = 1


@dataclass(frozen=True)
class EstimateSettings:
    """How ``teleop.run`` reads the hand from depth and steadies it (its estimate options):
    the ``checkpoint`` (None: the shipped one), the hand-object ``separation``, the shape hold's
    ``shape_confidence`` (0: off), the contact snap's reach ``contact_snap`` (m; 0: off) and
    the carry smoothing's time constant ``carry_smoothing`` (s; 0: off)."""

    checkpoint: str | None = None
    separation: str = DEFAULT_SEPARATION
    shape_confidence: float = SHAPE_CONFIDENCE
    contact_snap: float = MAX_SHIFT
    carry_smoothing: float = CARRY_TAU

    def check(self) -> EstimateSettings:
        """These settings, or a one-line TeleopError naming the option no run could take."""
        separation_named(self.separation)
        if not 0.0 <= self.shape_confidence <= 1.0:  # NaN too
            raise TeleopError(f"--shape-confidence must be in [0, 1], not {self.shape_confidence}")
        if not 0.0 <= self.contact_snap <= 0.1:
            raise TeleopError(f"--contact-snap must be in [0, 0.1] m, not {self.contact_snap}")
        check_carry(self.carry_smoothing)
        return self

    def row(self) -> dict:
        """The settings as the figures of a run record them."""
        return {
            "checkpoint": self.checkpoint,
            "separation": self.separation,
            "shape_confidence": self.shape_confidence,
            "contact_snap": self.contact_snap,
            "carry_smoothing": self.carry_smoothing,
        }


@dataclass(frozen=True)
class Percept:
    """What one frame shows of the hand."""

    joints_cam: np.ndarray | None  # (21, 3) float64, camera frame; None: no hand found
    joints_world: np.ndarray | None  # (21, 3) float64, world frame
    confidence: float | None  # the estimator's, in [0, 1]; None for given joints
    pose: HandPose | None = None  # the estimator's output (input cloud, clean hand), if any


class Perception:
    """Depth frames of one calibrated camera -> ``Percept`` (module docstring)."""

    def __init__(
        self,
        intrinsics: Intrinsics,
        camera_to_world: np.ndarray,
        estimator: HandPoseEstimator | None = None,
        separation: Separation | None = None,
    ):
        """``estimator``: a ``HandPoseEstimator`` for ``see``; None when only ``given`` is
        used. ``separation``: the hand-object separation's settings, None for none."""
        self.intrinsics = intrinsics
        self.camera_to_world = camera_to_world  # (4, 4)
        self.estimator = estimator
        self.separation = separation
        self.mask = _hand_mask() if separation is not None and separation.mask else None
        self.separation_s: list[float] = []  # seconds of each separation step run
        self._center: np.ndarray | None = None  # the last joints' centroid, camera frame
        self._joints: np.ndarray | None = None  # (21, 3) the last joints, camera frame

    @classmethod
    def from_checkpoint(
        cls,
        intrinsics: Intrinsics,
        camera_to_world: np.ndarray,
        checkpoint: str | None = None,
        separation: str = DEFAULT_SEPARATION,
        resamples: int = DEFAULT_RESAMPLES,
    ) -> Perception:
        """Perception with the estimator of ``checkpoint`` (None: the shipped one) and the
        separation named ``separation`` (a key of ``estimator.infer.SEPARATIONS``), averaging
        ``resamples`` draws of the input points per frame."""
        from estimator.infer import HandPoseEstimator

        # one frame at a time: one thread is as fast, and never waits on busy cores
        return cls(
            intrinsics,
            camera_to_world,
            HandPoseEstimator.from_checkpoint(checkpoint, threads=1, resamples=resamples),
            separation_named(separation),
        )

    def see(self, depth_mm: np.ndarray) -> Percept:
        """The hand in one recorded depth frame (H, W) uint16 millimetres."""
        if self.estimator is None:
            raise TeleopError("Perception.see needs an estimator (Perception.from_checkpoint)")
        depth = cut_table(depth_mm_to_m(depth_mm), self.intrinsics, self.camera_to_world)
        pose = self._predict(depth, self._center)
        if pose is None and self._center is not None:  # lost it: look again from scratch
            pose = self._predict(depth, None)
        if pose is None:
            return Percept(None, None, None)
        return self._percept(pose.joints.astype(np.float64), pose.confidence, pose)

    def given(self, joints_cam: np.ndarray) -> Percept:
        """Joints (21, 3) known in the camera frame, moved to the world."""
        return self._percept(joints_cam.astype(np.float64), None, None)

    def _predict(self, depth_m: np.ndarray, center: np.ndarray | None) -> HandPose | None:
        try:
            if self.separation is None or center is None:
                return self.estimator.predict(depth_m, self.intrinsics, center)
            return self._predict_separated(depth_m, center)
        except EstimatorError:  # no hand in view (or in the crop around ``center``)
            return None

    def _predict_separated(self, depth_m: np.ndarray, center: np.ndarray) -> HandPose:
        from estimator.infer import separate

        found = self.estimator.find_hand(depth_m, self.intrinsics, center)
        t0 = time.perf_counter()
        seeds = self._joints[list(self.separation.seed_joints)]
        found = separate(found, seeds, self.intrinsics, self.separation)
        if self.mask is not None:
            keep = self.mask.keep(found.points)
            found = type(found)(found.points[keep], found.center, found.pixels[keep])
        self.separation_s.append(time.perf_counter() - t0)
        return self.estimator.predict_points([found.points])[0]

    def _percept(
        self, joints_cam: np.ndarray, confidence: float | None, pose: HandPose | None
    ) -> Percept:
        self._center = joints_cam.mean(axis=0)
        self._joints = joints_cam
        return Percept(
            joints_cam, transform_points(self.camera_to_world, joints_cam), confidence, pose
        )


class ShapeHold:
    """Where the estimator is unsure, its position is trusted and its shape is not.

    The estimate degrades most where the hand meets the object: the object joins the hand in
    the crop, confidence falls, and the palm's orientation and the fingers' flexion go astray
    while the palm's position stays near. For a frame whose confidence is under ``threshold``
    the joints are those of the last frame at or over it (its shape: fingers and palm
    orientation), moved by how far the palm (the mean of the wrist and the four finger MCPs)
    moved since. Frames before any confident one, and given joints (no confidence), pass as
    they are; a frame without a hand forgets the shape (the next one starts afresh);
    ``threshold`` 0 turns it off. ``frames`` counts the frames whose shape was held (those under
    ``teleop.run``'s ``--min-confidence`` too, which the retargeter holds whole)."""

    def __init__(self, threshold: float = SHAPE_CONFIDENCE):
        from estimator.skeleton import PALM

        self.threshold = threshold
        self._palm = list(PALM)
        self._shape: np.ndarray | None = None  # the last confident frame's joints
        self.frames = 0

    def __call__(self, joints: np.ndarray | None, confidence: float | None) -> np.ndarray | None:
        """``joints`` (21, 3), or the last confident shape at their palm's position."""
        if joints is None:
            self._shape = None
            return joints
        if confidence is None or self.threshold <= 0:
            return joints
        if confidence >= self.threshold:
            self._shape = joints
            return joints
        if self._shape is None:
            return joints
        self.frames += 1
        palm = self._palm
        return self._shape + (joints[palm].mean(axis=0) - self._shape[palm].mean(axis=0))


@lru_cache(maxsize=1)
def _hand_mask():
    """The shipped learned hand mask (``estimator.handmask``), loaded once."""
    from estimator.handmask import load_mask

    try:
        return load_mask()
    except EstimatorError as e:
        raise TeleopError(str(e)) from None


def separation_named(name: str) -> Separation | None:
    """The settings of the separation called ``name`` (``estimator.infer.SEPARATIONS``)."""
    from estimator.infer import SEPARATIONS

    if name not in SEPARATIONS:
        raise TeleopError(f"--separation must be one of {', '.join(SEPARATIONS)}, not {name!r}")
    return SEPARATIONS[name]


def cut_table(
    depth_m: np.ndarray, intrinsics: Intrinsics, cam_to_world: np.ndarray, height: float = TABLE_CUT
) -> np.ndarray:
    """Depth with every reading at world z < ``height`` removed (set to 0)."""
    return np.where(
        depth_m * _height_rate(intrinsics, cam_to_world, depth_m.shape) + cam_to_world[2, 3]
        >= height,
        depth_m,
        0.0,
    ).astype(np.float32)


@lru_cache(maxsize=4)
def _height_rate_cached(fx, fy, cx, cy, r20, r21, r22, h, w) -> np.ndarray:
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    return (r20 * (u - cx) / fx + r21 * (v - cy) / fy + r22).astype(np.float32)


def _height_rate(intrinsics: Intrinsics, cam_to_world: np.ndarray, shape) -> np.ndarray:
    """World height per metre of depth along each pixel's ray (H, W): world z = depth * this
    + the camera's height."""
    r = cam_to_world[2, :3]
    return _height_rate_cached(
        intrinsics.fx,
        intrinsics.fy,
        intrinsics.cx,
        intrinsics.cy,
        float(r[0]),
        float(r[1]),
        float(r[2]),
        *shape,
    )


__all__ = [
    "DEFAULT_RESAMPLES",
    "DEFAULT_SEPARATION",
    "SEPARATION_HELP",
    "SHAPE_CONFIDENCE",
    "TABLE_CUT",
    "Percept",
    "Perception",
    "ShapeHold",
    "cut_table",
    "separation_named",
]
