"""The robot scene: a simulation that diverges is detected, reset and reported."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.objects import ObjectLibrary
from teleop.sim import MAX_JOINT_SPEED, NOSLIP_ITERATIONS, RobotScene


@pytest.fixture(scope="module")
def scene():
    return RobotScene("adroit", ObjectLibrary.procedural().get("mug_001"))


def _finger_dof(scene: RobotScene) -> int:
    m = scene.model
    actuator = scene.actuated[-1][0]  # the last servo drives a finger joint
    return int(m.jnt_dofadr[m.actuator_trnid[actuator, 0]])


def _corrupt_nan_qpos(scene):
    scene.data.qpos[0] = np.nan


def _corrupt_exploding_velocity(scene):
    scene.data.qvel[_finger_dof(scene)] = 1e8  # MuJoCo finds the accelerations it causes bad


def _corrupt_fast_finger(scene):
    scene.data.qvel[_finger_dof(scene)] = 1e4  # finite, and below what MuJoCo calls bad


def _corrupt_flung_object(scene):
    dof = scene.model.jnt_dofadr[scene.model.body_jntadr[scene.object]]
    scene.data.qvel[dof : dof + 3] = [0.0, 0.0, 100.0]


@pytest.mark.parametrize(
    ("corrupt", "reason"),
    [
        (_corrupt_nan_qpos, "mjWARN_BADQPOS"),
        (_corrupt_exploding_velocity, "mjWARN_BADQACC"),
        (_corrupt_fast_finger, "rad/s or m/s"),
        (_corrupt_flung_object, "object flung"),
    ],
)
def test_a_diverged_step_is_detected_reset_and_reported(scene, corrupt, reason):
    targets = scene.data.qpos[scene.actuated_qpos].copy()
    assert scene.step(targets, 1 / 30) and scene.divergence is None
    good = scene.data.qpos.copy(), scene.data.qvel.copy(), scene.data.time
    corrupt(scene)
    assert not scene.step(targets, 1 / 30)
    assert reason in scene.divergence
    # back in the last good state, not in the model's defaults where MuJoCo's reset put it
    np.testing.assert_array_equal(scene.data.qpos, good[0])
    np.testing.assert_array_equal(scene.data.qvel, good[1])
    assert scene.data.time == good[2]
    assert scene.step(targets, 1 / 30) and scene.divergence is None  # and it goes on


def test_full_range_jumps_of_every_servo_are_not_a_divergence(scene):
    m = scene.model
    low, high = m.jnt_range[[m.actuator_trnid[a, 0] for a, _, _ in scene.actuated]].T
    rng = np.random.default_rng(0)
    fastest = 0.0
    for _ in range(6):
        targets = rng.uniform(low, high)
        for _ in range(10):
            assert scene.step(targets, 1 / 30), scene.divergence
            fastest = max(fastest, float(np.abs(scene.data.qvel).max()))
    assert 1.0 < fastest < MAX_JOINT_SPEED / 10


def test_the_thumb_or_the_palm_on_the_object_opposes_the_fingers(scene, monkeypatch):
    """``opposes``: a robot body of the thumb, or of no finger (``[collision.fingers]``),
    touches the object; the other fingers alone do not."""
    from teleop.hands import PREFIX

    m = scene.model

    def touching(*bodies: str) -> bool:
        geoms = [int(m.body(PREFIX + b).geomadr[0]) for b in bodies]
        contacts = [(i, None, g, 1.0) for i, g in enumerate(geoms)]
        monkeypatch.setattr(scene, "robot_object_contacts", lambda: iter(contacts))
        return scene.opposes()

    assert not touching() and not touching("ffdistal", "mfmiddle")
    assert touching("thdistal") and touching("palm") and touching("ffdistal", "thmiddle")


def test_the_robot_starts_at_rest_where_it_touches_nothing():
    """``start_at`` puts the robot at its targets, held there by its servos; where that pose
    reaches into the object, the robot stays where it was."""
    from teleop.hands import PREFIX

    mug = ObjectLibrary.procedural().get("mug_001")
    scene = RobotScene("adroit", mug)
    names = scene.joint_names
    targets = scene.data.qpos[scene.actuated_qpos].copy()
    targets[names.index(PREFIX + "ARTz")] += 0.05  # the arm 5 cm up
    targets[names.index(PREFIX + "FFJ2")] = 0.8  # the index finger bent
    assert scene.start_at(targets)
    assert scene.data.qpos[scene.actuated_qpos] == pytest.approx(targets)
    assert scene.step(targets, 0.5)
    assert np.abs(scene.data.qpos[scene.actuated_qpos] - targets).max() < 0.01  # held there
    palm = scene.data.xpos[scene.model.body(PREFIX + "palm").id].copy()
    in_palm = RobotScene("adroit", mug, np.r_[palm, 1.0, 0.0, 0.0, 0.0], settle=0.0)
    home = in_palm.data.qpos.copy()
    assert not in_palm.start_at(targets)
    assert in_palm.data.qpos == pytest.approx(home)


def _pushed_box(noslip: int, share: float) -> float:
    """How far (m) a flat box resting on the table slides in 1 s under a horizontal force of
    ``share`` times what its friction holds (mu m g, mu = 1), with ``noslip`` iterations."""
    import mujoco

    from estimator.resources import scene_path

    spec = mujoco.MjSpec.from_file(str(scene_path("table.xml")))
    box = ObjectLibrary.procedural().get("box_001")  # 8.6 x 5.6 x 3.2 cm: it slides, not tips
    box.add_to_spec(spec, "object").pos = [0.0, 0.0, 0.03]
    m = spec.compile()
    m.opt.noslip_iterations = noslip
    d = mujoco.MjData(m)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
    mujoco.mj_step(m, d, nstep=500)  # settled
    start = d.xipos[body].copy()
    d.xfrc_applied[body, 0] = share * 1.0 * m.body_subtreemass[body] * 9.81
    mujoco.mj_step(m, d, nstep=int(1.0 / m.opt.timestep))
    return float(np.linalg.norm(d.xipos[body] - start))


def test_the_noslip_pass_stops_creep_and_keeps_the_friction_limit():
    """Friction made static, not glue: under 0.8 of its friction limit the box creeps less
    with the pass; over it, it slides as far as without."""
    creep, creep_without = _pushed_box(NOSLIP_ITERATIONS, 0.8), _pushed_box(0, 0.8)
    assert creep < 1e-4 and creep < creep_without / 3
    slid, slid_without = _pushed_box(NOSLIP_ITERATIONS, 1.2), _pushed_box(0, 1.2)
    assert slid > 0.5 and abs(slid - slid_without) < 0.05 * slid_without


def test_the_robot_scene_runs_the_noslip_pass_unless_told_not_to():
    obj = ObjectLibrary.procedural().get("mug_001")
    assert RobotScene("adroit", obj).model.opt.noslip_iterations == NOSLIP_ITERATIONS > 0
    assert RobotScene("adroit", obj, noslip=0).model.opt.noslip_iterations == 0
