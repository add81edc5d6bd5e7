"""Grasp quality measures on cases whose answer is known."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from teleop.grasp_eval import Grasp, contact_wrenches, evaluate, ferrari_canny
from teleop.hands import load_robot
from teleop.retarget import reference_palm
from teleop.sim import RobotScene

OPPOSED = (np.array([[0.03, 0.0, 0.0], [-0.03, 0.0, 0.0]]),
           np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))  # normals into the box


def _q1(points, normals, torsion=0.005, mu=0.5, centre=None, rotation=None):
    n = len(points)
    centre = np.zeros(3) if centre is None else centre
    return ferrari_canny(contact_wrenches(points, normals, np.full(n, mu), centre, 0.05,
                                          np.full(n, torsion), rotation=rotation))


def test_two_opposed_fingertips_on_a_box_hold():
    assert _q1(*OPPOSED) > 0.05


def test_point_contacts_without_torsion_cannot_resist_a_twist_about_their_line():
    assert _q1(*OPPOSED, torsion=0.0) == 0.0


def test_one_contact_or_one_face_gives_zero():
    points, normals = OPPOSED
    assert _q1(points[:1], normals[:1]) == 0.0
    face = np.array([[0.03, 0.01, 0.01], [0.03, -0.01, 0.01], [0.03, 0.0, -0.01]])
    assert _q1(face, np.tile([-1.0, 0.0, 0.0], (3, 1))) == 0.0


def test_q1_does_not_depend_on_the_objects_pose_in_the_world():
    rng = np.random.default_rng(0)
    points = np.array([[0.03, 0.01, 0.0], [-0.03, -0.01, 0.005], [0.0, 0.03, 0.0]])
    normals = -points / np.linalg.norm(points, axis=1, keepdims=True)
    base = _q1(points, normals)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, q)
    rot = rot.reshape(3, 3)
    shift = np.array([0.4, -0.2, 0.7])
    moved = _q1(points @ rot.T + shift, normals @ rot.T, centre=shift, rotation=rot)
    assert base > 0 and moved == pytest.approx(base, rel=1e-6)


def _grasp_at(object_pose):
    scene = RobotScene("adroit")
    names = tuple(scene.joint_names)
    q = scene.data.qpos[scene.actuated_qpos].copy()
    return Grasp("adroit", "box_001", np.asarray(object_pose, dtype=np.float64), names, q, q,
                 "test")


def test_an_object_inside_the_palm_reports_its_penetration():
    frame, origin = reference_palm(load_robot("adroit"))
    inside = origin + frame @ np.array([0.05, 0.0, 0.0])  # in the palm, 5 cm from the wrist
    result = evaluate(_grasp_at(np.r_[inside, 1, 0, 0, 0]), duration=0.2)
    assert result["penetration_m"] > 0.005


def test_an_untouched_object_fails_the_lift():
    result = evaluate(_grasp_at([0.3, 0.3, 0.06, 1, 0, 0, 0]), duration=0.2)
    assert result["contacts"] == 0 and result["q1"] == 0.0
    assert not result["lift"]["success"] and not result["disturbance"]["success"]
