"""Perception: the table cut, the camera -> world change, and looking again from scratch when
the crop around the last estimate has no hand."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.camera import depth_mm_to_m
from estimator.errors import EstimatorError
from teleop.perception import Perception, ShapeHold, cut_table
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


def _on_object(rec, t, points_cam):
    """Which camera-frame points lie within 6 mm of the recording's object at frame ``t``."""
    import mujoco

    from estimator.camera import transform_points
    from estimator.objects import load_object

    pose = np.array(rec.meta["object_poses"][t])
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, pose[3:])
    local = (transform_points(rec.camera_to_world, points_cam.astype(np.float64)) - pose[:3]) @ (
        rot.reshape(3, 3)
    )
    inside = np.zeros(len(local), bool)
    for planes in load_object(rec.meta["object"]["name"], None).planes:
        inside |= (local @ planes[:, :3].T + planes[:, 3]).max(axis=1) < 0.006
    return inside


def test_separation_cuts_the_object_apart_from_the_hand_and_keeps_the_hand(short_recording):
    from estimator.infer import SEPARATIONS, HandPoseEstimator, separate
    from estimator.skeleton import PALM

    rec = load_recording(short_recording)
    k, estimator = rec.intrinsics_obj(), HandPoseEstimator.from_checkpoint(threads=1)
    approach = [t for t, p in enumerate(rec.meta["phases"]) if p == "approach"]
    for t in approach[1:]:
        depth = cut_table(depth_mm_to_m(rec.depth[t]), k, rec.camera_to_world)
        found = estimator.find_hand(depth, k, rec.joints[t - 1].mean(axis=0))
        kept = separate(found, rec.joints[t - 1][list(PALM)], k, SEPARATIONS["grow"])
        crop_object, kept_object = _on_object(rec, t, found.points), _on_object(rec, t, kept.points)
        assert kept_object.sum() <= 0.05 * crop_object.sum()
        assert (~kept_object).sum() >= 0.9 * (~crop_object).sum()
    assert crop_object.sum() > 50  # the crop held the object at the end of the approach


def test_a_separation_runs_on_every_tracked_frame(short_recording):
    from estimator.infer import SEPARATIONS, HandPoseEstimator

    rec = load_recording(short_recording)
    estimator = HandPoseEstimator.from_checkpoint(threads=1)
    plain = Perception(rec.intrinsics_obj(), rec.camera_to_world, estimator)
    grown = Perception(rec.intrinsics_obj(), rec.camera_to_world, estimator, SEPARATIONS["grow"])
    seen = [(plain.see(rec.depth[t]), grown.see(rec.depth[t])) for t in range(4)]
    np.testing.assert_array_equal(seen[0][0].joints_cam, seen[0][1].joints_cam)  # nothing yet
    assert len(grown.separation_s) == 3 and plain.separation_s == []
    assert all(np.isfinite(b.joints_world).all() for _, b in seen)


def test_an_unknown_separation_is_refused():
    from teleop import TeleopError
    from teleop.perception import separation_named

    assert separation_named("none") is None
    with pytest.raises(TeleopError, match="--separation must be one of none, grow"):
        separation_named("sideways")


def test_resampling_averages_draws_of_the_input_points(short_recording):
    from estimator.infer import HandPoseEstimator

    rec = load_recording(short_recording)
    k = rec.intrinsics_obj()
    one = HandPoseEstimator.from_checkpoint(threads=1)
    four = HandPoseEstimator.from_checkpoint(threads=1, resamples=4)
    cloud = one.find_hand(cut_table(depth_mm_to_m(rec.depth[0]), k, rec.camera_to_world), k).points
    a, b = one.predict_points([cloud])[0], four.predict_points([cloud])[0]
    # The first of the four draws is the single draw: its input cloud is the same points.
    np.testing.assert_array_equal(a.points, b.points)
    assert abs(b.confidence - a.confidence) < 0.2  # a mean of four draws' confidences
    # The average differs from one draw, by the few mm that point sampling moves the joints.
    shift = np.linalg.norm(a.joints - b.joints, axis=1)
    assert 1e-5 < shift.mean() < 0.01
    draws = [one.predict_points([cloud], seed=s)[0].joints for s in range(3)]
    assert np.linalg.norm(draws[0] - draws[1], axis=1).mean() > 1e-5  # seeds draw differently
    with pytest.raises(EstimatorError, match="resamples must be a positive integer"):
        HandPoseEstimator.from_checkpoint(threads=1, resamples=0)


def test_an_unsure_frame_keeps_the_last_sure_shape_at_its_own_palm():
    rng = np.random.default_rng(0)
    sure, unsure = rng.normal(0.0, 0.05, (2, 21, 3))
    hold = ShapeHold(0.3)
    assert hold(unsure, 0.1) is unsure  # nothing sure yet: as given
    assert hold(sure, 0.6) is sure
    moved = hold(unsure, 0.2)
    palm = [0, 5, 9, 13, 17]  # the wrist and the four finger MCPs
    assert moved[palm].mean(axis=0) == pytest.approx(unsure[palm].mean(axis=0))
    assert moved - moved[0] == pytest.approx(sure - sure[0])  # the sure frame's shape
    assert hold.frames == 1
    assert hold(None, None) is None and hold(unsure, None) is unsure  # no hand; given joints
    assert ShapeHold(0.0)(unsure, 0.01) is unsure  # off
