"""The palm clearance: a robot palm that meets the object before the human grasps backs away
from it, the fingertips staying where the human's are.

The retargeter puts the robot's palm frame on the human's and its fingertips where the human's
are (``teleop.retarget``: fingertips at ``tip_scale`` 1). A robot hand larger than the human's
(quad16, 1.45 times) then has a palm that reaches where the human's fingers are: closing on a
mug, its palm meets the mug and pushes it away before the fingers touch, and the human's
fingertips never come near the simulated object (truth-driven, 28 of quad16's 63 failures on
the seeded set never engaged the grip; seen frame by frame on ``train/rec_013_mug_001``).

``PalmClearance``: while the grip (``teleop.grip``) is not engaged, each frame in which the
hand's palm body (``[model] palm``) touches the object moves the hand ``STEP`` along the
contacts' mean normal, out of the object, up to ``max_shift`` in all (``teleop.run
--palm-clearance``, default ``MAX_SHIFT``). The shift moves every joint the retargeter is given
but the fingertips, so
that the palm frame moves and the fingertip targets stay where the human's fingertips are: the
robot's fingers reach them from farther back. Without a palm contact the shift stays while a
fingertip is within ``NEAR`` of the object, else returns by ``ALPHA`` of itself per frame; once
the grip engages, or the object is ``teleop.snap.RAISED`` off its rest, it is held: the hand
carries the object as it took it. Fingers are not kept off: they touch what they grasp.

The human decides: the hand's shape, orientation and fingertips are the human's (or the
estimate's); only the palm keeps off an object the human has not grasped. Nothing touches the
object but the robot's bodies under their servos.

On the 96 grasp recordings of the seeded set's version 3 (``python -m teleop.transfer bench
--sources truth``), with the skin, servos and grip its TOML has now but without its palm margin
(``[retarget] palm_margin``: its IK keeps the palm off the object, and with it quad16 lifts 67
whether the clearance is on or off: it never acts), quad16 lifts 39 without it and 61 with it
(at its MJCF's finger servos and a 2 cm grip engagement, 42 and 59); with the MJCF's skin and
the default grip, 33 without it, 44 with the palm kept off (4 cm at most, 4 mm per frame), 42
with 7 cm, 44 with 7 cm at 8 mm per frame; keeping its knuckles off too (every robot body of no
finger) 43;
that variant left Adroit's truth-driven 88 as it was, gave Shadow 76 (77 without) and cost
Adroit's estimate-driven 3 of 45: its knuckles met the objects it then dropped. With the palm
alone: Adroit 88 truth-driven and 45 estimate-driven, as without it; Shadow 76; the human hand
96.
"""

from __future__ import annotations

import numpy as np

from estimator.skeleton import TIPS
from teleop.snap import raised, shift_figures

STEP = 0.004  # m per frame with a palm contact
MAX_SHIFT = 0.04  # m
NEAR = 0.06  # m: a fingertip this near the object's surface keeps the shift
ALPHA = 0.2  # of the shift returned per frame, away from the object


def check_clearance(max_shift: float) -> float:
    """``max_shift`` (``--palm-clearance``), or a one-line TeleopError when it is out of range."""
    from teleop import TeleopError

    if not 0.0 <= max_shift <= 0.1:  # NaN too
        raise TeleopError(f"--palm-clearance must be in [0, 0.1] m, not {max_shift}")
    return max_shift


class PalmClearance:
    """Joints moved so that the robot's palm keeps off the object (module docstring)."""

    def __init__(self, scene, obj, rest_height: float, max_shift: float = MAX_SHIFT):
        """``scene``: the run's ``teleop.sim.RobotScene``; ``rest_height``: the object's
        centre height (m, world z) where it rests; ``max_shift``: the most the hand moves (m)."""
        from teleop.grip import ObjectProximity
        from teleop.hands import PREFIX

        self.scene = scene
        self.proximity = ObjectProximity(obj)
        self.rest_height = rest_height
        self.max_shift = max_shift
        self._palm = scene.model.body(PREFIX + scene.robot.config.palm).id
        self.shift = np.zeros(3)  # m, world frame
        self.frames = 0  # frames that backed the palm off
        self.shifts: list[float] = []
        self._moved = np.ones(21, dtype=bool)
        self._moved[list(TIPS)] = False

    def __call__(self, joints: np.ndarray | None, engaged: bool) -> np.ndarray | None:
        """``joints`` (21, 3) world, all but the fingertips translated; ``engaged``: whether the
        grip presses now. None (no hand) and joints that are not finite (the retargeter holds
        on them) pass."""
        if joints is None:
            return None
        joints = np.asarray(joints, dtype=np.float64)
        if not np.isfinite(joints).all():
            return joints
        pose = self.scene.object_pose()
        held = engaged or raised(pose, self.rest_height)
        if not held:
            push = self._palm_push()
            if push is not None:
                self.frames += 1
                self.shift = self.shift + STEP * push
                norm = np.linalg.norm(self.shift)
                if norm > self.max_shift:
                    self.shift *= self.max_shift / norm
            elif self.shift.any() and self._far(joints, pose):
                self.shift = (1 - ALPHA) * self.shift
        self.shifts.append(float(np.linalg.norm(self.shift)))
        out = joints.copy()
        out[self._moved] += self.shift
        return out

    def _far(self, joints: np.ndarray, object_pose: np.ndarray) -> bool:
        """Whether every fingertip is farther than ``NEAR`` from the object's surface."""
        return bool(self.proximity.distances(joints[list(TIPS)], object_pose).min() > NEAR)

    def _palm_push(self) -> np.ndarray | None:
        """The unit mean normal, out of the object, of its contacts with the palm; None
        without any."""
        m, d = self.scene.model, self.scene.data
        if d.ncon == 0:
            return None
        contact = d.contact
        b1, b2 = m.geom_bodyid[contact.geom1], m.geom_bodyid[contact.geom2]
        obj = self.scene.object
        into_object = (b1 == self._palm) & (b2 == obj)  # the normal runs geom1 -> geom2
        out_of_object = (b1 == obj) & (b2 == self._palm)
        if not (into_object.any() or out_of_object.any()):
            return None
        normals = contact.frame[:, :3]
        mean = normals[out_of_object].sum(axis=0) - normals[into_object].sum(axis=0)
        norm = np.linalg.norm(mean)
        return mean / norm if norm > 1e-9 else None

    def figures(self) -> dict:
        """``frames_cleared`` (the frames a palm contact backed the hand off) and
        ``clearance_mm`` (the shift's mean and largest over the frames with a hand, mm)."""
        return {"frames_cleared": self.frames, "clearance_mm": shift_figures(self.shifts)}


__all__ = ["MAX_SHIFT", "STEP", "PalmClearance", "check_clearance"]
