"""A natural stream of human hand joints for the benchmark and tests: the synthetic hand
(``estimator.synth``) in pose-prior poses, its palm moving around a robot's reference palm."""

from __future__ import annotations

import mujoco
import numpy as np

from estimator.skeleton import JOINT_INDEX, NUM_JOINTS
from teleop.hands import FRAME_JOINTS, RobotHand, palm_frame


class HumanHand:
    """The synthetic human hand (``estimator.synth``) posed with its palm frame at a given
    world pose: natural inputs for the benchmark and tests."""

    def __init__(self):
        from estimator.synth.hand import HandModel

        self.hand = HandModel()
        self.hand.set_pose(np.zeros(22))
        k0 = self.hand.keypoints().astype(np.float64)
        self._wrist0 = k0[0]
        self._frame0 = palm_frame(*k0[[JOINT_INDEX[j] for j in FRAME_JOINTS]])

    def joints(self, angles: np.ndarray, frame: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """(21, 3) world joints for hand ``angles`` (22,) with the palm frame's axes ``frame``
        (3, 3) and its origin (the wrist keypoint) at ``origin``."""
        from estimator.geometry import quat_from_matrix

        r_hand = frame @ self._frame0.T
        self.hand.set_pose(angles, origin - r_hand @ self._wrist0, quat_from_matrix(r_hand))
        return self.hand.keypoints()


def reference_palm(robot: RobotHand) -> tuple[np.ndarray, np.ndarray]:
    """The robot's palm frame (axes (3, 3), origin (3,)) at its reference pose."""
    data = mujoco.MjData(robot.model)
    mujoco.mj_kinematics(robot.model, data)
    site = robot.palm_site
    return data.site_xmat[site].reshape(3, 3).copy(), data.site_xpos[site].copy()


def pose_stream(
    robot: RobotHand,
    frames: int,
    fps: float = 30.0,
    seed: int = 0,
    key_seconds: float = 0.6,
    wrist_travel: float = 0.05,
    wrist_turn_deg: float = 20.0,
) -> np.ndarray:
    """(frames, 21, 3) world joints of the synthetic human hand: poses of the pose prior
    every ``key_seconds``, blended smoothly, with the palm frame moving around the robot's
    reference palm frame (``wrist_travel`` m, ``wrist_turn_deg``)."""
    from estimator.synth.prior import PosePrior

    rng = np.random.default_rng(seed)
    human, prior = HumanHand(), PosePrior()
    keys = int(np.ceil(frames / (fps * key_seconds))) + 2
    poses = np.stack([prior.sample(rng, human.hand).angles for _ in range(keys)])
    r_ref, centre = reference_palm(robot)
    phase = rng.uniform(0, 2 * np.pi, 6)
    out = np.empty((frames, NUM_JOINTS, 3), dtype=np.float32)
    rot, quat = np.empty(9), np.empty(4)
    for t in range(frames):
        s = t / (fps * key_seconds)
        k, u = int(s), s - int(s)
        u = u * u * (3 - 2 * u)
        angles = (1 - u) * poses[k] + u * poses[k + 1]
        time_s = t / fps
        offset = wrist_travel * np.sin(
            2 * np.pi * np.array([0.23, 0.31, 0.17]) * time_s + phase[:3]
        )
        turn = np.deg2rad(wrist_turn_deg) * np.sin(
            2 * np.pi * np.array([0.19, 0.27, 0.13]) * time_s + phase[3:]
        )
        mujoco.mju_axisAngle2Quat(
            quat, turn / (np.linalg.norm(turn) + 1e-12), float(np.linalg.norm(turn))
        )
        mujoco.mju_quat2Mat(rot, quat)
        out[t] = human.joints(angles, rot.reshape(3, 3) @ r_ref, centre + offset)
    return out
