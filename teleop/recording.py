"""Recordings: the depth frames of one camera that ``python -m teleop.run`` takes as input.

A recording is a ``recording.npz``, format_version 1, read with ``allow_pickle=False``:

===============  ================  ===========================================================
key              dtype, shape      meaning
===============  ================  ===========================================================
depth            uint16 (T,H,W)    millimetres, 0 = no reading
intrinsics       float64 (4,)      fx, fy, cx, cy in pixels (OpenCV: pixel column j at u = j)
timestamps       float64 (T,)      seconds, strictly increasing
joints           float32 (T,21,3)  optional: true joints, metres, camera frame (for scoring)
camera_to_world  float64 (4,4)     optional: rigid (orthonormal rotation, det +1, last row
                                   0 0 0 1)
rgb              uint8 (T,H,W,3)   optional: colour frames registered to the depth frames
meta             unicode, 0-d      optional: a JSON object (object name and pose, source,
                                   hand shape, ...)
format_version   integer, 0-d      1
===============  ================  ===========================================================

Besides: T >= 1 and H, W >= 1; intrinsics, timestamps, joints and camera_to_world are finite;
fx, fy > 0 and the principal point lies in the image (-1/2 <= cx <= W - 1/2, likewise cy).
Anything else (a missing or unknown key, a wrong dtype or shape, a pickled object array, a file
that is no zip archive) is a ``RecordingError`` whose one-line message names the file, the key
and, for a per-frame problem, the first bad frame.

Size cap: the arrays of one recording may take at most ``MAX_RECORDING_BYTES`` (8 GiB, about
7.5 minutes of 640 x 480 depth at 30 fps; ``load_recording``'s ``max_bytes`` changes it) once
decompressed. Each array's size is read from the archive's ``.npy`` headers (shape and dtype)
before anything is decompressed, so a small file that would expand to more (a zip bomb) is
refused at once, naming the key, without the memory being taken.

``load_recording`` also reads a folder of 16-bit depth PNGs (``*.png`` in name order, Pillow
mode ``I;16``, all of one size) with an ``intrinsics.json`` ``{"fx", "fy", "cx", "cy"}`` and
either an optional ``"fps"`` in it (default 30: frame i at i / fps seconds) or a
``timestamps.txt`` of one time in seconds per line.

``save_recording`` validates, then writes the file deflate-compressed and atomically, with bytes
that depend only on the recording.

``python -m teleop.recording check FILE`` prints a one-line JSON summary of a recording, or its
one-line error and exit status 1.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

import numpy as np
from PIL import Image

from estimator.camera import Intrinsics
from estimator.cli import ArgumentParser, one_line
from estimator.errors import EstimatorError
from estimator.io import ARCHIVE_ERRORS, write_npz
from teleop import TeleopError, is_finite_number

if TYPE_CHECKING:
    from estimator.objects import SynthObject

FORMAT_VERSION = 1
REQUIRED_KEYS = ("depth", "intrinsics", "timestamps")
OPTIONAL_KEYS = ("joints", "camera_to_world", "rgb", "meta")
FILE_KEYS = ("format_version", *REQUIRED_KEYS, *OPTIONAL_KEYS)
DEFAULT_FPS = 30.0
MAX_RECORDING_BYTES = 8 * 2**30  # the arrays of one recording, decompressed (module docstring)
RIGID_TOLERANCE = 1e-6  # on |R^T R - I| and on the last row of camera_to_world

_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # what np.load takes for an .npz
_INTRINSICS_NAMES = ("fx", "fy", "cx", "cy")


class RecordingError(TeleopError):
    """A recording that breaks the format; the message is one line naming file, key, frame."""


@dataclass(frozen=True, eq=False)
class Recording:
    """One recording in memory, with the arrays of the file format (see the module docstring).

    ``eq=False``: arrays have no single truth value, so compare the fields instead.
    """

    depth: np.ndarray
    intrinsics: np.ndarray
    timestamps: np.ndarray
    joints: np.ndarray | None = None
    camera_to_world: np.ndarray | None = None
    rgb: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def frames(self) -> int:
        """T, the number of frames."""
        return int(self.depth.shape[0])

    @property
    def fps(self) -> float | None:
        """Frames per second from the median timestamp step; None for a single frame."""
        if self.frames < 2:
            return None
        return float(1.0 / np.median(np.diff(self.timestamps)))

    def intrinsics_obj(self) -> Intrinsics:
        """The camera of the depth frames (of a validated recording)."""
        _, height, width = self.depth.shape
        return Intrinsics.from_array(self.intrinsics, width=width, height=height)

    def present_keys(self) -> list[str]:
        """The keys a saved file holds besides ``format_version``, in file order."""
        optional = [k for k in ("joints", "camera_to_world", "rgb") if getattr(self, k) is not None]
        return [*REQUIRED_KEYS, *optional, *(["meta"] if self.meta else [])]

    def validate(self, source: str = "recording") -> None:
        """Raise ``RecordingError`` (message starting with ``source``) unless this follows the
        format."""
        t, h, w = _check_depth(self.depth, source)
        _check_intrinsics(self.intrinsics, w, h, source)
        _check_timestamps(self.timestamps, t, source)
        if self.joints is not None:
            _check_array(self.joints, "joints", np.float32, (t, 21, 3), "(T, 21, 3)", source)
            _check_finite_frames(self.joints, "joints", source)
        if self.camera_to_world is not None:
            _check_rigid(self.camera_to_world, source)
        if self.rgb is not None:
            _check_array(self.rgb, "rgb", np.uint8, (t, h, w, 3), "(T, H, W, 3)", source)
        _meta_json(self.meta, source)


def load_recording(path: str | os.PathLike, max_bytes: int = MAX_RECORDING_BYTES) -> Recording:
    """Read and validate a ``recording.npz`` or a folder of 16-bit depth PNGs whose arrays take
    at most ``max_bytes`` in memory (checked before decompressing: module docstring)."""
    path = Path(path)
    if path.is_dir():
        return _load_png_folder(path, max_bytes)
    arrays = _read_npz(path, max_bytes)
    source = str(path)
    _check_format_version(arrays.pop("format_version"), source)
    meta = _parse_meta(arrays.pop("meta"), source) if "meta" in arrays else {}
    rec = Recording(**arrays, meta=meta)
    rec.validate(source)
    return rec


def save_recording(rec: Recording, path: str | os.PathLike) -> None:
    """Validate ``rec``, then write it to ``path`` atomically, compressed, reproducibly."""
    path = Path(path)
    rec.validate(str(path))
    arrays = {"format_version": np.array(FORMAT_VERSION)}
    arrays.update({k: getattr(rec, k) for k in rec.present_keys() if k != "meta"})
    if rec.meta:
        arrays["meta"] = np.array(_meta_json(rec.meta, str(path)))
    try:
        write_npz(path, arrays, compress=True)
    except EstimatorError as e:
        raise RecordingError(str(e)) from None
    except OSError as e:
        raise RecordingError(f"cannot write {path}: {e.strerror or e}") from None


def first_object_pose(meta: dict, source: str = "recording") -> np.ndarray | None:
    """The object's first recorded pose (x, y, z, qw, qx, qy, qz) from ``meta``: the first of
    ``object_poses``, else ``object.pose``; None when there is neither. A malformed one is a
    ``TeleopError`` naming ``source``."""
    poses = meta.get("object_poses")
    entry = meta.get("object")
    if poses is not None and poses != []:
        key, pose = "object_poses[0]", poses[0] if isinstance(poses, list) else poses
    elif isinstance(entry, dict) and entry.get("pose") is not None:
        key, pose = "object.pose", entry["pose"]
    else:
        return None
    if not _is_pose(pose):
        raise TeleopError(
            one_line(
                f"{source}: meta: {key} must be 7 finite numbers (x, y, z, "
                f"qw, qx, qy, qz), got {str(pose)[:80]}"
            )
        )
    return np.asarray(pose, dtype=np.float64)


def _is_pose(pose) -> bool:
    return isinstance(pose, list) and len(pose) == 7 and all(map(is_finite_number, pose))


def object_poses(meta: dict, frames: int) -> np.ndarray | None:
    """The object's recorded pose in each of ``frames`` frames (``meta["object_poses"]``,
    quaternions normalised), or None when the recording has none that fit: one pose per frame,
    each 7 finite numbers with a non-zero quaternion."""
    poses = meta.get("object_poses")
    if not (isinstance(poses, list) and len(poses) == frames and all(map(_is_pose, poses))):
        return None
    poses = np.asarray(poses, dtype=np.float64)
    norms = np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    if not (norms > 1e-9).all():
        return None
    return np.c_[poses[:, :3], poses[:, 3:] / norms]


def recorded_object(meta: dict, mesh: str | None = None) -> SynthObject | None:
    """The recording's object: ``mesh`` (a file the user named) if given, else the procedural
    object named in ``meta``, else None (the robot then grasps at nothing). A mesh that cannot be
    read is a ``TeleopError``."""
    from estimator.objects import ObjectLibrary, load_object  # trimesh: only when asked

    if mesh is not None:
        try:
            return load_object(None, mesh)
        except EstimatorError as e:
            raise TeleopError(str(e)) from None
    entry = meta.get("object")
    name = entry.get("name") if isinstance(entry, dict) else None
    if not name or entry.get("category") == "mesh":
        return None  # a mesh object needs --object-mesh: a recording never names files to read
    library = ObjectLibrary.procedural()
    return library.get(name) if name in library.names() else None


def mesh_identity(path: str | Path) -> dict:
    """What a run records of its ``--object-mesh`` file: absolute path and SHA-256."""
    path = Path(path).resolve()
    return {"path": str(path), "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}


# --- validation ---------------------------------------------------------------------------


def _fail(source: str, key: str, message: str) -> NoReturn:
    raise RecordingError(f"{source}: {key}: {message}")


def _check_type(value, key: str, dtype, source: str) -> None:
    if not isinstance(value, np.ndarray):
        _fail(source, key, f"expected a numpy array, got {type(value).__name__}")
    if value.dtype != np.dtype(dtype):
        _fail(source, key, f"expected dtype {np.dtype(dtype)}, got {value.dtype}")


def _check_array(value, key: str, dtype, shape: tuple[int, ...], spec: str, source: str) -> None:
    _check_type(value, key, dtype, source)
    if value.shape != shape:
        _fail(source, key, f"expected shape {spec} = {shape}, got {value.shape}")


def _check_finite_frames(values: np.ndarray, key: str, source: str) -> None:
    bad = np.flatnonzero(~np.isfinite(values.reshape(len(values), -1)).all(axis=1))
    if bad.size:
        _fail(source, key, f"non-finite value at frame {bad[0]}")


def _check_depth(depth, source: str) -> tuple[int, int, int]:
    _check_type(depth, "depth", np.uint16, source)
    if depth.ndim != 3:
        _fail(source, "depth", f"expected shape (T, H, W), got {depth.shape}")
    t, h, w = depth.shape
    if t == 0:
        _fail(source, "depth", "zero frames")
    if h == 0 or w == 0:
        _fail(source, "depth", f"empty image of {h}x{w} (H x W) pixels")
    return t, h, w


def _check_intrinsics(intrinsics, width: int, height: int, source: str) -> None:
    _check_array(intrinsics, "intrinsics", np.float64, (4,), "(4,) fx, fy, cx, cy", source)
    values = dict(zip(_INTRINSICS_NAMES, intrinsics.tolist(), strict=True))
    for name, value in values.items():
        if not np.isfinite(value):
            _fail(source, "intrinsics", f"{name} is {value}")
    for name in ("fx", "fy"):
        if values[name] <= 0:
            _fail(source, "intrinsics", f"{name} must be > 0, got {values[name]}")
    for name, size, side in (("cx", width, "width"), ("cy", height, "height")):
        if not -0.5 <= values[name] <= size - 0.5:
            _fail(
                source,
                "intrinsics",
                f"{name} = {values[name]} lies outside the image "
                f"(-0.5 to {size - 0.5} for {side} {size})",
            )


def _check_timestamps(timestamps, frames: int, source: str) -> None:
    _check_array(timestamps, "timestamps", np.float64, (frames,), "(T,)", source)
    _check_finite_frames(timestamps, "timestamps", source)
    bad = np.flatnonzero(np.diff(timestamps) <= 0)
    if bad.size:
        i = bad[0] + 1
        _fail(
            source,
            "timestamps",
            f"not strictly increasing at frame {i} ({timestamps[i]} after {timestamps[i - 1]})",
        )


def _check_rigid(transform, source: str) -> None:
    key = "camera_to_world"
    _check_array(transform, key, np.float64, (4, 4), "(4, 4)", source)
    if not np.isfinite(transform).all():
        _fail(source, key, "non-finite values")
    if np.abs(transform[3] - [0.0, 0.0, 0.0, 1.0]).max() > RIGID_TOLERANCE:
        _fail(source, key, f"last row must be 0 0 0 1, got {transform[3].tolist()}")
    rotation = transform[:3, :3]
    error = np.abs(rotation.T @ rotation - np.eye(3)).max()
    if error > RIGID_TOLERANCE:
        _fail(source, key, f"not rigid: rotation not orthonormal (max |R^T R - I| = {error:.3g})")
    if np.linalg.det(rotation) < 0:
        _fail(source, key, "not rigid: rotation has det -1 (a reflection), expected +1")


def _meta_json(meta, source: str) -> str:
    """``meta`` as the JSON text a file stores; it must read back equal."""
    if not isinstance(meta, dict):
        _fail(source, "meta", f"expected a dict (a JSON object), got {type(meta).__name__}")
    try:
        text = json.dumps(meta, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as e:
        _fail(source, "meta", f"not JSON-serialisable ({e})")
    if json.loads(text) != meta:
        _fail(
            source, "meta", "does not read back equal from JSON (keys must be str, sequences lists)"
        )
    return text


# --- reading ------------------------------------------------------------------------------


def _read_npz(path: Path, max_bytes: int) -> dict[str, object]:
    """Every member of the archive at ``path``, after checking its keys and sizes."""
    source = str(path)
    try:
        with path.open("rb") as f:
            if f.read(4) not in _ZIP_MAGIC:
                raise RecordingError(f"{source}: not an .npz archive (no zip file)")
            f.seek(0)
            _check_sizes(f, source, max_bytes)
            f.seek(0)
            with np.load(f, allow_pickle=False) as z:
                keys = list(z.files)
                unknown = [k for k in keys if k not in FILE_KEYS]
                if unknown:
                    plural = "s" if len(unknown) > 1 else ""
                    raise RecordingError(
                        f"{source}: unknown key{plural} {', '.join(map(repr, unknown))} "
                        f"(a recording holds {', '.join(FILE_KEYS)})"
                    )
                for key in ("format_version", *REQUIRED_KEYS):
                    if key not in keys:
                        raise RecordingError(f"{source}: missing key '{key}'")
                return {k: _read_member(z, k, source) for k in keys}
    except FileNotFoundError:
        raise RecordingError(f"{source}: no such file or folder") from None
    except ARCHIVE_ERRORS as e:
        raise RecordingError(f"{source}: not a readable .npz archive ({e})") from None


def _size(nbytes: int) -> str:
    if nbytes >= 2**30:
        return f"{nbytes / 2**30:.3g} GiB"
    return f"{nbytes / 2**20:.3g} MiB" if nbytes >= 2**20 else f"{nbytes} bytes"


def _check_sizes(f, source: str, max_bytes: int) -> None:
    """Refuse an archive whose ``.npy`` members would take more than ``max_bytes`` in all once
    read; only each member's header (its shape and dtype) is decompressed."""
    total = 0
    with zipfile.ZipFile(f) as zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                continue  # not an array: np.load's keys, refused as unknown
            key = info.filename[: -len(".npy")]
            try:
                with zf.open(info) as member:
                    version = np.lib.format.read_magic(member)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(member)
                    elif version == (2, 0):
                        shape, _, dtype = np.lib.format.read_array_header_2_0(member)
                    else:
                        _fail(
                            source,
                            key,
                            f".npy format version {version[0]}.{version[1]} is "
                            "not read (1.0 or 2.0)",
                        )
            except ARCHIVE_ERRORS as e:
                _fail(source, key, f"cannot be read ({e})")
            nbytes = math.prod(shape) * dtype.itemsize
            total += nbytes
            if total > max_bytes:
                _fail(
                    source,
                    key,
                    f"{dtype} of shape {shape} would take {_size(nbytes)} "
                    f"decompressed ({_size(total)} with the keys before it): over "
                    f"the cap of {_size(max_bytes)} for a recording",
                )


def _read_member(z, key: str, source: str):
    try:
        return z[key]
    except (MemoryError, *ARCHIVE_ERRORS) as e:
        # Object arrays land here: np.load refuses to unpickle them with ValueError.
        _fail(source, key, f"cannot be read ({e})")


def _check_format_version(value, source: str) -> None:
    if not (
        isinstance(value, np.ndarray)
        and value.shape == ()
        and np.issubdtype(value.dtype, np.integer)
    ):
        _fail(source, "format_version", f"expected a 0-d integer, got {_describe(value)}")
    if int(value) != FORMAT_VERSION:
        _fail(
            source,
            "format_version",
            f"unsupported version {int(value)} (this reader knows {FORMAT_VERSION})",
        )


def _parse_meta(value, source: str) -> dict:
    if not (isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind == "U"):
        _fail(source, "meta", f"expected a 0-d unicode string of JSON, got {_describe(value)}")
    try:
        meta = json.loads(value.item())
    except (ValueError, RecursionError) as e:
        _fail(source, "meta", f"not valid JSON ({e})")
    if not isinstance(meta, dict):
        _fail(source, "meta", f"expected a JSON object, got {type(meta).__name__}")
    return meta


def _describe(value) -> str:
    if isinstance(value, np.ndarray):
        return f"dtype {value.dtype} of shape {value.shape}"
    return type(value).__name__


def _load_png_folder(folder: Path, max_bytes: int) -> Recording:
    spec = _read_intrinsics_json(folder / "intrinsics.json")
    pngs = sorted(folder.glob("*.png"))
    if not pngs:
        raise RecordingError(f"{folder}: no *.png depth frames")
    first = _read_png(pngs[0])
    if first.nbytes * len(pngs) > max_bytes:
        raise RecordingError(
            f"{folder}: {len(pngs)} frames of {first.shape[1]}x{first.shape[0]} "
            f"would take {_size(first.nbytes * len(pngs))}: over the cap of "
            f"{_size(max_bytes)} for a recording"
        )
    frames = [first]
    for png in pngs[1:]:
        frame = _read_png(png)
        if frame.shape != first.shape:
            raise RecordingError(
                f"{png}: size {frame.shape[1]}x{frame.shape[0]} (W x H) differs "
                f"from {first.shape[1]}x{first.shape[0]} of {pngs[0].name}"
            )
        frames.append(frame)
    times = folder / "timestamps.txt"
    if times.exists():
        if "fps" in spec:
            raise RecordingError(
                f"{folder}: both timestamps.txt and fps in intrinsics.json; give one"
            )
        timestamps = _read_timestamps(times, len(pngs))
    else:
        timestamps = np.arange(len(pngs), dtype=np.float64) / spec.get("fps", DEFAULT_FPS)
    rec = Recording(
        depth=np.stack(frames),
        intrinsics=np.array([spec[k] for k in _INTRINSICS_NAMES], dtype=np.float64),
        timestamps=timestamps,
    )
    rec.validate(str(folder))
    return rec


def _read_intrinsics_json(path: Path) -> dict[str, float]:
    try:
        spec = json.loads(path.read_text())
    except FileNotFoundError:
        raise RecordingError(f"{path.parent}: missing intrinsics.json for the PNG frames") from None
    except (OSError, ValueError) as e:
        raise RecordingError(f"{path}: not readable JSON ({e})") from None
    except RecursionError:
        raise RecordingError(f"{path}: not readable JSON (nested too deeply)") from None
    if not isinstance(spec, dict):
        raise RecordingError(f"{path}: expected a JSON object, got {type(spec).__name__}")
    allowed = (*_INTRINSICS_NAMES, "fps")
    for key in spec:
        if key not in allowed:
            raise RecordingError(f"{path}: unknown key '{key}' (allowed: {', '.join(allowed)})")
    for key in _INTRINSICS_NAMES:
        if key not in spec:
            raise RecordingError(f"{path}: missing key '{key}'")
    numbers = {}
    for key, value in spec.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise RecordingError(f"{path}: {key}: expected a number, got {value!r}")
        try:
            numbers[key] = float(value)
        except OverflowError:  # an integer of hundreds of digits
            raise RecordingError(
                f"{path}: {key}: an integer of {len(str(value))} digits is out of range"
            ) from None
    if "fps" in numbers and not (np.isfinite(numbers["fps"]) and numbers["fps"] > 0):
        raise RecordingError(f"{path}: fps: expected a positive number, got {numbers['fps']}")
    return numbers


def _read_png(path: Path) -> np.ndarray:
    try:
        with Image.open(path) as img:
            if img.mode != "I;16":
                raise RecordingError(
                    f"{path}: not a 16-bit depth PNG (Pillow mode {img.mode}, expected I;16)"
                )
            return np.array(img, dtype=np.uint16)
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as e:
        raise RecordingError(f"{path}: not a readable PNG ({e})") from None


def _read_timestamps(path: Path, frames: int) -> np.ndarray:
    try:
        lines = path.read_text().splitlines()
    except (OSError, ValueError) as e:
        raise RecordingError(f"{path}: not readable ({e})") from None
    values = []
    for number, line in enumerate(lines, start=1):
        if line.strip():
            try:
                values.append(float(line))
            except ValueError:
                raise RecordingError(f"{path}: line {number}: not a number: {line!r}") from None
    if len(values) != frames:
        raise RecordingError(f"{path}: {len(values)} timestamps for {frames} PNG frames")
    return np.array(values, dtype=np.float64)


# --- command line -------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    """``check FILE``: print a one-line JSON summary of a valid recording."""
    parser = ArgumentParser(prog="python -m teleop.recording", description="Recording files.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)
    check = sub.add_parser("check", help="validate; print a one-line JSON summary")
    check.add_argument("path", metavar="FILE", help="recording.npz or a folder of depth PNGs")
    args = parser.parse_args(argv)
    rec = load_recording(args.path)
    fps = rec.fps
    print(
        json.dumps(
            {
                "path": args.path,
                "frames": rec.frames,
                "height": rec.depth.shape[1],
                "width": rec.depth.shape[2],
                "fps": None if fps is None else round(fps, 3),
                "keys": rec.present_keys(),
            }
        )
    )
    return 0


__all__ = [
    "FORMAT_VERSION",
    "MAX_RECORDING_BYTES",
    "Recording",
    "RecordingError",
    "first_object_pose",
    "load_recording",
    "recorded_object",
    "save_recording",
]


if __name__ == "__main__":
    from teleop.cli import run

    sys.exit(run(main))
