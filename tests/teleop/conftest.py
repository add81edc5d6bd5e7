"""Fixtures shared by the teleop tests."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.objects import load_object
from teleop.record_synthetic import record
from teleop.recording import Recording, save_recording


@pytest.fixture(scope="package")
def short_recording(tmp_path_factory):
    """About 30 frames of the hand reaching for, grasping and lifting a mug."""
    path = tmp_path_factory.mktemp("rec") / "short.npz"
    save_recording(record(load_object("mug_001", None), seed=0, time_scale=0.3), path)
    return path


def tiny_recording(joints: bool = True, pose: bool = True, phases: bool = True) -> Recording:
    """A three-frame 8x8 recording of nothing, with (or without) true joints, a camera pose and
    phases: enough for the commands that check and read recordings."""
    frames = 3
    rng = np.random.default_rng(0)
    return Recording(
        depth=np.zeros((frames, 8, 8), np.uint16),
        intrinsics=np.array([10.0, 10.0, 3.5, 3.5]),
        timestamps=np.arange(frames) / 30.0,
        joints=(rng.normal(0.0, 0.05, (frames, 21, 3)) + [0.0, 0.0, 0.5]).astype(np.float32)
        if joints
        else None,
        camera_to_world=np.eye(4) if pose else None,
        meta={
            "object": {"name": "x", "split": "train"},
            **({"phases": ["approach"] * frames} if phases else {}),
        },
    )


@pytest.fixture
def tiny():
    """``tiny_recording``, for tests to call with their flags."""
    return tiny_recording
