import mujoco
import numpy as np
import pytest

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
    assert config.arm_kp_scale == 3.0
