from __future__ import annotations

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
