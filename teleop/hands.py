"""Robot hands described by TOML files, and the MuJoCo models built from them.

A hand is one file, ``assets/hands/NAME.toml`` (read with ``tomllib``); a new hand needs no
code. Its tables:

=============  ===================================================================================
``[model]``    ``file``: the MJCF, relative to the TOML's folder, or to the folder of an installed
               Python ``package`` when that key is given (``gymnasium_robotics`` for Adroit and
               Shadow).
               ``root``: the body attached (with its subtree, actuators and tendons) into the
               scene. ``pos`` / ``euler`` (radians, MuJoCo's xyz): where the root is mounted in
               the world, whose origin is the table top's centre (z up). ``palm``: the body that
               carries the palm frame. ``base = "floating"`` mounts a root that has no joints
               (a bare hand) on an actuated 6-DoF base: slides ``base_x/y/z`` (+-``reach`` m)
               then hinges ``base_rx/ry/rz``; ``base = "model"`` (default) uses the MJCF's own
               arm or base.
``[sites]``    Sites added where the MJCF lacks them: ``name = {body = "...", pos = [x, y, z]}``.
``[keypoints]`` Human joint name (``estimator.skeleton.JOINT_NAMES``) -> robot site. ``wrist``,
               ``index_mcp`` and ``little_mcp`` are required: they define the palm frame.
``[retarget]`` ``scale`` (a number, or ``"auto"``: robot index-finger length over the human's)
               for the keypoints' offsets from the wrist; ``tip_scale`` for the fingertips'
               (default 1: the robot touches where the human touched; ``"scale"``: as the
               rest); task weights, pinch distances, velocity limit, iterations per frame;
               ``palm_margin`` (m, default 0: off): in the teleop loop, the IK keeps the palm
               body this far from the object until the grip engages, backing it out where the
               object came closer (``teleop.retarget.keep_off``); ``finger_margin`` (m,
               default 0: off) the same for the finger bodies of ``[collision.fingers]``,
               through every joint (``finger_keep_off = "hand"``, the default) or only the
               joints below the palm body (``"fingers"``: a finger the object came under
               bends back, where the IK might raise a floating base that follows with its
               lag); ``finger_release`` (m, default 0: off) ends the fingers' keep-off also
               while the human's hand has closed that far (``teleop.grip.HandClosure``), so
               that a hand that closes on the object makes contact as it closes, not only
               once the grip engages.
``[sim]``      ``finger_kp``: stiffness (N m/rad) given to the position servos of the joints below
               the palm body in simulation, where the MJCF's are too weak to hold an object;
               ``arm_kp_scale``: a factor on the stiffness of the servos on the palm body and
               above it (arm, wrist, floating base), where the MJCF's lag a moving hand;
               ``finger_torque``: the most torque (N m) those finger servos exert (MuJoCo's
               actuator ``forcerange``, within the MJCF's own where it has one), so that a
               finger commanded deep inside the object presses it as a real finger's motor
               would, not with its stiffness times the depth (default: the MJCF's limit);
               ``skin_friction``: the sliding friction of the collision geoms of the palm body
               and the fingers, from 0.5 to 1.5, the range of a real pad's (default: the
               MJCF's; MuJoCo takes a contact's as the larger of its two geoms');
               ``skin_timeconst``: the time constant (s) of the same geoms' contacts (their
               ``solref``; MuJoCo averages a contact's over its two geoms; at least two of the
               scene's timesteps), how stiff the skin is: the objects' is 0.004 s, the
               MJCFs' 0.02 (default: the MJCF's).
``[grip]``     ``squeeze`` (rad, default 0: off): once two of the human's fingertips touch the
               object, the servo targets of the ``close`` joints (joint -> a number in
               [-1, 1] but 0: its sign the direction that closes the joint, its size the share
               of ``squeeze``) are moved that far past the retargeted pose, so
               that a finger stopped by the object presses it (``teleop.grip``); ``engage``,
               ``release`` (m), ``ramp`` (s); ``finger_kp`` (N m/rad) and ``finger_torque``
               (N m, within the MJCF's limit): the finger servos' stiffness and force limit
               while the grip presses, ramped in with the press (default: ``[sim]``'s: a
               compliant finger that closes without shoving the object, a firm one once it
               holds); ``oppose`` (s, default 0): how long after the grip engages its press
               waits for the robot's thumb (``[collision.fingers]``'s ``thumb``) or a body of
               no finger (the palm) to touch the object, so that fingers with nothing
               against them do not shove it (a hand that sets it lists its fingers, a
               ``thumb`` among them); ``closing`` (m, default 0: no test): how far the
               human's hand must have closed (its fingertips' mean distance from its palm
               below the widest it was in the last 3 s: ``teleop.grip.HandClosure``) for
               the grip to engage, so that an open hand touching the object does not.
``[collision]`` ``fingers``: finger name -> bodies whose collision geoms must not touch another
               finger's; ``table``: whether they also keep off the table; ``margin`` (m).
=============  ===================================================================================

The palm frame, the same for human and robot: origin at the wrist keypoint, x from the wrist
towards the midpoint of the index and little MCPs, z the palm normal
``(index_mcp - wrist) x (little_mcp - wrist)`` made orthogonal to x, y = z x x. For the robot it
is computed once at the model's reference pose and fixed to the palm body as the site
``retarget_palm``, which the wrist task drives.

Files named in a TOML resolve inside the TOML's folder (or the named package), symlinks
resolved first, and so must every file its MJCF names (``include``, meshes, textures, height
fields, skins, and the compiler's asset folders): a config cannot reach files elsewhere on disk.
``package`` is a top-level package name, which is looked up without importing anything.
"""

from __future__ import annotations

import importlib.util
import itertools
import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from xml.etree import ElementTree

import mujoco
import numpy as np

from estimator.cli import one_line
from estimator.geometry import quat_from_matrix
from estimator.resources import asset_path, scene_path
from estimator.skeleton import JOINT_INDEX, JOINT_NAMES
from teleop import TeleopError, is_finite_number

PREFIX = "robot/"
PALM_SITE = "retarget_palm"
SCALAR_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
FRAME_JOINTS = ("wrist", "index_mcp", "little_mcp")
SCALE_CHAIN = ("wrist", "index_mcp", "index_pip", "index_dip", "index_tip")
SKIN_FRICTION = (0.5, 1.5)  # sim.skin_friction: the range of a real pad's sliding friction
MAX_ITERATIONS = 100  # retarget.iterations: IK iterations per streamed frame
MAX_PALM_MARGIN = 0.05  # m, retarget.palm_margin and finger_margin
FINGER_KEEP_OFF = ("hand", "fingers")  # retarget.finger_keep_off: the joints that keep them off
# The palm frame of a hand at work over the table, which the shipped hands are mounted for at
# their reference pose: x (towards the fingers) along world +y, y along +x, z (out of the palm)
# down (``teleop.retarget.bench``'s mount check).
PALM_DOWN = np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True)
class RetargetSettings:
    """Weights and limits of the retargeting problem (see ``teleop.retarget``)."""

    scale: float | None = None  # keypoints' offsets from the wrist; None: "auto"
    # Fingertips' offsets: 1.0 keeps the human's, so the robot touches where the human did
    # (what grasping the same object needs); None follows ``scale``.
    tip_scale: float | None = 1.0
    wrist_position: float = 10.0
    wrist_orientation: float = 2.0
    fingertip: float = 5.0
    intermediate: float = 1.0
    pinch: float = 10.0
    pinch_near: float = 0.02  # full pinch weight below this thumb-finger distance (m)
    pinch_far: float = 0.05  # no pinch term above it
    posture: float = 0.02
    damping: float = 1e-2  # Levenberg-Marquardt term: 1e-3 let thumb joints chatter
    velocity_limit: float = 10.0  # rad/s (m/s for slide joints) in streaming
    iterations: int = 1  # IK iterations per streamed frame (warm-started)
    # m: in the teleop loop, the least distance the IK keeps between the palm body's collision
    # geoms and the object until the grip engages (0: none; ``teleop.retarget``)
    palm_margin: float = 0.0
    # m: the same for the bodies of ``[collision.fingers]`` (0: none)
    finger_margin: float = 0.0
    # which joints keep the fingers off: "hand" every joint (arm, wrist, base), "fingers" only
    # the joints below the palm body (``teleop.retarget.keep_off``)
    finger_keep_off: str = "hand"
    # m: the fingers' keep-off also ends while the human's hand has closed this far
    # (``teleop.grip.HandClosure``); 0: only once the grip engages
    finger_release: float = 0.0


@dataclass(frozen=True)
class HandConfig:
    name: str
    source: Path  # the TOML file
    mjcf: Path
    model_files: tuple[Path, ...]  # the MJCF and the files it includes
    root: str
    mount_pos: tuple[float, float, float]
    mount_euler: tuple[float, float, float]
    palm: str
    floating_base: bool
    sites: dict[str, tuple[str, tuple[float, float, float]]]
    keypoints: dict[int, str]  # human joint index -> robot site
    retarget: RetargetSettings
    fingers: dict[str, tuple[str, ...]] = field(default_factory=dict)
    table_collision: bool = True
    collision_margin: float = 0.002
    finger_kp: float | None = None
    arm_kp_scale: float = 1.0
    finger_torque: float | None = None  # N m; None: the MJCF's limit
    skin_friction: float | None = None  # sliding friction of the hand's geoms; None: the MJCF's
    skin_timeconst: float | None = None  # s, the hand's geoms' contact solref; None: the MJCF's
    grip: GripSettings = field(default_factory=lambda: GripSettings())


@dataclass(frozen=True)
class GripSettings:
    """``[grip]`` (module docstring; ``teleop.grip``)."""

    squeeze: float = 0.0  # rad past the retargeted pose; 0: no grip
    close: dict[str, float] = field(default_factory=dict)  # joint -> signed share of squeeze
    engage: float = 0.015  # m, a human fingertip keypoint from the object's surface
    release: float = 0.04  # m
    ramp: float = 0.2  # s to the full squeeze
    finger_kp: float | None = None  # N m/rad of the finger servos while pressing; None: [sim]'s
    finger_torque: float | None = None  # N m, their force limit then; None: [sim]'s
    oppose: float = 0.0  # s the press waits for the robot's thumb or palm on the object
    closing: float = 0.0  # m the human's hand must have closed for the grip to engage; 0: no test


def hands_dir() -> Path:
    return asset_path("hands")


def hand_names() -> list[str]:
    return sorted(p.stem for p in hands_dir().glob("*.toml"))


def _fail(where: Path, msg: str) -> TeleopError:
    return TeleopError(one_line(f"{where}: {msg}"))  # TOML keys may hold line breaks


def _vec(where: Path, key: str, value, n: int = 3) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n or not all(map(is_finite_number, value)):
        raise _fail(where, f"{key} must be a list of {n} finite numbers, got {value!r}")
    return tuple(float(v) for v in value)


def _resolved(where: Path, base: Path, rel: str, key: str) -> Path:
    """``base / rel`` with symlinks resolved; ``key`` names the entry at fault."""
    try:
        return (base / rel).resolve()
    except (OSError, ValueError) as e:  # a NUL byte, a symlink loop
        raise _fail(where, f"{key} = {rel!r}: not a usable path ({e})") from None


def _inside(where: Path, base: Path, rel: str, key: str) -> Path:
    if not isinstance(rel, str) or not rel:
        raise _fail(where, f"{key} must be a non-empty string")
    path = _resolved(where, base, rel, key)
    if not path.is_relative_to(base.resolve()):
        raise _fail(
            where,
            f"{key} = {rel!r} leaves {base}; configs may only name files "
            "inside their own folder or package",
        )
    try:
        is_file = path.is_file()
    except OSError:
        is_file = False
    if not is_file:
        raise _fail(where, f"{key} = {rel!r}: no such file {path}")
    return path


_MJCF_DIRS = ("meshdir", "texturedir", "assetdir")  # <compiler> attributes
_MAX_INCLUDES = 64


def _check_mjcf_files(where: Path, mjcf: Path, base: Path) -> tuple[Path, ...]:
    """Refuse an MJCF that names a file outside ``base``, before MuJoCo reads any of it; the
    MJCF files it is made of (itself and what it includes).

    MuJoCo resolves ``<include file>`` from the main MJCF's folder, and asset files (every
    attribute whose name starts with ``file``) from there or from a ``<compiler>`` asset
    folder; each of these places must stay inside ``base``.
    """
    folder = mjcf.parent
    parsed: dict[Path, list[ElementTree.Element]] = {}
    pending = [mjcf]
    while pending:
        xml = pending.pop()
        if xml in parsed:
            continue
        if len(parsed) == _MAX_INCLUDES:
            raise _fail(where, f"model.file: {mjcf.name} includes more than {_MAX_INCLUDES} files")
        try:
            parsed[xml] = list(ElementTree.parse(xml).getroot().iter())
        except (ElementTree.ParseError, OSError) as e:
            raise _fail(where, f"model.file: {xml} is not readable XML ({e})") from None
        pending += [
            _mjcf_file(where, folder, e.get("file"), xml, base)
            for e in parsed[xml]
            if e.tag == "include" and e.get("file") is not None
        ]
    elements = [(xml, e) for xml, found in parsed.items() for e in found]
    dirs = [
        (xml, e.get(a))
        for xml, e in elements
        if e.tag == "compiler"
        for a in _MJCF_DIRS
        if e.get(a) is not None
    ]
    for xml, d in dirs:
        _mjcf_file(where, folder, d, xml, base)
    starts = [folder, *(folder / d for _, d in dirs)]
    for xml, element in elements:
        for name, value in element.attrib.items():
            if name.startswith("file") and element.tag != "include":
                for start in starts:
                    _mjcf_file(where, start, value, xml, base)
    return tuple(sorted(parsed))


def _mjcf_file(where: Path, start: Path, rel: str, xml: Path, base: Path) -> Path:
    path = _resolved(where, start, rel, f"model.file: {xml.name}: {rel!r}")
    if not path.is_relative_to(base.resolve()):
        raise _fail(
            where,
            f"model.file: {xml.name} names {rel!r} outside {base}; an MJCF may "
            "only name files inside its hand's folder or package",
        )
    return path


def load_hand(name: str | Path) -> HandConfig:
    """The hand called ``name`` (a file in ``assets/hands``) or the TOML file at a path."""
    path = Path(name)
    if path.suffix != ".toml":
        path = hands_dir() / f"{name}.toml"
        if not path.is_file():
            raise TeleopError(
                f"unknown hand {name!r}; known: {', '.join(hand_names())}, or "
                "give a path to a .toml file"
            )
    if not path.is_file():
        raise TeleopError(f"{path}: no such hand config")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise _fail(path, f"not valid TOML ({e})") from None
    except RecursionError:
        raise _fail(path, "not valid TOML (nested too deeply)") from None
    except OSError as e:
        raise _fail(path, f"cannot read ({e.strerror or e})") from None
    return _parse(path, raw)


_TOP_KEYS = {
    "name",
    "description",
    "model",
    "sites",
    "keypoints",
    "retarget",
    "collision",
    "sim",
    "grip",
}
_MODEL_KEYS = {"package", "file", "root", "palm", "base", "pos", "euler"}
_COLLISION_KEYS = {"fingers", "table", "margin"}


def _table(where: Path, raw: dict, key: str, required: bool = True) -> dict:
    value = raw.get(key, None if required else {})
    if not isinstance(value, dict):
        raise _fail(where, f"[{key}] is missing" if value is None else f"{key} must be a table")
    return value


def _known_keys(where: Path, table: dict, key: str, known: set[str]) -> None:
    bad = sorted(set(table) - known)
    if bad:
        raise _fail(where, f"unknown {key} keys {bad}; known: {sorted(known)}")


def _parse(where: Path, raw: dict) -> HandConfig:
    """A hand's TOML document, table by table (module docstring); ``where`` names the file in
    every error."""
    unknown = sorted(set(raw) - _TOP_KEYS)
    if unknown:
        raise _fail(where, f"unknown keys {unknown}; expected {sorted(_TOP_KEYS)}")
    for key in ("name", "description"):
        if not isinstance(raw.get(key, ""), str):
            raise _fail(where, f"{key} must be a string, got {raw[key]!r}")
    model = _table(where, raw, "model")
    mjcf, floating, model_files = _parse_model(where, model)
    sites = _parse_sites(where, _table(where, raw, "sites", required=False))
    keypoints = _parse_keypoints(where, _table(where, raw, "keypoints"))
    settings = _parse_retarget(where, _table(where, raw, "retarget", required=False), keypoints)
    collision = _parse_collision(where, _table(where, raw, "collision", required=False))
    sim = _parse_sim(where, _table(where, raw, "sim", required=False))
    grip = _parse_grip(where, _table(where, raw, "grip", required=False))
    if grip.oppose > 0 and "thumb" not in collision["fingers"]:
        raise _fail(where, "grip.oppose needs a thumb in [collision.fingers]: the thumb opposes")
    return HandConfig(
        name=str(raw.get("name", where.stem)),
        source=where,
        mjcf=mjcf,
        model_files=model_files,
        root=model["root"],
        mount_pos=_vec(where, "model.pos", model.get("pos", [0, 0, 0])),
        mount_euler=_vec(where, "model.euler", model.get("euler", [0, 0, 0])),
        palm=model["palm"],
        floating_base=floating,
        sites=sites,
        keypoints=keypoints,
        retarget=settings,
        **collision,
        **sim,
        grip=grip,
    )


def _parse_model(where: Path, model: dict) -> tuple[Path, bool, tuple[Path, ...]]:
    """``[model]``: the MJCF (checked to name no file outside its folder or package),
    whether the base is floating and the MJCF files (``_check_mjcf_files``); ``pos`` and
    ``euler`` are read by ``_parse``."""
    _known_keys(where, model, "model", _MODEL_KEYS)
    base = where.parent
    if "package" in model:
        package = model["package"]
        # A dotted name would import its parent package: only top-level names are looked up.
        if not isinstance(package, str) or not package.isidentifier():
            raise _fail(
                where,
                f"model.package must be the name of an installed top-level "
                f"package, got {package!r}",
            )
        spec = importlib.util.find_spec(package)
        if spec is None or spec.origin is None:
            raise _fail(where, f"model.package {package!r} is not installed")
        base = Path(spec.origin).parent
    mjcf = _inside(where, base, model.get("file"), "model.file")
    model_files = _check_mjcf_files(where, mjcf, base)
    for key in ("root", "palm"):
        if not isinstance(model.get(key), str):
            raise _fail(where, f"model.{key} must be a body name")
    base = model.get("base", "model")
    if base not in ("model", "floating"):
        raise _fail(where, f'model.base must be "model" or "floating", got {base!r}')
    return mjcf, base == "floating", model_files


def _parse_sites(where: Path, table: dict) -> dict[str, tuple[str, tuple[float, float, float]]]:
    """``[sites]``: site name -> (body, pos)."""
    sites = {}
    for name, entry in table.items():
        if (
            not isinstance(entry, dict)
            or not isinstance(entry.get("body"), str)
            or set(entry) - {"body", "pos"}
        ):
            raise _fail(where, f'sites.{name} must be {{body = "...", pos = [x, y, z]}}')
        sites[name] = (entry["body"], _vec(where, f"sites.{name}.pos", entry.get("pos", [0, 0, 0])))
    return sites


def _parse_keypoints(where: Path, table: dict) -> dict[int, str]:
    """``[keypoints]``: human joint index -> robot site; the palm frame's three are required."""
    keypoints = {}
    for joint, site in table.items():
        if joint not in JOINT_INDEX:
            raise _fail(
                where, f"keypoints.{joint}: not a joint name; known: {', '.join(JOINT_NAMES)}"
            )
        if not isinstance(site, str):
            raise _fail(where, f"keypoints.{joint} must be a site name")
        keypoints[JOINT_INDEX[joint]] = site
    missing = [j for j in FRAME_JOINTS if JOINT_INDEX[j] not in keypoints]
    if missing:
        raise _fail(
            where,
            f"keypoints lacks {missing}: the palm frame needs wrist, index_mcp and little_mcp",
        )
    return keypoints


def _parse_retarget(where: Path, table: dict, keypoints: dict[int, str]) -> RetargetSettings:
    """``[retarget]``: the scales (``"auto"`` needs the ``SCALE_CHAIN`` keypoints), the
    iterations and the other weights and limits, all numbers >= 0."""
    rt = dict(table)
    scale = rt.pop("scale", "auto")
    if scale == "auto":
        if any(JOINT_INDEX[j] not in keypoints for j in SCALE_CHAIN):
            raise _fail(where, f'retarget.scale = "auto" needs keypoints {list(SCALE_CHAIN)}')
        scale = None
    elif not is_finite_number(scale) or not 0.1 <= scale <= 10:
        raise _fail(where, f'retarget.scale must be "auto" or a number in [0.1, 10], got {scale!r}')
    tip_scale = rt.pop("tip_scale", 1.0)
    if tip_scale == "scale":
        tip_scale = None
    elif not is_finite_number(tip_scale) or not 0.1 <= tip_scale <= 10:
        raise _fail(
            where, f'retarget.tip_scale must be "scale" or a number in [0.1, 10], got {tip_scale!r}'
        )
    finger_keep_off = rt.pop("finger_keep_off", RetargetSettings.finger_keep_off)
    if finger_keep_off not in FINGER_KEEP_OFF:
        raise _fail(
            where,
            f"retarget.finger_keep_off must be one of {list(FINGER_KEEP_OFF)}, "
            f"got {finger_keep_off!r}",
        )
    known = set(RetargetSettings.__dataclass_fields__) - {"scale", "tip_scale", "finger_keep_off"}
    bad = sorted(set(rt) - known)
    if bad:
        raise _fail(where, f"unknown retarget keys {bad}; known: {sorted(known)}")
    iterations = rt.pop("iterations", RetargetSettings.iterations)
    if (
        not isinstance(iterations, int)
        or isinstance(iterations, bool)
        or not (1 <= iterations <= MAX_ITERATIONS)
    ):
        raise _fail(
            where,
            f"retarget.iterations must be an integer from 1 to {MAX_ITERATIONS}, "
            f"got {iterations!r}",
        )
    for key, value in rt.items():
        if not is_finite_number(value) or value < 0:
            raise _fail(where, f"retarget.{key} must be a number >= 0, got {value!r}")
    for key in ("palm_margin", "finger_margin"):
        if rt.get(key, 0.0) > MAX_PALM_MARGIN:
            raise _fail(
                where,
                f"retarget.{key} must be at most {MAX_PALM_MARGIN} m (a hand kept farther "
                f"off cannot reach what it grasps), got {rt[key]!r}",
            )
    shaped = [k for k in ("finger_keep_off", "finger_release") if k in table]
    if shaped and not rt.get("finger_margin", 0.0) > 0:
        raise _fail(
            where,
            f"retarget.{shaped[0]} shapes the fingers' keep-off, which needs a "
            "retarget.finger_margin > 0",
        )
    return RetargetSettings(
        scale=None if scale is None else float(scale),
        tip_scale=None if tip_scale is None else float(tip_scale),
        iterations=iterations,
        finger_keep_off=finger_keep_off,
        **{k: float(v) for k, v in rt.items()},
    )


def _parse_collision(where: Path, col: dict) -> dict:
    """``[collision]``: the ``HandConfig`` fields ``fingers``, ``table_collision`` and
    ``collision_margin``."""
    _known_keys(where, col, "collision", _COLLISION_KEYS)
    fingers = {}
    fingers_table = col.get("fingers", {})
    if not isinstance(fingers_table, dict):
        raise _fail(where, "collision.fingers must be a table")
    for finger, bodies in fingers_table.items():
        if not isinstance(bodies, list) or not all(isinstance(b, str) for b in bodies):
            raise _fail(where, f"collision.fingers.{finger} must be a list of body names")
        fingers[finger] = tuple(bodies)
    table = col.get("table", True)
    if not isinstance(table, bool):
        raise _fail(where, f"collision.table must be true or false, got {table!r}")
    margin = col.get("margin", 0.002)
    if not is_finite_number(margin) or margin < 0:
        raise _fail(where, f"collision.margin must be a number >= 0, got {margin!r}")
    return {"fingers": fingers, "table_collision": table, "collision_margin": float(margin)}


def _parse_grip(where: Path, grip: dict) -> GripSettings:
    """``[grip]``: ``GripSettings``; the ``close`` joints are checked against the model when
    the robot scene is built (``teleop.grip``)."""
    _known_keys(where, grip, "grip", set(GripSettings.__dataclass_fields__))
    close = grip.get("close", {})
    if not isinstance(close, dict) or not all(
        is_finite_number(v) and 0 < abs(v) <= 1 for v in close.values()
    ):
        raise _fail(
            where,
            "grip.close must be a table of joint = a number in [-1, 0) or (0, 1]: its sign the"
            " direction that closes the joint, its size the share of grip.squeeze it is pressed",
        )
    values = {}
    for key in ("squeeze", "engage", "release", "ramp", "oppose", "closing"):
        value = grip.get(key, getattr(GripSettings, key))
        if not is_finite_number(value) or value < 0:
            raise _fail(where, f"grip.{key} must be a number >= 0, got {value!r}")
        values[key] = float(value)
    if values["squeeze"] > 0 and not close:
        raise _fail(where, "grip.squeeze needs grip.close: the joints it closes")
    if values["release"] < values["engage"]:
        raise _fail(where, "grip.release must be at least grip.engage")
    for key in ("finger_kp", "finger_torque"):
        value = grip.get(key)
        if value is not None and (not is_finite_number(value) or value <= 0):
            raise _fail(where, f"grip.{key} must be a number > 0, got {value!r}")
        values[key] = None if value is None else float(value)
    return GripSettings(close={str(k): float(v) for k, v in close.items()}, **values)


def _parse_sim(where: Path, sim: dict) -> dict:
    """``[sim]``: the ``HandConfig`` fields ``finger_kp``, ``arm_kp_scale``,
    ``finger_torque``, ``skin_friction`` and ``skin_timeconst``."""
    keys = ("finger_kp", "arm_kp_scale", "finger_torque", "skin_friction", "skin_timeconst")
    _known_keys(where, sim, "sim", set(keys))
    values = {key: sim.get(key) for key in keys}
    values["arm_kp_scale"] = sim.get("arm_kp_scale", 1.0)
    for key, value in values.items():
        if value is not None and (not is_finite_number(value) or value <= 0):
            raise _fail(where, f"sim.{key} must be a number > 0, got {value!r}")
    lo, hi = SKIN_FRICTION
    if values["skin_friction"] is not None and not lo <= values["skin_friction"] <= hi:
        raise _fail(
            where,
            f"sim.skin_friction must be from {lo} to {hi} (a real pad's sliding friction), "
            f"got {values['skin_friction']!r}",
        )
    return {key: None if value is None else float(value) for key, value in values.items()}


# ---------------------------------------------------------------------------------------------
# Models.


def _euler_quat(euler) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_euler2Quat(quat, np.asarray(euler, dtype=np.float64), "xyz")
    return quat


def palm_frame(wrist: np.ndarray, index_mcp: np.ndarray, little_mcp: np.ndarray) -> np.ndarray:
    """Rotation (..., 3, 3) whose columns are the palm frame's axes (module docstring)."""
    a, b = index_mcp - wrist, little_mcp - wrist
    x = a + b
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    n = np.cross(a, b)
    z = n - (n * x).sum(-1, keepdims=True) * x
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    return np.stack([x, np.cross(z, x), z], axis=-1)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (rad) of the rotation between rotation matrices ``a`` and ``b`` (3, 3)."""
    return float(np.arccos(np.clip((np.trace(a.T @ b) - 1.0) / 2.0, -1.0, 1.0)))


def palm_frame_one(w: np.ndarray, i: np.ndarray, li: np.ndarray) -> np.ndarray:
    """``palm_frame`` of one frame (3,) each, with MuJoCo's small-vector routines: the same
    axes, to rounding, five times as fast (it runs every streamed frame)."""
    a, b = i - w, li - w
    x = a + b
    x /= math.sqrt(x @ x)
    n, y = np.empty(3), np.empty(3)
    mujoco.mju_cross(n, a, b)
    z = n - (n @ x) * x
    z /= math.sqrt(z @ z)
    mujoco.mju_cross(y, z, x)
    return np.column_stack([x, y, z])


def _load_spec(path: Path) -> mujoco.MjSpec:
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as e:  # MuJoCo's parser raises ValueError with the line
        raise TeleopError(f"{path}: MJCF does not load ({str(e).splitlines()[0]})") from None


def attach_hand(scene: mujoco.MjSpec, config: HandConfig) -> None:
    """Attach the hand's root body (prefixed ``robot/``) into ``scene`` at its mount pose,
    with the config's extra sites."""
    child = _load_spec(config.mjcf)
    root = child.body(config.root)
    if root is None:
        raise _fail(config.source, f"model.root: no body {config.root!r} in {config.mjcf.name}")
    # The mount in the TOML replaces wherever the MJCF put its root.
    root.pos, root.quat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    root.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    for name, (body_name, pos) in config.sites.items():
        body = child.body(body_name)
        if body is None:
            raise _fail(config.source, f"sites.{name}: no body {body_name!r} in {config.mjcf.name}")
        body.add_site(name=name, pos=pos, size=[0.004, 0, 0], group=4)
    pose = {"pos": list(config.mount_pos), "quat": list(_euler_quat(config.mount_euler))}
    if config.floating_base:
        frame = _floating_base(scene, pose).add_frame()
    else:
        frame = scene.worldbody.add_frame(**pose)
    # The scene's solver options and sizes govern; the hand's give way (silently: MuJoCo
    # warns about every attached setting that differs).
    child.option = scene.option
    for size in ("njmax", "nconmax", *(a for a in dir(child) if a.startswith("nuser_"))):
        setattr(child, size, getattr(scene, size))
    # So does the scene's backdrop: a skybox the hand's MJCF brings (the Shadow hand's) goes.
    for texture in [t for t in child.textures if t.type == mujoco.mjtTexture.mjTEXTURE_SKYBOX]:
        child.delete(texture)
    frame.attach_body(root, PREFIX, "")


BASE_REACH = 0.5  # m, travel of a floating base's slides
BASE_KP = (2000.0, 200.0)  # position servo gains of its slides (N/m) and hinges (N m/rad)


def _floating_base(scene: mujoco.MjSpec, pose: dict) -> mujoco.MjsBody:
    """An actuated 6-DoF base body (``robot/base``) at ``pose``, for a hand without an arm."""
    base = scene.worldbody.add_body(name=PREFIX + "base", **pose)
    base.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.01, 0, 0],
        contype=0,
        conaffinity=0,
        group=5,
        mass=1.0,
    )
    joints = [
        (mujoco.mjtJoint.mjJNT_SLIDE, f"base_{a}", k, BASE_REACH, BASE_KP[0])
        for k, a in enumerate("xyz")
    ]
    joints += [
        (mujoco.mjtJoint.mjJNT_HINGE, f"base_r{a}", k, math.pi, BASE_KP[1])
        for k, a in enumerate("xyz")
    ]
    unit = 180.0 / math.pi if scene.compiler.degree else 1.0  # hinge ranges in scene units
    for kind, name, k, lim, kp in joints:
        r = lim * unit if kind == mujoco.mjtJoint.mjJNT_HINGE else lim
        base.add_joint(
            name=PREFIX + name,
            type=kind,
            axis=np.eye(3)[k],
            range=[-r, r],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            damping=0.2 * kp,
            armature=0.01,
        )
        act = scene.add_actuator(
            name=PREFIX + name + "_act", target=PREFIX + name, trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm[0], act.biasprm[1] = kp, -kp
        act.ctrlrange = [-lim, lim]
    return base


@dataclass
class RobotHand:
    """A hand's compiled scene: table, robot, the palm-frame site and keypoint site ids."""

    config: HandConfig
    model: mujoco.MjModel
    keypoint_sites: dict[int, int]  # human joint index -> site id
    palm_site: int
    reference_length: float  # robot wrist -> index tip along the chain, at the reference pose


def build_scene_spec(config: HandConfig, scene: str = "table.xml") -> mujoco.MjSpec:
    """The scene's spec with the hand attached and its palm-frame site added."""
    spec = _load_spec(scene_path(scene))
    attach_hand(spec, config)
    model = _compile(spec, config)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    ids = [
        _site(model, config, config.keypoints[JOINT_INDEX[j]], f"keypoints.{j}")
        for j in FRAME_JOINTS
    ]
    p = data.site_xpos[ids]
    rot = palm_frame(p[0], p[1], p[2])
    palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PREFIX + config.palm)
    if palm < 0:
        raise _fail(config.source, f"model.palm: no body {config.palm!r}")
    body_rot = data.xmat[palm].reshape(3, 3)
    local_pos = body_rot.T @ (p[0] - data.xpos[palm])
    local_rot = body_rot.T @ rot
    spec.body(PREFIX + config.palm).add_site(
        name=PREFIX + PALM_SITE,
        pos=local_pos,
        quat=quat_from_matrix(local_rot),
        size=[0.006, 0, 0],
        group=4,
    )
    return spec


def _compile(spec: mujoco.MjSpec, config: HandConfig) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as e:
        raise _fail(
            config.source, f"the hand does not compile into the scene ({str(e).splitlines()[0]})"
        ) from None


def _site(model: mujoco.MjModel, config: HandConfig, name: str, key: str) -> int:
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, PREFIX + name)
    if sid < 0:
        raise _fail(config.source, f"{key}: no site {name!r} in {config.mjcf.name} or [sites]")
    return sid


def robot_from_spec(config: HandConfig, spec: mujoco.MjSpec) -> RobotHand:
    """Compile ``spec`` (made by ``build_scene_spec``, maybe with more added) into a hand."""
    model = _compile(spec, config)
    _check_grip_joints(model, config)
    sites = {
        j: _site(model, config, s, f"keypoints.{JOINT_NAMES[j]}")
        for j, s in config.keypoints.items()
    }
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    chain = [data.site_xpos[sites[JOINT_INDEX[j]]] for j in SCALE_CHAIN if JOINT_INDEX[j] in sites]
    length = float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(chain)))
    return RobotHand(config, model, sites, _site(model, config, PALM_SITE, "palm frame"), length)


def _check_grip_joints(model: mujoco.MjModel, config: HandConfig) -> None:
    """``[grip] close`` names only joints that a position servo of the hand drives."""
    driven = {
        model.joint(int(model.actuator_trnid[a, 0])).name.removeprefix(PREFIX)
        for a in range(model.nu)
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
    }
    unknown = sorted(set(config.grip.close) - driven)
    if unknown:
        raise _fail(
            config.source, f"grip.close: {unknown[:4]} are not joints the hand's servos drive"
        )


@lru_cache(maxsize=8)
def _cached(name: str) -> RobotHand:
    config = load_hand(name)
    return robot_from_spec(config, build_scene_spec(config))


def robot_with_object(config: HandConfig, obj, body: str = "object") -> RobotHand:
    """The hand's scene with ``obj`` (an ``estimator.objects.SynthObject``) added as a mocap
    body ``body`` that collides with nothing: the IK's obstacle (``Retargeter(obstacle=)``)."""
    spec = build_scene_spec(config)
    obj.add_to_spec(spec, body, mocap=True, collide=False)
    return robot_from_spec(config, spec)


def load_robot(name: str | Path) -> RobotHand:
    """The hand ``name`` (or a TOML path) compiled into the table scene."""
    return _cached(str(name))
