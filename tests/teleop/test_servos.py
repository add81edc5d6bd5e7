from __future__ import annotations

import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from teleop import TeleopError
from teleop.hands import PREFIX, load_robot
from teleop.sim import RobotScene


@pytest.mark.parametrize("hand", ["adroit", "shadow"])
def test_sim_servos_are_stiffened_as_the_toml_says_and_hold_the_same_targets(hand):
    raw = load_robot(hand).model  # the MJCF's servos, as the IK sees them
    scene = RobotScene(hand, settle=0.0)
    m = scene.model
    config = scene.robot.config
    for a, _, name in scene.actuated:
        r = mujoco.mj_name2id(raw, mujoco.mjtObj.mjOBJ_ACTUATOR, m.actuator(a).name)
        ratio = m.actuator_biasprm[a, 1] / raw.actuator_biasprm[r, 1]
        finger = name.removeprefix(PREFIX).removeprefix("robot0:")[:2] in (
            "FF",
            "MF",
            "RF",
            "LF",
            "TH",
        )
        if finger:
            assert np.isclose(-m.actuator_biasprm[a, 1], config.finger_kp), name
        else:  # arm (or floating base) and wrist
            assert np.isclose(ratio, config.arm_kp_scale), name

        # the same ctrl still means the same equilibrium joint position
        def ctrl(model, i, q=0.1):
            return (
                -(model.actuator_biasprm[i, 0] + model.actuator_biasprm[i, 1] * q)
                / model.actuator_gainprm[i, 0]
            )

        assert np.isclose(ctrl(raw, r), ctrl(m, a)), name
    assert config.arm_kp_scale == {"adroit": 3.0, "shadow": 6.0}[hand]


def test_finger_servos_exert_at_most_the_tomls_finger_torque(tmp_path):
    """A finger commanded far past where it is (as into an object) pushes with its motor's
    limit, not with its stiffness times the error; the arm is not limited by it."""
    toml = load_robot("adroit").config.source.read_text()
    assert "finger_torque" in toml
    limited = tmp_path / "adroit.toml"
    limited.write_text(toml.replace("finger_torque = ", "finger_torque = 0.1  #"))
    scene = RobotScene(str(limited), settle=0.0)
    m, d = scene.model, scene.data
    fingers = [
        i
        for i, n in enumerate(scene.joint_names)
        if n.removeprefix(PREFIX)[:2] in ("FF", "MF", "RF", "LF")
    ]
    arm = [i for i, n in enumerate(scene.joint_names) if n.removeprefix(PREFIX)[:2] == "AR"]
    assert fingers and arm
    targets = d.qpos[scene.actuated_qpos].copy()
    targets[fingers] += 1.0  # a radian of flexion past the pose: 5 N m at finger_kp 5
    scene.step(targets, 0.002)
    force = np.abs(d.actuator_force[[scene.actuated[i][0] for i in fingers]])
    assert force.max() <= 0.1 + 1e-9 and force.max() > 0.099
    assert not m.actuator_forcelimited[[scene.actuated[i][0] for i in arm]].any()


def _adroit_with(tmp_path, key: str, value: str | None) -> Path:
    """A copy of Adroit's TOML whose ``[sim] key`` line reads ``value`` (``None``: gone)."""
    toml = load_robot("adroit").config.source.read_text()
    assert f"\n{key} = " in toml
    path = tmp_path / f"{key}-{value}.toml"
    line = f"\n# {key} = " if value is None else f"\n{key} = {value}  #"
    path.write_text(toml.replace(f"\n{key} = ", line))
    return path


def test_skin_friction_sets_the_hands_geoms_and_leaves_the_arm_and_the_object(tmp_path):
    bare = _adroit_with(tmp_path, "skin_friction", None)
    rough = _adroit_with(tmp_path, "skin_friction", "1.3")
    plain, scene = RobotScene(str(bare), settle=0.0), RobotScene(str(rough), settle=0.0)
    assert plain.robot.config.skin_friction is None
    m = scene.model
    palm = m.body(PREFIX + scene.robot.config.palm).id

    def in_hand(body):
        while body not in (0, palm):
            body = m.body_parentid[body]
        return body == palm

    colliding = (m.geom_contype > 0) | (m.geom_conaffinity > 0)
    hand = np.array([in_hand(b) for b in m.geom_bodyid]) & colliding
    assert hand.sum() > 10
    assert np.allclose(m.geom_friction[hand, 0], 1.3)
    assert np.allclose(m.geom_friction[~hand], plain.model.geom_friction[~hand])
    assert np.allclose(m.geom_friction[hand, 1:], plain.model.geom_friction[hand, 1:])


def test_skin_timeconst_sets_the_hands_contacts_and_refuses_what_the_timestep_cannot_resolve(
    tmp_path,
):
    bare = _adroit_with(tmp_path, "skin_timeconst", None)
    stiff = _adroit_with(tmp_path, "skin_timeconst", "0.005")
    plain, scene = RobotScene(str(bare), settle=0.0), RobotScene(str(stiff), settle=0.0)
    assert plain.robot.config.skin_timeconst is None
    changed = ~np.isclose(scene.model.geom_solref[:, 0], plain.model.geom_solref[:, 0])
    assert changed.sum() > 10 and np.allclose(scene.model.geom_solref[changed, 0], 0.005)
    assert np.allclose(scene.model.geom_solref[:, 1], plain.model.geom_solref[:, 1])
    bodies = {scene.model.body(b).name for b in scene.model.geom_bodyid[changed]}
    assert all(b.startswith(PREFIX) for b in bodies) and PREFIX + "palm" in bodies
    soft = _adroit_with(tmp_path, "skin_timeconst", "0.001")
    with pytest.raises(TeleopError, match=rf"{soft.name}: sim\.skin_timeconst 0\.001 s is under"):
        RobotScene(str(soft), settle=0.0)


def _finger_servos(scene):
    """(kp, upper force limit, actuator ids) of the hand's finger servos."""
    m, ids = scene.model, scene.finger_servos.ids
    return -m.actuator_biasprm[ids, 1], m.actuator_forcerange[ids, 1], ids


def test_the_grip_moves_the_finger_servos_to_its_stiffness_and_force_limit_and_back(tmp_path):
    scene = RobotScene("quad16", settle=0.0)
    m, config = scene.model, scene.robot.config
    assert config.grip.finger_kp == 24.0 and config.grip.finger_torque == 2.0
    assert len(scene.finger_servos.ids) == 16  # every finger joint, not the floating base
    arm = [a for a, _, _ in scene.actuated if a not in set(scene.finger_servos.ids.tolist())]
    arm_gain = m.actuator_gainprm[arm, 0].copy()
    ctrl = scene.data.ctrl.copy()
    for level, kp, torque in ((0.0, 12.0, 1.2), (0.5, 18.0, 1.6), (1.0, 24.0, 2.0), (0, 12, 1.2)):
        scene.finger_servos.set(level)
        stiffness, limit, ids = _finger_servos(scene)
        assert np.allclose(stiffness, kp) and np.allclose(limit, torque), level
        assert np.allclose(m.actuator_gainprm[ids, 0], kp)  # gain and bias together
        assert m.actuator_forcelimited[ids].all()
        assert np.allclose(m.actuator_gainprm[arm, 0], arm_gain)
    scene.set_targets(scene.data.qpos[scene.actuated_qpos])
    assert np.allclose(scene.data.ctrl, ctrl)  # the same ctrl holds the same joints

    # a finger commanded a radian into an object pushes with the limit of the moment
    fingers = [i for i, (a, _, _) in enumerate(scene.actuated) if a in set(ids)]
    for level, torque in ((0.0, 1.2), (1.0, 2.0)):
        scene.reset(settle=0.0)
        scene.finger_servos.set(level)
        targets = scene.data.qpos[scene.actuated_qpos].copy()
        targets[fingers] += 1.0
        scene.step(targets, 0.002)
        force = np.abs(scene.data.actuator_force[[scene.actuated[i][0] for i in fingers]])
        assert force.max() == pytest.approx(torque, abs=1e-6), level

    # a grip's force limit stays within the MJCF's (quad16's motors give 2 N m)
    shutil.copytree(config.source.parent / "quad16", tmp_path / "quad16")
    strong = tmp_path / "quad16.toml"
    strong.write_text(
        config.source.read_text().replace("finger_torque = 2.0", "finger_torque = 5.0")
    )
    scene = RobotScene(str(strong), settle=0.0)
    assert scene.robot.config.grip.finger_torque == 5.0
    scene.finger_servos.set(1.0)
    assert np.allclose(_finger_servos(scene)[1], 2.0)


def test_a_hand_whose_grip_names_no_servo_settings_keeps_its_servos():
    scene = RobotScene("adroit", settle=0.0)
    m = scene.model
    before = m.actuator_gainprm.copy(), m.actuator_biasprm.copy(), m.actuator_forcerange.copy()
    scene.finger_servos.set(1.0)
    after = m.actuator_gainprm, m.actuator_biasprm, m.actuator_forcerange
    assert all(np.array_equal(a, b) for a, b in zip(before, after, strict=True))
