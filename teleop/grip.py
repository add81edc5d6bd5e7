"""The grip: where the human's hand has closed on the object, the robot's fingers press it.

The retargeted pose puts the robot's fingers where the human's are. Under position control a
finger whose target lies on the object's surface stops there with no force: nothing holds the
object when it is lifted. The human pressed; the grip supplies that press, and only that:

- ``ObjectProximity`` measures the distance from world points (the human's fingertip keypoints)
  to the simulated object's surface, with MuJoCo's ``mj_geomDistance`` against the object's own
  collision geoms at its simulated pose.
- ``Grip`` engages when two of the human's fingertips come within ``[grip] engage`` of the
  surface (a hand closing on the object: a single fingertip may graze it; a power grasp may hold
  it without the thumb's tip), and lets go when fewer than two are within ``release`` or a frame
  has no hand. A frame the teleop loop holds (too low a confidence: ``teleop.run``) keeps the
  last press (``hold``). A hand whose ``[grip]`` sets ``closing`` engages only once the human's
  hand has also closed that far (``HandClosure``: its spread, the mean distance of its
  fingertips from its palm, a median over ``CLOSURE_MEDIAN`` frames, below the widest it was
  in the last ``CLOSURE_WINDOW`` seconds): an open hand that reaches the object and touches it
  has not grasped it, and a hand that grasps closes first. The spread is the hand's own: the
  estimate's bias (it reads an open hand some 17 mm less spread: RESULTS.md "Recording
  evaluation") cancels. The fingertips that engage it are the ones perceived: the estimate's,
  or the recording's true joints with ``--source truth``; those that keep it are the ones the
  robot follows (``teleop.run``: after the shape hold and the contact snap, which carries the
  object with its translation held), so that an estimate drifting off an object the robot
  carries does not drop it while the followed hand stays closed on it. While engaged (from the
  first frame on which the robot's thumb or palm touches the object, ``opposed``:
  ``teleop.sim.RobotScene.opposes``, or ``[grip] oppose`` seconds after the grip engaged,
  whichever is first: fingers that press with nothing against them shove the object across the
  table; ``oppose`` 0: at once), the servo targets of the hand's ``close`` joints move
  ``squeeze`` radians (times each joint's share) past the retargeted pose in the direction that
  closes them, ramped in over ``ramp`` seconds: a finger the object stops presses it with its
  servo's stiffness times that offset, capped by the servo's force limit. A finger that touches
  nothing closes a little further in the air. A hand whose ``[grip]`` sets ``finger_kp`` or
  ``finger_torque`` has its finger servos moved to that stiffness and force limit with the same
  ramp (``level``; ``teleop.sim.FingerServos``), and back when the grip lets go.

The human decides: a hand that reaches and withdraws open does not bring two fingertips to the
surface, nor (``closing``) close on it where an estimate's fingertips touch it, and a grasp's
place on the object is wherever the human's fingers are. Nothing
attaches the object (no welds, no changed mass or velocity): it is held by the contacts' forces.
The grip is a hand property (``[grip]`` of the hand's TOML, ``teleop.hands``); a hand without
``squeeze`` has none. With ``closing`` 1 cm and the contact snap's keep-out (``teleop.snap``),
and the robot brought to the hand's first pose (``teleop.run``), estimate-driven Adroit leaves
all 48 of the seeded set's no-grasp objects on the table and lifts 65 of its 96 grasp
recordings; on a second set (seed 200) it leaves 30 of 32 and lifts 56 of 96. With its fingers
kept off the object too (``[retarget] finger_margin``), 47 of 48 and 70 of 96; 31 of 32 and 69
of 96; with the IK backing them out where the object came to them (``teleop.retarget``), 48
of 48 and 71 of 96; 30 of 32 and 67 of 96. Before that start, with neither part it left 45 of
the 48 (45 and 46 with either alone, 47 with both) and 28 of the second set's 32 with both (29
with neither). The 1 cm was chosen on one of the 48 no-grasp recordings: an estimate that reads
a reaching hand as closing still engages it. Truth-driven the test changes no run's outcome
(RESULTS.md "Grasp transfer on the seeded set").
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import mujoco
import numpy as np

from estimator.skeleton import TIPS, tip_to_palm
from teleop import TeleopError
from teleop.hands import PREFIX, GripSettings

PROBE_RADIUS = 1e-4  # m: the probe spheres stand for points
REACH = 0.2  # m: farther is reported as this
CLOSURE_WINDOW = 3.0  # s: the hand's widest is taken over this much of its past
CLOSURE_MEDIAN = 3  # frames: the spread's running median


class ObjectProximity:
    """Distances from world points to an object's surface (module docstring)."""

    def __init__(self, obj, points: int = len(TIPS)):
        spec = mujoco.MjSpec()
        obj.add_to_spec(spec, "object", mocap=True, collide=False)
        for i in range(points):
            spec.worldbody.add_body(name=f"probe{i}", mocap=True).add_geom(
                name=f"probe{i}",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[PROBE_RADIUS, 0, 0],
                contype=0,
                conaffinity=0,
            )
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
        self._object_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == body]
        self._probes = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"probe{i}") for i in range(points)
        ]
        self._fromto = np.zeros(6)

    def distances(self, points: np.ndarray, object_pose: np.ndarray) -> np.ndarray:
        """(n,) distance (m) of each world point to the surface of the object at
        ``object_pose`` (xyz + wxyz); negative inside, at most ``REACH``."""
        return self.nearest(points, object_pose)[0]

    def nearest(self, points: np.ndarray, object_pose: np.ndarray):
        """``distances`` and, per point, the nearest surface point (n, 3) in the world (the
        point itself where the surface is beyond ``REACH``)."""
        m, d = self.model, self.data
        d.mocap_pos[0], d.mocap_quat[0] = object_pose[:3], object_pose[3:]
        d.mocap_pos[1 : 1 + len(points)] = points
        mujoco.mj_kinematics(m, d)
        out = np.full(len(points), REACH)
        surface = np.array(points, dtype=np.float64)
        for i in range(len(points)):
            for g in self._object_geoms:
                r = mujoco.mj_geomDistance(m, d, self._probes[i], g, REACH, self._fromto)
                if r + PROBE_RADIUS < out[i]:
                    out[i], surface[i] = r + PROBE_RADIUS, self._fromto[3:]
        return out, surface


def in_object_frame(points: np.ndarray, object_pose: np.ndarray) -> np.ndarray:
    """World points (n, 3) in the frame of an object at ``object_pose`` (xyz + wxyz, the
    quaternion normalised here)."""
    rot = np.empty(9)
    quat = np.asarray(object_pose[3:], dtype=np.float64)
    mujoco.mju_quat2Mat(rot, quat / np.linalg.norm(quat))
    return (np.asarray(points) - object_pose[:3]) @ rot.reshape(3, 3)


class ContactPlaces:
    """Where on the object the robot touches, against where the human's fingertips touched:
    per frame in which two of the human's fingertips (the recording's true joints) are within
    ``engage`` of the recorded object and the robot touches the simulated one, the mean over
    those fingertips of the distance, in the object's own frame, from the surface point under
    the fingertip to the nearest robot-object contact; and where, in the object's frame, the
    robot's contacts lie on average over those frames."""

    def __init__(self, obj, engage: float = GripSettings.engage):
        self.proximity = ObjectProximity(obj)
        self.engage = engage
        self.distances: list[float] = []  # m, per frame both touched
        self.robot_points: list[np.ndarray] = []  # (3,) object frame, per frame both touched
        self.human_frames = 0

    def add(
        self,
        human_world: np.ndarray,
        human_object_pose: np.ndarray,
        robot_points_world: np.ndarray,
        robot_object_pose: np.ndarray,
    ) -> None:
        tips = np.asarray(human_world, dtype=np.float64)[list(TIPS)]
        dist, surface = self.proximity.nearest(tips, human_object_pose)
        touching = dist < self.engage
        if touching.sum() < 2:
            return
        self.human_frames += 1
        if len(robot_points_world) == 0:
            return
        human = in_object_frame(surface[touching], human_object_pose)
        robot = in_object_frame(robot_points_world, robot_object_pose)
        gaps = np.linalg.norm(human[:, None] - robot[None], axis=2).min(axis=1)
        self.distances.append(float(gaps.mean()))
        self.robot_points.append(robot.mean(axis=0))

    def figures(self) -> dict:
        """``contact_distance_mm`` (mean over the frames both touched, None without any),
        ``robot_contact_point_m`` (the robot's contacts' mean there, object frame) and the
        frame counts."""
        return {
            "contact_distance_mm": round(1000 * float(np.mean(self.distances)), 1)
            if self.distances
            else None,
            "robot_contact_point_m": np.mean(self.robot_points, axis=0).round(4).tolist()
            if self.robot_points
            else None,
            "contact_frames": {"human": self.human_frames, "both": len(self.distances)},
        }


class HandClosure:
    """How far the hand has closed: its spread (the mean distance of its fingertips from its
    palm, the mean of ``PALM``; a running median over ``median`` frames) below the widest it
    was over the last ``window`` seconds of the frames it was given."""

    def __init__(self, window: float = CLOSURE_WINDOW, median: int = CLOSURE_MEDIAN):
        self.window = window
        self._recent: deque[float] = deque(maxlen=median)
        self._past: deque[tuple[float, float]] = deque()  # (time s, spread m)
        self._time = 0.0

    def update(self, joints: np.ndarray | None, dt: float) -> float | None:
        """The closure (m) with this frame's joints (21, 3); None for a frame without them."""
        self._time += dt
        if joints is None or not np.isfinite(joints).all():
            return None
        self._recent.append(float(tip_to_palm(np.asarray(joints, dtype=np.float64)).mean()))
        spread = float(np.median(self._recent))
        self._past.append((self._time, spread))
        while self._past[0][0] < self._time - self.window:
            self._past.popleft()
        return max(s for _, s in self._past) - spread


class Grip:
    """Per frame, the offsets to add to the servo targets (module docstring)."""

    def __init__(self, settings: GripSettings, obj, joint_names: list[str], source: str = ""):
        """``joint_names``: the robot scene's actuated joints, in its target order."""
        self.settings = settings
        self.proximity = ObjectProximity(obj)
        names = [n.removeprefix(PREFIX) for n in joint_names]
        unknown = sorted(set(settings.close) - set(names))
        if unknown:
            raise TeleopError(
                f"{source}: grip.close names joints the hand does not actuate: {unknown[:4]}"
            )
        self._direction = np.array([settings.close.get(n, 0.0) for n in names])
        self.engaged_s: float | None = None  # seconds engaged; None when not
        self.pressing_s: float | None = None  # seconds pressing; None when not (yet)
        self.frames_pressed = 0
        self.level = 0.0  # of the full press, 0 while not pressing (the ramp)
        self._last = np.zeros_like(self._direction)
        self._closure = HandClosure() if settings.closing > 0 else None

    def hold(self) -> np.ndarray:
        """The last press again, for a frame the loop holds (counted when it presses)."""
        self.frames_pressed += int(self._last.any())
        return self._last

    def offsets(
        self,
        joints_world: np.ndarray | None,
        object_pose: np.ndarray,
        dt: float,
        followed: np.ndarray | None = None,
        opposed: Callable[[], bool] | None = None,
    ) -> np.ndarray:
        """The offsets (rad, target order) for this frame's human joints (world; None: no
        hand) and the object's simulated pose. ``followed``: the joints the robot follows
        (after the shape hold and the snap; None: ``joints_world``), whose fingertips decide
        the release; ``opposed``: whether the robot's thumb or palm touches the object now
        (``teleop.sim.RobotScene.opposes``; asked only while the engaged grip waits to press:
        the press begins on the first engaged frame that it does, or ``oppose`` seconds after
        the grip engaged; None: never)."""
        s = self.settings
        closure = None if self._closure is None else self._closure.update(joints_world, dt)
        if joints_world is None or not np.isfinite(joints_world).all():
            self.engaged_s = None
        elif self.engaged_s is None:
            closed = closure is None or closure >= s.closing
            if closed and (self._distances(joints_world, object_pose) < s.engage).sum() >= 2:
                self.engaged_s = 0.0
        else:
            kept = joints_world if followed is None else followed
            if (self._distances(kept, object_pose) < s.release).sum() < 2:
                self.engaged_s = None
        if self.engaged_s is not None:
            self.engaged_s += dt
            # the wait in whole frames: a sum of frame times may fall a hair short of it
            waited = self.engaged_s >= s.oppose - 1e-6
            if self.pressing_s is None and (waited or (opposed is not None and opposed())):
                self.pressing_s = 0.0
        else:
            self.pressing_s = None
        if self.pressing_s is None:
            self.level = 0.0
            self._last = np.zeros_like(self._direction)
            return self._last
        self.pressing_s += dt
        self.frames_pressed += 1
        self.level = 1.0 if s.ramp <= 0 else min(1.0, self.pressing_s / s.ramp)
        self._last = self.level * s.squeeze * self._direction
        return self._last

    def _distances(self, joints_world: np.ndarray, object_pose: np.ndarray) -> np.ndarray:
        tips = np.asarray(joints_world, dtype=np.float64)[list(TIPS)]
        return self.proximity.distances(tips, object_pose)
