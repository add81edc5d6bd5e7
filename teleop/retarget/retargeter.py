"""``Retargeter``: 21 human joints (world frame) -> robot qpos, by mink's differential IK on the
tasks and limits of ``teleop.retarget``'s docstring."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import NamedTuple

import mink
import mujoco
import numpy as np

from estimator.skeleton import FINGER_CHAINS, JOINT_INDEX, NUM_JOINTS, TIPS
from teleop import TeleopError
from teleop.hands import (
    FRAME_JOINTS,
    PREFIX,
    SCALAR_JOINTS,
    SCALE_CHAIN,
    RobotHand,
    load_robot,
    palm_frame,
    palm_frame_one,
    rotation_angle,
)
from teleop.retarget.coupling import TendonLimit, coupling_violation
from teleop.retarget.keep_off import KeepOffLimit
from teleop.retarget.keypoint_task import KeypointTask
from teleop.retarget.one_euro import OneEuroFilter

SOLVER = "daqp"
SOLVE_DT = 0.05  # s per iteration of ``Retargeter.solve``
THUMB_TIP = FINGER_CHAINS["thumb"][-1]
COLLISION_BIT = 1 << 3  # a contype/conaffinity bit of the IK model only
NO_SOLUTION = "the IK's QP has no solution within its limits"
OBSTACLE_GAIN = 0.5  # of the gap to the obstacle the palm may close per IK iteration


def _colliding_geoms(model: mujoco.MjModel, body: int) -> list[int]:
    """The geoms of ``body`` that take part in collisions."""
    return [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]


def _mark(model: mujoco.MjModel, geoms: list[int]) -> None:
    """Put ``geoms`` in the IK model's own collision bit, where mink's limits see them."""
    for g in geoms:
        model.geom_contype[g] |= COLLISION_BIT
        model.geom_conaffinity[g] |= COLLISION_BIT


class _Obstacle(NamedTuple):
    """The IK's obstacle (``Retargeter(obstacle=)``): its mocap index, its keep-off limits and,
    among them, the palm's (None without a palm margin)."""

    mocap: int
    limits: list[KeepOffLimit]
    palm_limit: KeepOffLimit | None
    finger_limit: KeepOffLimit | None


@dataclass
class RetargetResult:
    qpos: np.ndarray  # the robot model's qpos (nq,)
    held: bool  # True: the input was rejected and the last pose kept
    reason: str | None = None  # why it was held
    iterations: int = 0


class Retargeter:
    """Human joints (21, 3) in the world frame -> robot qpos (module docstring)."""

    def __init__(
        self,
        robot: RobotHand | str,
        min_confidence: float = 0.3,
        filter: OneEuroFilter | None = None,
        collisions: bool = True,
        obstacle: str | None = None,
    ):
        """``obstacle``: a mocap body of ``robot``'s model (the object, added to its scene
        spec: ``teleop.hands.robot_from_spec``) that the palm body keeps ``palm_margin`` from,
        and the fingers ``finger_margin``, while ``keep_off`` has given it a pose."""
        self.robot = robot if isinstance(robot, RobotHand) else load_robot(robot)
        self.config = self.robot.config
        self.settings = self.config.retarget
        self.min_confidence = min_confidence
        self.filter = filter if filter is not None else OneEuroFilter()
        self.model = self._ik_model(collisions)
        self._obstacle, self._keep_off = self._obstacle_limit(obstacle), False
        self._limits_off: list[KeepOffLimit] = []  # the keep-off limits in force (``keep_off``)
        self.keep_off_relaxed = 0  # IK iterations that could not back away (``_iterate``)
        self.configuration = mink.Configuration(self.model)
        s = self.settings
        kp = self.robot.keypoint_sites
        self._frame_ids = [JOINT_INDEX[j] for j in FRAME_JOINTS]
        self._kp_joints = np.array(sorted(j for j in kp if j != 0))
        self._kp_weights = np.array(
            [s.fingertip if j in TIPS else s.intermediate for j in self._kp_joints]
        )
        self._kp_is_tip = np.isin(self._kp_joints, TIPS)
        self.keypoints = KeypointTask(self.model, [kp[j] for j in self._kp_joints])
        self._pinch_fingers = np.array([t for t in TIPS[1:] if t in kp and THUMB_TIP in kp])
        self.pinch = (
            KeypointTask(
                self.model,
                [kp[t] for t in self._pinch_fingers],
                [kp[THUMB_TIP]] * len(self._pinch_fingers),
            )
            if len(self._pinch_fingers)
            else None
        )
        self.wrist = mink.FrameTask(
            PREFIX + "retarget_palm",
            "site",
            position_cost=s.wrist_position,
            orientation_cost=s.wrist_orientation,
        )
        self.posture = mink.PostureTask(self.model, cost=s.posture)
        self.posture.set_target(self.model.qpos0)
        robot_joints = [
            self.model.joint(j).name
            for j in range(self.model.njnt)
            if self.model.joint(j).name.startswith(PREFIX)
            and int(self.model.jnt_type[j]) in SCALAR_JOINTS
        ]
        self._limits_step = [
            mink.ConfigurationLimit(self.model),
            mink.VelocityLimit(self.model, {n: s.velocity_limit for n in robot_joints}),
        ]
        self.tendons = TendonLimit(self.model)  # the MJCF's joint couplings (``coupling``)
        if self.tendons.couplings:
            self._limits_step.append(self.tendons)
        if collisions and self.collision_pairs:
            # mink's bound as it is: gain x gap / dt on a step of dt (``_limits`` says why that
            # is looser than it reads); the shipped hands' figures were measured with it
            self._limits_step.append(
                mink.CollisionAvoidanceLimit(
                    self.model,
                    self.collision_pairs,
                    minimum_distance_from_collisions=self.config.collision_margin,
                    collision_detection_distance=self.config.collision_margin + 0.03,
                )
            )
        self._wxyz_xyz = np.zeros(7)
        self.scale = s.scale
        self._scale_samples: list[float] = []
        self.reset()

    # -- set-up ------------------------------------------------------------------------------
    def _ik_model(self, collisions: bool) -> mujoco.MjModel:
        """A copy of the robot's model whose finger and table geoms collide with each other
        in a bit of their own, so that mink's collision limit sees every configured pair, and
        whose joint ranges are drawn in by their limit margins."""
        model = copy.copy(self.robot.model)
        fingers = []
        for finger, bodies in self.config.fingers.items():
            ids = []
            for name in bodies:
                body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PREFIX + name)
                if body < 0:
                    raise TeleopError(
                        f"{self.config.source}: collision.fingers.{finger}: no body {name!r}"
                    )
                ids += _colliding_geoms(model, body)
            fingers.append(ids)
        # every finger against every other, whatever the order of the TOML table
        pairs = [(a, b) for i, a in enumerate(fingers) for b in fingers[i + 1 :] if a and b]
        # the collision geoms of every [collision.fingers] body
        self.finger_geoms = [g for f in fingers for g in f]
        if self.config.table_collision:
            table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table")
            if table >= 0 and self.finger_geoms:
                pairs.append((self.finger_geoms, [table]))
                _mark(model, [table])
        _mark(model, self.finger_geoms)
        # (geoms, geoms) pairs mink keeps apart; empty without collisions
        self.collision_pairs = pairs if collisions else []
        # The simulator's limit constraint holds a joint ``margin`` inside its range (Adroit's
        # arm slides stop 10 mm short): the IK's limits are the range the joint can reach.
        for j in range(model.njnt):
            if model.jnt_limited[j] and int(model.jnt_type[j]) in SCALAR_JOINTS:
                lo, hi = model.jnt_range[j]
                margin = min(float(model.jnt_margin[j]), (hi - lo) / 4)
                model.jnt_range[j] = lo + margin, hi - margin
        return model

    def _obstacle_limit(self, body_name: str | None) -> _Obstacle | None:
        """The obstacle ``body_name`` and its keep-off limits: the palm body's geoms against
        its geoms at ``palm_margin``, the ``[collision.fingers]`` geoms at ``finger_margin``,
        each where its margin is set; None without an obstacle."""
        if body_name is None:
            return None
        m = self.model
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body_name)
        if body < 0 or m.body_mocapid[body] < 0:
            raise TeleopError(f"the IK model has no mocap body {body_name!r} to keep the hand off")
        own = [g for g in range(m.ngeom) if m.geom_bodyid[g] == body]  # it collides with none
        palm = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, PREFIX + self.config.palm)
        palm_limit = self._keep_off_limit(_colliding_geoms(m, palm), own, self.settings.palm_margin)
        dofs = None  # "hand": every joint keeps the fingers off
        if self.settings.finger_keep_off == "fingers":  # the joints below the palm body
            below = [b for b in mink.utils.get_subtree_body_ids(m, palm) if b != palm]
            dofs = np.isin(m.dof_bodyid, below)
        fingers = self._keep_off_limit(self.finger_geoms, own, self.settings.finger_margin, dofs)
        limits = [limit for limit in (palm_limit, fingers) if limit is not None]
        return _Obstacle(int(m.body_mocapid[body]), limits, palm_limit, fingers)

    def _keep_off_limit(self, geoms: list[int], own: list[int], margin: float, dofs=None):
        """A ``KeepOffLimit`` keeping ``geoms`` ``margin`` off the obstacle's ``own`` through
        ``dofs`` (None: all), or None where there is no margin or no geom."""
        if margin <= 0 or not geoms:
            return None
        _mark(self.model, own + geoms)
        return KeepOffLimit(
            self.model,
            [(geoms, own)],
            minimum_distance_from_collisions=margin,
            collision_detection_distance=margin + 0.03,
            dofs=dofs,
        )

    def keep_off(self, pose: np.ndarray | None, fingers: bool = True) -> None:
        """Keep the palm ``palm_margin`` and the fingers ``finger_margin`` off the obstacle at
        ``pose`` (xyz + wxyz, world) from the next frame on; None: no longer (the grip has
        engaged: the hand may touch what it holds); ``fingers`` False: the palm only."""
        if self._obstacle is None:
            return
        self._keep_off = pose is not None
        self._limits_off = [
            limit
            for limit in (self._obstacle.limits if pose is not None else ())
            if fingers or limit is not self._obstacle.finger_limit
        ]
        if pose is not None:
            d = self.configuration.data
            d.mocap_pos[self._obstacle.mocap] = pose[:3]
            d.mocap_quat[self._obstacle.mocap] = pose[3:]
            self.configuration.update()

    @property
    def fingers_kept_off(self) -> bool:
        """Whether the IK keeps the fingers ``finger_margin`` off the obstacle now."""
        finger = None if self._obstacle is None else self._obstacle.finger_limit
        return finger is not None and finger in self._limits_off

    def palm_gap(self) -> float | None:
        """The least distance (m) between the palm body's geoms and the obstacle's at the
        current configuration, up to 0.2 m (negative: inside); None while not keeping the palm
        off."""
        if not self._keep_off or self._obstacle.palm_limit is None:
            return None
        m, d = self.model, self.configuration.data
        fromto = np.zeros(6)
        return min(
            mujoco.mj_geomDistance(m, d, a, b, 0.2, fromto)
            for a, b in self._obstacle.palm_limit.geom_id_pairs
        )

    def _limits(self, dt: float) -> list:
        """The limits of an iteration of ``dt`` seconds."""
        if not self._keep_off:
            return self._limits_step
        # mink's collision limit bounds the QP's step (a displacement, dq) by its gain times the
        # remaining gap over dt, a velocity: at 1/30 s the palm could close 25 times the gap in
        # one step. Its gain times dt makes the bound the displacement it means.
        for limit in self._limits_off:
            limit.gain = OBSTACLE_GAIN * dt
        return [*self._limits_step, *self._limits_off]

    def _iterate(self, tasks: list, dt: float) -> np.ndarray:
        """One IK iteration of ``dt`` seconds: its velocity. Where the keep-off cannot back a
        geom out of the obstacle's margin within the other limits (``KeepOffLimit``), the
        iteration only forbids closing further, and ``keep_off_relaxed`` counts it."""
        limits = self._limits(dt)

        def solve() -> np.ndarray:
            return mink.solve_ik(
                self.configuration, tasks, dt, SOLVER, damping=self.settings.damping, limits=limits
            )

        try:
            return solve()
        except mink.NoSolutionFound:
            if not self._keep_off:
                raise
        self.keep_off_relaxed += 1
        for limit in self._obstacle.limits:
            limit.push = False
        try:
            return solve()
        finally:
            for limit in self._obstacle.limits:
                limit.push = True

    def reset(self, qpos: np.ndarray | None = None) -> None:
        """Start a new stream from ``qpos`` (default: the model's reference pose)."""
        q = self.model.qpos0 if qpos is None else np.asarray(qpos, dtype=np.float64)
        self.configuration.update(q.copy())
        self.filter.reset()
        self.last = RetargetResult(self.configuration.q.copy(), held=True, reason="no input yet")

    # -- targets -----------------------------------------------------------------------------
    def check(self, joints: np.ndarray | None, confidence: float | None) -> str | None:
        """Why a frame of ``joints`` (world, (21, 3); None: no hand) at ``confidence`` must
        hold the last pose, or None when it can be followed."""
        if joints is None:
            return "no hand"
        if joints.shape != (NUM_JOINTS, 3):
            raise TeleopError(f"joints must be ({NUM_JOINTS}, 3), got {joints.shape}")
        if not np.all(np.isfinite(joints)):
            return "non-finite joints"
        if confidence is not None and not confidence >= self.min_confidence:
            return f"confidence {confidence:.2f} < {self.min_confidence:.2f}"
        return None

    def human_scale(self, joints: np.ndarray) -> float:
        """Robot over human length of the wrist -> index tip chain."""
        chain = joints[[JOINT_INDEX[j] for j in SCALE_CHAIN]]
        human = float(np.linalg.norm(np.diff(chain, axis=0), axis=1).sum())
        return self.robot.reference_length / max(human, 1e-6)

    def current_scale(self, joints: np.ndarray) -> float:
        """The scale the keypoints' offsets get now: the configured one, else the median of
        the first second's samples (``joints``' own before any)."""
        return self._current_scale(joints, update=False)

    def _current_scale(self, joints: np.ndarray, update: bool) -> float:
        if self.scale is not None:
            return self.scale
        if update and len(self._scale_samples) < 30:  # settle on the first second of hand
            self._scale_samples.append(self.human_scale(joints))
        if not self._scale_samples:
            return self.human_scale(joints)
        return float(np.median(self._scale_samples))

    def _set_targets(self, joints: np.ndarray, scale: float) -> None:
        w, i, li = joints[self._frame_ids]
        rot = palm_frame_one(w, i, li)
        mujoco.mju_mat2Quat(self._wxyz_xyz[:4], rot.ravel())
        self._wxyz_xyz[4:] = w
        self.wrist.set_target(mink.SE3(self._wxyz_xyz.copy()))
        local = (joints[self._kp_joints] - w) @ rot
        factor = np.where(self._kp_is_tip, self._tip_scale(scale), scale)
        target = w + (factor[:, None] * local) @ rot.T
        self.keypoints.set_targets(target, self._kp_weights)
        if self.pinch is not None:
            d = joints[self._pinch_fingers] - joints[THUMB_TIP]
            dist = np.linalg.norm(d, axis=1)
            s = self.settings
            fade = np.clip((s.pinch_far - dist) / max(s.pinch_far - s.pinch_near, 1e-6), 0, 1)
            self.pinch.set_targets(d, s.pinch * fade)

    def _tip_scale(self, scale: float) -> float:
        return scale if self.settings.tip_scale is None else self.settings.tip_scale

    def _tasks(self) -> list:
        tasks = [self.wrist, self.keypoints, self.posture]
        if self.pinch is not None and np.any(self.pinch.cost > 0):
            tasks.append(self.pinch)
        return tasks

    # -- solving -----------------------------------------------------------------------------
    def stream_targets(
        self, joints_world: np.ndarray | None, dt: float, confidence: float | None = None
    ) -> str | None:
        """The first half of ``step``: check the frame, filter it and set the tasks' targets
        from it. Returns why the frame must hold (nothing is then set), or None."""
        joints = None if joints_world is None else np.asarray(joints_world, dtype=np.float64)
        reason = self.check(joints, confidence)
        if reason is None:
            joints = self.filter(joints, dt)
            self._set_targets(joints, self._current_scale(joints, update=True))
        return reason

    def step(
        self, joints_world: np.ndarray | None, dt: float, confidence: float | None = None
    ) -> RetargetResult:
        """One frame of a stream: filter, then ``iterations`` warm-started IK iterations whose
        motion respects the velocity limit over ``dt``. Bad frames, and a frame whose QP has
        no solution, hold the last pose."""
        reason = self.stream_targets(joints_world, dt, confidence)
        if reason is not None:
            self.last = RetargetResult(self.last.qpos.copy(), held=True, reason=reason)
            return self.last
        n = self.settings.iterations
        tasks = self._tasks()
        for _ in range(n):
            try:
                v = self._iterate(tasks, dt / n)
            except mink.NoSolutionFound:
                self.configuration.update(self.last.qpos.copy())
                self.last = RetargetResult(self.last.qpos.copy(), held=True, reason=NO_SOLUTION)
                return self.last
            self.configuration.integrate_inplace(v, dt / n)
        self.last = RetargetResult(self.configuration.q.copy(), held=False, iterations=n)
        return self.last

    def solve(
        self,
        joints_world: np.ndarray,
        max_iterations: int = 300,
        tolerance: float = 1e-5,
        qpos: np.ndarray | None = None,
    ) -> RetargetResult:
        """One frame to convergence (no filter), from ``qpos`` or the current configuration,
        in steps of at most the velocity limit times ``SOLVE_DT`` so that the collision limit
        sees every approach; ``tolerance`` is on the step norm."""
        joints = np.asarray(joints_world, dtype=np.float64)
        reason = self.check(joints, None)
        if reason is not None:
            raise TeleopError(f"cannot retarget: {reason}")
        if qpos is not None:
            self.configuration.update(np.asarray(qpos, dtype=np.float64).copy())
        self._set_targets(joints, self._current_scale(joints, update=False))
        tasks = self._tasks()
        it = 0
        for it in range(1, max_iterations + 1):  # noqa: B007 - reported
            try:
                v = self._iterate(tasks, SOLVE_DT)
            except mink.NoSolutionFound:
                raise TeleopError(f"cannot retarget: {NO_SOLUTION}") from None
            self.configuration.integrate_inplace(v, SOLVE_DT)
            if np.linalg.norm(v) * SOLVE_DT < tolerance:
                break
        self.last = RetargetResult(self.configuration.q.copy(), held=False, iterations=it)
        return self.last

    # -- measures ----------------------------------------------------------------------------
    def fingertip_error(self, joints_world: np.ndarray) -> float:
        """Mean distance (m) of robot fingertips from the human ones times ``tip_scale``, both in
        their own palm frame, at the current configuration."""
        joints = np.asarray(joints_world, dtype=np.float64)
        scale = self._tip_scale(self.current_scale(joints))
        w, i, li = joints[self._frame_ids]
        human = (joints[list(TIPS)] - w) @ palm_frame(w, i, li) * scale
        d = self.configuration.data
        site = self.robot.palm_site
        robot_tips = np.array(
            [
                d.site_xpos[self.robot.keypoint_sites[t]]
                for t in TIPS
                if t in self.robot.keypoint_sites
            ]
        )
        robot = (robot_tips - d.site_xpos[site]) @ d.site_xmat[site].reshape(3, 3)
        mapped = [k for k, t in enumerate(TIPS) if t in self.robot.keypoint_sites]
        return float(np.linalg.norm(robot - human[mapped], axis=1).mean())

    def wrist_error(self, joints_world: np.ndarray) -> tuple[float, float]:
        """How far the robot's palm frame (``retarget_palm``), at the current configuration,
        is from the human's: the origins' distance (m) and the angle (rad) between the frames."""
        joints = np.asarray(joints_world, dtype=np.float64)
        w, i, li = joints[self._frame_ids]
        d = self.configuration.data
        site = self.robot.palm_site
        position = float(np.linalg.norm(d.site_xpos[site] - w))
        return position, rotation_angle(d.site_xmat[site].reshape(3, 3), palm_frame(w, i, li))

    def fingertip_target_error(self) -> float:
        """Mean world distance (m) of the robot's fingertips, at the current configuration,
        from the targets the keypoint task holds: how well a solver met what it was asked."""
        tips = self._kp_is_tip
        p = self.configuration.data.site_xpos[self.keypoints.a[tips]]
        return float(np.linalg.norm(p - self.keypoints.target[tips], axis=1).mean())

    def pinch_error(self, joints_world: np.ndarray, near: float | None = None) -> float | None:
        """Mean |robot - human| thumb-finger distance (m) over pairs the human holds closer than
        ``near`` (default ``pinch_near``); None when there are none."""
        joints = np.asarray(joints_world, dtype=np.float64)
        near = self.settings.pinch_near if near is None else near
        kp = self.robot.keypoint_sites
        p = self.configuration.data.site_xpos
        errs = []
        for t in self._pinch_fingers:
            dh = np.linalg.norm(joints[t] - joints[THUMB_TIP])
            if dh < near:
                errs.append(abs(np.linalg.norm(p[kp[t]] - p[kp[THUMB_TIP]]) - dh))
        return float(np.mean(errs)) if errs else None

    def limit_violations(self, qpos: np.ndarray | None = None, tol: float = 1e-4) -> int:
        """Robot joints outside their range by more than ``tol``."""
        m = self.model
        q = self.configuration.q if qpos is None else qpos
        count = 0
        for j in range(m.njnt):
            if m.jnt_limited[j] and int(m.jnt_type[j]) in SCALAR_JOINTS:
                v = q[m.jnt_qposadr[j]]
                count += int(v < m.jnt_range[j, 0] - tol or v > m.jnt_range[j, 1] + tol)
        return count

    def coupling_errors_deg(self, qpos: np.ndarray | None = None) -> np.ndarray:
        """(n,) per coupling of ``self.tendons``: how far (degrees) its tendon's last joint
        (Adroit: the middle phalanx's J1) sits from where the tendon's range lets it be; 0
        where the coupling holds."""
        q = self.configuration.q if qpos is None else qpos
        coupled = self.tendons.couplings
        per_joint = np.array([abs(c.coef[-1]) for c in coupled])
        return np.degrees(coupling_violation(coupled, q) / per_joint) if coupled else per_joint

    def coupling_violations(self, qpos: np.ndarray | None = None, tol_deg: float = 0.5) -> int:
        """Couplings broken by more than ``tol_deg`` (``coupling_errors_deg``)."""
        return int((self.coupling_errors_deg(qpos) > tol_deg).sum())

    def collisions(self, depth: float = 0.001) -> int:
        """Finger-finger and finger-table geom pairs interpenetrating deeper than ``depth``."""
        m, d = self.model, self.configuration.data
        fromto = np.zeros(6)
        count = 0
        for ga, gb in self.collision_pairs:
            for a in ga:
                for b in gb:
                    if mujoco.mj_geomDistance(m, d, a, b, 0.05, fromto) < -depth:
                        count += 1
        return count
