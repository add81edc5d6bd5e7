"""Perception: the table cut, the camera -> world change, and looking again from scratch when
the crop around the last estimate has no hand."""

from __future__ import annotations

import numpy as np

from estimator.camera import depth_mm_to_m
from estimator.errors import EstimatorError
from teleop.perception import Perception, cut_table
from teleop.recording import load_recording


def test_table_cut_removes_the_table_and_keeps_the_hand(short_recording):
    rec = load_recording(short_recording)
    k = rec.intrinsics_obj()
    depth = depth_mm_to_m(rec.depth[0])
    cut = cut_table(depth, k, rec.camera_to_world)
    assert (cut > 0).sum() < 0.2 * (depth > 0).sum()  # the table filled most of the view
    uv = np.round(k.project(rec.joints[0].astype(np.float64))).astype(int)
    assert (cut[uv[:, 1], uv[:, 0]] > 0).mean() > 0.7


def test_given_joints_move_to_the_world(short_recording):
    rec = load_recording(short_recording)
    perception = Perception(rec.intrinsics_obj(), rec.camera_to_world)
    seen = perception.given(rec.joints[0])
    assert seen.confidence is None and seen.pose is None
    c2w = rec.camera_to_world
    np.testing.assert_allclose(
        seen.joints_world, rec.joints[0] @ c2w[:3, :3].T + c2w[:3, 3], atol=1e-6
    )
    np.testing.assert_allclose(
        seen.joints_world @ c2w[:3, :3] - c2w[:3, :3].T @ c2w[:3, 3], seen.joints_cam, atol=1e-12
    )


class _Estimator:
    """Finds a hand (``joints``, or none) only when it looks from scratch; records every call's
    crop centre."""

    def __init__(self, joints):
        self.joints, self.centers = joints, []

    def predict(self, depth_m, intrinsics, center=None):
        self.centers.append(center)
        if center is not None or self.joints is None:
            raise EstimatorError("no hand in the crop")
        return type("Pose", (), {"joints": self.joints, "confidence": 0.5})()


def test_a_lost_crop_looks_again_from_scratch(short_recording):
    rec = load_recording(short_recording)
    estimator = _Estimator(rec.joints[0])
    perception = Perception(rec.intrinsics_obj(), rec.camera_to_world, estimator)
    first = perception.see(rec.depth[0])
    assert estimator.centers == [None] and first.confidence == 0.5
    second = perception.see(rec.depth[1])  # the crop around the first fails, then from scratch
    assert len(estimator.centers) == 3 and estimator.centers[2] is None
    np.testing.assert_allclose(estimator.centers[1], first.joints_cam.mean(axis=0))
    np.testing.assert_array_equal(second.joints_world, first.joints_world)


def test_no_hand_is_a_percept_of_nothing(short_recording):
    rec = load_recording(short_recording)
    perception = Perception(rec.intrinsics_obj(), rec.camera_to_world, _Estimator(None))
    seen = perception.see(rec.depth[0])
    assert seen.joints_cam is None and seen.joints_world is None and seen.confidence is None
