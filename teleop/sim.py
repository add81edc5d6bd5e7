"""The robot scene in physics: table + robot hand + the recording's object.

``RobotScene(hand, obj, object_pose)`` compiles ``scenes/table.xml`` with the hand attached
(``teleop.hands``) and the object as a free body resting at ``object_pose`` (world xyz + wxyz),
lets it settle, and then ``step(qpos_target, seconds)`` drives every actuated robot joint towards
the retargeted configuration under position control for that long. An affine MuJoCo actuator
``gain * ctrl + b0 + b1 * q`` holds ``q`` at ``ctrl = -(b0 + b1 q) / gain``: that is the ``ctrl``
sent, clipped to the actuator's range, so models whose servos are not unit-gain (Adroit's arm)
are driven correctly. The robot's bodies are gravity-compensated (``body_gravcomp``). The finger
servos have ``[sim]``'s stiffness and force limit, and ``finger_servos`` (``FingerServos``) moves
them towards ``[grip]``'s while the grip presses (``teleop.run`` sets its level every frame).

The scene runs MuJoCo's no-slip pass (``noslip``: ``NOSLIP_ITERATIONS`` iterations of its
``noslip_iterations`` option after the main solver). MuJoCo's contacts are soft: under a steady
tangential load a contact inside its friction cone still drifts, and in a grasp that drift is
the held object creeping out of the fingers (a 566 g box pushed with 55 N crept past 2 cm in
0.2 s between fingers pressing it with 83 N at a friction of 1.5). The pass removes the drift
and keeps each contact's force inside its cone: an object pushed harder than its friction holds
slides as it would without it (``tests/teleop/test_sim.py``). It is friction made static, not
glue: nothing holds an object that its contacts' forces cannot.

A diverged simulation is one that MuJoCo itself found unstable (a NaN, infinite or huge
``qpos``, ``qvel`` or ``qacc``: MuJoCo then resets the data to the model's defaults, a finite
state the simulation never reached), a state that is not finite, a degree of freedom faster than
``MAX_JOINT_SPEED`` or an object flung faster than ``max_object_speed`` (``MAX_OBJECT_SPEED``;
a caller that tells a thrown object from a simulator failure itself sets it to ``math.inf``,
and ``reject_step`` is how it calls a step diverged). ``step`` then puts the scene back into its
last good state, returns False and says why in ``divergence``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from teleop import TeleopError
from teleop.hands import (
    PREFIX,
    SCALAR_JOINTS,
    HandConfig,
    RobotHand,
    build_scene_spec,
    load_hand,
    robot_from_spec,
)

OBJECT_BODY = "object"
OBJECT_COLLISION = 0b111  # collides with the table and with every robot's geoms
MAX_OBJECT_SPEED = 5.0  # m/s
MAX_JOINT_SPEED = 1000.0  # rad/s or m/s, any degree of freedom; full-range random actions reach 50
# The no-slip pass's iterations (module docstring). Of the seeded set's 96 grasp recordings,
# truth-driven (RESULTS.md "Grasp transfer on the seeded set"), quad16 lifted 71 and held 33 of
# them against 4 of grasp_eval's 6 pushes without it, 72 and 49 at 2 iterations, 70 and 51 at 5.
NOSLIP_ITERATIONS = 5
# The warnings with which mj_step resets an unstable simulation to the model's defaults.
UNSTABLE = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


def clear_instability(data: mujoco.MjData) -> None:
    """Forget MuJoCo's instability warnings, so that ``instability`` sees only what follows."""
    for warning in UNSTABLE:
        data.warning[warning].number = 0


def instability(data: mujoco.MjData) -> str | None:
    """Why the simulation is unstable since ``clear_instability`` (MuJoCo warned and reset the
    data, or the state is not finite), or None."""
    for warning in UNSTABLE:
        if data.warning[warning].number:
            return f"MuJoCo {mujoco.mjtWarning(warning).name} (it reset the data)"
    if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
        return "a state that is not finite"
    return None


@dataclass
class Contacts:
    count: int  # robot-object contacts
    bodies: list[str]  # robot bodies touching the object (without the prefix)
    force: float  # N, summed normal force


def _force_limits(model: mujoco.MjModel, actuators: np.ndarray) -> np.ndarray:
    """(n, 2) the actuators' force ranges, infinite where they have none."""
    limited = model.actuator_forcelimited[actuators].astype(bool)[:, None]
    return np.where(limited, model.actuator_forcerange[actuators], [-np.inf, np.inf])


def _capped(limits: np.ndarray, torque: float) -> np.ndarray:
    """(n, 2) force ranges of at most ``torque`` either way, within ``limits``."""
    return np.stack([np.maximum(limits[:, 0], -torque), np.minimum(limits[:, 1], torque)], 1)


class FingerServos:
    """The finger servos' stiffness and force limit between their own (``[sim]``, ``level``
    0) and the grip's (``[grip] finger_kp`` and ``finger_torque``, ``level`` 1), linearly
    between: compliant fingers close on the object without shoving it, firm ones hold it.
    Gain and bias scale together, so that the ``ctrl`` holding a joint stays the same; the
    grip's force limit stays within the MJCF's (``mjcf_limits``)."""

    def __init__(self, model: mujoco.MjModel, actuators: np.ndarray, mjcf_limits, grip):
        self.model, self.ids = model, actuators
        self.gain = model.actuator_gainprm[actuators, 0].copy()
        self.bias = model.actuator_biasprm[actuators, :3].copy()
        self.limits = _force_limits(model, actuators)
        self.active = grip.finger_kp is not None or grip.finger_torque is not None
        self.ratio = (
            np.ones(len(actuators))
            if grip.finger_kp is None
            else grip.finger_kp / np.abs(self.bias[:, 1])
        )
        t = grip.finger_torque
        self.grip_limits = self.limits if t is None else _capped(mjcf_limits, t)
        self.level = 0.0

    def set(self, level: float) -> None:
        """Put the servos ``level`` (0 to 1) of the way to the grip's settings."""
        level = float(np.clip(level, 0.0, 1.0))
        if not self.active or level == self.level:
            self.level = level
            return
        m, ids = self.model, self.ids
        k = 1.0 + level * (self.ratio - 1.0)
        m.actuator_gainprm[ids, 0] = self.gain * k
        m.actuator_biasprm[ids, :3] = self.bias * k[:, None]
        both = np.isfinite(self.limits) & np.isfinite(self.grip_limits)
        start, end = np.where(both, self.limits, 0.0), np.where(both, self.grip_limits, 0.0)
        # a servo without a force limit of its own takes the grip's once it presses
        limits = np.where(
            both, start + level * (end - start), self.grip_limits if level > 0 else self.limits
        )
        finite = np.isfinite(limits).all(axis=1)
        m.actuator_forcerange[ids] = np.where(finite[:, None], limits, 0.0)
        m.actuator_forcelimited[ids] = finite
        self.level = level


class RobotScene:
    """See the module docstring."""

    def __init__(
        self,
        hand: str | HandConfig,
        obj=None,
        object_pose: np.ndarray | None = None,
        settle: float = 0.3,
        spec: mujoco.MjSpec | None = None,
        noslip: int = NOSLIP_ITERATIONS,
    ):
        """``hand``: a name, a TOML path or a loaded ``HandConfig``; ``spec``: the hand's
        ``build_scene_spec(config)``, to build on (it is changed; pass a copy): a caller that
        builds many scenes of one hand parses and compiles the hand once; ``noslip``: the
        no-slip pass's iterations (module docstring; 0: none)."""
        config = hand if isinstance(hand, HandConfig) else load_hand(hand)
        if spec is None:
            spec = build_scene_spec(config)
        if obj is not None:
            body = obj.add_to_spec(spec, OBJECT_BODY, free=True, group=0)
            for geom in body.geoms:
                geom.contype = geom.conaffinity = OBJECT_COLLISION
        # The robot's controller compensates gravity, as arms under position control do;
        # without it Adroit's arm servos (200 N/m) sag 20 cm under the arm's weight.
        for body in spec.bodies:
            if body.name.startswith(PREFIX):
                body.gravcomp = 1.0
        self.robot: RobotHand = robot_from_spec(config, spec)
        m = self.model = self.robot.model
        m.opt.noslip_iterations = noslip
        self.data = mujoco.MjData(m)
        self.object = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
        self.object_qpos: int | None = None  # qpos address of the object's free joint
        if self.object >= 0:
            joint = m.body_jntadr[self.object]
            self.object_qpos = int(m.jnt_qposadr[joint])
            self._object_dof = int(m.jnt_dofadr[joint])
        robot_bodies = [b for b in range(m.nbody) if m.body(b).name.startswith(PREFIX)]
        # [collision.fingers]: body id -> its finger
        self._finger_of = {
            m.body(PREFIX + b).id: finger
            for finger, bodies in config.fingers.items()
            for b in bodies
        }
        self._robot_geoms = np.isin(m.geom_bodyid, robot_bodies)
        self._robot_dofs = np.flatnonzero(np.isin(m.dof_bodyid, robot_bodies))
        # actuated joints: the IK model's qpos address -> ctrl
        self.actuated = []
        for a in range(m.nu):
            if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
                continue
            j = int(m.actuator_trnid[a, 0])
            if (
                m.actuator_biastype[a] != mujoco.mjtBias.mjBIAS_AFFINE
                or m.actuator_gainprm[a, 0] <= 0
            ):
                raise TeleopError(
                    f"{config.source}: actuator {m.actuator(a).name} is not an "
                    "affine position servo; teleop drives joints by position"
                )
            self.actuated.append((a, int(m.jnt_qposadr[j]), m.joint(j).name))
        driven = {q for _, q, _ in self.actuated}
        # (qpos address, name) of the robot's hinge and slide joints that no servo drives
        # (Shadow's distal joints, which its MJCF couples to the middle ones by tendons)
        self.passive_joints: list[tuple[int, str]] = [
            (int(m.jnt_qposadr[j]), m.joint(j).name)
            for j in range(m.njnt)
            if m.joint(j).name.startswith(PREFIX)
            and int(m.jnt_type[j]) in SCALAR_JOINTS
            and int(m.jnt_qposadr[j]) not in driven
        ]
        fingers = self._finger_actuators()
        mjcf_limits = _force_limits(m, fingers)  # before [sim] narrows them
        self._stiffen(
            fingers, mjcf_limits, config.finger_kp, config.arm_kp_scale, config.finger_torque
        )
        self.finger_servos = FingerServos(m, fingers, mjcf_limits, config.grip)
        self._set_skin(config.skin_friction, config.skin_timeconst)
        # ctrl = -(b0 + b1 q) / gain per actuated joint, clipped where the actuator is limited
        ids = np.array([a for a, _, _ in self.actuated], dtype=int)
        self._act = ids
        self._gain = m.actuator_gainprm[ids, 0].copy()
        self._bias = m.actuator_biasprm[ids, :2].copy()
        limited = m.actuator_ctrllimited[ids].astype(bool)
        self._ctrl_lo = np.where(limited, m.actuator_ctrlrange[ids, 0], -np.inf)
        self._ctrl_hi = np.where(limited, m.actuator_ctrlrange[ids, 1], np.inf)
        self.divergence: str | None = None  # why the last step diverged; None if it did not
        self.max_object_speed = MAX_OBJECT_SPEED  # m/s: a faster object is a divergence
        self.reset(object_pose, settle)

    def _finger_actuators(self) -> np.ndarray:
        """The servos of the joints below the palm body (the fingers')."""
        m = self.model
        palm = m.body(PREFIX + self.robot.config.palm).id
        owner = [int(m.jnt_bodyid[m.actuator_trnid[a, 0]]) for a, _, _ in self.actuated]
        return np.array(
            [
                a
                for (a, _, _), own in zip(self.actuated, owner, strict=True)
                if own != palm and self._in_hand(own)
            ],
            dtype=int,
        )

    def _stiffen(
        self,
        fingers: np.ndarray,
        mjcf_limits: np.ndarray,
        finger_kp: float | None,
        arm_scale: float,
        finger_torque: float | None,
    ) -> None:
        """The finger servos (``fingers``, the joints below the palm body) get stiffness
        ``finger_kp`` and at most ``finger_torque`` (within ``mjcf_limits``, their MJCF's);
        those on the palm body and above it their stiffness times ``arm_scale``. Equilibria
        stay where they were."""
        m = self.model
        if finger_torque is not None:
            m.actuator_forcerange[fingers] = _capped(mjcf_limits, finger_torque)
            m.actuator_forcelimited[fingers] = 1
        finger = set(fingers.tolist())
        for a, _, _ in self.actuated:
            if a not in finger:
                ratio = arm_scale
            elif finger_kp is not None:
                ratio = finger_kp / abs(m.actuator_biasprm[a, 1])
            else:
                continue
            m.actuator_gainprm[a, 0] *= ratio
            m.actuator_biasprm[a, :3] *= ratio

    def _in_hand(self, body: int) -> bool:
        """Whether ``body`` is the palm body or below it (not the arm or base above it)."""
        m = self.model
        palm = m.body(PREFIX + self.robot.config.palm).id
        while body not in (0, palm):
            body = int(m.body_parentid[body])
        return body == palm

    def _set_skin(self, friction: float | None, timeconst: float | None) -> None:
        """The sliding friction and the contact time constant (``solref[0]``) of the collision
        geoms of the palm body and the fingers below it (the hand's skin, not its arm), where
        the TOML sets them; torsion, rolling and damping ratio stay the MJCF's. MuJoCo takes a
        contact's friction as the larger of its two geoms' and its solref as their mean."""
        m = self.model
        if friction is None and timeconst is None:
            return
        if timeconst is not None and timeconst < 2 * m.opt.timestep:
            raise TeleopError(
                f"{self.robot.config.source}: sim.skin_timeconst {timeconst} s is under two of "
                f"the scene's timesteps ({2 * m.opt.timestep} s): the contacts would not resolve"
            )
        for g in range(m.ngeom):
            if not (m.geom_contype[g] or m.geom_conaffinity[g]):
                continue
            if not self._in_hand(int(m.geom_bodyid[g])):
                continue
            if friction is not None:
                m.geom_friction[g, 0] = friction
            if timeconst is not None:
                m.geom_solref[g, 0] = timeconst

    @property
    def joint_names(self) -> list[str]:
        """The actuated joints, in the order ``step`` takes targets."""
        return [name for _, _, name in self.actuated]

    @property
    def actuated_qpos(self) -> np.ndarray:
        """Their addresses in this scene's qpos."""
        return np.array([q for _, q, _ in self.actuated], dtype=int)

    def set_actuated(self, qpos: np.ndarray, passive: dict[str, float] | None = None) -> None:
        """Put the actuated joints at ``qpos`` (``joint_names`` order) and the passive ones
        (``passive_joints``) at ``passive`` (name -> value) where it names them, else where
        the couplings that tie them to the actuated ones hold them
        (``teleop.retarget.coupling.fill_coupled``)."""
        from teleop.retarget.coupling import fill_coupled

        d = self.data
        d.qpos[self.actuated_qpos] = qpos
        d.qpos[:] = fill_coupled(self.model, d.qpos, self.actuated_qpos)
        for address, name in self.passive_joints:
            if passive and name in passive:
                d.qpos[address] = passive[name]

    def start_at(self, targets: np.ndarray) -> bool:
        """Put the robot, at rest, at ``targets`` (``joint_names`` order; the passive joints
        where their couplings hold them) with its servos holding it there: the pose a
        teleoperated robot is brought to before the stream drives it, so that its first move
        is not a sweep from its reference pose across the scene. Where that pose would touch
        the object or the table, the robot stays where it is and this returns False."""
        m, d = self.model, self.data
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        self.set_actuated(np.asarray(targets, dtype=np.float64))
        d.qvel[self._robot_dofs] = 0.0
        mujoco.mj_forward(m, d)
        if self._robot_touches_scene():
            d.qpos[:], d.qvel[:] = qpos, qvel
            mujoco.mj_forward(m, d)
            return False
        self.set_targets(targets)
        self.mark_good()
        return True

    def _robot_touches_scene(self) -> bool:
        """Whether a robot geom reaches into a geom that is not the robot's (the object, the
        table)."""
        d = self.data
        for c in d.contact[: d.ncon]:
            if c.dist < 0 and self._robot_geoms[c.geom1] != self._robot_geoms[c.geom2]:
                return True
        return False

    def qpos_index(self, ik_model: mujoco.MjModel) -> np.ndarray:
        """Where each actuated joint sits in ``ik_model``'s qpos (same names)."""
        out = []
        for _, _, name in self.actuated:
            j = mujoco.mj_name2id(ik_model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise TeleopError(f"the IK model lacks joint {name}")
            out.append(int(ik_model.jnt_qposadr[j]))
        return np.array(out, dtype=int)

    def reset(self, object_pose: np.ndarray | None = None, settle: float = 0.3) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        if object_pose is not None and self.object_qpos is not None:
            a = self.object_qpos
            d.qpos[a : a + 7] = object_pose
        self.set_targets(d.qpos[[q for _, q, _ in self.actuated]])
        self.finger_servos.set(0.0)
        mujoco.mj_forward(m, d)
        if settle > 0:
            mujoco.mj_step(m, d, nstep=max(1, int(settle / m.opt.timestep)))
        self.mark_good()
        self.divergence = None
        self.object_start = self.object_pose()

    def set_targets(self, targets: np.ndarray) -> None:
        """Send the servos the ``ctrl`` that holds the actuated joints at ``targets``
        (``qpos_index`` order; module docstring), without stepping."""
        ctrl = -(self._bias[:, 0] + self._bias[:, 1] * np.asarray(targets)) / self._gain
        self.data.ctrl[self._act] = np.clip(ctrl, self._ctrl_lo, self._ctrl_hi)

    def step(self, targets: np.ndarray, seconds: float) -> bool:
        """Drive the actuated joints to ``targets`` (in ``qpos_index`` order) for ``seconds``.
        Returns False when the simulation diverged (and was reset to its last good state; the
        reason is in ``divergence``)."""
        m, d = self.model, self.data
        self.set_targets(targets)
        clear_instability(d)
        mujoco.mj_step(m, d, nstep=max(1, round(seconds / m.opt.timestep)))
        self.divergence = self._divergence()
        if self.divergence is not None:
            self._restore_good()
            return False
        before = self._good
        self.mark_good()
        self._before = before
        return True

    def reject_step(self, reason: str) -> None:
        """Call the step just taken diverged after all (a caller's own test found it bad): the
        scene goes back to the good state before it, and ``divergence`` is ``reason``."""
        self._good = self._before
        self._restore_good()
        self.divergence = reason

    def mark_good(self) -> None:
        """The state now is the one a diverged step returns to."""
        d = self.data
        self._good = (d.time, d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy())
        self._before = self._good

    def _restore_good(self) -> None:
        m, d = self.model, self.data
        d.time, qpos, qvel, act, ctrl = self._good
        d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:] = qpos, qvel, act, ctrl
        mujoco.mj_forward(m, d)

    def _divergence(self) -> str | None:
        """Why the state just reached is not a good one, or None when it is."""
        d = self.data
        reason = instability(d)
        if reason is not None:
            return reason
        speed = float(np.abs(d.qvel).max(initial=0.0))
        if speed > MAX_JOINT_SPEED:
            return f"a degree of freedom at {speed:.3g} rad/s or m/s"
        if self.object_qpos is not None:
            speed = math.hypot(*d.qvel[self._object_dof : self._object_dof + 3])
            if speed > self.max_object_speed:
                return f"the object flung at {speed:.3g} m/s"
        return None

    def object_pose(self) -> np.ndarray:
        """World xyz + wxyz of the object (NaN without one)."""
        if self.object < 0:
            return np.full(7, np.nan)
        return np.r_[self.data.xpos[self.object], self.data.xquat[self.object]]

    def robot_object_contacts(self):
        """Each robot-object contact as (index, contact, robot geom, sign): ``sign`` is +1 when
        the contact normal (geom1 to geom2) points into the object, else -1."""
        m, d = self.model, self.data
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
            if self.object not in (b1, b2):
                continue
            robot = c.geom2 if b1 == self.object else c.geom1
            if self._robot_geoms[robot]:
                yield i, c, int(robot), 1.0 if b2 == self.object else -1.0

    def finger(self, body: int) -> str | None:
        """The finger of ``[collision.fingers]`` whose bodies include ``body``; None for a
        body of no finger (the palm, a knuckle, the arm)."""
        return self._finger_of.get(body)

    def opposes(self) -> bool:
        """Whether the thumb (``[collision.fingers]``'s ``thumb``) or a robot body of no finger
        (the palm, a knuckle) touches the object now."""
        m = self.model
        return any(
            self.finger(int(m.geom_bodyid[robot])) in (None, "thumb")
            for _, _, robot, _ in self.robot_object_contacts()
        )

    def contacts(self) -> Contacts:
        m, d = self.model, self.data
        count, bodies, force = 0, set(), 0.0
        f6 = np.zeros(6)
        for i, _, robot, _ in self.robot_object_contacts():
            count += 1
            bodies.add(m.body(m.geom_bodyid[robot]).name.removeprefix(PREFIX))
            mujoco.mj_contactForce(m, d, i, f6)
            force += abs(f6[0])
        return Contacts(count, sorted(bodies), force)
