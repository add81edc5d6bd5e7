"""Grasp-and-lift with a robot hand on the table scene, for imitation learning.

    env = gymnasium.make("teleop:teleop/GraspImitation-v0", hand="adroit", split="train")

(the ``teleop:`` prefix has gymnasium import ``teleop``, which registers the ids; after
``import teleop`` the id alone does; ``teleop.envs`` lists the ids). See ``GraspImitationEnv``;
``make_grasp_env`` is the registered entry point.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from estimator.errors import EstimatorError
from estimator.geometry import quat_from_matrix
from estimator.objects import SPLITS, ObjectLibrary, open_library
from estimator.skeleton import TIPS
from teleop import TeleopError, is_finite_number
from teleop.envs import EPISODE_SECONDS
from teleop.hands import PREFIX, build_scene_spec, load_hand
from teleop.render import look_at_camera
from teleop.sim import MAX_OBJECT_SPEED, RobotScene

# Reward terms (dense): summed each step.
APPROACH = 0.1  # per m of palm-frame origin -> object centre distance, subtracted
CONTACT = 0.1  # per finger touching the object, for at most CONTACT_CAP fingers
CONTACT_CAP = 3  # fingers
LIFT = 2.0  # per m of object rise above its start (clipped to [0, LIFT_CAP]), >= 2 fingers on
LIFT_CAP = 0.2  # m
HOLD = 1.0  # per step while held (>= MIN_HOLD_FINGERS fingers on, risen >= HOLD_HEIGHT)
MIN_HOLD_FINGERS = 2
HOLD_HEIGHT = 0.10  # m
SUCCESS_SECONDS = 0.5  # s held, consecutively
FALL_HEIGHT = -0.05  # m: an object centre below it has fallen off the table
TOUCH_DISTANCE = 1e-3  # m: contacts closer than this count as touching
# Throws: an object faster than THROW_SPEED in a stable simulation was thrown by the hand when no
# faster than THROW_RATIO times the hand's fastest point during the step (what a collision with
# a heavier body can give it at most); faster still, the contact solver ejected it: a divergence.
THROW_SPEED = MAX_OBJECT_SPEED  # m/s
THROW_RATIO = 2.0
THROW_PENALTY = 10.0  # subtracted from the reward of the step that throws (either reward)

# Reset.
OBJECT_XY_RANGE = 0.03  # m, uniform about the table's centre
OBJECT_CLEARANCE = 0.001  # m, from the object's lowest vertex to the table top
OBJECT_TILT = 0.03  # rad, about a random horizontal axis: an object balanced on a point topples
ARM_SLIDE_OFFSET = 0.05  # m, uniform about the reference, for the arm / base slides
ARM_HINGE_OFFSET = 0.15  # rad, for the arm / base / wrist hinges
POSE_TRIES = 20  # hand poses drawn until one touches nothing
SETTLE_SECONDS = 0.1  # s of physics after placing, holding the hand still, at least ...
SETTLE_MAX_SECONDS = 1.5  # ... and at most, until the object is at rest (toppled, if it does)
REST_SPEED = (0.01, 0.1)  # m/s, rad/s: at rest below both
# Compiled scenes (one per object) kept per env: with rendering (about 8 MB each, and a
# renderer), and without (about 0.8 MB each: no textures or visual meshes; every procedural
# object fits, 230 MB for the 288 of the train split once each has been drawn).
SCENE_CACHE_SIZE = 8
LEAN_SCENE_CACHE_SIZE = 512

# Physics: coarser than teleop.run's 2 ms (its scene, scenes/table.xml), for learning speed. Each
# env step is the fewest equal physics steps of at most max_timestep (at 30 Hz: 6 of 5.56 ms).
MAX_TIMESTEP = 0.006  # s
INTEGRATOR = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # implicit in the servos' stiff damping
TABLE_CONDIM = 3  # contacts with the table: sliding friction only (the objects' 4 adds torsion)

RENDER_SIZE = (240, 320)  # height, width
# The render camera: a free camera at this azimuth and elevation (degrees, MuJoCo's convention:
# from the +x side, a little in front, looking down 30 degrees), aimed and distanced so that the
# workspace fills the frame but CAMERA_MARGIN of each side: the hand (palm and fingers, each
# colliding geom grown by HAND_REACH for the reset offsets) at its reference pose and moved, as
# it is, to put its palm GRASP_PALM_HEIGHTS above the table's centre (reaching the object,
# lifting it), and the box +-WORKSPACE_XY x [0, WORKSPACE_Z] the object starts and rises in.
CAMERA_AZIMUTH = -160.0
CAMERA_ELEVATION = -30.0
CAMERA_MARGIN = 0.08  # of the half-width / half-height
HAND_REACH = 0.05  # m
WORKSPACE_XY = 0.1  # m
WORKSPACE_Z = 0.25  # m
GRASP_PALM_HEIGHTS = (0.05, 0.25)  # m
REWARDS = ("dense", "sparse")
# MjData fields that make up the simulation state (qacc_warmstart: the solver's warm start, so
# that a restored environment continues bit for bit).
STATE_FIELDS = (
    "qpos",
    "qvel",
    "act",
    "ctrl",
    "qacc_warmstart",
    "qfrc_applied",
    "xfrc_applied",
    "mocap_pos",
    "mocap_quat",
)
STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION  # what a step is replayed from


@lru_cache(maxsize=4)
def _library(objects: str) -> ObjectLibrary:
    try:
        return open_library(objects)
    except EstimatorError as e:
        raise TeleopError(f"objects={objects!r}: {e}") from None


def _without_visuals(spec: mujoco.MjSpec) -> mujoco.MjSpec:
    """``spec`` without what only rendering uses, for an env that does not render: the geoms
    that collide with nothing (a hand's visual meshes), their meshes and the textures, where the
    bodies' masses and inertias stay the same; else ``spec`` itself. For Adroit that is 23
    meshes and 3 MB of textures: compiling an object's scene takes a third as long, and a
    compiled scene a tenth of the memory."""
    stripped = spec.copy()
    for geom in list(stripped.geoms):
        if geom.contype == 0 and geom.conaffinity == 0:
            stripped.delete(geom)
    used = {g.meshname for g in stripped.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH}
    for mesh in list(stripped.meshes):
        if mesh.name not in used:
            stripped.delete(mesh)
    for material in stripped.materials:  # textures: images decoded at every compile
        material.textures = [""] * len(material.textures)
    for texture in list(stripped.textures):
        stripped.delete(texture)
    try:
        full, lean = spec.copy().compile(), stripped.copy().compile()
    except ValueError:
        return spec
    same = (
        full.nbody == lean.nbody
        and full.nv == lean.nv
        and all(
            np.array_equal(getattr(full, f), getattr(lean, f))
            for f in ("body_mass", "body_inertia", "body_ipos", "body_iquat")
        )
    )
    return stripped if same else spec


def _fastest_point(m: mujoco.MjModel, d: mujoco.MjData, geoms: np.ndarray) -> float:
    """m/s: a bound on the speed of any point of ``geoms`` (each its centre's speed plus its
    angular speed times its bounding radius), from ``d.cvel`` (spatial velocities about each
    tree's centre of mass, ``subtree_com`` of its root body)."""
    body = m.geom_bodyid[geoms]
    angular, linear = d.cvel[body, :3], d.cvel[body, 3:]
    arm = d.geom_xpos[geoms] - d.subtree_com[m.body_rootid[body]]
    centre = linear + np.cross(angular, arm)
    bound = np.linalg.norm(centre, axis=1) + np.linalg.norm(angular, axis=1) * m.geom_rbound[geoms]
    return float(bound.max(initial=0.0))


def _workspace_camera(e: _Scene) -> mujoco.MjvCamera:
    """A free camera at ``CAMERA_AZIMUTH`` / ``CAMERA_ELEVATION`` that frames the hand at its
    reference pose and moved to grasp (each colliding geom of the palm and fingers as a sphere,
    its bounding radius plus ``HAND_REACH``) and the object's workspace box, ``CAMERA_MARGIN``
    inside each side of the image (module constants)."""
    m = e.scene.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)  # the reference pose, qpos0
    geoms = np.flatnonzero(e.hand_geom)
    hand = d.geom_xpos[geoms]
    palm = d.site_xpos[e.scene.robot.palm_site]
    corners = np.array(
        [
            [x, y, z]
            for x in (-WORKSPACE_XY, WORKSPACE_XY)
            for y in (-WORKSPACE_XY, WORKSPACE_XY)
            for z in (0.0, WORKSPACE_Z)
        ]
    )
    grasping = [hand - palm + [0.0, 0.0, z] for z in GRASP_PALM_HEIGHTS]
    centres = np.vstack([hand, *grasping, corners])
    radii = np.r_[
        np.tile(m.geom_rbound[geoms] + HAND_REACH, 1 + len(grasping)), np.zeros(len(corners))
    ]
    az, el = np.radians(CAMERA_AZIMUTH), np.radians(CAMERA_ELEVATION)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    up = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
    right = np.cross(forward, up)
    half_v = np.tan(np.radians(m.vis.global_.fovy) / 2) * (1 - CAMERA_MARGIN)
    half_u = half_v * RENDER_SIZE[1] / RENDER_SIZE[0]

    def fit(lookat):  # the distance at which every sphere is in frame, and the coordinates
        rel = centres - lookat
        x, y, z = rel @ right, rel @ up, rel @ forward
        distance = float(
            max(((np.abs(x) + radii) / half_u - z).max(), ((np.abs(y) + radii) / half_v - z).max())
        )
        return distance, x, y, z + distance

    lookat = (centres.min(axis=0) + centres.max(axis=0)) / 2
    for _ in range(4):  # centre the image on the spheres' extent
        distance, x, y, depth = fit(lookat)
        u = np.r_[(x - radii) / depth, (x + radii) / depth]
        v = np.r_[(y - radii) / depth, (y + radii) / depth]
        lookat = lookat + distance * (
            (u.min() + u.max()) / 2 * right + (v.min() + v.max()) / 2 * up
        )
    return look_at_camera(lookat, fit(lookat)[0], CAMERA_AZIMUTH, CAMERA_ELEVATION)


@dataclass
class _Scene:
    """A compiled scene for one object and the indices the env reads it by."""

    name: str
    scene: RobotScene
    vertices: np.ndarray  # (V, 3) the object's, in its frame
    act_qpos: np.ndarray  # (n,) qpos address per actuated joint
    act_dof: np.ndarray  # (n,) dof address per actuated joint
    tip_sites: np.ndarray  # (k,) fingertip sites
    finger_of_geom: np.ndarray  # (ngeom,) finger index of a geom, -1 if on no finger
    robot_geom: np.ndarray  # (ngeom,) bool
    object_geom: np.ndarray  # (ngeom,) bool
    object_qpos: int
    object_dof: int
    hand_geom: np.ndarray  # (ngeom,) bool: colliding geoms of the palm body and the fingers
    state: np.ndarray  # mj_getState buffer: the state before a step, to replay it
    renderer: mujoco.Renderer | None = None

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None


def _option_vector(options: dict | None, key: str, n: int, what: str) -> np.ndarray | None:
    """``options[key]`` as ``n`` finite floats (``what`` they are, for the error); None when
    it is not given."""
    value = (options or {}).get(key)
    if value is None:
        return None
    try:
        vector = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        vector = None
    if vector is None or vector.shape != (n,) or not np.all(np.isfinite(vector)):
        raise TeleopError(f"options[{key!r}] must be {n} finite numbers, {what}")
    return vector


class GraspImitationEnv(gymnasium.Env):
    """Grasp an object on the table with a robot hand and lift it 10 cm.

    The scene is ``teleop.sim.RobotScene``: ``scenes/table.xml`` (table top z = 0 about the
    origin), the hand (``teleop.hands``) and the object as a free body. Registered as
    ``teleop/GraspImitation-v0`` (any hand, ``hand=``) and once per shipped hand with ``hand``
    fixed (``teleop/GraspImitationAdroit-v0``, ``...Human-v0``, ``...Quad16-v0``), each made
    ``gymnasium.make("teleop:ID")`` from a fresh interpreter or ``gymnasium.make("ID")`` after
    ``import teleop``. An episode lasts ``episode_seconds`` of simulated time (5 s): the
    registered entry point wraps the env in gymnasium's ``TimeLimit`` of ``max_episode_steps``
    = ``round(episode_seconds * control_hz)`` steps (150 at 30 Hz, 300 at 60 Hz), which
    ``env.spec.max_episode_steps`` reports; ``gymnasium.make``'s ``max_episode_steps`` can only
    shorten it. ``dt`` = ``1 / control_hz`` s per step.

    Parameters
    ----------
    ================== ============================================================================
    hand               ``"adroit"`` (default), ``"shadow"``, ``"quad16"``, ``"human"`` or a hand
                       TOML's path
    objects            ``"procedural"`` (``estimator.objects``, default) or a folder of meshes
    split              ``"train"`` (default), ``"test"`` or ``"all"``: objects episodes draw from
    reward             ``"dense"`` (default): the terms below; ``"sparse"``: 1 while held 0.5 s
    render_mode        ``None`` or ``"rgb_array"``: (240, 320, 3) uint8 from ``camera`` (below)
    control_hz         env steps per simulated second (30): each holds the targets for
                       the fewest equal physics steps of at most ``max_timestep``
    max_timestep       s (``MAX_TIMESTEP`` = 0.006): at 30 Hz, 6 physics steps of 5.56 ms
    episode_seconds    s of simulated time per episode (``EPISODE_SECONDS`` = 5), in (0, 3600]
    ================== ============================================================================

    Physics
    -------
    The env trades some of ``teleop.run``'s fidelity (2 ms steps, Euler) for speed: physics steps
    of up to 6 ms, MuJoCo's ``implicitfast`` integrator (implicit in the position servos'
    damping, stable at that step), no joint friction loss (Adroit's 0.001 N m, under 0.2 mrad
    of its 5 N m/rad finger servos, costs a solver row per joint) and contacts with the table
    on the table's terms: sliding friction only (``TABLE_CONDIM``) and MuJoCo's default contact
    softness (solref 0.02 s; the objects ask for 0.004 s, which MuJoCo raises to two physics
    steps, 11 ms, anyway). Robot-object contacts keep the objects' torsional friction. The
    finger servos are the hand's own (``[sim]``): the env has no grip, so a hand whose ``[grip]``
    stiffens them while it presses (quad16) keeps its closing stiffness throughout; an action
    is the servo targets.
    Replayed open-loop, 85 of the 96 truth-driven demonstrations of RESULTS.md ("Grasp
    imitation") succeed at this setting; ``teleop.run``'s own runs of them lift 88.

    Reset
    -----
    An object of the split (uniform; ``options={"object": name}`` picks one, and
    ``"object_pose"``: world xyz + wxyz puts it there instead, e.g. a recording's) upright (its own
    frame, tilted ``OBJECT_TILT`` = 0.03 rad about a random horizontal axis, so that one balanced
    on a point topples) with a uniform yaw, its lowest vertex 1 mm above the table, its centre
    uniform within +-3 cm of the origin in x and y. The hand's arm or floating-base joints and
    its wrist's (the actuated joints on the palm body and above it) are offset uniformly from the
    reference pose (``model.qpos0``; Adroit's palm at about (0, -0.27, 0.20) m, facing down,
    fingers along +y) by up to ``ARM_SLIDE_OFFSET`` = 0.05 m / ``ARM_HINGE_OFFSET`` = 0.15 rad
    within the joint ranges, redrawn until the hand touches neither table nor object; the
    fingers are at the reference. ``options["robot_qpos"]`` (n,) puts the actuated joints there
    instead (a teleoperated run's start, ``teleop.imitation.collect``); a pose that touches the
    table or the object is refused.
    The scene then settles, the hand held, for ``SETTLE_SECONDS`` = 0.1 s and on until the
    object is at rest (under 1 cm/s and 0.1 rad/s; an object that topples has fallen) or 1.5 s
    have passed (round ones may still roll): its height then is its start. Randomness is
    ``self.np_random`` (``reset(seed=...)``).

    Spaces
    ------
    n: actuated joints (``RobotScene.joint_names``; Adroit 30, Shadow 26, quad16 22, human 28);
    k: fingertips mapped (``estimator.skeleton.TIPS`` in ``[keypoints]``; Adroit 5, Shadow 5,
    quad16 4, human 5).

    ============================ ====== ==========================================================
    action                       n      in [-1, 1], linear onto each joint's ``jnt_range``
                                        (rad or m): -1 the lower end, +1 the upper; position
                                        targets of the servos
    observation (float32)        2n+20+k concatenated, in this order:
    - joint positions            n      rad or m, actuated joints
    - joint velocities           n      rad/s or m/s
    - palm position              3      m, world, origin of the palm frame ``retarget_palm``
    - palm orientation           4      quaternion wxyz, world
    - object position            3      m, object centre minus palm, in the palm frame
    - object orientation         4      quaternion wxyz, world
    - object linear velocity     3      m/s, of the object's frame origin, palm frame axes
    - object angular velocity    3      rad/s, in the palm frame (axes)
    - fingertip distances        k      m, each tip site to the object centre, in TIPS order
    ============================ ====== ==========================================================

    Reward (dense), per step; module constants
    ------------------------------------------
    =========== ================================================================================
    APPROACH    -0.1 per m of palm -> object centre distance
    CONTACT     +0.1 per finger touching the object (a contact closer than 1 mm with a tip's
                body chain below the palm), at most ``CONTACT_CAP`` = 3 fingers
    LIFT        +2.0 per m of the object's rise above its start (after settling), clipped to
                [0, 0.2] m, while >= 2 fingers touch it
    HOLD        +1.0 while held: >= 2 fingers touch it and it has risen >= ``HOLD_HEIGHT`` = 0.10 m
    =========== ================================================================================

    The sparse reward is 1 on each step at which the object has been held for
    ``SUCCESS_SECONDS`` = 0.5 s of consecutive steps (15 at 30 Hz), else 0. Success is reaching
    that once: ``info["success"]`` (and ``info["is_success"]``, the key stable-baselines3's
    callbacks read) turns True at that step and stays True to the episode's end, the object
    let go or not. As in Adroit relocate an episode does not end on success (the time limit
    truncates it).

    Endings
    -------
    ============ ============ =================================================================
    fell         terminated   the object's centre below ``FALL_HEIGHT`` = -0.05 m: off the
                              table (``info["fell"]``)
    thrown       terminated   the hand threw the object: faster than ``THROW_SPEED`` = 5 m/s,
                              and no faster than ``THROW_RATIO`` = 2 times the fastest point of
                              the robot's colliding geoms during the step (a heavier body that
                              hits it gives it at most twice its own speed). The step's reward,
                              dense or sparse, is ``THROW_PENALTY`` = 10 lower
                              (``info["thrown"]``); the observation is the state reached. Full-
                              range random actions move Adroit's palm at 5-12 m/s at most in
                              an episode and points of its hand at 10-23 m/s: a learner that
                              flails throws objects, and learns that it costs.
    diverged     truncated    a failure of the simulator, not a state of the task, so neither
                              terminal nor data to learn from (``info["diverged"]``; why in
                              ``scene.divergence``); the scene is back in its last good state:
                              MuJoCo's instability warnings, a state that is not finite or a
                              joint over 1000 rad/s (``RobotScene.step``), or an object faster
                              than 5 m/s and than ``THROW_RATIO`` times the robot's fastest
                              point (the contact solver ejected it: an object pushed into the
                              table in one physics step)
    time limit   truncated    ``max_episode_steps`` steps (gymnasium's ``TimeLimit``)
    ============ ============ =================================================================

    Under uniform random actions (seeds 0-29) 6 of 30 Adroit episodes end thrown and none
    diverged; quad16's: 9 thrown, none diverged; the human hand's: 8 thrown and 5 diverged, its
    floating base's servos (no force limit) pushing objects into the table.

    Info
    ----
    ==================== ======================================================================
    success              bool, the object has been held for 0.5 s (consecutively) at some step
                         of this episode: kept once reached
    is_success           bool, the same (stable-baselines3's key)
    object               str, the object's name
    lift_m               float, m, object centre height above its start
    diverged             bool, this step's simulation diverged (the episode is truncated)
    fell                 bool, the object fell off the table (the episode is terminated)
    thrown               bool, the hand threw the object (terminated, ``THROW_PENALTY``)
    fingers_in_contact   int
    held_steps           int, consecutive steps held
    distance_m           float, palm -> object centre
    ==================== ======================================================================

    Rendering
    ---------
    ``render()`` (``render_mode="rgb_array"``) views the scene from ``camera``, a free camera
    the same for every object of the env: from the +x side, a little in front (azimuth
    ``CAMERA_AZIMUTH`` = -160 degrees), looking down ``CAMERA_ELEVATION`` = 30 degrees, aimed
    and distanced to frame the workspace: the hand (its palm and fingers, each geom grown by
    ``HAND_REACH`` = 5 cm) at its reference pose and moved to put its palm 5 cm and 25 cm above
    the table's centre, and the box of +-10 cm x [0, 25 cm] that the object starts and rises in,
    8 % inside each side of the image. The arm behind the palm (Adroit's forearm) may leave it.

    Copies: ``pickle`` / ``copy.deepcopy`` rebuild the MuJoCo scene from the constructor's
    arguments and restore the simulation state and ``np_random``: the copy continues identically.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        hand: str = "adroit",
        objects: str = "procedural",
        split: str = "train",
        reward: str = "dense",
        render_mode: str | None = None,
        control_hz: float = 30,
        max_timestep: float = MAX_TIMESTEP,
        episode_seconds: float = EPISODE_SECONDS,
    ):
        self._kwargs = {
            "hand": hand,
            "objects": objects,
            "split": split,
            "reward": reward,
            "render_mode": render_mode,
            "control_hz": control_hz,
            "max_timestep": max_timestep,
            "episode_seconds": episode_seconds,
        }
        if reward not in REWARDS:
            raise TeleopError(f"reward={reward!r}: use one of {', '.join(REWARDS)}")
        if split not in SPLITS:
            raise TeleopError(f"split={split!r}: use one of {', '.join(SPLITS)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise TeleopError(f"render_mode={render_mode!r}: use None or 'rgb_array'")
        if not is_finite_number(control_hz) or not 1 <= control_hz <= 500:
            raise TeleopError(f"control_hz={control_hz!r}: use a number in [1, 500]")
        if not is_finite_number(max_timestep) or not 1e-4 <= max_timestep <= 0.01:
            raise TeleopError(f"max_timestep={max_timestep!r}: use seconds in [0.0001, 0.01]")
        if not is_finite_number(episode_seconds) or not 0 < episode_seconds <= 3600:
            raise TeleopError(f"episode_seconds={episode_seconds!r}: use seconds in (0, 3600]")
        self._config = load_hand(hand)  # TeleopError for an unknown hand
        self._spec = build_scene_spec(self._config)  # parsed once, copied per object
        self._cache_size = SCENE_CACHE_SIZE
        if render_mode is None:
            self._spec = _without_visuals(self._spec)
            self._cache_size = LEAN_SCENE_CACHE_SIZE
        self._substeps = math.ceil(1.0 / (control_hz * max_timestep) - 1e-9)
        self.timestep = 1.0 / (control_hz * self._substeps)
        self._library = _library(str(objects))
        self._names = self._library.names(split)
        if not self._names:
            raise TeleopError(f"objects={objects!r} has no {split} objects")
        self.hand, self.split, self.reward_mode = hand, split, reward
        self.render_mode = render_mode
        self.control_hz = float(control_hz)
        self.metadata = {**self.metadata, "render_fps": self.control_hz}
        self._success_steps = max(1, math.ceil(SUCCESS_SECONDS * self.control_hz - 1e-9))
        self.episode_seconds = float(episode_seconds)
        self.max_episode_steps = max(1, round(self.episode_seconds * self.control_hz))
        self._scenes: OrderedDict[str, _Scene] = OrderedDict()
        self._cur = self._use(self._names[0])
        m = self._cur.scene.model
        self.joint_names = self._cur.scene.joint_names
        joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joint_names]
        self._low = m.jnt_range[joints, 0].copy()
        self._high = m.jnt_range[joints, 1].copy()
        unlimited = ~m.jnt_limited[joints].astype(bool) | (self._high <= self._low)
        if unlimited.any():
            bad = [n for n, u in zip(self.joint_names, unlimited, strict=True) if u]
            raise TeleopError(
                f"{self._config.source}: actuated joints {bad} have no range; "
                "actions map onto joint ranges"
            )
        self._reference = m.qpos0[self._cur.act_qpos].copy()
        self._arm, self._arm_low, self._arm_high = self._arm_offsets(m)
        n, k = len(self.joint_names), len(self._cur.tip_sites)
        self.tips = tuple(t for t in TIPS if t in self._config.keypoints)
        self.action_space = spaces.Box(-1.0, 1.0, (n,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (2 * n + 20 + k,), np.float32)
        self._targets = self._reference.copy()
        self._start_z = 0.0
        self._held_steps = 0
        self._succeeded = False
        self._camera = None  # the render camera, made on the first render
        self._place(self._names[0], np.random.default_rng(0))  # a valid state before reset

    # --- scenes --------------------------------------------------------------------------

    def _use(self, name: str) -> _Scene:
        """The compiled scene of object ``name`` (least recently used ones are dropped)."""
        if name in self._scenes:
            self._scenes.move_to_end(name)
            return self._scenes[name]
        obj = self._library.get(name)
        scene = RobotScene(self._config, obj, None, settle=0.0, spec=self._spec.copy())
        scene.max_object_speed = math.inf  # step tells a throw from a divergence itself
        m = scene.model
        m.opt.timestep, m.opt.integrator = self.timestep, INTEGRATOR
        robot_body = np.array([m.body(b).name.startswith(PREFIX) for b in range(m.nbody)])
        m.dof_frictionloss[robot_body[m.dof_bodyid]] = 0.0
        table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
        if table < 0:
            raise TeleopError("the scene has no geom 'table' (scenes/table.xml)")
        m.geom_priority[table] = int(m.geom_priority.max()) + 1  # its condim and friction win
        m.geom_condim[table] = TABLE_CONDIM
        vertices = np.concatenate([mesh.vertices for mesh in obj.meshes])
        above = self._palm_and_ancestors(m)
        palm = m.body(PREFIX + self._config.palm).id
        in_hand = np.array(
            [robot_body[b] and (b == palm or b not in above) for b in range(m.nbody)]
        )
        finger_of_body = np.full(m.nbody, -1)
        tip_sites = []
        for i, t in enumerate(t for t in TIPS if t in scene.robot.keypoint_sites):
            site = scene.robot.keypoint_sites[t]
            tip_sites.append(site)
            b = int(m.site_bodyid[site])
            while b > 0 and b not in above:
                finger_of_body[b] = i
                b = int(m.body_parentid[b])
        joints = [int(m.actuator_trnid[a, 0]) for a, _, _ in scene.actuated]
        entry = _Scene(
            name=name,
            scene=scene,
            vertices=vertices,
            act_qpos=scene.actuated_qpos,
            act_dof=np.array([m.jnt_dofadr[j] for j in joints], dtype=int),
            tip_sites=np.array(tip_sites, dtype=int),
            finger_of_geom=finger_of_body[m.geom_bodyid],
            robot_geom=robot_body[m.geom_bodyid],
            object_geom=m.geom_bodyid == scene.object,
            object_qpos=int(m.jnt_qposadr[m.body_jntadr[scene.object]]),
            object_dof=int(m.jnt_dofadr[m.body_jntadr[scene.object]]),
            hand_geom=in_hand[m.geom_bodyid] & ((m.geom_contype | m.geom_conaffinity) > 0),
            state=np.empty(mujoco.mj_stateSize(m, STATE_SPEC)),
        )
        self._scenes[name] = entry
        while len(self._scenes) > self._cache_size:
            _, old = self._scenes.popitem(last=False)
            old.close()
        return entry

    def _palm_and_ancestors(self, m: mujoco.MjModel) -> set[int]:
        """The palm body and the bodies above it (the arm or floating base), not the world."""
        above, b = set(), m.body(PREFIX + self._config.palm).id
        while b > 0:
            above.add(b)
            b = int(m.body_parentid[b])
        return above

    def _arm_offsets(self, m: mujoco.MjModel):
        """Actuated joints on the palm body or above it, and their reset offsets' bounds."""
        above = self._palm_and_ancestors(m)
        arm, low, high = [], [], []
        for i, name in enumerate(self.joint_names):
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if int(m.jnt_bodyid[j]) not in above:
                continue
            slide = m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE
            reach = ARM_SLIDE_OFFSET if slide else ARM_HINGE_OFFSET
            q0 = self._reference[i]
            arm.append(i)
            low.append(max(self._low[i], q0 - reach))
            high.append(min(self._high[i], q0 + reach))
        return np.array(arm, dtype=int), np.array(low), np.array(high)

    # --- gymnasium API -------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        name = (options or {}).get("object")
        if name is None:
            name = self._names[int(rng.integers(len(self._names)))]
        elif name not in self._library.names("all"):
            raise TeleopError(
                f"options['object'] = {name!r}: no such object in {self._kwargs['objects']!r}"
            )
        what = "world xyz + wxyz quaternion (non-zero)"
        pose = _option_vector(options, "object_pose", 7, what)
        if pose is not None:
            if np.linalg.norm(pose[3:]) < 1e-6:
                raise TeleopError(f"options['object_pose'] must be 7 finite numbers, {what}")
            pose = np.r_[pose[:3], pose[3:] / np.linalg.norm(pose[3:])]
        start = _option_vector(
            options,
            "robot_qpos",
            len(self._reference),
            "the actuated joints' positions in joint_names order",
        )
        self._place(str(name), rng, pose, start)
        return self._observation(), self._info(0, 0.0, False)

    def _place(
        self,
        name: str,
        rng: np.random.Generator,
        object_pose: np.ndarray | None = None,
        robot_qpos: np.ndarray | None = None,
    ) -> None:
        self._cur = e = self._use(name)
        scene = e.scene
        m, d = scene.model, scene.data
        yaw = rng.uniform(-np.pi, np.pi)
        tilt_axis = rng.uniform(-np.pi, np.pi)
        xy = rng.uniform(-OBJECT_XY_RANGE, OBJECT_XY_RANGE, 2)
        quat = np.empty(4)
        tilt = np.r_[
            np.cos(OBJECT_TILT / 2),
            np.sin(OBJECT_TILT / 2) * np.array([np.cos(tilt_axis), np.sin(tilt_axis), 0]),
        ]
        mujoco.mju_mulQuat(quat, tilt, np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]))
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, quat)
        lowest = float((e.vertices @ rot.reshape(3, 3)[2]).min())
        pose = np.r_[xy, OBJECT_CLEARANCE - lowest, quat] if object_pose is None else object_pose
        targets = self._reference.copy()
        for _ in range(POSE_TRIES):
            mujoco.mj_resetData(m, d)
            d.qpos[e.object_qpos : e.object_qpos + 7] = pose
            if robot_qpos is None:
                targets[self._arm] = rng.uniform(self._arm_low, self._arm_high)
            else:
                targets = robot_qpos.copy()
            d.qpos[e.act_qpos] = targets
            mujoco.mj_forward(m, d)
            if not self._robot_touches(e):
                break
            if robot_qpos is not None:
                raise TeleopError(
                    "options['robot_qpos'] puts the robot into contact with the object or the table"
                )
        else:
            targets = self._reference.copy()
        scene.reset(pose, settle=0.0)
        d.qpos[e.act_qpos] = targets
        mujoco.mj_forward(m, d)
        dof = int(m.jnt_dofadr[m.body_jntadr[scene.object]])
        waited = 0.0
        while waited < SETTLE_MAX_SECONDS:  # the servos hold the drawn pose
            chunk = SETTLE_SECONDS if waited == 0.0 else 0.05
            scene.step(targets, chunk)
            waited += chunk
            v = d.qvel[dof : dof + 6]
            if np.linalg.norm(v[:3]) < REST_SPEED[0] and np.linalg.norm(v[3:]) < REST_SPEED[1]:
                break
        mujoco.mj_forward(m, d)
        self._targets = targets
        self._start_z = float(d.xpos[scene.object, 2])
        self._held_steps = 0
        self._succeeded = False

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise TeleopError(
                f"action has shape {action.shape}; expected {self.action_space.shape}"
            )
        if not np.all(np.isfinite(action)):
            raise TeleopError("action has non-finite values")
        e = self._cur
        scene = e.scene
        mujoco.mj_getState(scene.model, scene.data, e.state, STATE_SPEC)
        self._targets = self.action_to_targets(action)
        ok = scene.step(self._targets, 1.0 / self.control_hz)
        thrown = ok and self._thrown(e)
        ok = ok and scene.divergence is None  # _thrown found the contacts' ejection
        # observe the state reached (mj_step leaves positions and contacts of the one before):
        # its kinematics and contacts are all the observation and reward read
        mujoco.mj_kinematics(scene.model, scene.data)
        mujoco.mj_collision(scene.model, scene.data)
        fingers = self._fingers_in_contact(e)
        d = scene.data
        obj = d.xpos[scene.object]
        lift = float(obj[2]) - self._start_z
        distance = math.dist(obj, d.site_xpos[scene.robot.palm_site])
        held = fingers >= MIN_HOLD_FINGERS and lift >= HOLD_HEIGHT
        self._held_steps = self._held_steps + 1 if held else 0
        holding = self._held_steps >= self._success_steps
        self._succeeded |= holding
        if self.reward_mode == "sparse":
            reward = 1.0 if holding else 0.0
        else:
            reward = -APPROACH * distance + CONTACT * min(fingers, CONTACT_CAP)
            if fingers >= MIN_HOLD_FINGERS:
                reward += LIFT * min(max(lift, 0.0), LIFT_CAP)
            if held:
                reward += HOLD
        fell = ok and float(obj[2]) < FALL_HEIGHT
        if thrown:
            reward -= THROW_PENALTY
        return (
            self._observation(),
            float(reward),
            bool(fell or thrown),
            not ok,
            self._info(fingers, lift, not ok, distance, fell, thrown),
        )

    def _thrown(self, e: _Scene) -> bool:
        """Whether the step just taken threw the object (faster than ``THROW_SPEED``, and no
        faster than ``THROW_RATIO`` times the fastest point of the robot's colliding geoms at
        any physics step of it). An object faster than that was ejected by the contact solver:
        the scene goes back to its good state before the step (``RobotScene.reject_step``),
        ``divergence`` says why, and this returns False."""
        scene = e.scene
        m, d = scene.model, scene.data
        speed = math.hypot(*d.qvel[e.object_dof : e.object_dof + 3])
        if speed <= THROW_SPEED:
            return False
        # replay the step from the state before it (bit for bit) to see how fast the robot went
        mujoco.mj_setState(m, d, e.state, STATE_SPEC)
        scene.set_targets(self._targets)
        geoms = np.flatnonzero(e.robot_geom & ((m.geom_contype | m.geom_conaffinity) > 0))
        fastest = 0.0
        for _ in range(self._substeps):  # mj_step's velocities: of the state it started from
            mujoco.mj_step(m, d)
            fastest = max(fastest, _fastest_point(m, d, geoms))
        mujoco.mj_forward(m, d)  # and of the state reached
        fastest = max(fastest, _fastest_point(m, d, geoms))
        if speed <= THROW_RATIO * fastest:
            return True
        scene.reject_step(
            f"the object flung at {speed:.3g} m/s, over {THROW_RATIO:g} times "
            f"the robot's fastest point ({fastest:.3g} m/s)"
        )
        return False

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        e = self._cur
        if e.renderer is None:
            e.renderer = mujoco.Renderer(e.scene.model, *RENDER_SIZE)
        e.renderer.update_scene(e.scene.data, camera=self.camera)
        return e.renderer.render().copy()

    @property
    def camera(self) -> mujoco.MjvCamera:
        """The render camera (module constants ``CAMERA_*``): the same for every object."""
        if self._camera is None:
            self._camera = _workspace_camera(self._cur)
        return self._camera

    def close(self) -> None:
        for entry in self._scenes.values():
            entry.close()

    # --- the rest ------------------------------------------------------------------------

    def action_to_targets(self, action: np.ndarray) -> np.ndarray:
        """Joint position targets (rad / m, ``joint_names`` order) of an action in [-1, 1]."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return self._low + (a + 1.0) * 0.5 * (self._high - self._low)

    @property
    def joint_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper limits (n,) of the actuated joints (``joint_names`` order): the
        targets of actions -1 and +1."""
        return self._low.copy(), self._high.copy()

    def prepare_objects(self) -> int:
        """Make the meshes of every object of the split now, rather than at its first reset
        (about 10 ms each, once per process: the library is shared by the process's envs);
        returns how many."""
        for name in self._names:
            _ = self._library.get(name).meshes
        return len(self._names)

    @property
    def dt(self) -> float:
        """s of simulated time per step, ``1 / control_hz``."""
        return 1.0 / self.control_hz

    @property
    def object_name(self) -> str:
        return self._cur.name

    @property
    def scene(self) -> RobotScene:
        """The current object's scene (``.model``, ``.data``). After a step ``data`` holds the
        state reached with its kinematics and contacts; forces, ``efc_*`` and ``cvel`` are those
        of the last physics step (``mujoco.mj_forward`` brings them up to date)."""
        return self._cur.scene

    def _robot_touches(self, e: _Scene) -> bool:
        d = e.scene.data
        if d.ncon == 0:
            return False
        geoms = np.asarray(d.contact.geom)[: d.ncon]
        return bool(e.robot_geom[geoms].any())

    def _fingers_in_contact(self, e: _Scene) -> int:
        d = e.scene.data
        if d.ncon == 0:
            return 0
        c = d.contact
        geoms = np.asarray(c.geom)[: d.ncon]
        near = np.asarray(c.dist)[: d.ncon] < TOUCH_DISTANCE
        on_obj = e.object_geom[geoms]
        pairs = near & (on_obj[:, 0] ^ on_obj[:, 1])
        other = np.where(on_obj[:, 0], geoms[:, 1], geoms[:, 0])[pairs]
        fingers = e.finger_of_geom[other]
        return len(set(fingers[fingers >= 0].tolist()))

    def _observation(self) -> np.ndarray:
        e = self._cur
        scene = e.scene
        d = scene.data
        palm_p = d.site_xpos[scene.robot.palm_site]
        rot = d.site_xmat[scene.robot.palm_site].reshape(3, 3)
        palm_q = quat_from_matrix(d.site_xmat[scene.robot.palm_site])
        obj_p = d.xpos[scene.object]
        # the free joint's velocity: linear of the body's origin in world axes, angular in the
        # body's own
        v = d.qvel[e.object_dof : e.object_dof + 6]
        angular = d.xmat[scene.object].reshape(3, 3) @ v[3:]
        return np.concatenate(
            [
                d.qpos[e.act_qpos],
                d.qvel[e.act_dof],
                palm_p,
                palm_q,
                rot.T @ (obj_p - palm_p),
                d.xquat[scene.object],
                rot.T @ v[:3],
                rot.T @ angular,
                np.sqrt(np.square(d.site_xpos[e.tip_sites] - obj_p).sum(axis=1)),
            ]
        ).astype(np.float32)

    def _info(
        self,
        fingers: int,
        lift: float,
        diverged: bool,
        distance: float | None = None,
        fell: bool = False,
        thrown: bool = False,
    ) -> dict:
        if distance is None:
            scene = self._cur.scene
            distance = math.dist(
                scene.data.xpos[scene.object], scene.data.site_xpos[scene.robot.palm_site]
            )
        return {
            "success": self._succeeded,
            "is_success": self._succeeded,
            "object": self._cur.name,
            "lift_m": float(lift),
            "diverged": bool(diverged),
            "fell": bool(fell),
            "thrown": bool(thrown),
            "fingers_in_contact": int(fingers),
            "held_steps": int(self._held_steps),
            "distance_m": float(distance),
        }

    # --- pickling: rebuild the scene, restore the state ------------------------------------

    def __getstate__(self) -> dict:
        d = self._cur.scene.data
        return {
            "kwargs": dict(self._kwargs),
            "spec": self.spec,
            "np_random": self._np_random,
            "np_random_seed": self._np_random_seed,
            "object": self._cur.name,
            "time": float(d.time),
            "sim": {f: getattr(d, f).copy() for f in STATE_FIELDS},
            "episode": {
                "targets": self._targets.copy(),
                "start_z": self._start_z,
                "held_steps": self._held_steps,
                "succeeded": self._succeeded,
            },
        }

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state["kwargs"])
        self.spec = state["spec"]
        self._np_random = state["np_random"]
        self._np_random_seed = state["np_random_seed"]
        self._cur = e = self._use(state["object"])
        m, d = e.scene.model, e.scene.data
        mujoco.mj_resetData(m, d)
        for f in STATE_FIELDS:
            getattr(d, f)[:] = state["sim"][f]
        d.time = state["time"]
        mujoco.mj_forward(m, d)
        d.qacc_warmstart[:] = state["sim"]["qacc_warmstart"]
        # RobotScene returns to its last good state on divergence: that is the state now.
        e.scene.mark_good()
        ep = state["episode"]
        self._targets = ep["targets"].copy()
        self._start_z, self._held_steps = ep["start_z"], ep["held_steps"]
        self._succeeded = ep["succeeded"]


def make_grasp_env(**kwargs) -> gymnasium.Env:
    """The registered ids' entry point: a ``GraspImitationEnv(**kwargs)`` in gymnasium's
    ``TimeLimit`` of its ``max_episode_steps`` (``episode_seconds`` times ``control_hz``)."""
    env = GraspImitationEnv(**kwargs)
    return gymnasium.wrappers.TimeLimit(env, env.max_episode_steps)


make_grasp_env.metadata = GraspImitationEnv.metadata  # what gymnasium.make checks render_mode by
