"""Synthetic depth recordings of a hand that reaches for an object, grasps it and lifts it.

    python -m teleop.record_synthetic --object mug_001 --out rec.npz --seed 0
    python -m teleop.record_synthetic --object-mesh bunny.obj --out rec.npz
    python -m teleop.record_synthetic --object mug_001 --out reach.npz --no-grasp
    python -m teleop.record_synthetic --object capsule_003 --out end.npz --grasp-at end
    python -m teleop.record_synthetic --object-mesh meshes/ --out recs/ --seeds 3

Given a folder of meshes (OBJ/STL/PLY, searched recursively), each mesh is recorded into
``--out``'s folder as ``<name>.npz`` (its path in the folder, ``/`` as ``__``) with the first of
``--seeds`` seeds (from ``--seed``) that finds a grasp, and ``coverage.json`` there lists every
mesh: the seed that worked, or why none did (per seed: how many simulated grasps held, how many
placements were tried and why they failed). A rerun with the same settings and grasp search
(``SEARCH_VERSION``) keeps every mesh's row and records only the recordings that are missing.

The world is the table's frame (top at z = 0, origin at its centre). The synthetic human hand
(``estimator.synth``) is given a grasp that holds the object in physics (``GraspSimulator``),
turned so that its palm faces down with the fingers along +y (where the robot hands of
``assets/hands`` reach from), and the object is set on the table in the pose that grasp implies
(rejected when that pose would not rest or when the hand would go through the table). A grasp is
recorded only if it lifts the object in physics: the synthetic hand's own model as a robot
(``assets/hands/human.toml``, its grip pressing where the fingers stop), driven through
``teleop.run``'s loop by the true joints of the grasp's recording at the standard pace and lift,
must lift the object and still hold it at the end (``lifted_when_replayed``; ``GraspSimulator``
only holds it against gravity for a moment with the palm fixed, and many of the grasps it passes
slip out of a hand that lifts them). The search (``plan_grasp``) first tries the grasp families
that suit the object's size with the object turned at random in the hand, then every family with
the object turned as it rests on the table under a palm-down hand, then those again with the
table under the object in the grasp simulation, so that the fingers stop on it instead of closing
under a flat object. A procedural object rests on the faces it is built on; a mesh on the faces
of its convex hull that its centre of mass stands over, likeliest first (``rest_poses``). With
``--grasp-at end`` the grasp takes a long object (its longest side at least ``ELONGATED`` times
its next) by one of its ends (``END_REACH``, ``END_HELD``), and ``meta`` says where:
``grasp_point``, the mean of its fingertips in the object's frame (metres). Then, at 30 Hz:

=========  ====================================================================================
approach   from 12 cm behind and 16 cm above, the hand opens and moves over the object
descend    the open hand lowers onto the grasp pose
close      the fingers close from the open preshape to the grasp
lift       hand and object rise ``lift`` m together
hold       they stay
=========  ====================================================================================

With ``--no-grasp`` the hand reaches and withdraws without closing (what a teleoperated robot
must not turn into a grasp): approach and descend as above, then

=========  ====================================================================================
hover      the open hand stays at the grasp pose as long as ``close`` would last
withdraw   it rises ``lift`` m, still open, as long as ``lift`` would last; the object stays
hold       the hand stays there
=========  ====================================================================================

A fixed depth camera behind and above the hand (the egocentric views the estimator was trained
on) records uint16 millimetres with the sensor noise of ``estimator.synth.render.DepthNoise``,
table included. The file follows the recording format (``teleop.recording``; docs/formats.md):
``joints`` are the true joints in the camera frame, ``camera_to_world`` the camera's pose, and
``meta`` holds the object (name, category, the per-frame world pose ``object_poses`` (T, 7)
xyz + wxyz), the grasp family, the hand shape, the phases, the seed and ``intent``: ``"grasp"``,
or ``"reach"`` for a recording made with ``--no-grasp``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from estimator.camera import SYNTHHANDS, Intrinsics, depth_m_to_mm
from estimator.geometry import quat_from_matrix
from teleop import TeleopError
from teleop.hands import palm_frame

FPS = 30.0
CAMERA = Intrinsics(
    fx=SYNTHHANDS.fx / 2, fy=SYNTHHANDS.fy / 2, cx=159.5, cy=119.5, width=320, height=240
)
# Camera position relative to the grasp's palm centre, and the point it looks at (world).
CAMERA_OFFSET = np.array([0.05, -0.36, 0.40])
PHASES = (("approach", 0.8), ("descend", 0.5), ("close", 0.6), ("lift", 0.9), ("hold", 0.4))
REACH_PHASES = (
    ("approach", 0.8),
    ("descend", 0.5),
    ("hover", 0.6),
    ("withdraw", 0.9),
    ("hold", 0.4),
)  # --no-grasp
TABLE_HALF = (0.45, 0.45, 0.025)
WANTED_PALM = np.column_stack([[0, 1, 0], [1, 0, 0], [0, 0, -1]])  # fingers +y, palm down
MAX_PALM_OFFSET = np.deg2rad(35)
REST_NUDGE = 0.2  # rad/s: the push a rest pose must not fall from (``_rests``)
REST_DROP = 0.002  # m: how far its centre may sink after the push
# A grasp of one end (``--grasp-at end``): of an object whose longest side is at least
# ``ELONGATED`` times its next, the hand is put to the point ``END_REACH`` of the way from the
# middle of its bounds to one end (which end: drawn per attempt), and the grasp counts when
# its fingertips' mean lies at least ``END_HELD`` of the way out on that side (``end_side``).
ELONGATED = 1.5
END_REACH = 0.5
END_HELD = 0.2
GRASP_AT = ("middle", "end")
REPLAY_HAND = "human"  # the hand that must lift a grasp recording's object (lifted_when_replayed)
REST_POSES = (
    np.eye(3),
    np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]),
    np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
)  # a procedural object's rests: as built, on one side, another
MESH_REST_POSES = 6  # a mesh object's likeliest rests that the grasp search tries
ROUNDS = 3  # of the grasp search (``plan_grasp``)
# The seeded sets' search (``teleop.recording_sets``, ``teleop.imitation.make_recordings``): their
# recordings were made with the first two rounds, and a third would change which of their
# attempts find a grasp, and so the sets.
SET_ROUNDS = 2
UNDER_TABLE = 0.006  # m: how far a placed hand's capsule may reach below the table top
# Raised whenever the grasp search would find other grasps for a mesh: a folder's coverage made
# by another version is not resumed (``record_folder``).
SEARCH_VERSION = 3


@dataclass(frozen=True)
class Plan:
    """A grasp placed in the world."""

    angles: np.ndarray  # (22,) the grasp
    hand_rot: np.ndarray  # (3, 3) world_from_palm-body at the grasp
    hand_pos: np.ndarray  # (3,) palm body origin at the grasp
    object_pos: np.ndarray  # (3,) world, at rest
    object_quat: np.ndarray  # (4,)
    object_in_hand: np.ndarray  # (4, 4) palm body from object
    family: str
    grasp_point: np.ndarray | None = None  # (3,) object frame: an end grasp's fingertips' mean


def _rot(axis, angle: float) -> np.ndarray:
    q, m = np.empty(4), np.empty(9)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, dtype=np.float64), angle)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """The rotation angle between two rotation matrices."""
    return float(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1.0, 1.0)))


def _rests(obj, pos: np.ndarray, quat: np.ndarray, seconds: float) -> bool:
    """Whether ``obj`` set down at ``pos``, ``quat`` on the table of ``scenes/table.xml`` (the
    robot scene's world: its physics options and table, without the robot scene's no-slip pass,
    ``teleop.sim``, so that the recordings of a seed stay the same files) stays put for
    ``seconds`` (moving under 1 cm, turning under 8 degrees), and does not fall when nudged
    (``REST_NUDGE`` rad/s about the object's own x and then y axis as it is set down, the free
    joint's angular velocity: its centre never sinks ``REST_DROP`` below where it rested). A
    pose balanced on an edge or a tip falls at the nudge; a ball rolls but does not fall. For an
    object set down on its side one of the two axes is vertical, so that nudge only spins it."""
    from estimator.resources import scene_path

    spec = mujoco.MjSpec.from_file(str(scene_path("table.xml")))
    body = obj.add_to_spec(spec, "object")
    body.pos, body.quat = pos.tolist(), quat.tolist()
    model = spec.compile()
    data = mujoco.MjData(model)
    obj_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    dof = int(model.jnt_dofadr[model.body_jntadr[obj_id]])
    steps = int(seconds / model.opt.timestep)
    for nudge in ((0.0, 0.0), (REST_NUDGE, 0.0), (0.0, REST_NUDGE)):
        mujoco.mj_resetData(model, data)
        data.qvel[dof + 3 : dof + 5] = nudge
        mujoco.mj_forward(model, data)
        start = data.xipos[obj_id].copy(), data.xquat[obj_id].copy()
        lowest = start[0][2]
        for _ in range(steps):
            mujoco.mj_step(model, data)
            lowest = min(lowest, data.xipos[obj_id, 2])
        if start[0][2] - lowest > REST_DROP:
            return False  # it fell
        if nudge == (0.0, 0.0):
            moved = np.linalg.norm(data.xipos[obj_id] - start[0])
            turned = 2 * np.arccos(min(1.0, abs(float(data.xquat[obj_id] @ start[1]))))
            if not (moved < 0.01 and turned < np.deg2rad(8)):
                return False
    return True


def rest_poses(obj) -> tuple[np.ndarray, ...]:
    """The rotations (world from object, before a turn about the vertical) in which ``obj``
    may rest on the table: a procedural object's ``REST_POSES``, the faces it is built on; a
    mesh object's ``MESH_REST_POSES`` likeliest rests, its convex hull's faces that its centre
    of mass stands over (``trimesh.poses.compute_stable_poses``, likeliest first: the hull is
    what MuJoCo's contacts see, and a mesh's frame as built need not stand on anything)."""
    if obj.category != "mesh":
        return REST_POSES
    import trimesh

    hull = trimesh.convex.convex_hull(np.concatenate([m.vertices for m in obj.meshes]))
    volumes = np.array([m.volume for m in obj.meshes])
    centre = (
        volumes @ np.array([m.center_mass for m in obj.meshes]) / volumes.sum()
        if volumes.sum() > 0
        else hull.centroid  # parts without volume: their hull's centre
    )
    transforms, _ = trimesh.poses.compute_stable_poses(hull, center_mass=centre)
    return tuple(t[:3, :3] for t in transforms[:MESH_REST_POSES]) or REST_POSES


def _placements(in_hand: np.ndarray, frame: np.ndarray, rests: tuple[np.ndarray, ...]):
    """(world_from_palm-body, world_from_object) rotations of a grasp (``in_hand``: the
    object's rotation in the palm body; ``frame``: the palm frame there): per rest pose of
    ``rests``, the turn about the vertical nearest palm-down, fingers along +y; nearest first,
    those within ``MAX_PALM_OFFSET``."""
    found = []
    for rest in rests:
        best = None
        for yaw in np.linspace(-np.pi, np.pi, 72, endpoint=False):
            world_obj_rot = _rot([0, 0, 1], yaw) @ rest
            hand_rot = world_obj_rot @ in_hand.T
            off = _angle(hand_rot @ frame, WANTED_PALM)
            if best is None or off < best[0]:
                best = (off, hand_rot, world_obj_rot)
        if best[0] <= MAX_PALM_OFFSET:
            found.append(best)
    return [(h, w) for _, h, w in sorted(found, key=lambda f: f[0])]


def long_axis(obj) -> tuple[np.ndarray, np.ndarray, float]:
    """The middle of ``obj``'s bounds (object frame), its longest side's unit axis and half
    that side's length (m); a one-line error for an object not long enough to have ends
    (``ELONGATED``)."""
    lo, hi = obj.bounds
    extents = hi - lo
    long, middle = np.sort(extents)[::-1][:2]
    if long < ELONGATED * middle:
        raise TeleopError(
            f"{obj.name} has no ends to grasp: its longest side is "
            f"{long / middle:.2f}x its next, under {ELONGATED}x"
        )
    axis = np.zeros(3)
    axis[int(np.argmax(extents))] = 1.0
    return (lo + hi) / 2, axis, float(long / 2)


def end_side(obj, point: np.ndarray) -> float:
    """Where along ``obj``'s long axis a point of its frame lies: -1 and 1 at its ends, 0 at
    its middle."""
    centre, axis, half = long_axis(obj)
    return float((np.asarray(point) - centre) @ axis / half)


# The grasp search's second round (``plan_grasp``): every family in turn, the object turned in
# the hand as one of its rest poses would be under a palm-down hand.
PLACED_FAMILIES = ("pinch", "tripod", "lateral", "power", "spherical")


def plan_grasp(
    obj,
    rng: np.random.Generator,
    attempts: int = 150,
    rest_seconds: float = 3.5,
    at: str = "middle",
    accept=None,
    rounds: int = ROUNDS,
) -> Plan:
    """A held grasp of ``obj``, palm down and fingers along +y, whose object rests on the
    table (``_rests`` for ``rest_seconds``, a recording's length and more) and whose hand
    stays above it; ``at="end"``: a grasp of one of its ends (``END_REACH``).

    First ``attempts`` grasps of the families that suit the object's size, the object turned
    at random in the hand (``GraspSimulator``); if none is placed, ``attempts`` more of
    ``PLACED_FAMILIES`` in turn, the object turned in the hand as one of its ``rest_poses`` is
    under a palm-down hand, fingers along +y, at a random turn about the vertical; if none is
    placed, ``attempts`` more as the second round, with the table under the object while the
    fingers close (``GraspSimulator``'s ``table``: they stop on it instead of closing under a
    flat object); ``rounds``: how many of the three. ``accept(plan)``: a last test of a placed
    grasp (``record``: ``lifted_when_replayed``)."""
    from estimator.synth.grasp import GraspSimulator
    from estimator.synth.hand import HandModel, HandShape

    if at not in GRASP_AT:
        raise TeleopError(f"--grasp-at must be one of {', '.join(GRASP_AT)}, not {at!r}")
    ends = long_axis(obj) if at == "end" else None
    sim, hand = GraspSimulator(cache_size=1), HandModel()
    counts = dict.fromkeys(("held", "tried", "under_table", "fell", "dropped", "elsewhere"), 0)
    palm_down = WANTED_PALM @ _open_palm_frame(hand).T  # world_from_palm-body, palm down
    rests = rest_poses(obj)
    up = palm_down.T @ np.array([0.0, 0.0, 1.0])  # the world's up in the palm body's frame
    for k in range(rounds * attempts):
        family = rotation = side = point = table = None
        if k >= attempts:  # the second and third rounds
            family = PLACED_FAMILIES[k % len(PLACED_FAMILIES)]
            rest = rests[(k // len(PLACED_FAMILIES)) % len(rests)]
            rotation = palm_down.T @ _rot([0, 0, 1], rng.uniform(-np.pi, np.pi)) @ rest
        if k >= 2 * attempts:  # the third round: on the table
            table = up
        if ends is not None:
            centre, direction, half = ends
            side = float(rng.choice([-1.0, 1.0]))
            point = centre + side * END_REACH * half * direction
        grasp, _ = sim.grasp(obj, HandShape(), rng, family, point, rotation, table)
        plan = (
            _place(
                obj, grasp, hand, rng, rest_seconds, side, counts, accept, rests, table is not None
            )
            if grasp.held
            else None
        )
        if plan is not None:
            return plan
    c = counts
    where = " by one end" if ends is not None else ""
    nearer = f", {c['elsewhere']} of them nearer its middle" if ends is not None else ""
    raise TeleopError(
        f"no grasp of {obj.name}{where} held with the palm down, the object "
        f"resting on the table and the human hand lifting it: {c['held']} of "
        f"{rounds * attempts} simulated grasps held{nearer}, {c['tried']} placements "
        f"of them tried ({c['under_table']} with fingers under the table, "
        f"{c['fell']} where the object does not rest, {c['dropped']} dropped when "
        "replayed); try another --seed or object"
    )


def _open_palm_frame(hand) -> np.ndarray:
    """The palm frame (``teleop.hands.palm_frame``) of the synthetic hand at rest, in its palm
    body's frame."""
    from estimator.skeleton import JOINT_INDEX

    hand.set_pose(np.zeros(22))
    k = hand.keypoints().astype(np.float64)
    return palm_frame(k[0], k[JOINT_INDEX["index_mcp"]], k[JOINT_INDEX["little_mcp"]])


def _place(
    obj,
    grasp,
    hand,
    rng: np.random.Generator,
    rest_seconds: float,
    side: float | None,
    counts: dict,
    accept=None,
    rests: tuple[np.ndarray, ...] = REST_POSES,
    on_table: bool = False,
) -> Plan | None:
    """The held ``grasp`` set down palm down on the table (``plan_grasp``) in one of
    ``rests`` (``rest_poses``), or None (why, in ``counts``); ``side``: the end an end grasp
    must hold; ``accept``: ``plan_grasp``'s; ``on_table``: the grasp was closed on the table
    (``plan_grasp``'s third round).

    A hand reaches under the table when a capsule goes more than ``UNDER_TABLE`` below it: in
    the first two rounds every capsule is taken at the thickest's radius (the palm's, 21.5 mm:
    a fingertip must stay 8 mm clear), which the seeded recordings were made with; in the
    third, whose fingers the table stopped, each at its own."""
    from estimator.skeleton import JOINT_INDEX, TIPS
    from estimator.synth.prior import FAMILY_NAMES

    counts["held"] += 1
    hand.set_pose(grasp.angles)
    k = hand.keypoints().astype(np.float64)
    # the palm frame (teleop.hands) of the grasp, in the palm body's frame
    frame = palm_frame(k[0], k[JOINT_INDEX["index_mcp"]], k[JOINT_INDEX["little_mcp"]])
    obj_rot = np.empty(9)
    mujoco.mju_quat2Mat(obj_rot, grasp.object_pose[3:])
    in_hand = np.eye(4)
    in_hand[:3, :3], in_hand[:3, 3] = obj_rot.reshape(3, 3), grasp.object_pose[:3]
    point = None
    if side is not None:  # where the fingertips took it, in the object's frame
        point = (k[list(TIPS)].mean(axis=0) - in_hand[:3, 3]) @ in_hand[:3, :3]
        if side * end_side(obj, point) < END_HELD:
            counts["elsewhere"] += 1
            return None
    # The object rests upright or on a side, turned about the vertical so that the hand comes
    # as near palm-down, fingers forward as it can; each rest pose's best turn is tried,
    # nearest first, and those too far from palm-down are rejected.
    placements = _placements(in_hand[:3, :3], frame, rests)
    xy = rng.uniform(-0.03, 0.03, 2) if placements else None  # where on the table
    for hand_rot, world_obj_rot in placements:
        counts["tried"] += 1
        verts = np.concatenate([m.vertices for m in obj.meshes]) @ world_obj_rot.T
        obj_pos = np.array([xy[0], xy[1], 0.001 - verts[:, 2].min()])
        hand_pos = obj_pos - hand_rot @ in_hand[:3, 3]
        hand.set_pose(grasp.angles, hand_pos, quat_from_matrix(hand_rot))
        start, end, radius = hand.capsules_world()
        lowest = np.minimum(start[:, 2], end[:, 2]) - (radius if on_table else radius.max())
        if lowest.min() < -UNDER_TABLE:
            counts["under_table"] += 1
            continue
        obj_quat = quat_from_matrix(world_obj_rot)
        if not _rests(obj, obj_pos, obj_quat, rest_seconds):
            counts["fell"] += 1
            continue
        plan = Plan(
            grasp.angles.copy(),
            hand_rot,
            hand_pos,
            obj_pos,
            obj_quat,
            in_hand,
            FAMILY_NAMES[grasp.family],
            point,
        )
        if accept is not None and not accept(plan):
            counts["dropped"] += 1
            continue
        return plan
    return None


def _smooth(u: float) -> float:
    u = min(1.0, max(0.0, u))
    return u * u * (3 - 2 * u)


def trajectory(plan: Plan, lift: float = 0.15, time_scale: float = 1.0, grasp: bool = True):
    """Per frame: (phase, hand angles (22,), palm body position, object position); the
    phases last ``time_scale`` times their ``PHASES`` (``REACH_PHASES`` without ``grasp``)
    durations."""
    open_angles = 0.2 * plan.angles
    up = np.array([0.0, 0.0, 1.0])
    above = plan.hand_pos + 0.06 * up
    start = plan.hand_pos + np.array([0.0, -0.12, 0.16])
    phases = [
        (name, duration * time_scale) for name, duration in (PHASES if grasp else REACH_PHASES)
    ]
    t_total = sum(d for _, d in phases)
    frames = []
    for i in range(round(t_total * FPS)):
        t = i / FPS
        t0 = 0.0
        for name, duration in phases:
            if t < t0 + duration or name == phases[-1][0]:
                u = _smooth((t - t0) / duration)
                break
            t0 += duration
        obj = plan.object_pos.copy()
        if name == "approach":
            angles = open_angles * u + 0.05 * plan.angles * (1 - u)
            pos = start + (above - start) * u
        elif name == "descend":
            angles, pos = open_angles, above + (plan.hand_pos - above) * u
        elif name == "close":
            angles, pos = open_angles + (plan.angles - open_angles) * u, plan.hand_pos
        elif not grasp:  # hover, withdraw and hold: open, and the object stays
            rise = {"hover": 0.0, "withdraw": u}.get(name, 1.0)
            angles, pos = open_angles, plan.hand_pos + lift * rise * up
        else:
            height = lift * (u if name == "lift" else 1.0)
            angles, pos = plan.angles, plan.hand_pos + height * up
            obj = obj + height * up
        frames.append((name, angles, pos, obj))
    return frames


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """camera_to_world (4, 4) of an OpenCV camera at ``eye`` looking at ``target``, image up
    towards world +z."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, y, z])
    pose[:3, 3] = eye
    return pose


def record(
    obj,
    seed: int,
    lift: float = 0.15,
    noise: bool = True,
    time_scale: float = 1.0,
    grasp: bool = True,
    at: str = "middle",
    rounds: int = ROUNDS,
):
    """Render the recording (``grasp=False``: ``--no-grasp``; ``at``: ``--grasp-at``;
    ``rounds``: ``plan_grasp``'s); returns a ``teleop.recording.Recording``."""
    from estimator.synth.hand import HandModel, build_hand_spec
    from estimator.synth.render import DepthNoise, DepthRenderer, add_depth_camera
    from teleop.recording import Recording

    rng = np.random.default_rng(seed)
    seconds = sum(duration for _, duration in (PHASES if grasp else REACH_PHASES)) * time_scale
    plan = plan_grasp(
        obj,
        rng,
        rest_seconds=seconds + 0.5,
        at=at,
        accept=(lambda plan: lifted_when_replayed(obj, plan)) if grasp else None,
        rounds=rounds,
    )
    frames = trajectory(plan, lift, time_scale, grasp)
    centre = plan.hand_pos + plan.hand_rot @ np.array([0.0, 0.05, 0.0])
    cam_to_world = look_at(centre + CAMERA_OFFSET, centre + np.array([0.0, 0.0, 0.05]))
    world_to_cam = np.linalg.inv(cam_to_world)
    r_cw, t_cw = world_to_cam[:3, :3], world_to_cam[:3, 3]

    spec = build_hand_spec()
    add_depth_camera(spec, CAMERA)
    spec.worldbody.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(TABLE_HALF),
        pos=(r_cw @ [0, 0, -TABLE_HALF[2]] + t_cw).tolist(),
        quat=quat_from_matrix(r_cw).tolist(),
        contype=0,
        conaffinity=0,
    )
    obj.add_to_spec(spec, "object", mocap=True, collide=False, group=0)
    hand = HandModel(spec=spec)
    m, d = hand.model, hand.data
    mocap = int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")])
    sensor = DepthNoise()
    depth = np.zeros((len(frames), CAMERA.height, CAMERA.width), dtype=np.uint16)
    joints = np.zeros((len(frames), 21, 3), dtype=np.float32)
    obj_rot_world = hand_rot_q = None
    with DepthRenderer(m, CAMERA.width, CAMERA.height) as renderer:
        renderer.scene_option.geomgroup[:] = 1
        for i, (_, angles, pos, obj_pos) in enumerate(frames):
            hand_rot_q = quat_from_matrix(r_cw @ plan.hand_rot)
            hand.set_pose(angles, r_cw @ pos + t_cw, hand_rot_q)
            obj_rot_world = np.empty(9)
            mujoco.mju_quat2Mat(obj_rot_world, plan.object_quat)
            d.mocap_pos[mocap] = r_cw @ obj_pos + t_cw
            d.mocap_quat[mocap] = quat_from_matrix(r_cw @ obj_rot_world.reshape(3, 3))
            mujoco.mj_kinematics(m, d)
            joints[i] = hand.keypoints()
            metres = renderer.render(d, CAMERA)
            if noise:
                metres = sensor.apply(metres, rng)
            depth[i] = depth_m_to_mm(metres)
    return Recording(
        depth=depth,
        intrinsics=CAMERA.as_array().astype(np.float64),
        timestamps=np.arange(len(frames)) / FPS,
        joints=joints,
        camera_to_world=cam_to_world,
        meta=_meta(obj, seed, plan, frames, lift, grasp),
    )


def _meta(obj, seed: int, plan: Plan, frames, lift: float, grasp: bool) -> dict:
    """The recording's ``meta`` (module docstring)."""
    meta = {
        "source": "teleop.record_synthetic",
        "seed": seed,
        "object": {"name": obj.name, "category": obj.category, "split": obj.split},
        "object_poses": [np.r_[o, plan.object_quat].round(6).tolist() for *_, o in frames],
        "grasp_family": plan.family,
        "hand_shape": "mean",
        "phases": [name for name, *_ in frames],
        "lift_m": lift,
        "intent": "grasp" if grasp else "reach",
    }
    if plan.grasp_point is not None:
        meta["grasp_point"] = plan.grasp_point.round(6).tolist()
    return meta


def lifted_when_replayed(obj, plan: Plan) -> bool:
    """Whether ``plan``'s grasp lifts ``obj`` in physics: ``REPLAY_HAND``, the synthetic
    hand's own model as a robot (its grip pressing where its fingers stop on the object),
    driven through ``teleop.run``'s loop by the true joints (world frame) of the recording
    ``trajectory`` makes of it at the standard pace and lift (a faster recording plays the
    same grasp faster than a servoed hand follows). ``GraspSimulator``'s test holds the object
    for a moment with the palm fixed in space; this one lifts it 15 cm and holds it to the
    end."""
    from estimator.synth.hand import HandModel
    from teleop.recording import Recording
    from teleop.run import lifts

    frames = trajectory(plan)
    hand = HandModel()
    joints = np.zeros((len(frames), 21, 3), dtype=np.float32)
    for i, (_, angles, pos, _) in enumerate(frames):
        hand.set_pose(angles, pos, quat_from_matrix(plan.hand_rot))
        joints[i] = hand.keypoints()
    rec = Recording(
        depth=np.zeros((len(frames), 1, 1), dtype=np.uint16),
        intrinsics=CAMERA.as_array().astype(np.float64),
        timestamps=np.arange(len(frames)) / FPS,
        joints=joints,
        camera_to_world=np.eye(4),  # joints in the world frame
        meta=_meta(obj, 0, plan, frames, 0.15, True),
    )
    return lifts(rec, obj, REPLAY_HAND)


def mesh_files(folder: Path, option: str) -> list[Path]:
    """The mesh files (OBJ/STL/PLY) under ``folder``, searched recursively, sorted; a one-line
    error, naming the command-line ``option`` that gave it, for a folder with none."""
    from estimator.objects import MESH_SUFFIXES

    files = sorted(
        p for p in folder.rglob("*") if p.suffix.lower() in MESH_SUFFIXES and p.is_file()
    )
    if not files:
        raise TeleopError(f"{option} {folder}: no {'/'.join(MESH_SUFFIXES)} files in it")
    return files


def record_folder(
    folder: Path, out: Path, seed: int = 0, seeds: int = 3, progress: bool = True, **options
) -> dict:
    """Every mesh of ``folder`` recorded into ``out`` (module docstring); returns the coverage
    (what ``coverage.json`` holds, rewritten after each mesh). ``options`` go to ``record``.

    A mesh is named by its path in ``folder``, ``/`` as ``__`` (``ObjectLibrary.from_folder``'s
    names). A rerun into the same ``out`` with the same seeds, options and grasp search
    (``SEARCH_VERSION``) keeps each mesh's row (a recording still there, or the failures, which
    seeded attempts would repeat); others are refused, so that one folder never mixes
    recordings made differently."""
    import json

    from tqdm import tqdm

    from estimator.io import atomic_write, ensure_writable_dir
    from estimator.objects import mesh_name

    files = mesh_files(folder, "--object-mesh")
    if out.suffix == ".npz" or out.is_file():
        raise TeleopError(f"--out {out}: a folder of meshes is recorded into a folder, not a file")
    ensure_writable_dir(out)
    settings = {
        "seeds": list(range(seed, seed + seeds)),
        "options": options,
        "search": SEARCH_VERSION,
    }
    index = out / "coverage.json"
    before = {}
    if index.is_file():
        try:
            previous = json.loads(index.read_text())
            made = {
                "seeds": previous["seeds"],
                "options": previous["options"],
                "search": previous.get("search"),
            }
            rows = previous["per_mesh"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise TeleopError(
                f"{index}: not a coverage file of record_synthetic ({e}); use another --out"
            ) from None
        if made != settings:
            raise TeleopError(
                f"--out {out} holds recordings made with {made}, not {settings}; use another --out"
            )
        before = {r["mesh"]: r for r in rows if isinstance(r, dict) and "mesh" in r}
    rows = []

    def save() -> dict:
        recorded = sum(r["recorded"] for r in rows)
        coverage = {
            "folder": str(folder),
            "meshes": len(rows),
            "recorded": recorded,
            "share": round(recorded / max(len(rows), 1), 3),
            **settings,
            "per_mesh": rows,
        }
        data = (json.dumps(coverage, indent=1) + "\n").encode()
        atomic_write(index, lambda f: f.write(data))
        return coverage

    for path in tqdm(files, desc="record_synthetic", disable=not progress, dynamic_ncols=True):
        rel = path.relative_to(folder).as_posix()
        target = out / f"{mesh_name(rel)}.npz"
        old = before.get(rel)
        if old is not None and (not old.get("recorded") or target.is_file()):
            rows.append(old)
            continue
        rows.append({"mesh": rel} | _record_mesh(path, target, settings["seeds"], options))
        save()
    return save()


def _record_mesh(path: Path, target: Path, seeds: list[int], options: dict) -> dict:
    """One mesh of ``record_folder``: its row. An error of the mesh or of one seed is one
    line in ``failures``; any other exception too (a folder of arbitrary meshes goes on)."""
    from estimator.errors import EstimatorError
    from estimator.objects import load_object
    from teleop.recording import save_recording

    row: dict = {"recording": target.name, "recorded": False, "failures": []}
    try:
        obj = load_object(None, path)
    except Exception as e:  # a mesh that does not load is a row, not a stop
        row["failures"].append(_one_line(e))
        return row
    for s in seeds:
        try:
            save_recording(record(obj, s, **options), target)
        except Exception as e:  # as above; an unexpected error says its type
            kind = "" if isinstance(e, TeleopError | EstimatorError) else f"{type(e).__name__}: "
            row["failures"].append(f"seed {s}: {kind}{_one_line(e)}")
            continue
        return row | {"recorded": True, "seed": s}
    return row


def _one_line(e: Exception) -> str:
    text = str(e).strip()
    return text.splitlines()[0][:300] if text else type(e).__name__


def main(argv: list[str] | None = None) -> int:
    import json

    from estimator.cli import ArgumentParser, positive_int
    from estimator.objects import load_object
    from teleop.recording import save_recording

    p = ArgumentParser(prog="python -m teleop.record_synthetic", description=__doc__.split("\n")[0])
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument(
        "--object",
        help="a procedural object, e.g. mug_001 (test split: every instance ending in 4 or 9)",
    )
    what.add_argument(
        "--object-mesh", help="an OBJ/STL/PLY file, scaled to a graspable size, or a folder of them"
    )
    p.add_argument("--out", required=True, help="the .npz to write (a folder for a folder)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--seeds",
        type=positive_int,
        default=None,
        help="a folder of meshes: seeds tried per mesh, from --seed (default 3)",
    )
    p.add_argument("--quiet", action="store_true", help="a folder of meshes: no progress bar")
    p.add_argument("--lift", type=float, default=0.15, help="metres the object is lifted")
    p.add_argument("--no-noise", action="store_true", help="perfect depth")
    p.add_argument(
        "--no-grasp",
        action="store_true",
        help="the hand reaches and withdraws open: the object must stay",
    )
    p.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        help="phase durations times this (0.5: twice as fast, half the frames)",
    )
    p.add_argument(
        "--grasp-at",
        choices=GRASP_AT,
        default="middle",
        help="end: the hand takes a long object by one of its ends",
    )
    args = p.parse_args(argv)
    if not 0.1 <= args.time_scale <= 10:
        raise TeleopError("--time-scale must lie in [0.1, 10]")
    if args.object_mesh is not None and Path(args.object_mesh).is_dir():
        coverage = record_folder(
            Path(args.object_mesh),
            Path(args.out),
            args.seed,
            args.seeds or 3,
            not args.quiet,
            lift=args.lift,
            noise=not args.no_noise,
            time_scale=args.time_scale,
            grasp=not args.no_grasp,
            at=args.grasp_at,
        )
        print(
            json.dumps(
                {k: coverage[k] for k in ("meshes", "recorded", "share", "seeds")}
                | {"coverage": str(Path(args.out) / "coverage.json")}
            )
        )
        return 0
    if args.seeds is not None or args.quiet:
        raise TeleopError("--seeds and --quiet are for a folder of meshes (--object-mesh DIR)")
    obj = load_object(args.object, args.object_mesh)
    rec = record(
        obj,
        args.seed,
        args.lift,
        noise=not args.no_noise,
        time_scale=args.time_scale,
        grasp=not args.no_grasp,
        at=args.grasp_at,
    )
    save_recording(rec, args.out)
    size = Path(args.out).stat().st_size
    print(
        json.dumps(
            {
                "written": args.out,
                "frames": rec.frames,
                "bytes": size,
                "object": obj.name,
                "grasp_family": rec.meta["grasp_family"],
                "intent": rec.meta["intent"],
            }
        )
    )
    return 0


if __name__ == "__main__":
    from teleop.cli import run

    sys.exit(run(main))
