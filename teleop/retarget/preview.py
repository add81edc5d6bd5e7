"""A picture of a robot hand retargeted from the pose prior's families, the human skeleton
drawn in: ``python -m teleop.retarget preview``."""

from __future__ import annotations

import mujoco
import numpy as np

from teleop.hands import load_robot
from teleop.retarget.retargeter import Retargeter
from teleop.retarget.stream import HumanHand, reference_palm


def preview(
    hand: str,
    out: str,
    families: tuple[str, ...] = ("open", "fist", "pinch", "power", "tripod", "point"),
) -> str:
    """A PNG: the robot retargeted from pose-prior families, the human skeleton drawn in."""
    from PIL import Image

    from estimator.synth.prior import family_angles
    from teleop.render import SceneCamera, label, look_at_camera

    robot = load_robot(hand)
    r = Retargeter(robot)
    human = HumanHand()
    frame, origin = reference_palm(robot)
    data = mujoco.MjData(robot.model)
    tiles = []
    centre = origin + frame @ np.array([0.09, 0.0, 0.0])
    with SceneCamera(
        robot.model, 320, 240, look_at_camera(centre, 0.42, 200.0, -35.0), transparent=True
    ) as cam:
        for name in families:
            joints = human.joints(np.r_[family_angles(name), 0.0, 0.0], frame, origin)
            res = r.solve(joints.astype(np.float64), qpos=robot.model.qpos0)
            data.qpos[:] = res.qpos
            mujoco.mj_kinematics(robot.model, data)
            tiles.append(label(cam.render(data, skeleton=joints), f"{hand}: {name}"))
    rows = [np.concatenate(tiles[i : i + 3], axis=1) for i in range(0, len(tiles), 3)]
    Image.fromarray(np.concatenate(rows, axis=0)).save(out)
    return out
