"""The IK keeps the joint couplings a hand's MJCF declares (teleop.retarget.coupling)."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

from teleop.hands import load_robot
from teleop.retarget import Retargeter
from teleop.retarget.coupling import TendonLimit, coupling_violation, couplings
from teleop.retarget.stream import pose_stream


@pytest.mark.parametrize("hand, prefix", [("adroit", ""), ("shadow", "robot0:")])
def test_the_shadow_hands_declare_their_four_distal_couplings(hand, prefix):
    found = couplings(load_robot(hand).model)
    assert [c.name for c in found] == [f"robot/{prefix}T_{f}J1c" for f in ("FF", "MF", "RF", "LF")]
    for c in found:
        np.testing.assert_allclose(c.coef, [0.00705, -0.00805])
        assert (c.lo, c.hi) == (-0.001, 0.001)


def test_the_other_hands_declare_none():
    # single-joint tendons whose range the joint's own range already keeps add no row
    assert couplings(load_robot("quad16").model) == []
    assert couplings(load_robot("human").model) == []


def test_violation_is_the_tendon_length_outside_its_range():
    found = couplings(load_robot("adroit").model)
    q = np.zeros(load_robot("adroit").model.nq)
    assert np.all(coupling_violation(found, q) == 0)
    c = found[0]
    q[c.qpos[0]] = 1.0  # J0 bent alone: 7.05 mm of tendon, 6.05 mm past its +1 mm
    np.testing.assert_allclose(coupling_violation(found, q), [0.00605, 0, 0, 0], atol=1e-12)


def test_limit_rows_are_the_tendon_lengths_gradient():
    """G dq is the change of each tendon's length (MuJoCo's own ten_length) for a small dq."""
    model = load_robot("adroit").model
    limit = TendonLimit(model)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    dq = rng.normal(scale=1e-4, size=model.nv)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, c.name) for c in limit.couplings]
    mujoco.mj_forward(model, data)
    G = limit.compute_qp_inequalities(mink.Configuration(model, data.qpos), 1 / 30).G
    before = data.ten_length[ids].copy()
    mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
    mujoco.mj_forward(model, data)
    n = len(ids)
    np.testing.assert_allclose(G[:n] @ dq, data.ten_length[ids] - before, atol=1e-12)
    np.testing.assert_array_equal(G[n:], -G[:n])


@pytest.mark.parametrize("gain", [0.0, 1.5])
def test_gain_outside_the_unit_interval_is_refused(gain):
    with pytest.raises(ValueError, match="gain"):
        TendonLimit(load_robot("adroit").model, gain=gain)


@pytest.mark.parametrize("hand", ["adroit", "shadow"])
def test_streamed_retargeting_keeps_every_coupling(hand):
    robot = load_robot(hand)
    r = Retargeter(robot)
    stream = pose_stream(robot, 60, seed=3)
    for joints in stream:
        r.step(joints, 1 / 30)
        assert r.coupling_violations() == 0
        assert r.coupling_errors_deg().max() <= 0.5
    r.solve(stream[-1])
    assert r.coupling_violations() == 0


@pytest.mark.parametrize("hand", ["shadow", "adroit"])
def test_a_state_of_the_actuated_joints_puts_the_coupled_ones_where_the_coupling_holds(hand):
    """Shadow's distal joints have no servo: a grasp set up from its actuated joints alone would
    hold them straight, its fingertips through what they held (``RobotScene.set_actuated``)."""
    from teleop.sim import RobotScene

    scene = RobotScene(hand, settle=0.0)
    m, d = scene.model, scene.data
    coupled = couplings(m)
    names = scene.joint_names
    q = d.qpos[scene.actuated_qpos].copy()
    for i, name in enumerate(names):
        if name.endswith("J1") and name.split("/")[-1].removeprefix("robot0:")[:2] != "TH":
            q[i] = 1.0  # the middle joints bent; the distal ones must follow
    d.qpos[:] = 0.0
    scene.set_actuated(q)
    np.testing.assert_allclose(d.qpos[scene.actuated_qpos], q)
    distal = [c.qpos[0] for c in coupled]
    if hand == "shadow":  # J0 has no servo: set from J1 by the coupling
        assert np.all(coupling_violation(coupled, d.qpos) < 1e-9)
        np.testing.assert_allclose(d.qpos[distal], 1.0 * 0.00805 / 0.00705)
    else:  # Adroit's J0 has a servo of its own: kept as given
        assert set(distal) <= set(scene.actuated_qpos)
        np.testing.assert_allclose(d.qpos[distal], 0.0)
