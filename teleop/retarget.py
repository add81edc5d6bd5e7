"""Retarget 21 human hand joints (world frame) onto a MuJoCo robot hand with mink.

    r = Retargeter(load_robot("adroit"))
    out = r.step(joints_world, dt=1 / 30, confidence=c)   # a stream: warm-started, filtered
    out = r.solve(joints_world)                           # one frame, to convergence
    python -m teleop.retarget bench --hand adroit --json [--baseline scipy]

The problem, solved by mink's differential IK (QP with the daqp solver) each iteration:

============== ==============================================================================
wrist          ``FrameTask`` on the robot's palm-frame site (``teleop.hands``): position and
               orientation of the human palm frame. It drives the arm or floating base.
keypoints      every mapped keypoint except the wrist, at the human keypoint's offset in the
               human palm frame times the hand's ``scale`` (fingertips: ``tip_scale``, 1 by
               default, so that the robot touches where the human touched), placed in the
               target palm frame, fingertips then moved ``squeeze`` towards their centroid
               (position-controlled fingers only press on what they aim inside).
               Fingertips weigh ``fingertip``, the other keypoints ``intermediate``.
pinch          DexPilot-like: for each finger, the robot thumb-tip -> fingertip vector towards
               the human's *unscaled* one, weighted fully below ``pinch_near`` and fading to
               zero at ``pinch_far``; small pinches survive scaling.
posture        a small pull towards the model's reference pose (regularisation).
limits         joint limits; in streaming also a velocity limit (``velocity_limit``); and
               mink's collision-avoidance limit between the collision geoms of different
               fingers and between the fingers and the table.
============== ==============================================================================

Input filtering: the one-euro filter (Casiez et al., CHI 2012) per coordinate, with cutoff
``min_cutoff + beta * |speed|`` Hz: still hands are smoothed hard, fast ones follow with little
lag. A frame whose joints are not finite or whose confidence is under ``min_confidence`` holds
the last pose and is flagged ``held``; it never reaches the filter or the solver.

``bench --baseline scipy`` also runs ``least_squares_ik`` on the same stream: a plain SciPy
least-squares IK towards the same position targets (same filter, same mapping), solved to its
tolerance each frame from the last frame's solution. ``fingertip_target_error_mm`` (world
distance of the robot fingertips from the targets a solver was given) says how well each met
its targets; ``fingertip_error_mm`` (in the palm frame) also counts a tilted palm, which the
baseline, having no orientation term, trades for positions.
"""

from __future__ import annotations

import copy
import math
import sys
import time
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from estimator.skeleton import FINGER_CHAINS, JOINT_INDEX, NUM_JOINTS, TIPS
from teleop import TeleopError
from teleop.hands import (
    FRAME_JOINTS,
    PREFIX,
    SCALE_CHAIN,
    RobotHand,
    load_robot,
    palm_frame,
)

SOLVER = "daqp"
SOLVE_DT = 0.05  # s per iteration of ``Retargeter.solve``
THUMB_TIP = FINGER_CHAINS["thumb"][-1]
_SCALAR_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
COLLISION_BIT = 1 << 3  # a contype/conaffinity bit of the IK model only


def _palm_frame_one(w: np.ndarray, i: np.ndarray, li: np.ndarray) -> np.ndarray:
    """``palm_frame`` for one frame, with MuJoCo's small-vector routines (no NumPy overhead)."""
    a, b = i - w, li - w
    x = a + b
    x /= math.sqrt(x @ x)
    n, y = np.empty(3), np.empty(3)
    mujoco.mju_cross(n, a, b)
    z = n - (n @ x) * x
    z /= math.sqrt(z @ z)
    mujoco.mju_cross(y, z, x)
    return np.column_stack([x, y, z])


class OneEuroFilter:
    """The one-euro filter on arrays (module docstring); ``reset`` forgets the past."""

    def __init__(self, min_cutoff: float = 1.5, beta: float = 4.0, d_cutoff: float = 1.0):
        self.min_cutoff, self.beta, self.d_cutoff = min_cutoff, beta, d_cutoff
        self.reset()

    def reset(self) -> None:
        self._x: np.ndarray | None = None
        self._dx: np.ndarray | None = None

    @staticmethod
    def _alpha(cutoff, dt: float):
        tau = 1.0 / (2 * math.pi * cutoff)
        return 1.0 / (1.0 + tau / dt)

    def __call__(self, x: np.ndarray, dt: float) -> np.ndarray:
        if self._x is None or dt <= 0:
            self._x, self._dx = x.copy(), np.zeros_like(x)
            return x.copy()
        dx = (x - self._x) / dt
        a_d = self._alpha(self.d_cutoff, dt)
        self._dx = a_d * dx + (1 - a_d) * self._dx
        speed = np.linalg.norm(self._dx, axis=-1, keepdims=True)
        a = self._alpha(self.min_cutoff + self.beta * speed, dt)
        self._x = a * x + (1 - a) * self._x
        return self._x.copy()


class KeypointTask(mink.Task):
    """World positions of robot sites, or of differences ``site_a - site_b``, towards targets.

    One task for all keypoints: one error vector and one Jacobian, instead of one 6-D frame
    task each. ``set_targets`` sets the targets (k, 3) and per-row weights (k,).
    """

    def __init__(self, model: mujoco.MjModel, sites_a, sites_b=None):
        self.a = np.asarray(sites_a, dtype=int)
        self.b = np.full_like(self.a, -1) if sites_b is None else np.asarray(sites_b, dtype=int)
        k = len(self.a)
        super().__init__(cost=np.ones(3 * k))
        self.target = np.zeros((k, 3))
        self._unique = np.unique(np.concatenate([self.a, self.b[self.b >= 0]]))
        row = {int(s): i for i, s in enumerate(self._unique)}
        self._rows_a = np.array([row[int(s)] for s in self.a])
        self._has_b = self.b >= 0
        self._rows_b = np.array([row[int(s)] for s in self.b[self._has_b]], dtype=int)
        self._jac = np.zeros((len(self._unique), 3, model.nv))

    def set_targets(self, target: np.ndarray, weights: np.ndarray) -> None:
        self.target[:] = target
        self.cost = np.repeat(np.asarray(weights, dtype=np.float64), 3)

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        p = configuration.data.site_xpos
        e = p[self.a] - self.target
        e[self._has_b] -= p[self.b[self._has_b]]
        return e.ravel()

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        m, d = configuration.model, configuration.data
        for i, s in enumerate(self._unique):
            mujoco.mj_jacSite(m, d, self._jac[i], None, int(s))
        jac = self._jac[self._rows_a]
        jac[self._has_b] -= self._jac[self._rows_b]
        return jac.reshape(-1, m.nv)


@dataclass
class RetargetResult:
    qpos: np.ndarray  # the robot model's qpos (nq,)
    held: bool  # True: the input was rejected and the last pose kept
    reason: str | None = None  # why it was held
    iterations: int = 0


class Retargeter:
    """Human joints (21, 3) in the world frame -> robot qpos (module docstring)."""

    def __init__(self, robot: RobotHand | str, min_confidence: float = 0.3,
                 filter: OneEuroFilter | None = None, collisions: bool = True,
                 squeeze: float = 0.0):
        self.robot = robot if isinstance(robot, RobotHand) else load_robot(robot)
        self.config = self.robot.config
        self.settings = self.config.retarget
        self.min_confidence = min_confidence
        self.squeeze = squeeze
        self.filter = filter if filter is not None else OneEuroFilter()
        self.model = self._ik_model(collisions)
        self.configuration = mink.Configuration(self.model)
        s = self.settings
        kp = self.robot.keypoint_sites
        self._frame_ids = [JOINT_INDEX[j] for j in FRAME_JOINTS]
        self._kp_joints = np.array(sorted(j for j in kp if j != 0))
        self._kp_weights = np.array([s.fingertip if j in TIPS else s.intermediate
                                     for j in self._kp_joints])
        self._kp_is_tip = np.isin(self._kp_joints, TIPS)
        self.keypoints = KeypointTask(self.model, [kp[j] for j in self._kp_joints])
        self._pinch_fingers = np.array([t for t in TIPS[1:] if t in kp and THUMB_TIP in kp])
        self.pinch = (KeypointTask(self.model, [kp[t] for t in self._pinch_fingers],
                                   [kp[THUMB_TIP]] * len(self._pinch_fingers))
                      if len(self._pinch_fingers) else None)
        self.wrist = mink.FrameTask(PREFIX + "retarget_palm", "site",
                                    position_cost=s.wrist_position,
                                    orientation_cost=s.wrist_orientation)
        self.posture = mink.PostureTask(self.model, cost=s.posture)
        self.posture.set_target(self.model.qpos0)
        robot_joints = [self.model.joint(j).name for j in range(self.model.njnt)
                        if self.model.joint(j).name.startswith(PREFIX)
                        and int(self.model.jnt_type[j]) in _SCALAR_JOINTS]
        self._limits_step = [mink.ConfigurationLimit(self.model),
                             mink.VelocityLimit(self.model, {n: s.velocity_limit
                                                             for n in robot_joints})]
        if collisions and self._collision_pairs:
            self._limits_step.append(mink.CollisionAvoidanceLimit(
                self.model, self._collision_pairs,
                minimum_distance_from_collisions=self.config.collision_margin,
                collision_detection_distance=self.config.collision_margin + 0.03))
        self._wxyz_xyz = np.zeros(7)
        self.scale = s.scale
        self._scale_samples: list[float] = []
        self.reset()

    # -- set-up ------------------------------------------------------------------------------
    def _ik_model(self, collisions: bool) -> mujoco.MjModel:
        """A copy of the robot's model whose finger and table geoms collide with each other
        in a bit of their own, so that mink's collision limit sees every configured pair."""
        model = copy.copy(self.robot.model)
        fingers = []
        for finger, bodies in self.config.fingers.items():
            ids = []
            for name in bodies:
                body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PREFIX + name)
                if body < 0:
                    raise TeleopError(f"{self.config.source}: collision.fingers.{finger}: no "
                                      f"body {name!r}")
                ids += [g for g in range(model.ngeom) if model.geom_bodyid[g] == body
                        and (model.geom_contype[g] or model.geom_conaffinity[g])]
            fingers.append(ids)
        # the thumb against every finger; each other finger against its neighbour
        pairs = [(a, b) for i, a in enumerate(fingers) for k, b in enumerate(fingers)
                 if a and b and (i == 0 < k or k == i + 1 > 1)]
        if self.config.table_collision:
            table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table")
            tips = [g for f in fingers for g in f]
            if table >= 0 and tips:
                pairs.append((tips, [table]))
                model.geom_contype[table] |= COLLISION_BIT
                model.geom_conaffinity[table] |= COLLISION_BIT
        for g in (g for f in fingers for g in f):
            model.geom_contype[g] |= COLLISION_BIT
            model.geom_conaffinity[g] |= COLLISION_BIT
        self._collision_pairs = pairs if collisions else []
        return model

    def reset(self, qpos: np.ndarray | None = None) -> None:
        """Start a new stream from ``qpos`` (default: the model's reference pose)."""
        q = self.model.qpos0 if qpos is None else np.asarray(qpos, dtype=np.float64)
        self.configuration.update(q.copy())
        self.filter.reset()
        self.last = RetargetResult(self.configuration.q.copy(), held=True, reason="no input yet")

    # -- targets -----------------------------------------------------------------------------
    def _check(self, joints: np.ndarray, confidence: float | None) -> str | None:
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
        rot = _palm_frame_one(w, i, li)
        mujoco.mju_mat2Quat(self._wxyz_xyz[:4], rot.ravel())
        self._wxyz_xyz[4:] = w
        self.wrist.set_target(mink.SE3(self._wxyz_xyz.copy()))
        local = (joints[self._kp_joints] - w) @ rot
        factor = np.where(self._kp_is_tip, self._tip_scale(scale), scale)
        target = w + (factor[:, None] * local) @ rot.T
        if self.squeeze > 0:
            tips = target[self._kp_is_tip]
            towards = tips.mean(axis=0) - tips
            dist = np.linalg.norm(towards, axis=1, keepdims=True)
            target[self._kp_is_tip] = tips + towards * np.minimum(1.0, self.squeeze
                                                                  / np.maximum(dist, 1e-9))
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
    def stream_targets(self, joints_world: np.ndarray | None, dt: float,
                       confidence: float | None = None) -> str | None:
        """The first half of ``step``: check the frame, filter it and set the tasks' targets
        from it. Returns why the frame must hold (nothing is then set), or None."""
        joints = None if joints_world is None else np.asarray(joints_world, dtype=np.float64)
        reason = self._check(joints, confidence)
        if reason is None:
            joints = self.filter(joints, dt)
            self._set_targets(joints, self._current_scale(joints, update=True))
        return reason

    def step(self, joints_world: np.ndarray | None, dt: float,
             confidence: float | None = None) -> RetargetResult:
        """One frame of a stream: filter, then ``iterations`` warm-started IK iterations whose
        motion respects the velocity limit over ``dt``. Bad frames hold the last pose."""
        reason = self.stream_targets(joints_world, dt, confidence)
        if reason is not None:
            self.last = RetargetResult(self.last.qpos.copy(), held=True, reason=reason)
            return self.last
        n = self.settings.iterations
        tasks = self._tasks()
        for _ in range(n):
            v = mink.solve_ik(self.configuration, tasks, dt / n, SOLVER,
                              damping=self.settings.damping, limits=self._limits_step)
            self.configuration.integrate_inplace(v, dt / n)
        self.last = RetargetResult(self.configuration.q.copy(), held=False, iterations=n)
        return self.last

    def solve(self, joints_world: np.ndarray, max_iterations: int = 300,
              tolerance: float = 1e-5, qpos: np.ndarray | None = None) -> RetargetResult:
        """One frame to convergence (no filter), from ``qpos`` or the current configuration,
        in steps of at most the velocity limit times ``SOLVE_DT`` so that the collision limit
        sees every approach; ``tolerance`` is on the step norm."""
        joints = np.asarray(joints_world, dtype=np.float64)
        reason = self._check(joints, None)
        if reason is not None:
            raise TeleopError(f"cannot retarget: {reason}")
        if qpos is not None:
            self.configuration.update(np.asarray(qpos, dtype=np.float64).copy())
        self._set_targets(joints, self._current_scale(joints, update=False))
        tasks = self._tasks()
        it = 0
        for it in range(1, max_iterations + 1):  # noqa: B007 - reported
            v = mink.solve_ik(self.configuration, tasks, SOLVE_DT, SOLVER,
                              damping=self.settings.damping, limits=self._limits_step)
            self.configuration.integrate_inplace(v, SOLVE_DT)
            if np.linalg.norm(v) * SOLVE_DT < tolerance:
                break
        self.last = RetargetResult(self.configuration.q.copy(), held=False, iterations=it)
        return self.last

    # -- measures ----------------------------------------------------------------------------
    def robot_keypoints(self, qpos: np.ndarray | None = None) -> dict[int, np.ndarray]:
        """World positions of the robot's mapped keypoints at ``qpos`` (default: current)."""
        if qpos is not None:
            self.configuration.update(np.asarray(qpos, dtype=np.float64).copy())
        p = self.configuration.data.site_xpos
        return {j: p[s].copy() for j, s in self.robot.keypoint_sites.items()}

    def fingertip_error(self, joints_world: np.ndarray) -> float:
        """Mean distance (m) of robot fingertips from the human ones times ``tip_scale`` (before
        any squeeze), both in their own palm frame, at the current configuration."""
        joints = np.asarray(joints_world, dtype=np.float64)
        scale = self._tip_scale(self._current_scale(joints, update=False))
        w, i, li = joints[self._frame_ids]
        human = (joints[list(TIPS)] - w) @ palm_frame(w, i, li) * scale
        d = self.configuration.data
        site = self.robot.palm_site
        robot_tips = np.array([d.site_xpos[self.robot.keypoint_sites[t]] for t in TIPS
                               if t in self.robot.keypoint_sites])
        robot = (robot_tips - d.site_xpos[site]) @ d.site_xmat[site].reshape(3, 3)
        mapped = [k for k, t in enumerate(TIPS) if t in self.robot.keypoint_sites]
        return float(np.linalg.norm(robot - human[mapped], axis=1).mean())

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
            if m.jnt_limited[j] and int(m.jnt_type[j]) in _SCALAR_JOINTS:
                v = q[m.jnt_qposadr[j]]
                count += int(v < m.jnt_range[j, 0] - tol or v > m.jnt_range[j, 1] + tol)
        return count

    def collisions(self, depth: float = 0.001) -> int:
        """Finger-finger and finger-table geom pairs interpenetrating deeper than ``depth``."""
        m, d = self.model, self.configuration.data
        fromto = np.zeros(6)
        count = 0
        for ga, gb in self._collision_pairs:
            for a in ga:
                for b in gb:
                    if mujoco.mj_geomDistance(m, d, a, b, 0.05, fromto) < -depth:
                        count += 1
        return count


# ---------------------------------------------------------------------------------------------
# A natural stream for the benchmark and tests.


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
        from estimator.synth.hand import quat_from_matrix

        r_hand = frame @ self._frame0.T
        self.hand.set_pose(angles, origin - r_hand @ self._wrist0, quat_from_matrix(r_hand))
        return self.hand.keypoints()


def reference_palm(robot: RobotHand) -> tuple[np.ndarray, np.ndarray]:
    """The robot's palm frame (axes (3, 3), origin (3,)) at its reference pose."""
    data = mujoco.MjData(robot.model)
    mujoco.mj_kinematics(robot.model, data)
    site = robot.palm_site
    return data.site_xmat[site].reshape(3, 3).copy(), data.site_xpos[site].copy()


def pose_stream(robot: RobotHand, frames: int, fps: float = 30.0, seed: int = 0,
                key_seconds: float = 0.6, wrist_travel: float = 0.05,
                wrist_turn_deg: float = 20.0) -> np.ndarray:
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
        offset = wrist_travel * np.sin(2 * np.pi * np.array([0.23, 0.31, 0.17]) * time_s
                                       + phase[:3])
        turn = np.deg2rad(wrist_turn_deg) * np.sin(2 * np.pi * np.array([0.19, 0.27, 0.13])
                                                   * time_s + phase[3:])
        mujoco.mju_axisAngle2Quat(quat, turn / (np.linalg.norm(turn) + 1e-12),
                                  float(np.linalg.norm(turn)))
        mujoco.mju_quat2Mat(rot, quat)
        out[t] = human.joints(angles, rot.reshape(3, 3) @ r_ref, centre + offset)
    return out


# ---------------------------------------------------------------------------------------------
# A reference to compare with: plain least-squares IK (SciPy), no mink.


def qpos_bounds(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds (nq,) of every qpos: the joint's range where it is limited,
    unbounded where not. Only for models of hinge and slide joints (qpos = qvel coordinates)."""
    if model.nq != model.nv or any(int(t) not in _SCALAR_JOINTS for t in model.jnt_type):
        raise TeleopError("the least-squares baseline needs a model of hinge and slide joints "
                          f"only (nq {model.nq}, nv {model.nv})")
    lower, upper = np.full(model.nq, -np.inf), np.full(model.nq, np.inf)
    for j in range(model.njnt):
        if model.jnt_limited[j]:
            lower[model.jnt_qposadr[j]], upper[model.jnt_qposadr[j]] = model.jnt_range[j]
    return lower, upper


def least_squares_ik(r: Retargeter, q0: np.ndarray, data: mujoco.MjData,
                     bounds: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, int]:
    """Plain least-squares IK towards the position targets ``r``'s tasks hold now (set by
    ``r.stream_targets``): the baseline ``bench`` compares mink with.

    Solves, with ``scipy.optimize.least_squares`` (trust-region reflective, its default
    tolerances),

        min_q  sum_k  w_k^2 |p_k(q) - p*_k|^2   subject to  lower <= q <= upper,

    where p_k are the world positions of the palm site and of the keypoint sites, p*_k the
    wrist task's target position and the keypoint targets, and w_k the same weights mink gives
    them (``wrist_position``, ``fingertip``, ``intermediate``: mink scales each residual row by
    its cost). The Jacobian is MuJoCo's (``mj_jacSite``; d qpos = d qvel for hinge and slide
    joints). No palm orientation, pinch, posture, velocity or collision terms: the IK one
    writes first. Warm-started from ``q0`` (clipped into the bounds); ``data`` is scratch.

    Returns:
        The solution (nq,) and the number of residual evaluations it took.
    """
    from scipy.optimize import least_squares

    model = r.model
    sites = np.r_[r.robot.palm_site, r.keypoints.a]  # (k,)
    target = np.vstack([r.wrist.transform_target_to_world.translation(), r.keypoints.target])
    weight = np.r_[r.settings.wrist_position, r.keypoints.cost[::3]][:, None]  # (k, 1)
    jac = np.zeros((len(sites), 3, model.nv))  # (k, 3, nv)

    def residuals(q: np.ndarray) -> np.ndarray:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        return (weight * (data.site_xpos[sites] - target)).ravel()

    def jacobian(q: np.ndarray) -> np.ndarray:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)  # the dof axes mj_jacSite reads
        for k, s in enumerate(sites):
            mujoco.mj_jacSite(model, data, jac[k], None, int(s))
        return (weight[:, :, None] * jac).reshape(-1, model.nv)

    x0 = np.clip(q0, *bounds)
    solution = least_squares(residuals, x0, jac=jacobian, bounds=bounds, method="trf")
    return solution.x, int(solution.nfev)


def _tip_target_error(r: Retargeter) -> float:
    """Mean world distance (m) of the robot's fingertips, at ``r``'s configuration, from the
    targets its keypoint task holds: how well a solver met what it was asked."""
    tips = r._kp_is_tip
    p = r.configuration.data.site_xpos[r.keypoints.a[tips]]
    return float(np.linalg.norm(p - r.keypoints.target[tips], axis=1).mean())


def _scipy_stream(robot: RobotHand, stream: np.ndarray) -> dict:
    """``least_squares_ik`` over ``stream``, warm-started frame to frame, with the targets of a
    fresh ``Retargeter`` (the same filter and mapping as the mink run) and its measures."""
    r = Retargeter(robot)  # sets targets and measures; its mink solver never runs
    data = mujoco.MjData(r.model)
    bounds = qpos_bounds(r.model)
    r.stream_targets(stream[0], 1 / 30)
    q, _ = least_squares_ik(r, r.model.qpos0, data, bounds)
    times, tips, tip_targets, evaluations, limits, cols = [], [], [], [], 0, 0
    for k, joints in enumerate(stream[1:]):
        t0 = time.perf_counter()
        r.stream_targets(joints, 1 / 30)
        q, nfev = least_squares_ik(r, q, data, bounds)
        times.append(time.perf_counter() - t0)
        evaluations.append(nfev)
        if k % 5 == 0:  # the frames the mink run measures
            r.configuration.update(q)
            tips.append(r.fingertip_error(joints))
            tip_targets.append(_tip_target_error(r))
            limits += r.limit_violations()
            cols += r.collisions()
    ms = 1000.0 * np.array(times)
    return {
        "solver": "scipy.optimize.least_squares (trf), analytic Jacobian, warm-started",
        "retarget_ms_p50": round(float(np.percentile(ms, 50)), 3),
        "retarget_ms_p95": round(float(np.percentile(ms, 95)), 3),
        "fingertip_error_mm": round(1000 * float(np.mean(tips)), 2),
        "fingertip_target_error_mm": round(1000 * float(np.mean(tip_targets)), 2),
        "evaluations_per_frame": round(float(np.mean(evaluations)), 1),
        "measured_frames": len(tips),
        "joint_limit_violations": limits, "self_collisions": cols,
    }


def bench(hand: str, frames: int = 600, seed: int = 0, baseline: str | None = None) -> dict:
    """The figures of ``python -m teleop.retarget bench``; ``baseline="scipy"`` adds those of
    ``least_squares_ik`` on the same stream (``scipy_baseline``) and ``scipy_over_mink_p50``."""
    if baseline not in (None, "scipy"):
        raise TeleopError(f"unknown baseline {baseline!r}; known: scipy")
    robot = load_robot(hand)
    stream = pose_stream(robot, frames, seed=seed)
    r = Retargeter(robot)
    times, tips, tip_targets, pinches, limits, cols = [], [], [], [], 0, 0
    r.step(stream[0], 1 / 30)
    for k, joints in enumerate(stream[1:]):
        t0 = time.perf_counter()
        r.step(joints, 1 / 30)
        times.append(time.perf_counter() - t0)
        if k % 5 == 0:  # what the stream delivers, measured outside the timing
            tips.append(r.fingertip_error(joints))
            p = r.pinch_error(joints)
            if p is not None:
                pinches.append(p)
            tip_targets.append(_tip_target_error(r))
            limits += r.limit_violations()
            cols += r.collisions()
    converged = []
    for joints in stream[::20]:
        r.solve(joints)
        converged.append(r.fingertip_error(joints))
    ms = 1000.0 * np.array(times)
    result = {
        "hand": hand, "frames": frames, "iterations_per_frame": r.settings.iterations,
        "retarget_ms_p50": round(float(np.percentile(ms, 50)), 3),
        "retarget_ms_p95": round(float(np.percentile(ms, 95)), 3),
        "fingertip_error_mm": round(1000 * float(np.mean(tips)), 2),
        "fingertip_error_mm_converged": round(1000 * float(np.mean(converged)), 2),
        "fingertip_target_error_mm": round(1000 * float(np.mean(tip_targets)), 2),
        "pinch_error_mm": round(1000 * float(np.mean(pinches)), 2) if pinches else None,
        "pinch_frames": len(pinches), "measured_frames": len(tips),
        "joint_limit_violations": limits, "self_collisions": cols,
        "scale": round(r._current_scale(stream[0], update=False), 4),
    }
    if baseline == "scipy":
        result["scipy_baseline"] = _scipy_stream(robot, stream)
        result["scipy_over_mink_p50"] = round(result["scipy_baseline"]["retarget_ms_p50"]
                                              / result["retarget_ms_p50"], 2)
    return result


def preview(hand: str, out: str, families: tuple[str, ...] = (
        "open", "fist", "pinch", "power", "tripod", "point")) -> str:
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
    with SceneCamera(robot.model, 320, 240, look_at_camera(centre, 0.42, 200.0, -35.0),
                     transparent=True) as cam:
        for name in families:
            joints = human.joints(np.r_[family_angles(name), 0.0, 0.0], frame, origin)
            res = r.solve(joints.astype(np.float64), qpos=robot.model.qpos0)
            data.qpos[:] = res.qpos
            mujoco.mj_kinematics(robot.model, data)
            tiles.append(label(cam.render(data, skeleton=joints), f"{hand}: {name}"))
    rows = [np.concatenate(tiles[i:i + 3], axis=1) for i in range(0, len(tiles), 3)]
    Image.fromarray(np.concatenate(rows, axis=0)).save(out)
    return out


def main(argv: list[str] | None = None) -> int:
    import json

    from estimator.cli import ArgumentParser, positive_int

    p = ArgumentParser(prog="python -m teleop.retarget", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="speed and accuracy on a natural pose stream")
    b.add_argument("--hand", default="adroit")
    b.add_argument("--frames", type=positive_int, default=600)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--baseline", default=None,
                   help="'scipy': also a plain SciPy least-squares IK on the same stream")
    v = sub.add_parser("preview", help="a PNG of the robot in retargeted pose families")
    v.add_argument("--hand", default="adroit")
    v.add_argument("--out", required=True)
    args = p.parse_args(argv)
    if args.command == "preview":
        print(preview(args.hand, args.out))
        return 0
    result = bench(args.hand, args.frames, args.seed, args.baseline)
    print(json.dumps(result) if args.json else "\n".join(f"{k}: {v}" for k, v in result.items()))
    return 0


if __name__ == "__main__":
    from teleop.cli import run

    sys.exit(run(main))
