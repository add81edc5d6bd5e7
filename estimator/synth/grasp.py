"""Hands that really grasp: the synthetic hand closes on an object in MuJoCo physics.

The hand's palm is fixed at the world origin (the hand frame) and the object is a free body.
A grasp:

1. picks a grasp family for the object's size (``choose_family``): large objects get power or
   spherical grasps, small ones pinch, tripod or lateral, medium ones any of power, tripod and
   spherical;
2. places the object where that family holds things (against the palm for power and spherical
   grasps, between the closed pose's thumb and finger tips for precision grasps), backing it off
   along the palm normal until the open preshape does not touch it; given a ``grasp_point``
   (object frame), the object is first shifted along the palm so that this point of it lies
   over where its origin would (a grasp of one end of a long object);
3. closes the fingers under position control, from a preshape (the family's flexion x 0.2) to
   past the family's closed pose (flexion x 1.4), over ``close_time`` with gravity off, so that
   they stop where they meet the object, and lets the contacts settle;
4. turns gravity on along the palm normal, pulling the object out of the hand, for
   ``hold_time``: the grasp holds if the object moves less than ``max_slip`` and still touches the
   hand, and the deepest hand-object penetration stays under ``max_penetration``.

Given a ``table`` (the world's up in the hand frame: a grasp of an object resting under the
hand), a plane under the object's lowest point stops the closing fingers and the object as a
table would, so that the fingers take a flat object by its sides instead of closing under it;
the hold test (4) runs without it, and the grasp returned is the one the table left (without
it the fingers it stopped close on under the object, where a table would keep them).

``GraspSimulator`` keeps one compiled model per object (hand + object + a movable depth camera)
and reshapes the hand in place, as ``HandModel`` does.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Final, NamedTuple

import mujoco
import numpy as np

from estimator.geometry import quat_from_matrix
from estimator.objects import SynthObject
from estimator.synth.hand import (
    HAND_JOINT_NAMES,
    JOINT_LIMITS,
    NUM_FINGER_JOINTS,
    PALM_CENTRE,
    HandModel,
    HandShape,
    build_hand_spec,
)
from estimator.synth.prior import FAMILY_NAMES, FLEXION_JOINTS, family_angles
from estimator.synth.render import add_depth_camera

# Thumb CMC abduction, CMC flexion, MCP, IP of the preshape: abducted and extended.
THUMB_OPEN = np.deg2rad([35.0, -15.0, 0.0, 0.0])
THUMB_CLOSE = {
    "power": np.deg2rad([-5.0, 55.0, 40.0, 30.0]),
    "spherical": np.deg2rad([10.0, 55.0, 25.0, 25.0]),
}
LARGE_FAMILIES = ("power", "spherical")
MEDIUM_FAMILIES = ("power", "tripod", "spherical")
SMALL_FAMILIES = ("pinch", "tripod", "lateral")


@dataclass(frozen=True)
class GraspConfig:
    """Attributes:
    preshape_flexion / closed_flexion: flexion factors of the open preshape and of the target
        the servos drive towards (past the closed pose, so that fingers stop at contact).
    close_time, settle_time, hold_time: seconds of each phase.
    max_slip: how far the object may move in the hold test, metres.
    max_penetration: deepest allowed hand-object interpenetration, metres.
    gravity: m/s^2 in the hold test.
    """

    preshape_flexion: float = 0.2
    closed_flexion: float = 1.4
    close_time: float = 0.25
    settle_time: float = 0.1
    hold_time: float = 0.3
    max_slip: float = 0.02
    max_penetration: float = 0.002
    gravity: float = 9.81


def choose_family(obj: SynthObject, rng: np.random.Generator) -> str:
    """A grasp family that suits the object's size (its middle extent)."""
    middle = float(np.sort(obj.extents)[1])
    if middle >= 0.055:
        options = LARGE_FAMILIES
    elif middle < 0.035:
        options = SMALL_FAMILIES
    else:
        options = MEDIUM_FAMILIES
    return options[int(rng.integers(len(options)))]


class GraspResult(NamedTuple):
    held: bool
    family: int
    angles: np.ndarray  # (22,) final joint angles
    object_pose: np.ndarray  # (7,) position, quaternion in the hand frame
    penetration: float  # metres, deepest hand-object interpenetration seen
    slip: float  # metres the object moved in the hold test
    contacts: int  # hand-object contacts at the end
    reason: str  # why it failed, "" when held


TABLE_CONTYPE: Final = 4  # the grasp's table: the hand and the object collide with it


class _ObjectScene:
    def __init__(self, obj: SynthObject, table: bool = False):
        spec = build_hand_spec(free_wrist=False)
        obj.add_to_spec(spec)
        if table:  # a mocap body: MuJoCo's broadphase follows it where it is put
            spec.worldbody.add_body(name="table", mocap=True).add_geom(
                name="table",
                type=mujoco.mjtGeom.mjGEOM_PLANE,
                size=[1.0, 1.0, 0.01],
                contype=TABLE_CONTYPE,  # off (below) until ``GraspSimulator.grasp`` sets it
                conaffinity=0,
            )
        add_depth_camera(spec)
        spec.option.gravity = [0.0, 0.0, 0.0]
        self.hand = HandModel(spec=spec)
        m = self.hand.model
        self.model = m
        self.data = self.hand.data
        self.object_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "object_free")
        self.object_qpos = int(m.jnt_qposadr[jid])
        self.object_dof = int(m.jnt_dofadr[jid])
        self.object_geoms = np.nonzero(m.geom_bodyid == self.object_body)[0]
        # Actuators in the order of the hand's joints (HAND_JOINT_NAMES).
        self.actuator_of_joint = np.array(
            [
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{n}_act")
                for n in HAND_JOINT_NAMES
            ]
        )
        self.object_vertices = np.concatenate([mesh.vertices for mesh in obj.meshes])
        self.table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table") if table else None
        if self.table is not None:  # (compiled on, so that its body passes MuJoCo's filter)
            m.geom_contype[self.table] = 0


class GraspSimulator:
    """Grasps objects with the synthetic hand (see the module docstring)."""

    def __init__(self, config: GraspConfig = GraspConfig(), cache_size: int = 48):
        self.config = config
        self._scenes: OrderedDict[str, _ObjectScene] = OrderedDict()
        self._cache_size = cache_size

    def scene(self, obj: SynthObject, table: bool = False) -> _ObjectScene:
        key = (obj.name, table)
        scene = self._scenes.pop(key, None) or _ObjectScene(obj, table)
        self._scenes[key] = scene
        while len(self._scenes) > self._cache_size:
            self._scenes.popitem(last=False)
        return scene

    def grasp(
        self,
        obj: SynthObject,
        shape: HandShape,
        rng: np.random.Generator,
        family: str | None = None,
        grasp_point: np.ndarray | None = None,
        rotation: np.ndarray | None = None,
        table: np.ndarray | None = None,
    ) -> tuple[GraspResult, _ObjectScene]:
        """One grasp (module docstring); ``grasp_point``: where on the object (its own frame,
        metres) the hand takes it, None for where the family puts it; ``rotation``: the
        object's (3, 3) in the hand frame, None for the family's (``_object_rotation``);
        ``table``: the world's up (3,) in the hand frame, a table under the object while the
        fingers close."""
        cfg = self.config
        scene = self.scene(obj, table is not None)
        m, d, hand = scene.model, scene.data, scene.hand
        hand.set_shape(shape)
        family = family or choose_family(obj, rng)
        base = np.r_[family_angles(family, rng.uniform(0.55, 0.8)), 0.0, 0.0]
        base[:NUM_FINGER_JOINTS] += rng.normal(0, np.deg2rad(4), NUM_FINGER_JOINTS)
        base[NUM_FINGER_JOINTS:] = rng.normal(0, np.deg2rad([10, 5]))
        preshape, closed, target = base.copy(), base.copy(), base.copy()
        preshape[FLEXION_JOINTS] *= cfg.preshape_flexion
        preshape[:4] = THUMB_OPEN  # the thumb waits out of the way, then closes over
        target[FLEXION_JOINTS] *= cfg.closed_flexion
        if family in THUMB_CLOSE:  # wrap grasps: the thumb closes over the object
            target[:4] = THUMB_CLOSE[family]
        lo, hi = JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1]
        preshape, closed, target = (np.clip(a, lo, hi) for a in (preshape, closed, target))

        mujoco.mj_resetData(m, d)
        m.opt.gravity[:] = 0.0
        if rotation is None:
            rotation = self._object_rotation(family, obj, rng)
        position = self._object_position(family, hand, closed, rotation, scene, shape)
        if grasp_point is not None:  # along the palm: the family's depth stays
            shift = rotation @ np.asarray(grasp_point, dtype=np.float64)
            position = position - shift * [1.0, 1.0, 0.0]
        qa = scene.object_qpos
        d.qpos[qa : qa + 3], d.qpos[qa + 3 : qa + 7] = position, quat_from_matrix(rotation)
        hand.set_pose(preshape)
        # Back off along the palm normal until the preshaped hand does not touch the object.
        for _ in range(16):
            mujoco.mj_forward(m, d)
            if self._penetration(scene) <= 1e-4:
                break
            d.qpos[qa + 2] += 0.002
        else:
            return self._fail(family, scene, "object cannot be placed"), scene
        if table is not None and not self._set_table(scene, table, rotation, d.qpos[qa : qa + 3]):
            return self._fail(family, scene, "the open hand reaches under the table"), scene

        steps_close = int(cfg.close_time / m.opt.timestep)
        steps_settle = int(cfg.settle_time / m.opt.timestep)
        for k in range(steps_close + steps_settle):
            t = min(1.0, (k + 1) / steps_close)
            # The fingers close first and the thumb follows, closing the grasp over them.
            t_thumb = min(1.0, max(0.0, 2.0 * t - 0.6))
            ramp = np.full(len(target), t)
            ramp[:4] = t_thumb
            d.ctrl[scene.actuator_of_joint] = (1 - ramp) * preshape + ramp * target
            mujoco.mj_step(m, d)
        deepest = self._penetration(scene)  # the settled grasp, then all through the hold
        if not np.all(np.isfinite(d.qpos)):
            return self._fail(family, scene, "simulation diverged"), scene
        if self._hand_contacts(scene) < 2:
            return self._fail(family, scene, "fingers did not close on the object"), scene
        before = d.xpos[scene.object_body].copy()
        closed = d.qpos[hand.qpos_adr].copy(), d.qpos[qa : qa + 7].copy()
        if scene.table is not None:  # the hold test pulls the object off the table's side
            m.geom_contype[scene.table] = 0
        m.opt.gravity[:] = (0.0, 0.0, cfg.gravity)  # +z: away from the palm
        for k in range(int(cfg.hold_time / m.opt.timestep)):
            mujoco.mj_step(m, d)
            if k % 5 == 4:
                deepest = max(deepest, self._penetration(scene))
            if k % 25 == 24 and np.linalg.norm(d.xpos[scene.object_body] - before) > cfg.max_slip:
                break  # already dropped: no need to watch it fall
        m.opt.gravity[:] = 0.0
        slip = float(np.linalg.norm(d.xpos[scene.object_body] - before))
        contacts = self._hand_contacts(scene)
        angles = d.qpos[hand.qpos_adr].copy()
        pose = d.qpos[qa : qa + 7].copy()
        if scene.table is not None:  # the grasp as the table left it (module docstring)
            angles, pose = closed
        reason = ""
        if not np.all(np.isfinite(d.qpos)):
            reason = "simulation diverged"
        elif slip > cfg.max_slip or contacts < 2:
            reason = f"object slipped {slip * 1000:.0f} mm"
        elif deepest > cfg.max_penetration:
            reason = f"penetration {deepest * 1000:.1f} mm"
        return GraspResult(
            not reason, FAMILY_NAMES.index(family), angles, pose, deepest, slip, contacts, reason
        ), scene

    # -- helpers ------------------------------------------------------------------------------
    @staticmethod
    def _set_table(
        scene: _ObjectScene, up: np.ndarray, rotation: np.ndarray, position: np.ndarray
    ) -> bool:
        """Put the table plane under the object placed at ``rotation``, ``position`` (the hand
        frame), its normal ``up``; False when the open hand already reaches under it."""
        m, d = scene.model, scene.data
        up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
        lowest = scene.object_vertices @ rotation.T + position
        g = scene.table
        mocap = m.body_mocapid[m.geom_bodyid[g]]
        d.mocap_pos[mocap] = lowest[np.argmin(lowest @ up)]
        mujoco.mju_quatZ2Vec(d.mocap_quat[mocap], up)
        m.geom_contype[g] = TABLE_CONTYPE
        mujoco.mj_forward(m, d)
        n = d.ncon
        geoms = d.contact.geom[:n]
        hand_on_table = (geoms == g).any(axis=1) & ~np.isin(geoms, scene.object_geoms).any(axis=1)
        return not np.any(d.contact.dist[:n][hand_on_table] < -1e-3)

    @staticmethod
    def _object_rotation(family: str, obj: SynthObject, rng: np.random.Generator) -> np.ndarray:
        """Power grasps lay the object's long axis across the palm (hand x); the rest turn it
        at random."""
        if family == "power":
            axes = np.argsort(obj.extents)  # short, middle, long
            rot = np.zeros((3, 3))
            rot[0, axes[2]] = 1.0  # long axis -> hand x
            rot[2, axes[0]] = 1.0  # short axis -> palm normal
            rot[1] = np.cross(rot[2], rot[0])
            spin = rng.uniform(-0.3, 0.3)
            c, s = np.cos(spin), np.sin(spin)
            return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ rot
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, q)
        return mat.reshape(3, 3)

    @staticmethod
    def _object_position(
        family: str,
        hand: HandModel,
        closed: np.ndarray,
        rotation: np.ndarray,
        scene: _ObjectScene,
        shape: HandShape,
    ) -> np.ndarray:
        verts = scene.object_vertices @ rotation.T
        if family in ("power", "spherical"):
            palm = PALM_CENTRE * shape.scale
            palm_surface = 0.015 * shape.scale  # the palmar face of the palm capsules
            y = (0.062 if family == "power" else 0.07) * shape.scale
            return np.array([palm[0], y, palm_surface + 0.002 - verts[:, 2].min()])
        hand.set_pose(closed)
        kp = hand.keypoints().astype(np.float64)
        if family == "pinch":
            return 0.5 * (kp[4] + kp[8])
        if family == "tripod":
            return (kp[4] + kp[8] + kp[12]) / 3.0
        return 0.5 * (kp[4] + 0.5 * (kp[6] + kp[7]))  # lateral: thumb pad and index side

    @staticmethod
    def _hand_object_contacts(scene: _ObjectScene) -> tuple[np.ndarray, np.ndarray]:
        """Distances (K,) and hand bodies (K,) of the current hand-object contacts."""
        d = scene.data
        n = d.ncon
        if n == 0:
            return np.zeros(0), np.zeros(0, dtype=int)
        geoms = d.contact.geom[:n]  # (n, 2)
        bodies = scene.model.geom_bodyid[geoms]
        on_object = bodies == scene.object_body
        pair = on_object[:, 0] != on_object[:, 1]
        if scene.table is not None:  # the table is not the hand
            pair &= ~(geoms == scene.table).any(axis=1)
        hand_body = np.where(on_object[:, 0], bodies[:, 1], bodies[:, 0])
        return d.contact.dist[:n][pair], hand_body[pair]

    @classmethod
    def _penetration(cls, scene: _ObjectScene) -> float:
        dist, _ = cls._hand_object_contacts(scene)
        return float(max(0.0, -dist.min())) if len(dist) else 0.0

    @classmethod
    def _hand_contacts(cls, scene: _ObjectScene) -> int:
        """How many hand bodies touch the object."""
        return len(np.unique(cls._hand_object_contacts(scene)[1]))

    def _fail(self, family: str, scene: _ObjectScene, reason: str) -> GraspResult:
        d = scene.data
        qa = scene.object_qpos
        return GraspResult(
            False,
            FAMILY_NAMES.index(family),
            d.qpos[scene.hand.qpos_adr].copy(),
            d.qpos[qa : qa + 7].copy(),
            0.0,
            float("nan"),
            0,
            reason,
        )


__all__ = ["GraspConfig", "GraspResult", "GraspSimulator", "choose_family"]
