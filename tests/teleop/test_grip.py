"""The grip presses only where two of the human's fingertips touch the object."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.objects import load_object
from estimator.skeleton import FINGER_CHAINS, TIPS
from teleop import TeleopError
from teleop.grip import Grip, ObjectProximity
from teleop.hands import GripSettings

BOX = load_object("box_001", None)
POSE = np.array([0.1, 0.2, 0.05, 1.0, 0.0, 0.0, 0.0])
THUMB = TIPS.index(FINGER_CHAINS["thumb"][-1])
SETTINGS = GripSettings(squeeze=0.3, close={"a": 1.0, "b": -1.0}, ramp=0.1)


def _joints(tip_distance: dict[int, float]) -> np.ndarray:
    """21 joints far above the box, with the named tips that far outside its +x face."""
    joints = np.tile(POSE[:3] + [0.0, 0.0, 0.3], (21, 1))
    half = BOX.meshes[0].bounds[1][0]
    for k, d in tip_distance.items():
        joints[TIPS[k]] = POSE[:3] + [half + d, 0.0, 0.0]
    return joints


def test_distances_to_the_surface_are_signed():
    half = BOX.meshes[0].bounds[1][0]
    points = POSE[:3] + np.array([[half + 0.02, 0, 0], [half - 0.005, 0, 0], [0, 0, 1.0]])
    d = ObjectProximity(BOX).distances(points, POSE)
    assert d[0] == pytest.approx(0.02, abs=1e-4) and d[1] < 0 and d[2] == pytest.approx(0.2)


def test_it_engages_on_thumb_and_finger_ramps_in_and_lets_go():
    grip = Grip(SETTINGS, BOX, ["robot/a", "robot/b", "robot/c"])
    assert not grip.offsets(_joints({THUMB: 0.005}), POSE, 0.05).any()  # one fingertip
    assert not grip.offsets(_joints({1: 0.005, 2: 0.02}), POSE, 0.05).any()  # one near
    half = grip.offsets(_joints({THUMB: 0.005, 1: 0.005}), POSE, 0.05)
    assert half == pytest.approx([0.15, -0.15, 0.0])  # half-way through the ramp
    full = grip.offsets(_joints({THUMB: 0.03, 1: 0.005}), POSE, 0.05)  # within release
    assert full == pytest.approx([0.3, -0.3, 0.0])
    assert not grip.offsets(_joints({THUMB: 0.06, 1: 0.005}), POSE, 0.05).any()  # let go
    assert grip.offsets(_joints({1: 0.005, 2: 0.005}), POSE, 0.05).any()  # two fingers
    assert not grip.offsets(None, POSE, 0.05).any()
    assert grip.frames_engaged == 3


def test_a_close_joint_the_hand_lacks_is_one_line():
    with pytest.raises(TeleopError, match=r"h\.toml: grip\.close names joints .*'b'"):
        Grip(SETTINGS, BOX, ["robot/a"], "h.toml")


def test_the_human_hand_lifts_with_its_grip_and_not_without(tmp_path):
    from estimator.resources import asset_path
    from teleop.run import run

    demo = asset_path("recordings", "demo.npz")
    got = {
        grip: run(
            str(demo),
            "human",
            str(tmp_path / str(grip)),
            video=False,
            source="truth",
            progress=False,
            grip=grip,
        )
        for grip in (True, False)
    }
    assert got[True]["grip_frames"] > 0 and got[False]["grip_frames"] == 0
    assert got[True]["grasp_success"] and not got[False]["grasp_success"]
