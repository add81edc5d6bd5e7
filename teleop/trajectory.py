"""The record of a teleop run, frame by frame: the arrays of ``trajectory.npz`` and the figures
of ``metrics.json`` read from them (both described in ``teleop.run``).

``grasp_success``: the object rose at least ``LIFT_SUCCESS`` above where it rested and the robot
still touches it at the end.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from estimator.io import write_npz
from estimator.skeleton import NUM_JOINTS, TIPS

if TYPE_CHECKING:
    from teleop.perception import Percept
    from teleop.retarget import Retargeter
    from teleop.sim import RobotScene

LIFT_SUCCESS = 0.05  # m


def tracking_gaps(scene: RobotScene, retargeter: Retargeter) -> tuple[float, float]:
    """How far the simulated robot is from the pose the IK gave it (m): its palm (world
    frame: what the arm's servos lag) and the mean of its fingertips in its own palm frame (what
    the finger servos, the hand's couplings and contacts, an object in the way, left)."""
    sim, ik = scene.robot.keypoint_sites, retargeter.robot.keypoint_sites
    tips = [t for t in TIPS if t in sim and t in ik]
    gaps = []
    for data, sites, palm in (
        (scene.data, sim, scene.robot.palm_site),
        (retargeter.configuration.data, ik, retargeter.robot.palm_site),
    ):
        origin, frame = data.site_xpos[palm], data.site_xmat[palm].reshape(3, 3)
        gaps.append((origin, (data.site_xpos[[sites[t] for t in tips]] - origin) @ frame))
    (palm_sim, tips_sim), (palm_ik, tips_ik) = gaps
    return (
        float(np.linalg.norm(palm_sim - palm_ik)),
        float(np.linalg.norm(tips_sim - tips_ik, axis=1).mean()),
    )


class Trajectory:
    """Per-frame arrays of a run over ``frames`` frames of ``scene``, filled by ``add``;
    ``loop_s`` and ``render_s`` are the seconds the caller spent in the loop and the video."""

    def __init__(self, frames: int, scene: RobotScene):
        self.scene = scene
        n = len(scene.actuated_qpos)
        self.joints = np.full((frames, NUM_JOINTS, 3), np.nan, np.float32)  # camera frame
        self.confidence = np.full(frames, np.nan, np.float32)
        self.held = np.zeros(frames, bool)
        self.robot_qpos = np.zeros((frames, n))  # as simulated
        self.robot_target = np.zeros((frames, n))  # as commanded
        self.object_pose = np.full((frames, 7), np.nan)
        self.contacts = np.zeros(frames, np.int32)
        self.diverged = np.zeros(frames, bool)
        self.grip = np.zeros(frames, np.float32)  # the grip's level (FingerServos)
        self.tip_errors: list[float] = []  # m, the frames the retargeter followed
        self.gaps = np.full((frames, 2), np.nan)  # m, ``tracking_gaps`` after each step
        self.loop_s = self.render_s = 0.0
        self._robot_qpos = scene.actuated_qpos
        self._passive = scene.passive_joints
        self._passive_qpos = np.array([a for a, _ in self._passive], dtype=int)
        self.robot_passive_qpos = np.zeros((frames, len(self._passive)))

    def add(
        self,
        t: int,
        seen: Percept,
        held: bool,
        target: np.ndarray,
        diverged: bool,
        tip_error: float | None,
        gaps: tuple[float, float],
    ) -> None:
        """Frame ``t``: what perception saw, whether the retargeter held, the targets sent,
        whether the step diverged, the retargeter's fingertip error (None when it held), the
        ``tracking_gaps`` and the scene's state after the step."""
        if seen.joints_cam is not None:
            self.joints[t] = seen.joints_cam
            self.confidence[t] = np.nan if seen.confidence is None else seen.confidence
        self.held[t] = held
        self.robot_target[t] = target
        self.diverged[t] = diverged
        if tip_error is not None:
            self.tip_errors.append(tip_error)
        self.gaps[t] = gaps
        scene = self.scene
        self.robot_qpos[t] = scene.data.qpos[self._robot_qpos]
        self.robot_passive_qpos[t] = scene.data.qpos[self._passive_qpos]
        self.object_pose[t] = scene.object_pose()
        self.contacts[t] = scene.contacts().count
        self.grip[t] = scene.finger_servos.level

    def save(self, path: str | Path, timestamps: np.ndarray) -> None:
        """``trajectory.npz``."""
        write_npz(
            path,
            {
                "timestamps": timestamps,
                "joints": self.joints,
                "confidence": self.confidence,
                "held": self.held,
                "robot_qpos": self.robot_qpos,
                "robot_target": self.robot_target,
                "robot_joint_names": np.array(self.scene.joint_names),
                "robot_passive_qpos": self.robot_passive_qpos,
                "robot_passive_joint_names": np.array([n for _, n in self._passive], dtype=str),
                "object_pose": self.object_pose,
                "contacts": self.contacts,
                "diverged": self.diverged,
                "grip": self.grip,
            },
            compress=True,
        )

    def metrics(
        self,
        hand: str,
        source: str,
        min_confidence: float,
        truth: np.ndarray | None,
        object_name: str | None,
    ) -> dict:
        """``metrics.json`` but ``input``: the settings, the counts and rates, the pose error
        against ``truth`` (T, 21, 3) when there is one, and the grasp of ``object_name``."""
        frames = len(self.held)
        loop_s, render_s = self.loop_s, self.render_s
        metrics: dict = {
            "hand": hand,
            "source": source,
            "frames": int(frames),
            "frames_held": int(self.held.sum()),
            "diverged_steps": int(self.diverged.sum()),
            "min_confidence": min_confidence,
            "loop_fps": round(frames / loop_s, 1) if loop_s > 0 else None,
            "render_fps": round(frames / render_s, 1) if render_s > 0 else None,
        }
        if truth is not None:
            metrics["pose_error_mm"] = self._pose_error_mm(truth)
        metrics["fingertip_retarget_error_mm"] = (
            round(1000 * float(np.mean(self.tip_errors)), 2) if self.tip_errors else None
        )
        metrics["tracking_error_mm"] = (
            {
                part: {
                    "mean": round(float(g.mean()), 2),
                    "p95": round(float(np.percentile(g, 95)), 2),
                }
                for part, g in zip(("palm", "fingertips_in_palm"), 1000 * self.gaps.T, strict=True)
            }
            if frames
            else None
        )
        if object_name is not None:
            rise = self.object_pose[:, 2] - self.scene.object_start[2]
            metrics["object"] = object_name
            metrics["object_lift_m"] = round(float(np.nanmax(rise)), 4)
            metrics["grasp_success"] = bool(
                np.nanmax(rise) >= LIFT_SUCCESS
                and rise[-1] >= LIFT_SUCCESS
                and self.contacts[-1] > 0
            )
        else:
            metrics["object"], metrics["grasp_success"] = None, None
        return metrics

    def _pose_error_mm(self, truth: np.ndarray) -> dict:
        """Mean joint error (mm) over the frames with an estimate, of the fingertips, and per
        frame (None where there was none)."""
        error = np.linalg.norm(self.joints - truth, axis=-1) * 1000.0  # (T, 21) mm
        per_frame = error.mean(axis=1)
        seen = np.isfinite(per_frame)
        return {
            "mean": round(float(per_frame[seen].mean()), 2) if seen.any() else None,
            "fingertips_mean": (
                round(float(error[seen][:, list(TIPS)].mean()), 2) if seen.any() else None
            ),
            "per_frame": [
                round(float(e), 2) if s else None for e, s in zip(per_frame, seen, strict=True)
            ],
        }


__all__ = ["LIFT_SUCCESS", "Trajectory", "tracking_gaps"]
