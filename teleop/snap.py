"""The contact snap: where the estimated hand meets the simulated object, its fingertips are put
on the object's surface.

Where the hand meets the object the estimate is at its worst (the object joins the hand in the
crop): its palm drifts by one to three centimetres, so a robot that follows it closes its fingers
beside the object, or in it, though the human's were on it. The teleop loop knows the object the
robot grasps: its simulated pose and its collision geometry (``teleop.grip.ObjectProximity``).

Per frame (``ContactSnap``), where at least two of the followed fingertip keypoints lie within
``REACH`` of the object's surface, the whole hand is translated so that those keypoints sit, on
average, ``SKIN`` outside the surface along its normal (a fingertip keypoint lies about a
finger's radius inside the skin), at most ``max_shift`` from where it was seen; the translation
moves ``ALPHA`` of the way to that each frame, and back to nothing the same way when fewer than
two keypoints are near. Once the object is ``RAISED`` above where it rested, the translation is
held as it is: the robot carries the object as the human's hand moves, and the snap does not
chase an object that sags in the robot's grip (following it, the hand lowered what it held: on
the first 24 train-split recordings the 13 objects lifted rose 11.4-16.5 cm, against 12.7-16.8
with the translation held, the same 13 lifted).

Until the hand's grip engages (``keep_out``: the human's hand has not closed on the object yet,
``teleop.grip``; a hand without a grip has nothing to wait for and is not kept out) no
fingertip keypoint is put in the object: one that the translated hand has nearer the surface
than ``SKIN`` (the estimate's fingers close tighter than the object is wide) is put ``SKIN``
outside it, along the normal under it (``frames_tips_kept_out`` counts those frames). A finger
that follows it touches the object without pressing into it: under position control a fingertip
target inside the object is a press, and the press is the grip's. Without it, in the no-grasp
recording ``reach/rec_013_capsule_018`` of the seeded set, the robot's fingers, following the
estimate into a capsule 27 mm thick, squeezed it 19 mm up, though no grip engaged.

The human decides: the snap translates the whole hand by at most ``max_shift`` and never changes
its shape or orientation but to keep a fingertip out of the object before the grip engages, so
a hand that stays open stays open, a grasp is made where the human's
fingers are to within that distance, and the grip (``teleop.grip``) still engages from the
fingertips as perceived. Nothing touches the object but the robot's fingers under their servos.
On the first 24 train-split recordings of the seeded set, estimate-driven Adroit lifted 13 with the
snap against 7 without; with ``SKIN`` 0 (keypoints onto the surface) 10, 12 mm 12; at most 5 cm
10; turning the hand too (up to 15 degrees, to fit three or more keypoints) 8; flat (no vertical
translation) 8; ``REACH`` 2.5 cm 5; only while the grip presses 6, or held from when it engages
11 (RESULTS.md "Grasp transfer on the seeded set"). On all 96 grasp recordings of the set's
version 3, with the learned hand mask and Adroit's finger torque limit and knuckle grip, a
``max_shift`` of 3 cm lifted 37, 4 cm 43, 5 cm 42 and 6 cm 42, each leaving 15 of its 16
no-grasp objects on the table: ``MAX_SHIFT`` is 4 cm.
"""

from __future__ import annotations

import numpy as np

from estimator.skeleton import TIPS

REACH = 0.04  # m: a fingertip keypoint nearer the surface than this is snapped
SKIN = 0.008  # m: where a snapped keypoint goes, outside the surface
ALPHA = 0.3  # of the way to the wanted translation, per frame
MAX_SHIFT = 0.04  # m: the default most the hand is moved (teleop.run --contact-snap)
RAISED = 0.01  # m above its rest: the object is carried, the translation held


def raised(object_pose: np.ndarray, rest_height: float) -> bool:
    """Whether the object (its pose, xyz first, world) is more than ``RAISED`` above the
    height it rested at: something carries it."""
    return bool(object_pose[2] - rest_height > RAISED)


class ContactSnap:
    """The hand's joints moved onto the object's surface (module docstring). ``frames`` counts
    the frames that sought contact (two or more keypoints near, the object not carried);
    ``shifts`` holds each frame's translation (m), zero or not."""

    def __init__(self, obj, rest_height: float, max_shift: float = MAX_SHIFT):
        """``rest_height``: the object's centre height (m, world z) where it rests."""
        from teleop.grip import ObjectProximity

        self.proximity = ObjectProximity(obj)
        self.rest_height = rest_height
        self.max_shift = max_shift
        self.shift = np.zeros(3)  # m, world frame
        self.frames = 0
        self.frames_kept_out = 0  # frames with a fingertip put back out of the object
        self.shifts: list[float] = []

    def __call__(
        self, joints: np.ndarray | None, object_pose: np.ndarray, keep_out: bool = False
    ) -> np.ndarray | None:
        """``joints`` (21, 3) world, translated (and with ``keep_out``, while a grip has not
        engaged, no fingertip in the object); None (no hand) passes, and lets the snap go
        unless the object is carried."""
        carried = raised(object_pose, self.rest_height)  # the hand's place on it is set
        if joints is None:
            if not carried:
                self.shift = np.zeros(3)
            return None
        joints = np.asarray(joints, dtype=np.float64)
        if carried:
            self.shifts.append(float(np.linalg.norm(self.shift)))
            return joints + self.shift
        tips = joints[list(TIPS)] + self.shift
        dist, surface = self.proximity.nearest(tips, object_pose)
        near = dist < REACH
        wanted = np.zeros(3)
        if near.sum() >= 2:
            gap = tips[near] - surface[near]
            # the outward normal under each keypoint: from the surface to a keypoint outside it,
            # from a keypoint inside it to the surface
            outward = np.sign(dist[near])[:, None] * gap
            outward /= np.maximum(np.linalg.norm(outward, axis=1, keepdims=True), 1e-9)
            goal = surface[near] + SKIN * outward
            wanted = self.shift + (goal - tips[near]).mean(axis=0)
            norm = np.linalg.norm(wanted)
            if norm > self.max_shift:
                wanted *= self.max_shift / norm
            self.frames += 1
        self.shift = self.shift + ALPHA * (wanted - self.shift)
        self.shifts.append(float(np.linalg.norm(self.shift)))
        joints = joints + self.shift
        return self._kept_out(joints, object_pose) if keep_out else joints

    def _kept_out(self, joints: np.ndarray, object_pose: np.ndarray) -> np.ndarray:
        """``joints`` with each fingertip keypoint nearer the surface than ``SKIN`` (or in the
        object) put ``SKIN`` outside it, along the normal under it."""
        tips = np.array(TIPS)
        dist, surface = self.proximity.nearest(joints[tips], object_pose)
        near = dist < SKIN
        if near.any():
            inward = dist[near] < 0  # from the keypoint to the surface is then outward
            outward = np.where(inward, -1.0, 1.0)[:, None] * (joints[tips[near]] - surface[near])
            outward /= np.maximum(np.linalg.norm(outward, axis=1, keepdims=True), 1e-9)
            joints[tips[near]] = surface[near] + SKIN * outward
            self.frames_kept_out += 1
        return joints

    def figures(self) -> dict:
        """``frames_snapped`` (the frames that sought contact), ``snap_shift_mm`` (the
        translation's mean and largest over the frames with a hand, mm) and
        ``frames_tips_kept_out`` (the frames with a fingertip put back out of the object)."""
        return {
            "frames_snapped": self.frames,
            "snap_shift_mm": shift_figures(self.shifts),
            "frames_tips_kept_out": self.frames_kept_out,
        }


def shift_figures(shifts: list[float]) -> dict:
    """The ``mean`` and ``max`` (mm) of per-frame translations (m); 0 without any."""
    mm = 1000 * np.array(shifts) if shifts else np.zeros(1)
    return {"mean": round(float(mm.mean()), 2), "max": round(float(mm.max()), 2)}


__all__ = [
    "ALPHA",
    "MAX_SHIFT",
    "RAISED",
    "REACH",
    "SKIN",
    "ContactSnap",
    "raised",
    "shift_figures",
]
