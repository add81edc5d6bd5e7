"""A parametric human right hand in MuJoCo.

The hand frame (the palm body) has its origin at the wrist joint centre, x towards the radial
(thumb) side, y distal (wrist to middle MCP) and z palmar (out of the palm): z = x × y.
Finger flexion is a positive rotation about x (it curls y towards z), finger abduction is
positive towards the thumb.

Geometry is all capsules, so that depth, contact and the tests' surface checks share one exact
shape. Each phalanx is one capsule from its joint centre to the next; the distal capsule ends so
that its cap touches the tip keypoint. The palm is four metacarpal capsules fanned from the heel
of the hand to the MCPs plus two transverse capsules (heel and distal palm); the forearm is a stub
on two wrist hinges. One site per keypoint, at the joint centre, named after
``estimator.skeleton.JOINT_NAMES``.

Proportions follow average adult bone lengths (metacarpal and phalanx lengths as reported in
anthropometric studies, rounded), so ``HandShape()`` is a mid-sized adult hand of about 19 cm
from wrist to middle fingertip.

``HandShape`` scales the hand (overall size, palm width, per-finger length and thickness).
``build_hand_spec`` makes an ``mujoco.MjSpec`` (for physics, with position actuators), and
``HandModel`` keeps one compiled model whose geometry is reshaped in place for each new shape,
so that kinematics and rendering of thousands of different hands need no recompilation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final, NamedTuple

import mujoco
import numpy as np

from estimator.errors import EstimatorError
from estimator.geometry import quat_from_matrix
from estimator.skeleton import FINGER_CHAINS, FINGERS, JOINT_NAMES, NUM_JOINTS, WRIST

# --------------------------------------------------------------------------------------------
# Average adult dimensions, metres (scale 1).

# Finger MCP joint centres in the hand frame (x radial, y distal, z palmar).
_MCP_POS: Final = {
    "index": (0.0275, 0.086, 0.000),
    "middle": (0.0080, 0.089, 0.000),
    "ring": (-0.0110, 0.084, 0.002),
    "little": (-0.0285, 0.076, 0.004),
}
# Rest splay of each finger in the palm plane, radians, positive towards the thumb.
_SPLAY: Final = {"index": 0.07, "middle": 0.0, "ring": -0.07, "little": -0.16}
# Proximal, middle, distal lengths (distal includes the pulp up to the tip keypoint).
_PHALANX_LENGTH: Final = {
    "thumb": (0.046, 0.032, 0.027),  # metacarpal (CMC->MCP), proximal (MCP->IP), distal
    "index": (0.041, 0.024, 0.021),
    "middle": (0.045, 0.028, 0.022),
    "ring": (0.042, 0.027, 0.021),
    "little": (0.033, 0.020, 0.019),
}
_PHALANX_RADIUS: Final = {
    "thumb": (0.0125, 0.0105, 0.0095),
    "index": (0.0094, 0.0084, 0.0075),
    "middle": (0.0096, 0.0086, 0.0077),
    "ring": (0.0090, 0.0080, 0.0072),
    "little": (0.0080, 0.0071, 0.0064),
}
# Thumb CMC joint centre and the thumb's rest frame: its long axis (distal), and the direction
# its flexion curls towards (palmar side of the thumb).
_THUMB_CMC_POS: Final = (0.021, 0.024, 0.010)
_THUMB_AXIS: Final = (0.54, 0.80, 0.26)
_THUMB_FLEX_TOWARDS: Final = (-0.45, -0.10, 0.89)
# Metacarpal capsules start at the heel of the hand.
_METACARPAL_BASE: Final = {
    "index": (0.015, 0.018, 0.002),
    "middle": (0.005, 0.018, 0.002),
    "ring": (-0.006, 0.018, 0.003),
    "little": (-0.015, 0.018, 0.004),
}
_METACARPAL_RADIUS: Final = 0.0115
_PALM_HEEL: Final = ((-0.017, 0.022, 0.003), (0.017, 0.022, 0.003), 0.0135)
_PALM_DISTAL: Final = ((-0.024, 0.066, 0.003), (0.021, 0.070, 0.001), 0.0120)
# The thenar eminence: the muscle between the thumb metacarpal and the index metacarpal.
_THENAR: Final = ((0.016, 0.026, 0.008), (0.024, 0.052, 0.006), 0.0125)
_FOREARM: Final = (0.05, 0.0215)  # length, radius: a stub, the crop box cuts arms anyway
# The palm centre keypoints are placed around: a fixed point of the hand frame.
PALM_CENTRE: Final = np.array([0.0, 0.05, 0.002])

# --------------------------------------------------------------------------------------------
# Joints: the 20 finger joints, then the 2 wrist joints. (name, axis, lower, upper) in radians.


def _deg(lo: float, hi: float) -> tuple[float, float]:
    return float(np.deg2rad(lo)), float(np.deg2rad(hi))


_X, _NZ, _Z = (1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 0.0, 1.0)

_FINGER_JOINT_SPECS: Final = {
    # thumb: CMC abduction (swing about the thumb's palmar axis) and flexion, MCP, IP
    "thumb": (
        ("cmc_abd", _NZ, _deg(-25, 45)),
        ("cmc_flex", _X, _deg(-20, 60)),
        ("mcp_flex", _X, _deg(-10, 65)),
        ("ip_flex", _X, _deg(-15, 85)),
    ),
    "index": (
        ("mcp_abd", _NZ, _deg(-20, 20)),
        ("mcp_flex", _X, _deg(-25, 90)),
        ("pip_flex", _X, _deg(-5, 110)),
        ("dip_flex", _X, _deg(-5, 85)),
    ),
    "middle": (
        ("mcp_abd", _NZ, _deg(-15, 15)),
        ("mcp_flex", _X, _deg(-25, 90)),
        ("pip_flex", _X, _deg(-5, 110)),
        ("dip_flex", _X, _deg(-5, 85)),
    ),
    "ring": (
        ("mcp_abd", _NZ, _deg(-15, 15)),
        ("mcp_flex", _X, _deg(-25, 90)),
        ("pip_flex", _X, _deg(-5, 110)),
        ("dip_flex", _X, _deg(-5, 85)),
    ),
    "little": (
        ("mcp_abd", _NZ, _deg(-20, 25)),
        ("mcp_flex", _X, _deg(-25, 95)),
        ("pip_flex", _X, _deg(-5, 110)),
        ("dip_flex", _X, _deg(-5, 85)),
    ),
}
_WRIST_JOINT_SPECS: Final = (("wrist_flex", _X, _deg(-50, 50)), ("wrist_dev", _NZ, _deg(-25, 15)))

FINGER_JOINT_NAMES: Final[tuple[str, ...]] = tuple(
    f"{finger}_{name}" for finger in FINGERS for name, _, _ in _FINGER_JOINT_SPECS[finger]
)
WRIST_JOINT_NAMES: Final[tuple[str, ...]] = tuple(name for name, _, _ in _WRIST_JOINT_SPECS)
HAND_JOINT_NAMES: Final[tuple[str, ...]] = FINGER_JOINT_NAMES + WRIST_JOINT_NAMES
NUM_FINGER_JOINTS: Final = len(FINGER_JOINT_NAMES)  # 20
JOINT_LIMITS: Final = np.array(
    [lim for finger in FINGERS for _, _, lim in _FINGER_JOINT_SPECS[finger]]
    + [lim for _, _, lim in _WRIST_JOINT_SPECS]
)  # (22, 2) radians

# Collision bits: hand geoms touch objects and the world, never each other (self-contact is
# checked geometrically by HandModel.self_penetration instead).
HAND_CONTYPE: Final = 1
HAND_CONAFFINITY: Final = 2 | 4


# --------------------------------------------------------------------------------------------
# Shape parameters.


@dataclass(frozen=True)
class HandShape:
    """Shape parameters of the hand; all factors are relative to an average adult hand.

    Attributes:
        scale: overall size (0.8-1.2 covers small to large adults).
        palm_width: width of the palm across the knuckles.
        finger_length: per finger (thumb, index, middle, ring, little) length factor.
        finger_thickness: per finger radius factor.
    """

    scale: float = 1.0
    palm_width: float = 1.0
    finger_length: tuple[float, ...] = (1.0,) * 5
    finger_thickness: tuple[float, ...] = (1.0,) * 5

    NAMES = (
        ("scale", "palm_width")
        + tuple(f"length_{f}" for f in FINGERS)
        + tuple(f"thickness_{f}" for f in FINGERS)
    )

    def __post_init__(self) -> None:
        if len(self.finger_length) != 5 or len(self.finger_thickness) != 5:
            raise EstimatorError("finger_length and finger_thickness need one value per finger (5)")
        values = np.array(self.as_array(), dtype=np.float64)
        if not np.all(np.isfinite(values)) or np.any(values <= 0.3) or np.any(values > 3.0):
            raise EstimatorError(f"hand shape factors must lie in (0.3, 3], got {values.tolist()}")

    def as_array(self) -> np.ndarray:
        """(12,) float32 in the order of ``HandShape.NAMES``."""
        return np.array(
            [self.scale, self.palm_width, *self.finger_length, *self.finger_thickness],
            dtype=np.float32,
        )

    @classmethod
    def from_array(cls, values: np.ndarray) -> HandShape:
        v = [float(x) for x in np.asarray(values).reshape(-1)]
        if len(v) != 12:
            raise EstimatorError(f"a hand shape has 12 values, got {len(v)}")
        return cls(v[0], v[1], tuple(v[2:7]), tuple(v[7:12]))

    @classmethod
    def sample(
        cls, rng: np.random.Generator, scale_range: tuple[float, float] = (0.8, 1.2)
    ) -> HandShape:
        """A random adult hand: uniform overall scale, then correlated per-finger variation
        of a few percent (fingers of one hand are long or short together)."""
        scale = rng.uniform(*scale_range)
        common_len = rng.normal(0.0, 0.04)
        lengths = np.clip(1.0 + common_len + rng.normal(0.0, 0.03, 5), 0.85, 1.15)
        common_thick = rng.normal(0.0, 0.06)
        thick = np.clip(1.0 + common_thick + rng.normal(0.0, 0.03, 5), 0.82, 1.18)
        # Thick fingers sit on a wide palm: the knuckle spacing follows the finger thickness.
        palm_width = np.clip(thick[1:].max() * rng.normal(1.0, 0.02), 0.82, 1.22)
        return cls(float(scale), float(palm_width), tuple(lengths.tolist()), tuple(thick.tolist()))


# --------------------------------------------------------------------------------------------
# Geometry for a shape: what both the spec builder and the in-place reshaper use.


class Capsule(NamedTuple):
    name: str
    body: str
    start: np.ndarray  # (3,) in the body frame
    end: np.ndarray  # (3,)
    radius: float


class BodyFrame(NamedTuple):
    name: str
    parent: str
    pos: np.ndarray  # (3,) in the parent frame
    quat: np.ndarray  # (4,) w, x, y, z


@dataclass
class HandGeometry:
    bodies: list[BodyFrame] = field(default_factory=list)
    capsules: list[Capsule] = field(default_factory=list)
    sites: dict[str, tuple[str, np.ndarray]] = field(default_factory=dict)  # name -> body, pos


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _rotz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _frame_from_axes(distal, towards_palmar) -> np.ndarray:
    """Rotation whose columns are (x, y, z) = (y × z, distal, palmar ⟂ distal)."""
    y = _unit(distal)
    z = _unit(np.asarray(towards_palmar) - np.dot(towards_palmar, y) * y)
    x = _cross(y, z)
    return np.stack([x, y, z], axis=1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross costs ~30 us on 3-vectors; this is what a shape change is made of.
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def hand_geometry(shape: HandShape) -> HandGeometry:
    """Bodies, capsules and keypoint sites of a hand of ``shape``, in metres."""
    geo = HandGeometry()
    s = shape.scale
    width = np.array([shape.palm_width, 1.0, 1.0])
    eye = np.array([1.0, 0.0, 0.0, 0.0])
    zero = np.zeros(3)

    geo.bodies.append(BodyFrame("palm", "world", zero, eye))
    geo.sites[JOINT_NAMES[WRIST]] = ("palm", zero.copy())
    for finger in ("index", "middle", "ring", "little"):
        base = np.asarray(_METACARPAL_BASE[finger]) * width * s
        mcp = np.asarray(_MCP_POS[finger]) * width * s
        geo.capsules.append(
            Capsule(f"palm_{finger}_metacarpal", "palm", base, mcp, _METACARPAL_RADIUS * s)
        )
    for cap_name, (a, b, r) in (
        ("palm_heel", _PALM_HEEL),
        ("palm_distal", _PALM_DISTAL),
        ("palm_thenar", _THENAR),
    ):
        geo.capsules.append(
            Capsule(cap_name, "palm", np.asarray(a) * width * s, np.asarray(b) * width * s, r * s)
        )

    geo.bodies.append(BodyFrame("forearm", "palm", zero, eye))
    length, radius = _FOREARM
    geo.capsules.append(
        Capsule(
            "forearm",
            "forearm",
            np.array([0.0, -0.2 * radius, 0.0]) * s,
            np.array([0.0, -length, 0.0]) * s,
            radius * s,
        )
    )

    for i, finger in enumerate(FINGERS):
        lengths = np.asarray(_PHALANX_LENGTH[finger]) * s * shape.finger_length[i]
        radii = np.asarray(_PHALANX_RADIUS[finger]) * s * shape.finger_thickness[i]
        chain = FINGER_CHAINS[finger]
        if finger == "thumb":
            pos = np.asarray(_THUMB_CMC_POS) * width * s
            rot = _frame_from_axes(_THUMB_AXIS, _THUMB_FLEX_TOWARDS)
        else:
            pos = np.asarray(_MCP_POS[finger]) * width * s
            rot = _rotz(-_SPLAY[finger])
        parent = "palm"
        for k in range(3):
            body = f"{finger}_{k}"
            geo.bodies.append(
                BodyFrame(body, parent, pos, quat_from_matrix(rot) if k == 0 else eye)
            )
            geo.sites[JOINT_NAMES[chain[k]]] = (body, zero.copy())
            r = radii[k]
            end_len = lengths[k] - r if k == 2 else lengths[k]
            geo.capsules.append(
                Capsule(f"{finger}_{k}", body, zero.copy(), np.array([0.0, end_len, 0.0]), r)
            )
            pos, parent = np.array([0.0, lengths[k], 0.0]), body
        geo.sites[JOINT_NAMES[chain[3]]] = (f"{finger}_2", np.array([0.0, lengths[2], 0.0]))
    return geo


def _capsule_pose(c: Capsule) -> tuple[np.ndarray, np.ndarray, float]:
    """Centre, quaternion (capsule axis = local z) and half-length of a capsule."""
    axis = c.end - c.start
    quat = np.empty(4)
    mujoco.mju_quatZ2Vec(quat, axis)
    return 0.5 * (c.start + c.end), quat, 0.5 * float(np.sqrt(axis @ axis))


# --------------------------------------------------------------------------------------------
# The MjSpec.


@dataclass(frozen=True)
class HandPhysics:
    """Physical parameters of the hand for simulation (position-controlled fingers)."""

    density: float = 1050.0  # kg/m^3, soft tissue and bone
    kp: float = 0.6  # N m / rad, finger position servos
    damping: float = 0.03  # N m s / rad
    armature: float = 2e-4  # kg m^2, joint-space inertia added for a stable servo
    friction: tuple[float, float, float] = (1.2, 0.02, 0.001)
    forcerange: float = 0.6  # N m, servo torque limit (fingers press objects, not crush them)
    solref: tuple[float, float] = (0.004, 1.0)  # stiff skin contacts: millimetre penetration


def build_hand_spec(
    shape: HandShape | None = None,
    physics: HandPhysics | None = None,
    free_wrist: bool = True,
    name: str = "human_hand",
) -> mujoco.MjSpec:
    """An ``MjSpec`` of the hand: free wrist (optional), 22 hinge joints with anatomical
    limits, one position actuator per hinge, capsule geoms and one site per keypoint."""
    shape = shape or HandShape()
    physics = physics or HandPhysics()
    geo = hand_geometry(shape)
    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.compiler.degree = False
    spec.option.timestep = 0.002

    joint_specs = {f: _FINGER_JOINT_SPECS[f] for f in FINGERS}
    bodies: dict[str, mujoco.MjsBody] = {"world": spec.worldbody}
    for frame in geo.bodies:
        body = bodies[frame.parent].add_body(name=frame.name, pos=frame.pos, quat=frame.quat)
        bodies[frame.name] = body
        if frame.name == "palm":
            if free_wrist:
                body.add_freejoint(name="wrist_free")
        elif frame.name == "forearm":
            for jname, axis, lim in _WRIST_JOINT_SPECS:
                _add_hinge(body, jname, axis, lim, physics)
        else:
            finger, k = frame.name.rsplit("_", 1)
            specs = joint_specs[finger]
            if int(k) == 0:  # two joints at the base: abduction then flexion
                for jname, axis, lim in specs[:2]:
                    _add_hinge(body, f"{finger}_{jname}", axis, lim, physics)
            else:
                jname, axis, lim = specs[int(k) + 1]
                _add_hinge(body, f"{finger}_{jname}", axis, lim, physics)

    for cap in geo.capsules:
        pos, quat, half = _capsule_pose(cap)
        bodies[cap.body].add_geom(
            name=cap.name,
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            pos=pos,
            quat=quat,
            size=[cap.radius, half, 0.0],
            density=physics.density,
            friction=list(physics.friction),
            condim=4,
            solref=list(physics.solref),
            contype=HAND_CONTYPE,
            conaffinity=HAND_CONAFFINITY,
            rgba=[0.86, 0.67, 0.55, 1.0],
        )
    for site_name, (body_name, pos) in geo.sites.items():
        bodies[body_name].add_site(
            name=site_name, pos=pos, size=[0.004, 0, 0], rgba=[0.1, 0.3, 0.9, 1.0], group=4
        )

    for jname in HAND_JOINT_NAMES:
        lo, hi = JOINT_LIMITS[HAND_JOINT_NAMES.index(jname)]
        act = spec.add_actuator(
            name=f"{jname}_act", target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm[0] = physics.kp
        act.biasprm[1] = -physics.kp
        act.ctrlrange = [lo, hi]
        act.forcerange = [-physics.forcerange, physics.forcerange]
    return spec


def _add_hinge(body, name: str, axis, limits, physics: HandPhysics) -> None:
    body.add_joint(
        name=name,
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=axis,
        range=limits,
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        damping=physics.damping,
        armature=physics.armature,
    )


# --------------------------------------------------------------------------------------------
# A compiled hand for kinematics and rendering.


class HandModel:
    """One compiled hand whose shape can change in place, for fast kinematics and rendering.

    ``set_shape`` rewrites body offsets, capsule sizes and site positions of the compiled
    model (no recompilation); ``set_pose`` places the wrist and sets the 22 joint angles;
    ``keypoints`` returns the 21 keypoints in the world frame.
    """

    def __init__(self, shape: HandShape | None = None, spec: mujoco.MjSpec | None = None):
        self.shape = shape or HandShape()
        self.spec = spec if spec is not None else build_hand_spec(self.shape)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._body_ids = {
            b.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b.name)
            for b in hand_geometry(self.shape).bodies
            if b.name != "world"
        }
        self.site_ids = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in JOINT_NAMES]
        )
        if np.any(self.site_ids < 0):
            raise EstimatorError("hand model lacks a keypoint site")
        self.qpos_adr = np.array(
            [
                m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]
                for n in HAND_JOINT_NAMES
            ]
        )
        free = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "wrist_free")
        self.free_adr = int(m.jnt_qposadr[free]) if free >= 0 else None
        self._geom_names = [c.name for c in hand_geometry(self.shape).capsules]
        self.geom_ids = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in self._geom_names]
        )
        self._pairs = self._penetration_pairs()
        # The compiler marks frames that coincide with their body's (inertial) frame so that
        # kinematics copies instead of composing; reshaping moves them apart, so turn it off.
        m.geom_sameframe[self.geom_ids] = 0
        m.site_sameframe[self.site_ids] = 0
        m.body_sameframe[list(self._body_ids.values())] = 0
        self.set_shape(self.shape)

    # -- shape -----------------------------------------------------------------------------
    def set_shape(self, shape: HandShape) -> None:
        m = self.model
        geo = hand_geometry(shape)
        for frame in geo.bodies:
            if frame.name in self._body_ids:
                bid = self._body_ids[frame.name]
                m.body_pos[bid] = frame.pos
                m.body_quat[bid] = frame.quat
        for gid, cap in zip(self.geom_ids, geo.capsules, strict=True):
            pos, quat, half = _capsule_pose(cap)
            m.geom_pos[gid] = pos
            m.geom_quat[gid] = quat
            m.geom_size[gid] = (cap.radius, half, 0.0)
            m.geom_rbound[gid] = cap.radius + half
            m.geom_aabb[gid] = (0.0, 0.0, 0.0, cap.radius, cap.radius, cap.radius + half)
        for sid, name in zip(self.site_ids, JOINT_NAMES, strict=True):
            m.site_pos[sid] = geo.sites[name][1]
        self.shape = shape

    # -- pose ------------------------------------------------------------------------------
    def set_pose(
        self,
        angles: np.ndarray,
        wrist_pos: np.ndarray | None = None,
        wrist_quat: np.ndarray | None = None,
    ) -> None:
        """Set joint angles (22,) (or the 20 finger angles, wrist joints then 0), the palm's
        world position (3,) and orientation quaternion (4,) w, x, y, z; run kinematics."""
        angles = np.asarray(angles, dtype=np.float64)
        q = self.data.qpos
        q[self.qpos_adr] = 0.0  # only the hand's joints: other bodies keep their state
        if self.free_adr is not None:
            a = self.free_adr
            q[a : a + 3] = np.zeros(3) if wrist_pos is None else wrist_pos
            q[a + 3 : a + 7] = (1.0, 0.0, 0.0, 0.0) if wrist_quat is None else wrist_quat
        q[self.qpos_adr[: angles.shape[0]]] = angles
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # camera poses, for rendering

    def keypoints(self) -> np.ndarray:
        """The 21 keypoints in the world frame, (21, 3) float32."""
        return self.data.site_xpos[self.site_ids].astype(np.float32)

    def capsules_world(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World-frame capsule segments: start (G, 3), end (G, 3), radius (G,)."""
        ids = self.geom_ids
        centre = self.data.geom_xpos[ids]
        axis = self.data.geom_xmat[ids].reshape(-1, 3, 3)[:, :, 2]
        half = self.model.geom_size[ids, 1][:, None]
        return centre - axis * half, centre + axis * half, self.model.geom_size[ids, 0].copy()

    # -- self-penetration --------------------------------------------------------------------
    def _penetration_pairs(self) -> np.ndarray:
        """Capsule pairs that may not interpenetrate: on different bodies that are neither the
        same nor parent and child (those meet at a joint by construction)."""
        m = self.model
        bodies = m.geom_bodyid[self.geom_ids]
        parent = m.body_parentid
        pairs = []
        for i in range(len(bodies)):
            for j in range(i + 1, len(bodies)):
                a, b = bodies[i], bodies[j]
                if a == b or parent[a] == b or parent[b] == a:
                    continue
                pairs.append((i, j))
        return np.array(pairs, dtype=np.int64)

    def self_penetration(self) -> float:
        """Deepest interpenetration of two hand capsules in the current pose, metres (0 when
        none). Adjacent phalanges (which share a joint) are not counted."""
        start, end, radius = self.capsules_world()
        i, j = self._pairs[:, 0], self._pairs[:, 1]
        dist = segment_distances(start[i], end[i], start[j], end[j])
        depth = radius[i] + radius[j] - dist
        return float(max(0.0, depth.max()))


def segment_distances(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Closest distance between segments [p0, p1] and [q0, q1], vectorised over (K, 3).

    Solves for the closest parameters on both segments with clamping (the standard method of
    Ericson, Real-Time Collision Detection, 5.1.9).
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    denom = a * e - b * b
    eps = 1e-12
    s = np.where(denom > eps, np.clip((b * f - c * e) / np.maximum(denom, eps), 0.0, 1.0), 0.0)
    t = (b * s + f) / np.maximum(e, eps)
    t_clamped = np.clip(t, 0.0, 1.0)
    s = np.where(
        t < 0.0,
        np.clip(-c / np.maximum(a, eps), 0.0, 1.0),
        np.where(t > 1.0, np.clip((b - c) / np.maximum(a, eps), 0.0, 1.0), s),
    )
    cp = p0 + d1 * s[:, None]
    cq = q0 + d2 * t_clamped[:, None]
    return np.linalg.norm(cp - cq, axis=1)


__all__ = [
    "FINGER_JOINT_NAMES",
    "HAND_JOINT_NAMES",
    "JOINT_LIMITS",
    "NUM_FINGER_JOINTS",
    "NUM_JOINTS",
    "PALM_CENTRE",
    "WRIST_JOINT_NAMES",
    "HandModel",
    "HandPhysics",
    "HandShape",
    "build_hand_spec",
    "hand_geometry",
    "segment_distances",
]
