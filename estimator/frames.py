"""Depth frames from a file, for ``python -m estimator.infer``: the depth and intrinsics of a
recording (the format ``teleop/recording.py`` owns, docs/formats.md), read without teleop.

    frames = read_frames("rec.npz")        # or a folder of 16-bit depth PNGs
    frames.depth                           # uint16 (T, H, W) millimetres, 0 = no reading
    frames.intrinsics                      # estimator.camera.Intrinsics

- A recording ``.npz``: its ``depth`` (``uint16`` (T, H, W)) and ``intrinsics`` (fx, fy, cx, cy)
  and, when present, ``timestamps`` (T,); its other keys are not read here.
- A folder: its ``*.png`` files in name order (Pillow mode ``I;16``, one size) and its
  ``intrinsics.json`` ``{"fx", "fy", "cx", "cy"}`` (an ``"fps"`` beside them is allowed and
  unused).

Every problem is one ``EstimatorError`` naming the file and the key; nothing is unpickled.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimator.camera import Intrinsics
from estimator.errors import EstimatorError
from estimator.io import read_npz

INTRINSICS_KEYS = ("fx", "fy", "cx", "cy")


@dataclass
class Frames:
    depth: np.ndarray  # uint16 (T, H, W), millimetres, 0 = no reading
    intrinsics: Intrinsics
    timestamps: np.ndarray | None  # float64 (T,) seconds, where the file has them
    names: list[str] | None  # the PNG files, for a folder

    def __len__(self) -> int:
        return len(self.depth)


def read_frames(path: str | os.PathLike) -> Frames:
    """The frames of a recording ``.npz`` or a folder of depth PNGs (module docstring)."""
    path = Path(path)
    if path.is_dir():
        return _read_folder(path)
    if not path.exists():
        raise EstimatorError(f"{path}: no such recording or folder")
    arrays = read_npz(path)
    for key in ("depth", "intrinsics"):
        if key not in arrays:
            raise EstimatorError(f"{path}: no {key!r} (a recording has depth and intrinsics)")
    depth = arrays["depth"]
    if depth.dtype != np.uint16 or depth.ndim != 3 or 0 in depth.shape:
        raise EstimatorError(
            f"{path}: 'depth' must be uint16 (T, H, W) millimetres, got {depth.dtype} {depth.shape}"
        )
    intrinsics = _intrinsics(path, "intrinsics", arrays["intrinsics"], depth.shape)
    timestamps = arrays.get("timestamps")
    if timestamps is not None:
        if (
            timestamps.dtype.kind not in "fiu"
            or timestamps.shape != (len(depth),)
            or not np.isfinite(timestamps).all()
        ):
            raise EstimatorError(
                f"{path}: 'timestamps' must be {len(depth)} finite numbers, "
                f"got {timestamps.dtype} {timestamps.shape}"
            )
        timestamps = timestamps.astype(np.float64)
    return Frames(depth, intrinsics, timestamps, None)


def _intrinsics(source, key: str, values, shape: tuple[int, ...]) -> Intrinsics:
    values = np.asarray(values)
    if values.dtype.kind not in "fiu" or values.shape != (4,):
        raise EstimatorError(
            f"{source}: {key!r} must be 4 numbers fx, fy, cx, cy, got {values.dtype} {values.shape}"
        )
    try:
        return Intrinsics.from_array(values, shape[2], shape[1])
    except EstimatorError as e:
        raise EstimatorError(f"{source}: {key}: {e}") from None


def _read_folder(folder: Path) -> Frames:
    from PIL import Image

    spec_file = folder / "intrinsics.json"
    try:
        spec = json.loads(spec_file.read_text())
    except FileNotFoundError:
        raise EstimatorError(f"{folder}: no intrinsics.json beside the PNG frames") from None
    except (OSError, ValueError, RecursionError) as e:
        raise EstimatorError(f"{spec_file}: not readable JSON ({str(e)[:200]})") from None
    if not isinstance(spec, dict):
        raise EstimatorError(f"{spec_file}: expected a JSON object, got {type(spec).__name__}")
    for key in INTRINSICS_KEYS:
        value = spec.get(key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise EstimatorError(f"{spec_file}: {key!r} must be a number, got {str(value)[:40]!r}")
    pngs = sorted(folder.glob("*.png"))
    if not pngs:
        raise EstimatorError(f"{folder}: no *.png depth frames")
    frames = []
    for png in pngs:
        try:
            with Image.open(png) as img:
                if img.mode != "I;16":
                    raise EstimatorError(
                        f"{png}: not a 16-bit depth PNG (Pillow mode {img.mode}, expected I;16)"
                    )
                frame = np.array(img, dtype=np.uint16)
        except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as e:
            raise EstimatorError(f"{png}: not a readable PNG ({str(e)[:200]})") from None
        if frames and frame.shape != frames[0].shape:
            raise EstimatorError(
                f"{png}: size {frame.shape[1]}x{frame.shape[0]} (W x H) differs "
                f"from {frames[0].shape[1]}x{frames[0].shape[0]} of "
                f"{pngs[0].name}"
            )
        frames.append(frame)
    depth = np.stack(frames)
    try:
        values = np.array([float(spec[k]) for k in INTRINSICS_KEYS])
    except OverflowError:
        raise EstimatorError(f"{spec_file}: a number out of range") from None
    intrinsics = _intrinsics(spec_file, "intrinsics", values, depth.shape)
    return Frames(depth, intrinsics, None, [p.name for p in pngs])


__all__ = ["Frames", "read_frames"]
