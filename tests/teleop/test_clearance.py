"""The palm clearance backs the hand off an object its palm meets before the grip engages,
leaving the fingertips where the human's are."""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from estimator.objects import load_object
from estimator.skeleton import TIPS
from teleop.clearance import MAX_SHIFT, NEAR, STEP, PalmClearance

BOX = load_object("box_001", None)
POSE = np.array([0.0, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0])
UP = np.array([0.0, 0.0, 1.0])
TOP = POSE[2] + 0.02  # the scene's object: a 4 cm cube at POSE


class _Scene:
    """A palm and a finger over a free cube, each put into it or away from it by the test."""

    def __init__(self):
        spec = mujoco.MjSpec()
        cube = spec.worldbody.add_body(name="object", pos=POSE[:3])
        cube.add_freejoint()
        cube.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.02, 0.02])
        for name in ("robot/palm", "robot/distal"):
            spec.worldbody.add_body(name=name, pos=[0, 0, 1]).add_geom(
                type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.01, 0.01, 0.01]
            )
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.object = self.model.body("object").id
        self.robot = SimpleNamespace(config=SimpleNamespace(palm="palm"))
        self.touch()

    def touch(self, *bodies: str) -> None:
        """``bodies`` 5 mm into the cube's top, the others far above it."""
        for name in ("robot/palm", "robot/distal"):
            z = TOP + 0.005 if name in bodies else 1.0
            self.model.body(name).pos[:] = [0.0, 0.0, z]
        mujoco.mj_forward(self.model, self.data)

    def object_pose(self):
        return POSE


def _hand(height: float) -> np.ndarray:
    return np.tile(POSE[:3] + [0.0, 0.0, height], (21, 1))


def test_a_palm_contact_lifts_all_but_the_fingertips():
    scene = _Scene()
    clear = PalmClearance(scene, BOX, rest_height=POSE[2])
    joints = _hand(0.05)
    scene.touch("robot/palm")
    assert scene.data.ncon > 0
    out = clear(joints, engaged=False)
    moved = np.ones(21, dtype=bool)
    moved[list(TIPS)] = False
    assert out[moved] - joints[moved] == pytest.approx(np.tile(STEP * UP, (moved.sum(), 1)))
    assert out[list(TIPS)] == pytest.approx(joints[list(TIPS)])
    assert clear.figures()["frames_cleared"] == 1


def test_a_finger_contact_does_not_count_and_the_shift_is_capped():
    """Fingers touch what they grasp: only the palm is kept off."""
    scene = _Scene()
    clear = PalmClearance(scene, BOX, rest_height=POSE[2])
    scene.touch("robot/distal")
    assert scene.data.ncon > 0
    assert clear(_hand(0.05), engaged=False)[0] == pytest.approx(_hand(0.05)[0])
    scene.touch("robot/palm", "robot/distal")
    for _ in range(round(2 * MAX_SHIFT / STEP)):
        out = clear(_hand(0.05), engaged=False)
    assert out[0] - _hand(0.05)[0] == pytest.approx(MAX_SHIFT * UP)


def test_the_shift_is_held_while_gripped_and_near_and_returns_when_far():
    scene = _Scene()
    clear = PalmClearance(scene, BOX, rest_height=POSE[2])
    scene.touch("robot/palm")
    clear(_hand(0.05), engaged=False)
    held = clear(_hand(0.05), engaged=True)  # gripped: the contact no longer pushes
    assert held[0] - _hand(0.05)[0] == pytest.approx(STEP * UP)
    scene.touch()
    near = clear(_hand(0.05), engaged=False)  # no contact, fingertips near: kept
    assert near[0] - _hand(0.05)[0] == pytest.approx(STEP * UP)
    far = clear(_hand(NEAR + 0.1), engaged=False)  # the hand left: it returns
    assert np.linalg.norm(far[0] - _hand(NEAR + 0.1)[0]) < STEP
    assert clear(None, engaged=False) is None
    nan = np.full((21, 3), np.nan)
    assert np.isnan(clear(nan, engaged=False)).all()
