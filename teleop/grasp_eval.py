"""Headless grasp-quality evaluation in MuJoCo physics.

    python -m teleop.grasp_eval --run runs/demo --json grasp.json --plots plots/
    python -m teleop.grasp_eval --run runs/bunny --object-mesh bunny.obj
    python -m teleop.grasp_eval --grasps grasps.npz --json grasp.json
    python -m teleop.grasp_eval --dataset teleop/grasp-adroit-truth-v0 --root runs/minari

A grasp is a robot hand configuration (commanded and actual actuated joints), an object and
its pose, all in the world of ``scenes/table.xml``. From a teleop run (``teleop.run``'s
``trajectory.npz``) the grasp is the frame of firmest hold, the one with the most robot-object
contacts (the latest of ties), or ``--frame K``. A run of a mesh object (``teleop.run
--object-mesh``) remembers the mesh's path and SHA-256 in ``metrics.json``: it is scored with
that file while its content is unchanged, or with ``--object-mesh FILE`` of the same content.
A ``--grasps`` file holds several: ``hand`` (a string), ``object`` (G,) names, ``object_pose``
(G, 7) xyz + wxyz, ``robot_joint_names`` (n,), ``robot_qpos`` (G, n) and optionally
``robot_target`` (G, n) (default: ``robot_qpos``), and ``robot_passive_joint_names`` (p,) with
``robot_passive_qpos`` (G, p), the joints no servo drives, as a run's trajectory has them, and
``grip`` (G,), the grip's level as the grasp held (0 to 1, default 0; a run's trajectory has it
per frame), which puts the finger servos of a hand whose ``[grip]`` sets their stiffness and
force limit that far towards them.
From a Minari dataset of ``teleop/GraspImitation-v0`` episodes (``teleop.imitation``), each
episode's step with the most fingers on the object.

Each grasp is set up with the hand at its joints (those no servo drives, such as Shadow's distal
joints, as the grasp recorded them, else where the MJCF's couplings hold them:
``teleop.sim.RobotScene.set_actuated``), the commanded targets on its servos (the squeeze the
grasp was holding with), its finger servos at the stiffness and force limit they held with
(``[grip]``) and gravity off; after ``SETTLE`` s:

===============  ===============================================================================
penetration      the deepest robot-object interpenetration (m), at set-up
contacts         robot-object contacts per finger (``[collision.fingers]`` of the hand; other
                 robot bodies count as ``palm``)
q1               the Ferrari-Canny epsilon (GraspIt!'s ``QualEpsilon``): the radius of the
                 largest origin-centred ball in the convex hull of the contact wrenches, with
                 each contact's friction cone linearised by ``CONE_EDGES`` edges (and, for
                 MuJoCo's soft contacts, its torsional friction, at most ``MAX_TORSION`` m:
                 Adroit's geoms say 0.5 m, a patch no fingertip has), torques divided by the
                 object's radius so that forces and torques compare; 0 when the hull does not
                 contain the origin (the grasp cannot resist some wrench)
lift             gravity on; the hand's palm frame is driven ``LIFT`` m up (mink IK, fingers
                 kept) over 1 s and held 0.5 s: success when the object rose at least 80% of it
                 and still touches the robot
disturbance      gravity off; a force of ``k`` m g along +x, -x, +y, -y, +z, -z in turn, each for
                 ``duration`` s from the set-up state (DexGraspBench / BODex: k = 10, 2 s):
                 success per direction when the object moved under 2 cm and turned under 15
                 degrees in the palm's frame; the grasp passes when all six do. The hand's
                 base is not fixed as in those benchmarks: the push moves the arm on its
                 servos too (``palm_shift_m``; the object's own ``world_shift_m``)
at rest          the same ``duration`` from the set-up state with no force (``at_rest``: the
                 same 2 cm and 15 degrees): whether the grasp holds the object still by itself.
                 A grasp that is not at rest fails directions because it moves, not because
                 it gives way to the push; a grasp taken from a run held the object against
                 gravity, and with gravity off its fingers may turn it to another equilibrium
diverged         test -> why its simulation diverged (MuJoCo's instability warnings, which mean
                 it reset the data, or a state that is not finite); a diverged test fails
===============  ===============================================================================
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from tqdm import tqdm

from estimator.cli import one_line
from estimator.errors import EstimatorError
from estimator.geometry import perpendicular_basis
from estimator.io import read_npz
from teleop import TeleopError

CONE_EDGES = 8
MAX_TORSION = 0.01  # m: torsional friction counts as from a contact patch of at most 1 cm
SETTLE = 0.2  # s
LIFT = 0.10  # m
MAX_SHIFT = 0.02  # m
MAX_TURN_DEG = 15.0
DIRECTIONS = {
    "+x": (1, 0, 0),
    "-x": (-1, 0, 0),
    "+y": (0, 1, 0),
    "-y": (0, -1, 0),
    "+z": (0, 0, 1),
    "-z": (0, 0, -1),
}


@dataclass(frozen=True)
class Grasp:
    hand: str
    object: str
    object_pose: np.ndarray  # (7,)
    joint_names: tuple[str, ...]
    qpos: np.ndarray  # (n,) actual
    target: np.ndarray  # (n,) commanded
    source: str  # where it came from (file and frame)
    object_mesh: str | None = None  # the mesh file of a mesh object (``teleop.run --object-mesh``)
    passive: tuple[tuple[str, float], ...] = ()  # joints no servo drives: (name, value) as held
    grip: float = 0.0  # the grip's level as held (``teleop.sim.FingerServos``)


# ---------------------------------------------------------------------------------------------
# Loading.


def _file_hand(source: str | Path, hand, override: str | None) -> str:
    """The hand to evaluate with: ``override`` (from the command line) if given, else the one
    ``source`` names, which must be a shipped hand: a file cannot make the evaluation read a
    TOML, or the MJCF it names, from elsewhere on disk."""
    from teleop.hands import hand_names

    if override is not None:
        return override
    if not isinstance(hand, str) or hand not in hand_names():
        raise TeleopError(
            one_line(
                f"{source}: hand {str(hand)[:80]!r} is not a shipped hand "
                f"({', '.join(hand_names())}); name its TOML file with --hand"
            )
        )
    return hand


def _run_mesh(folder: Path, recorded, override: str | None) -> str | None:
    """The mesh file to score a run with: ``override`` or the one ``metrics.json`` recorded,
    which must still hold the content the run was made with."""
    if recorded is None and override is None:
        return None
    if not (
        isinstance(recorded, dict)
        and isinstance(recorded.get("path"), str)
        and isinstance(recorded.get("sha256"), str)
    ):
        if recorded is not None:
            raise TeleopError(
                f"{folder / 'metrics.json'}: object_mesh must hold a path and a sha256"
            )
        raise TeleopError(
            f"{folder}: --object-mesh: the run grasped a procedural object, not a mesh"
        )
    from teleop.recording import mesh_identity

    path = Path(override if override is not None else recorded["path"])
    if not path.is_file():
        hint = "" if override is not None else "; pass --object-mesh FILE"
        raise TeleopError(one_line(f"{folder}: the run's object mesh {path} is gone{hint}"))
    try:
        digest = mesh_identity(path)["sha256"]
    except OSError as e:
        raise TeleopError(one_line(f"{folder}: cannot read the object mesh {path} ({e})")) from None
    if digest != recorded["sha256"]:
        raise TeleopError(
            one_line(
                f"{folder}: {path} is not the mesh the run grasped (its "
                "SHA-256 differs from the one the run recorded)"
            )
        )
    return str(path)


def _check_grasp_arrays(source: str | Path, data: dict, frames: int | None = None) -> int:
    """Check the grasp arrays of a run's trajectory or a grasps file (``frames``: the expected
    count, if known); returns the count."""
    for key in ("object_pose", "robot_joint_names", "robot_qpos"):
        if key not in data:
            raise TeleopError(f"{source}: missing key {key!r}")
    names, qpos = data["robot_joint_names"], data["robot_qpos"]
    if names.ndim != 1 or names.dtype.kind != "U":
        raise TeleopError(f"{source}: robot_joint_names must be a 1-d array of strings")
    g = len(qpos) if frames is None else frames
    shapes = {"object_pose": (g, 7), "robot_qpos": (g, len(names)), "robot_target": (g, len(names))}
    for key, shape in shapes.items():
        value = data.get(key)
        if value is None:
            continue
        if value.shape != shape or value.dtype.kind != "f":
            raise TeleopError(
                f"{source}: {key} must be floats of shape {shape}, got {value.dtype} {value.shape}"
            )
    if not np.isfinite(data["robot_qpos"]).all():
        raise TeleopError(f"{source}: robot_qpos: non-finite values")
    grip = data.get("grip")
    if grip is not None and (
        grip.shape != (g,)
        or grip.dtype.kind != "f"
        or not (np.isfinite(grip) & (grip >= 0) & (grip <= 1)).all()
    ):
        raise TeleopError(f"{source}: grip must be floats from 0 to 1 of shape {(g,)}")
    if ("robot_passive_qpos" in data) != ("robot_passive_joint_names" in data):
        raise TeleopError(f"{source}: robot_passive_qpos and robot_passive_joint_names go together")
    if "robot_passive_qpos" in data:
        names, qpos = data["robot_passive_joint_names"], data["robot_passive_qpos"]
        if names.ndim != 1 or (len(names) and names.dtype.kind != "U"):
            raise TeleopError(f"{source}: robot_passive_joint_names must be a 1-d array of strings")
        if qpos.shape != (g, len(names)) or qpos.dtype.kind != "f" or not np.isfinite(qpos).all():
            raise TeleopError(
                f"{source}: robot_passive_qpos must be finite floats of shape {(g, len(names))}"
            )
    return g


def _passive(data: dict, i: int) -> tuple[tuple[str, float], ...]:
    """Grasp ``i``'s passive joints, (name, value), where the file has them."""
    if "robot_passive_qpos" not in data:
        return ()
    names = data["robot_passive_joint_names"]
    return tuple(
        (str(n), float(v)) for n, v in zip(names, data["robot_passive_qpos"][i], strict=True)
    )


def _grip(data: dict, i: int) -> float:
    """Grasp ``i``'s grip level, where the file has it (else 0: the servos' own)."""
    return float(data["grip"][i]) if "grip" in data else 0.0


def grasp_from_run(
    folder: str | Path,
    frame: int | None = None,
    hand: str | None = None,
    object_mesh: str | None = None,
) -> Grasp:
    """The grasp of a ``teleop.run`` folder (module docstring); ``hand`` replaces the run's,
    ``object_mesh`` is the file of a mesh object moved since the run."""
    folder = Path(folder)
    try:
        metrics = json.loads((folder / "metrics.json").read_text())
        traj = read_npz(folder / "trajectory.npz")
    except (OSError, ValueError, RecursionError, EstimatorError) as e:
        raise TeleopError(one_line(f"{folder}: not a teleop run folder ({e})")) from None
    if not isinstance(metrics, dict):
        raise TeleopError(f"{folder / 'metrics.json'}: not a JSON object")
    if not metrics.get("object"):
        raise TeleopError(f"{folder}: the run had no object to grasp")
    trajectory = folder / "trajectory.npz"
    if "contacts" not in traj or traj["contacts"].ndim != 1:
        raise TeleopError(f"{trajectory}: contacts must be a 1-d array of the frames")
    contacts = traj["contacts"]
    if len(contacts) == 0:
        raise TeleopError(f"{trajectory}: the run has no frames")
    _check_grasp_arrays(trajectory, traj, len(contacts))
    if frame is None:
        frame = int(len(contacts) - 1 - np.argmax(contacts[::-1]))
    if not 0 <= frame < len(contacts):
        raise TeleopError(f"{folder}: --frame {frame} outside 0..{len(contacts) - 1}")
    mesh = _run_mesh(folder, metrics.get("object_mesh"), object_mesh)
    return Grasp(
        _file_hand(folder / "metrics.json", metrics.get("hand"), hand),
        str(metrics["object"]),
        traj["object_pose"][frame],
        tuple(str(n) for n in traj["robot_joint_names"]),
        traj["robot_qpos"][frame],
        traj.get("robot_target", traj["robot_qpos"])[frame],
        f"{folder}#{frame}",
        mesh,
        _passive(traj, frame),
        _grip(traj, frame),
    )


def grasps_from_dataset(
    dataset_id: str, root: str | None = None, hand: str | None = None
) -> list[Grasp]:
    """One grasp per episode of a Minari dataset of ``teleop/GraspImitation-v0``: the step with
    the most fingers on the object (the latest of ties), its joints from the observation and its
    commanded targets from the action; ``hand`` replaces the dataset's."""
    import os

    import gymnasium

    from teleop.envs import GRASP_ID
    from teleop.imitation import dataset_env_kwargs, load_dataset

    if root is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(root)
    dataset = load_dataset(dataset_id)
    kwargs = dataset_env_kwargs(dataset, dataset_id, hand)
    env = gymnasium.make(GRASP_ID, **kwargs).unwrapped  # by id: not the spec's entry point
    names, n = tuple(env.joint_names), len(env.joint_names)
    hand = kwargs.get("hand", "adroit")
    out = []
    for episode in dataset.iterate_episodes():
        fingers = np.asarray(episode.infos["fingers_in_contact"])
        k = int(len(fingers) - 1 - np.argmax(fingers[::-1]))  # infos[k] follows actions[k - 1]
        obs = episode.observations[k]
        palm_p, palm_q = obs[2 * n : 2 * n + 3], obs[2 * n + 3 : 2 * n + 7]
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, palm_q.astype(np.float64))
        obj_p = palm_p + rot.reshape(3, 3) @ obs[2 * n + 7 : 2 * n + 10]
        pose = np.r_[obj_p, obs[2 * n + 10 : 2 * n + 14]].astype(np.float64)
        action = episode.actions[max(0, k - 1)]
        obj = np.asarray(episode.infos["object"])[k]
        obj = obj.decode() if isinstance(obj, bytes) else str(obj)  # HDF5 keeps bytes
        out.append(
            Grasp(
                hand,
                obj,
                pose,
                names,
                obs[:n].astype(np.float64),
                env.action_to_targets(action),
                f"{dataset_id}#{episode.id}@{k}",
            )
        )
    env.close()
    return out


def load_grasps(path: str | Path, hand: str | None = None) -> list[Grasp]:
    """The grasps of an .npz (module docstring); ``hand`` replaces the file's."""
    path = Path(path)
    try:
        data = read_npz(path)
    except EstimatorError as e:
        raise TeleopError(one_line(str(e))) from None
    for key in ("hand", "object"):
        if key not in data:
            raise TeleopError(f"{path}: missing key {key!r}")
    if data["hand"].shape != () or data["hand"].dtype.kind != "U":
        raise TeleopError(f"{path}: hand must be a 0-d string")
    if data["object"].ndim != 1 or data["object"].dtype.kind != "U":
        raise TeleopError(f"{path}: object must be a 1-d array of object names")
    g = _check_grasp_arrays(path, data, len(data["object"]))
    hand = _file_hand(path, str(data["hand"]), hand)
    names = tuple(str(n) for n in data["robot_joint_names"])
    target = data.get("robot_target", data["robot_qpos"])
    return [
        Grasp(
            hand,
            str(data["object"][i]),
            data["object_pose"][i],
            names,
            data["robot_qpos"][i],
            target[i],
            f"{path}#{i}",
            passive=_passive(data, i),
            grip=_grip(data, i),
        )
        for i in range(g)
    ]


# ---------------------------------------------------------------------------------------------
# Ferrari-Canny.


def contact_wrenches(
    points: np.ndarray,
    normals: np.ndarray,
    mu: np.ndarray,
    centre: np.ndarray,
    radius: float,
    torsion: np.ndarray | None = None,
    edges: int = CONE_EDGES,
    rotation: np.ndarray | None = None,
) -> np.ndarray:
    """Primitive wrenches (k, 6) of unit normal force at each contact: the friction cone's
    edges, forces and torques about ``centre`` divided by ``radius``; with ``torsion``
    (coefficients, m) each edge also twists by +-torsion about the normal. ``normals``
    point into the object. Everything is expressed in the object's frame (``rotation``,
    world from object), so that the cones' edges, and Q1, do not depend on its pose."""
    rot = np.eye(3) if rotation is None else np.asarray(rotation)
    points = (np.asarray(points) - centre) @ rot
    normals = np.asarray(normals) @ rot
    centre = np.zeros(3)
    out = []
    angles = 2 * np.pi * np.arange(edges) / edges
    for i, (p, n) in enumerate(zip(points, normals, strict=True)):
        n = n / np.linalg.norm(n)
        t1, t2 = perpendicular_basis(n)
        for a in angles:
            f = n + mu[i] * (np.cos(a) * t1 + np.sin(a) * t2)
            tau = np.cross(p - centre, f) / radius
            if torsion is not None and torsion[i] > 0:
                for s in (-1.0, 1.0):
                    out.append(np.r_[f, tau + s * torsion[i] * n / radius])
            else:
                out.append(np.r_[f, tau])
    return np.array(out).reshape(-1, 6)


def ferrari_canny(wrenches: np.ndarray) -> float:
    """Radius of the largest origin-centred ball inside the convex hull of ``wrenches`` (k, 6);
    0 when the origin is outside it or the hull is degenerate."""
    from scipy.spatial import ConvexHull, QhullError

    if len(wrenches) < 7:
        return 0.0
    try:
        hull = ConvexHull(wrenches)
    except (QhullError, ValueError):
        return 0.0  # flat: some direction has no wrench at all
    offsets = hull.equations[:, -1]  # normal . x + offset <= 0 inside, normals unit length
    return float(max(0.0, -offsets.max()))


# ---------------------------------------------------------------------------------------------
# Physics.


class _Setup:
    def __init__(self, grasp: Grasp):
        from estimator.objects import load_object
        from teleop.sim import RobotScene

        try:
            self.obj = load_object(grasp.object, grasp.object_mesh)
        except EstimatorError as e:
            raise TeleopError(str(e)) from None
        self.scene = RobotScene(grasp.hand, self.obj, np.asarray(grasp.object_pose), settle=0.0)
        self.scene.finger_servos.set(grasp.grip)
        names = self.scene.joint_names
        missing = [n for n in grasp.joint_names if n not in names]
        if missing or len(grasp.joint_names) != len(names):
            raise TeleopError(
                f"{grasp.source}: joints {missing or grasp.joint_names} do not "
                f"match hand {grasp.hand}'s actuated joints"
            )
        order = [grasp.joint_names.index(n) for n in names]
        self.qpos, self.target = grasp.qpos[order], grasp.target[order]
        self.passive = dict(grasp.passive)
        unknown = sorted(set(self.passive) - {n for _, n in self.scene.passive_joints})
        if unknown:
            raise TeleopError(
                f"{grasp.source}: passive joints {unknown[:4]} are not joints of hand "
                f"{grasp.hand} that no servo drives"
            )
        m = self.scene.model
        self.config = self.scene.robot.config
        self.mass = float(m.body_subtreemass[self.scene.object])
        verts = np.concatenate([mesh.vertices for mesh in self.obj.meshes])
        self.radius = float(np.linalg.norm(verts - verts.mean(axis=0), axis=1).max())

    def reset(self, pose: np.ndarray, gravity: bool) -> None:
        s, m, d = self.scene, self.scene.model, self.scene.data
        mujoco.mj_resetData(m, d)
        s.set_actuated(self.qpos, self.passive)
        a = s.object_qpos
        d.qpos[a : a + 7] = pose
        m.opt.gravity[:] = (0, 0, -9.81) if gravity else (0, 0, 0)
        s.set_targets(self.target)
        mujoco.mj_forward(m, d)

    def penetration(self) -> float:
        return max([0.0, *(-float(c.dist) for _, c, _, _ in self.scene.robot_object_contacts())])

    def robot_contacts(self):
        m = self.scene.model
        out = []
        for _, c, robot, sign in self.scene.robot_object_contacts():
            finger = self.scene.finger(int(m.geom_bodyid[robot]))
            out.append(
                (
                    np.array(c.pos),
                    sign * np.array(c.frame[:3]),
                    float(c.friction[0]),
                    min(float(c.friction[2]), MAX_TORSION) if c.dim >= 4 else 0.0,
                    finger or "palm",
                )
            )
        return out


def _run_for(scene, seconds: float, force: np.ndarray | None = None) -> str | None:
    """Simulate ``seconds`` (pushing the object with ``force``); why the simulation diverged
    (MuJoCo's instability warnings: it reset the data; or a state that is not finite), or None.
    An object that escapes a disturbance at speed has not diverged: it was let go."""
    from teleop.sim import clear_instability, instability

    m, d = scene.model, scene.data
    clear_instability(d)
    for _ in range(round(seconds / m.opt.timestep)):
        if force is not None:
            d.xfrc_applied[scene.object, :3] = force
        mujoco.mj_step(m, d)
    d.xfrc_applied[scene.object] = 0
    return instability(d)


def _moved(start: np.ndarray, end: np.ndarray) -> tuple[float, float]:
    shift = float(np.linalg.norm(end[:3] - start[:3]))
    turn = float(np.degrees(2 * np.arccos(min(1.0, abs(float(start[3:] @ end[3:]))))))
    return shift, turn


def _in_palm(scene, palm: int) -> np.ndarray:
    """The object's xyz + wxyz in the frame of the palm body ``palm``."""
    d = scene.data
    rotation = d.xmat[palm].reshape(3, 3)
    xyz = rotation.T @ (d.xpos[scene.object] - d.xpos[palm])
    inverse = np.empty(4)
    mujoco.mju_negQuat(inverse, d.xquat[palm])
    quat = np.empty(4)
    mujoco.mju_mulQuat(quat, inverse, d.xquat[scene.object])
    return np.r_[xyz, quat]


def _pushed(scene, palm: int, force: np.ndarray, duration: float) -> tuple[dict, str | None]:
    """One disturbance: ``force`` on the object for ``duration`` s from the state now; its
    outcome (held, the object's motion in the palm's frame and in the world, the palm's) and
    why the simulation diverged (None)."""
    before, world_before = _in_palm(scene, palm), scene.object_pose()
    palm_before = scene.data.xpos[palm].copy()
    why = _run_for(scene, duration, force)
    shift, turn = _moved(before, _in_palm(scene, palm))
    world_shift, _ = _moved(world_before, scene.object_pose())
    ok = bool(why is None and np.isfinite(shift) and shift < MAX_SHIFT and turn < MAX_TURN_DEG)
    return {
        "held": ok,
        "shift_m": round(shift, 4),
        "turn_deg": round(turn, 2),
        "world_shift_m": round(world_shift, 4),
        "palm_shift_m": round(float(np.linalg.norm(scene.data.xpos[palm] - palm_before)), 4),
    }, why


def _lift_targets(setup: _Setup) -> np.ndarray:
    """Actuated targets that raise the palm frame by ``LIFT`` with the fingers kept."""
    import mink

    from teleop.hands import PALM_SITE, PREFIX

    s = setup.scene
    robot_model = s.model
    cfg = mink.Configuration(robot_model, s.data.qpos.copy())
    task = mink.FrameTask(PREFIX + PALM_SITE, "site", position_cost=10.0, orientation_cost=2.0)
    start = cfg.get_transform_frame_to_world(PREFIX + PALM_SITE, "site")
    target = mink.SE3.from_rotation_and_translation(
        start.rotation(), start.translation() + [0, 0, LIFT]
    )
    task.set_target(target)
    posture = mink.PostureTask(robot_model, cost=0.05)
    posture.set_target(s.data.qpos.copy())
    for _ in range(60):
        v = mink.solve_ik(
            cfg,
            [task, posture],
            0.05,
            "daqp",
            damping=1e-2,
            limits=[mink.ConfigurationLimit(robot_model)],
        )
        cfg.integrate_inplace(v, 0.05)
    q = cfg.q[s.actuated_qpos]
    # the fingers keep squeezing as commanded
    keep = setup.target - setup.qpos
    return q + keep


def evaluate(grasp: Grasp, k: float = 10.0, duration: float = 2.0) -> dict:
    """The measures of the module docstring for one grasp."""
    from teleop.hands import PREFIX

    setup = _Setup(grasp)
    s = setup.scene
    pose0 = np.asarray(grasp.object_pose, dtype=np.float64)
    setup.reset(pose0, gravity=False)
    penetration = setup.penetration()
    diverged: dict[str, str] = {}  # test -> why its simulation diverged (the test fails)
    if (why := _run_for(s, SETTLE)) is not None:
        diverged["settle"] = why
    settled = s.data.qpos.copy(), s.data.qvel.copy(), s.object_pose()
    contacts = setup.robot_contacts()
    per_finger: dict[str, int] = {}
    for *_, finger in contacts:
        per_finger[finger] = per_finger.get(finger, 0) + 1
    com = s.data.xipos[s.object].copy()
    q1 = 0.0
    if contacts:
        w = contact_wrenches(
            np.array([c[0] for c in contacts]),
            np.array([c[1] for c in contacts]),
            np.array([c[2] for c in contacts]),
            com,
            setup.radius,
            np.array([c[3] for c in contacts]),
            rotation=s.data.xmat[s.object].reshape(3, 3),
        )
        q1 = ferrari_canny(w)

    def restore(gravity: bool) -> None:
        m, d = s.model, s.data
        d.qpos[:], d.qvel[:] = settled[0], settled[1]
        m.opt.gravity[:] = (0, 0, -9.81) if gravity else (0, 0, 0)
        s.set_targets(setup.target)
        d.xfrc_applied[:] = 0
        mujoco.mj_forward(m, d)

    # lift
    restore(gravity=True)
    lift_q = _lift_targets(setup)
    start_pose = s.object_pose()
    steps = 20
    for i in range(1, steps + 1):
        s.set_targets(setup.target + (lift_q - setup.target) * i / steps)
        if (why := _run_for(s, 1.0 / steps)) is not None:
            diverged.setdefault("lift", why)
    if (why := _run_for(s, 0.5)) is not None:
        diverged.setdefault("lift", why)
    rise = float(s.object_pose()[2] - start_pose[2])
    lift_ok = bool(rise >= 0.8 * LIFT and s.contacts().count > 0 and "lift" not in diverged)

    # disturbances: the object's motion in the palm's frame (the arm's servos give way too),
    # and the control: the same time with no force
    outcomes = {}
    force = k * setup.mass * 9.81
    palm = s.model.body(PREFIX + setup.config.palm).id
    for name, direction in (*DIRECTIONS.items(), ("at_rest", (0, 0, 0))):
        restore(gravity=False)
        outcomes[name], why = _pushed(s, palm, force * np.asarray(direction, float), duration)
        if why is not None:
            diverged[name] = why
    at_rest = outcomes.pop("at_rest")
    s.model.opt.gravity[:] = (0, 0, -9.81)
    if "settle" in diverged:  # every test started from a state MuJoCo reset: none counts
        lift_ok, q1, contacts, per_finger = False, 0.0, [], {}
        for o in (*outcomes.values(), at_rest):
            o["held"] = False
    return {
        "source": grasp.source,
        "hand": grasp.hand,
        "object": grasp.object,
        "object_mass_kg": round(setup.mass, 4),
        "penetration_m": round(penetration, 5),
        "contacts": len(contacts),
        "contacts_per_finger": per_finger,
        "q1": round(q1, 5),
        "lift": {"success": lift_ok, "rise_m": round(rise, 4)},
        "disturbance": {
            "k": k,
            "duration_s": duration,
            "force_n": round(force, 3),
            "success": all(o["held"] for o in outcomes.values()),
            "directions": outcomes,
            "at_rest": at_rest,
        },
        "diverged": diverged,
    }


def summarise(results: list[dict]) -> dict:
    if not results:
        raise TeleopError("no grasps to evaluate")

    def rate(key):
        return round(float(np.mean([r[key]["success"] for r in results])), 3)

    q1 = np.array([r["q1"] for r in results])
    per_object: dict[str, dict] = {}
    for r in results:
        o = per_object.setdefault(r["object"], {"grasps": 0, "lift": 0, "disturbance": 0})
        o["grasps"] += 1
        o["lift"] += int(r["lift"]["success"])
        o["disturbance"] += int(r["disturbance"]["success"])
    return {
        "grasps": len(results),
        "lift_success_rate": rate("lift"),
        "disturbance_success_rate": rate("disturbance"),
        "at_rest_rate": round(
            float(np.mean([r["disturbance"]["at_rest"]["held"] for r in results])), 3
        ),
        "q1": {
            "mean": round(float(q1.mean()), 5),
            "median": round(float(np.median(q1)), 5),
            "positive_fraction": round(float((q1 > 0).mean()), 3),
        },
        "penetration_m": {
            "mean": round(float(np.mean([r["penetration_m"] for r in results])), 5),
            "max": round(float(np.max([r["penetration_m"] for r in results])), 5),
        },
        "per_object": per_object,
        "diverged_grasps": sum(1 for r in results if r.get("diverged")),
    }


def plot(summary: dict, results: list[dict], folder: str | Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = sorted(summary["per_object"])
    fig, ax = plt.subplots(figsize=(max(4, 0.8 * len(names) + 2), 3.2))
    x = np.arange(len(names))
    for off, key in ((-0.2, "lift"), (0.2, "disturbance")):
        ax.bar(
            x + off,
            [summary["per_object"][n][key] / summary["per_object"][n]["grasps"] for n in names],
            0.4,
            label=key,
        )
    ax.set_xticks(x, names, rotation=30, ha="right")
    ax.set_ylim(0, 1)
    ax.set_ylabel("success rate")
    ax.legend()
    fig.tight_layout()
    bars = folder / "success_per_object.png"
    fig.savefig(bars, dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.hist([r["q1"] for r in results], bins=20)
    ax.set_xlabel("Ferrari-Canny Q1")
    ax.set_ylabel("grasps")
    fig.tight_layout()
    hist = folder / "q1_histogram.png"
    fig.savefig(hist, dpi=120)
    plt.close(fig)
    return [str(bars), str(hist)]


def main(argv: list[str] | None = None) -> int:
    from estimator.cli import ArgumentParser
    from estimator.io import write_json

    p = ArgumentParser(prog="python -m teleop.grasp_eval", description=__doc__.split("\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", action="append", help="a teleop run folder (repeat for several)")
    src.add_argument("--grasps", help="an .npz of grasps (module docstring)")
    src.add_argument("--dataset", help="a Minari dataset of teleop/GraspImitation-v0 episodes")
    p.add_argument("--root", default=None, help="with --dataset: the Minari datasets folder")
    p.add_argument("--frame", type=int, default=None, help="with --run: this frame's grasp")
    p.add_argument(
        "--object-mesh",
        default=None,
        help="with --run: the mesh file of a run made with --object-mesh, when it "
        "moved since (its content must be the same)",
    )
    p.add_argument(
        "--hand",
        default=None,
        help="evaluate with this hand (a name or a TOML file) instead of the one the "
        "run or grasps file names (which must be a shipped hand)",
    )
    p.add_argument("--k", type=float, default=10.0, help="disturbance force in m g (anchor 10)")
    p.add_argument("--duration", type=float, default=2.0, help="seconds per direction")
    p.add_argument("--json", default=None, help="write the results here")
    p.add_argument("--plots", default=None, help="folder for the plots")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    if args.run:
        grasps = [grasp_from_run(r, args.frame, args.hand, args.object_mesh) for r in args.run]
    elif args.dataset:
        grasps = grasps_from_dataset(args.dataset, args.root, args.hand)
    else:
        grasps = load_grasps(args.grasps, args.hand)
    results = [
        evaluate(g, args.k, args.duration) for g in tqdm(grasps, desc="grasps", disable=args.quiet)
    ]
    out = {"summary": summarise(results), "grasps": results}
    if args.plots:
        out["plots"] = plot(out["summary"], results, args.plots)
    if args.json:
        write_json(args.json, out)
    print(json.dumps(out["summary"]))
    return 0


if __name__ == "__main__":
    from teleop.cli import run

    sys.exit(run(main))
