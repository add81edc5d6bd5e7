"""Retargeting onto the TOML hands: identity on the human hand, expected joint signs on
Adroit, pinches, held frames, collision avoidance, the keypoint task's Jacobian, and the SciPy
baseline."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from estimator.skeleton import TIPS
from estimator.synth.prior import PosePrior, family_angles
from teleop.hands import load_robot
from teleop.retarget import Retargeter
from teleop.retarget.baseline import least_squares_ik, qpos_bounds
from teleop.retarget.stream import HumanHand, pose_stream, reference_palm


@pytest.fixture(scope="module")
def human():
    return HumanHand()


def _pose(robot, human, angles):
    frame, origin = reference_palm(robot)
    return human.joints(np.asarray(angles, dtype=np.float64), frame, origin).astype(np.float64)


def _robot_keypoints(retargeter) -> dict[int, np.ndarray]:
    """World positions of the robot's mapped keypoints at the retargeter's configuration."""
    p = retargeter.configuration.data.site_xpos
    return {j: p[s].copy() for j, s in retargeter.robot.keypoint_sites.items()}


def _q(retargeter, name):
    m = retargeter.model
    return retargeter.configuration.q[m.jnt_qposadr[m.joint("robot/" + name).id]]


def test_human_hand_retargets_to_the_identity(human):
    robot = load_robot("human")
    r = Retargeter(robot)
    rng = np.random.default_rng(3)
    for _ in range(3):
        joints = _pose(robot, human, PosePrior().sample(rng, human.hand).angles)
        r.solve(joints)
        got = _robot_keypoints(r)
        err = max(np.linalg.norm(got[j] - joints[j]) for j in got)
        assert err < 0.002, f"{err * 1000:.2f} mm"


def _pinned_wrist(name: str):
    """The hand with the default wrist weights (10, 2): the palm held at the human's, so that
    the fingers alone shape the pose (Adroit's TOML lightens them for grasping)."""
    from dataclasses import replace

    from teleop.hands import RetargetSettings

    robot = load_robot(name)
    defaults = RetargetSettings()
    settings = replace(
        robot.config.retarget,
        wrist_position=defaults.wrist_position,
        wrist_orientation=defaults.wrist_orientation,
    )
    return replace(robot, config=replace(robot.config, retarget=settings))


def test_adroit_open_fist_and_pinch_have_the_expected_joint_signs(human):
    robot = _pinned_wrist("adroit")
    r = Retargeter(robot)
    r.solve(_pose(robot, human, family_angles("open").tolist() + [0, 0]))
    open_flex = [_q(r, f"{f}J{k}") for f in ("FF", "MF", "RF", "LF") for k in (1, 2)]
    r.solve(_pose(robot, human, family_angles("fist").tolist() + [0, 0]))
    fist_flex = [_q(r, f"{f}J{k}") for f in ("FF", "MF", "RF", "LF") for k in (1, 2)]
    assert max(open_flex) < 0.3 and min(fist_flex) > 0.6, (open_flex, fist_flex)
    assert r.collisions() == 0
    pinch = _pose(robot, human, family_angles("pinch").tolist() + [0, 0])
    r.solve(pinch)
    tips = _robot_keypoints(r)
    human_gap = np.linalg.norm(pinch[8] - pinch[4])
    robot_gap = np.linalg.norm(tips[8] - tips[4])
    assert human_gap < 0.03 and robot_gap < human_gap + 0.01, (human_gap, robot_gap)
    assert _q(r, "FFJ2") > 0.2 and _q(r, "THJ3") > 0.2  # index and thumb both flex to meet


def test_collision_limit_keeps_a_fist_apart(human):
    robot = _pinned_wrist("adroit")
    fist = _pose(robot, human, family_angles("fist").tolist() + [0, 0])
    guarded, free = Retargeter(robot), Retargeter(robot, collisions=False)
    guarded.solve(fist)
    free.solve(fist)
    free.collision_pairs = guarded.collision_pairs  # count the same pairs on both
    assert guarded.collisions() == 0
    assert free.collisions() > 0  # without the limit the same fist does interpenetrate


def test_stream_holds_on_nan_and_low_confidence():
    robot = load_robot("adroit")
    stream = pose_stream(robot, 10)
    r = Retargeter(robot)
    good = r.step(stream[0], 1 / 30)
    assert not good.held
    bad = stream[1].copy()
    bad[3, 1] = np.nan
    held = r.step(bad, 1 / 30)
    assert held.held and "non-finite" in held.reason
    np.testing.assert_array_equal(held.qpos, good.qpos)
    low = r.step(stream[1], 1 / 30, confidence=0.05)
    assert low.held and "confidence" in low.reason
    np.testing.assert_array_equal(low.qpos, good.qpos)
    assert r.step(None, 1 / 30).reason == "no hand"
    moved = r.step(stream[2], 1 / 30)
    assert not moved.held and np.abs(moved.qpos - good.qpos).max() > 0


def test_streaming_respects_limits_and_velocity():
    robot = load_robot("quad16")
    r = Retargeter(robot)
    stream = pose_stream(robot, 40, seed=2)
    prev = r.step(stream[0], 1 / 30).qpos
    for joints in stream[1:]:
        q = r.step(joints, 1 / 30).qpos
        assert r.limit_violations() == 0
        assert np.abs(q - prev).max() <= robot.config.retarget.velocity_limit / 30 + 1e-6
        prev = q


def test_the_ik_keeps_to_the_range_the_simulator_lets_a_joint_reach():
    """Adroit's arm slides stop their 10 mm limit margin short of the range's ends in MuJoCo:
    the IK is told the range less that margin, and the robot's own model keeps its range."""
    robot = load_robot("adroit")
    r = Retargeter(robot)
    j = robot.model.joint("robot/ARTy").id
    assert robot.model.jnt_margin[j] == pytest.approx(0.01)
    np.testing.assert_allclose(robot.model.jnt_range[j], [0.0, 0.2])
    np.testing.assert_allclose(r.model.jnt_range[j], [0.01, 0.19])
    stream = pose_stream(robot, 30, seed=3)
    for joints in stream:  # a hand 30 cm below the table pulls the arm to its lowest
        r.step(joints - [0.0, 0.0, 0.3], 1 / 30)
    assert r.configuration.q[robot.model.jnt_qposadr[j]] == pytest.approx(0.01, abs=1e-4)


def test_least_squares_baseline_reaches_the_human_hand_and_keeps_the_limits(human):
    robot = load_robot("human")
    r = Retargeter(robot)
    data = mujoco.MjData(r.model)
    lower, upper = qpos_bounds(r.model)
    joints = _pose(robot, human, PosePrior().sample(np.random.default_rng(5), human.hand).angles)
    assert r.stream_targets(joints, 1 / 30) is None  # first frame: the filter passes it as is
    q, evaluations = least_squares_ik(r, r.model.qpos0, data, (lower, upper))
    r.configuration.update(q)
    got = _robot_keypoints(r)
    err = max(np.linalg.norm(got[j] - joints[j]) for j in got)
    assert err < 0.001, f"{err * 1000:.2f} mm after {evaluations} evaluations"
    assert np.all(q >= lower) and np.all(q <= upper)
    _, again = least_squares_ik(r, q, data, (lower, upper))
    assert again < evaluations  # warm-started at the answer, it has little left to do
    # a target far out of reach: the solution stays inside the joint ranges
    r.keypoints.target[:] += np.array([0.0, 0.0, 1.0])
    q_far, _ = least_squares_ik(r, q, data, (lower, upper))
    assert np.all(q_far >= lower) and np.all(q_far <= upper)
    assert r.limit_violations(q_far) == 0


@pytest.mark.parametrize("hand", ["adroit", "human"])
def test_keypoint_task_jacobian_matches_finite_differences(hand):
    import mink

    r = Retargeter(load_robot(hand))
    model = r.model
    rng = np.random.default_rng(0)
    q = model.qpos0.copy()
    mujoco.mj_integratePos(model, q, 0.3 * rng.normal(size=model.nv), 1.0)
    configuration = mink.Configuration(model, q)
    eps = 1e-6
    tasks = [t for t in (r.keypoints, r.pinch) if t is not None]
    assert len(tasks) == 2  # positions of sites, and differences of two sites
    for task in tasks:
        task.set_targets(0.1 * rng.normal(size=task.target.shape), np.ones(len(task.target)))
        error = task.compute_error(configuration)  # (3k,)
        jac = task.compute_jacobian(configuration)  # (3k, nv)
        fd = np.empty_like(jac)
        for k in range(model.nv):
            dq = np.zeros(model.nv)
            dq[k] = eps
            qk = configuration.q.copy()
            mujoco.mj_integratePos(model, qk, dq, 1.0)
            fd[:, k] = (task.compute_error(mink.Configuration(model, qk)) - error) / eps
        np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-5)


@pytest.mark.parametrize("hand", ["adroit", "quad16"])
def test_every_pair_of_configured_fingers_is_kept_apart_whatever_the_table_order(hand):
    import dataclasses

    robot = load_robot(hand)
    fingers = robot.config.fingers
    reordered = dataclasses.replace(robot.config, fingers=dict(reversed(fingers.items())))

    def pairs(config):
        r = Retargeter(dataclasses.replace(robot, config=config))
        return {frozenset((frozenset(a), frozenset(b))) for a, b in r.collision_pairs}

    found = pairs(robot.config)
    n = len(fingers)
    assert len(found) == n * (n - 1) // 2 + robot.config.table_collision  # + fingers vs table
    assert pairs(reordered) == found


def _palm_gap(r: Retargeter) -> float:
    """The least distance (m) between the palm body's geoms and the obstacle's, at the
    retargeter's configuration (negative: inside)."""
    m, d = r.model, r.configuration.data
    palm = m.body("robot/" + r.config.palm).id
    obstacle = m.body("object").id
    palm_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == palm and m.geom_contype[g]]
    own = [g for g in range(m.ngeom) if m.geom_bodyid[g] == obstacle]
    fromto = np.zeros(6)
    return min(mujoco.mj_geomDistance(m, d, a, b, 0.2, fromto) for a in palm_geoms for b in own)


def _finger_gap(r: Retargeter) -> float:
    """The least distance (m) between the ``[collision.fingers]`` geoms and the obstacle's."""
    m, d = r.model, r.configuration.data
    bodies = {m.body("robot/" + b).id for names in r.config.fingers.values() for b in names}
    fingers = [g for g in range(m.ngeom) if m.geom_bodyid[g] in bodies and m.geom_contype[g]]
    own = [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body("object").id]
    fromto = np.zeros(6)
    return min(mujoco.mj_geomDistance(m, d, a, b, 0.2, fromto) for a in fingers for b in own)


def _fist_and_ball(human):
    """Adroit with a 4 mm finger margin and ``sphere_007`` as its obstacle, a fist's human
    joints, and where the fist's fingertips meet."""
    from dataclasses import replace

    from estimator.objects import load_object
    from teleop.hands import robot_with_object

    config = load_robot("adroit").config
    config = replace(config, retarget=replace(config.retarget, finger_margin=0.004))
    robot = robot_with_object(config, load_object("sphere_007", None))
    closed = _pose(robot, human, family_angles("fist").tolist() + [0, 0])
    probe = Retargeter(robot, obstacle="object")
    probe.solve(closed)
    sites = [robot.keypoint_sites[j] for j in TIPS if j in robot.keypoint_sites]
    return robot, closed, np.mean(probe.configuration.data.site_xpos[sites], axis=0)


def test_the_ik_keeps_the_fingers_off_the_object_with_a_finger_margin(human):
    """``[retarget] finger_margin``: a hand that closes into a fist around a ball puts Adroit's
    fingers into it, unless the IK keeps them off; the palm, with no margin of its own, is not
    kept off."""
    robot, closed, centre = _fist_and_ball(human)
    open_hand = _pose(robot, human, family_angles("open").tolist() + [0, 0])
    ball = np.r_[centre, 1.0, 0.0, 0.0, 0.0]  # where the closed fingers meet
    gaps = {}
    for keep in (True, False):
        r = Retargeter(robot, obstacle="object")
        r.solve(open_hand)
        r.keep_off(ball)
        assert _finger_gap(r) > 0.005  # the open hand clears it
        r.keep_off(ball if keep else None)
        for _ in range(60):
            r.step(closed, 1 / 30)
        r.keep_off(ball)  # poses the obstacle for the measure
        gaps[keep] = _finger_gap(r)
        assert r.palm_gap() is None  # no palm margin: the palm is not kept off
    assert gaps[True] > 0.003, gaps
    assert gaps[False] < 0.0, gaps


def test_the_ik_backs_the_fingers_out_of_an_object_that_came_to_them(human):
    """``teleop.retarget.keep_off``: a ball that rolls into the kept-off fingers of a fist is
    left, the fingers backing out to their margin, where mink's limit alone would hold them
    inside it."""
    robot, closed, centre = _fist_and_ball(human)
    gaps = {}
    for push in (True, False):
        r = Retargeter(robot, obstacle="object")
        r.solve(closed)
        for limit in r._obstacle.limits:
            limit.push = push
        ball = np.r_[centre + [0.0, 0.0, 0.2], 1.0, 0.0, 0.0, 0.0]  # far off the fingers
        r.keep_off(ball)
        assert _finger_gap(r) > 0.05
        r.keep_off(np.r_[centre, 1.0, 0.0, 0.0, 0.0])  # it rolled into the closed fingers
        assert _finger_gap(r) < -0.005
        for _ in range(30):
            r.step(closed, 1 / 30)
        gaps[push] = _finger_gap(r)
        assert r.keep_off_relaxed == 0
    assert gaps[True] > 0.003, gaps
    assert gaps[False] < -0.005, gaps


def test_fingers_kept_off_by_their_own_joints_bend_back_where_the_object_came(human):
    """``finger_keep_off = "fingers"``: the keep-off's rows of the QP bound the gap's rate
    through the joints below the palm body alone, as with every joint free there, and nothing
    through the arm and wrist; a ball that came 4 mm into a pinching finger is still backed out
    of, by the fingers."""
    from dataclasses import replace

    from estimator.objects import load_object
    from teleop.hands import robot_with_object

    rows, gaps = {}, {}
    for how in ("hand", "fingers"):
        config = load_robot("adroit").config
        settings = replace(config.retarget, finger_margin=0.003, finger_keep_off=how)
        robot = robot_with_object(replace(config, retarget=settings), load_object("sphere_001"))
        pinch = _pose(robot, human, family_angles("pinch").tolist() + [0, 0])
        r = Retargeter(robot, obstacle="object")
        r.solve(pinch)
        d = r.configuration.data
        tip = d.site_xpos[robot.keypoint_sites[TIPS[1]]]
        down = d.site_xmat[r.model.site("robot/retarget_palm").id].reshape(3, 3)[:, 2]
        lo, hi = 0.0, 0.1  # how far along the palm's normal the ball is 4 mm into the finger
        for _ in range(40):
            mid = (lo + hi) / 2
            r.keep_off(np.r_[tip + down * mid, 1.0, 0.0, 0.0, 0.0])
            lo, hi = (mid, hi) if _finger_gap(r) < -0.004 else (lo, mid)
        rows[how] = r._obstacle.finger_limit.compute_qp_inequalities(r.configuration, 1 / 30).G
        for _ in range(30):
            r.step(pinch, 1 / 30)
        gaps[how] = _finger_gap(r)
    arm = r._obstacle.finger_limit.fixed
    assert arm.sum() == 8  # Adroit's six arm joints and two wrist joints
    assert np.abs(rows["hand"][:, arm]).max() > 0.1  # the arm moves the fingers too
    assert not rows["fingers"][:, arm].any()
    assert np.allclose(rows["fingers"][:, ~arm], rows["hand"][:, ~arm])
    assert min(gaps.values()) > 0.0015, gaps  # out of the ball, most of the way to the margin


def test_an_ik_that_cannot_back_out_holds_instead(human, monkeypatch):
    """Where backing out of the margin is infeasible (here: asked 10^4 times faster than the
    velocity limit allows), the iteration falls back on mink's bound, counted, instead of
    failing."""
    import teleop.retarget.retargeter as retargeter

    robot, closed, centre = _fist_and_ball(human)
    r = Retargeter(robot, obstacle="object")
    r.solve(closed)
    r.keep_off(np.r_[centre, 1.0, 0.0, 0.0, 0.0])
    inside = _finger_gap(r)
    monkeypatch.setattr(retargeter, "OBSTACLE_GAIN", 1e4)
    for _ in range(3):
        r.step(closed, 1 / 30)
    assert r.keep_off_relaxed == 3
    assert _finger_gap(r) >= inside - 1e-4  # mink's bound: no deeper


def test_a_frame_whose_qp_has_no_solution_holds_the_last_pose(human, monkeypatch):
    """An infeasible QP holds the stream's last pose, with its reason, and makes ``solve`` fail
    in one line, instead of raising from inside mink."""
    import mink

    import teleop.retarget.retargeter as retargeter
    from teleop import TeleopError

    robot = load_robot("adroit")
    open_hand = _pose(robot, human, family_angles("open").tolist() + [0, 0])
    closed = _pose(robot, human, family_angles("fist").tolist() + [0, 0])
    r = Retargeter(robot)
    first = r.step(open_hand, 1 / 30).qpos

    def infeasible(*args, **kwargs):
        raise mink.NoSolutionFound("daqp")

    monkeypatch.setattr(retargeter.mink, "solve_ik", infeasible)
    out = r.step(closed, 1 / 30)
    assert out.held and out.reason == retargeter.NO_SOLUTION
    assert np.array_equal(out.qpos, first) and np.array_equal(r.configuration.q, first)
    with pytest.raises(TeleopError, match="no solution"):
        r.solve(closed)


def test_the_ik_keeps_the_palm_off_the_object_until_told_not_to(human):
    """``[retarget] palm_margin``: a human hand that lowers 5 cm onto a box takes quad16's big
    palm into it, unless the IK has the box as an obstacle."""
    from dataclasses import replace

    from estimator.objects import load_object
    from teleop.hands import robot_with_object

    config = load_robot("quad16").config
    config = replace(config, retarget=replace(config.retarget, palm_margin=0.005))
    robot = robot_with_object(config, load_object("box_001", None))
    above = _pose(robot, human, family_angles("open").tolist() + [0, 0])
    lowered = above - [0.0, 0.0, 0.05]
    probe = Retargeter(robot, obstacle="object")
    probe.solve(above)
    palm = probe.configuration.data.xpos[probe.model.body("robot/" + config.palm).id]
    box = np.r_[palm - [0.0, 0.0, 0.06], 1.0, 0.0, 0.0, 0.0]  # under the palm, clear of it
    gaps = {}
    for keep in (True, False):
        r = Retargeter(robot, obstacle="object")
        r.solve(above)
        r.keep_off(box)  # poses the obstacle, for the gap's measure too
        assert _palm_gap(r) > 0.01
        r.keep_off(box if keep else None)
        for _ in range(60):
            r.step(lowered, 1 / 30)
        gaps[keep] = _palm_gap(r)
    assert gaps[True] > 0.004, gaps  # the margin, to the solver's tolerance
    assert gaps[False] < 0.0, gaps  # the same motion without it goes in
