"""What every dataset reader shares: the ``Frame`` it yields, the ``Reader`` base, the file
helpers (16-bit depth PNGs, finite numbers and text with the file and line at fault, the note
for frames a reader leaves out) and mirroring.

Mirroring (``mirror_frame``, EgoDexter's left hands -> the project's right hand): the image is
flipped about its vertical centre line, column u -> u' = W - 1 - u, with the intrinsics kept;
a camera point (x, y, z) that projects to u = fx x / z + cx maps to the point that projects to
u' at the same depth: x' = ((W - 1 - u) - cx) z / fx = (W - 1 - 2 cx) z / fx - x, y' = y,
z' = z. This is an involution (applying it twice is the identity) and consistent with
back-projecting the flipped image with the same intrinsics, but not a rigid reflection unless
cx = (W - 1) / 2: with SynthHands' cx it shears x by k = (W - 1 - 2 cx) / fx = 0.035 of z,
so lengths of bones with a depth extent change by up to 3.5 % of that extent. Map predictions
back with the same function before scoring against unmirrored labels.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Final, NamedTuple

import numpy as np

from estimator.camera import Intrinsics
from estimator.errors import EstimatorError

MM: Final = 1e-3  # metres per millimetre
_PNG_SIGNATURE: Final = b"\x89PNG\r\n\x1a\n"
_COLOUR_TYPES: Final = {0: "grey", 2: "RGB", 3: "palette", 4: "grey+alpha", 6: "RGBA"}


class Frame(NamedTuple):
    """One depth frame with its labels."""

    depth_m: np.ndarray  # (H, W) float32 metres, 0 = no reading
    intrinsics: Intrinsics
    joints: np.ndarray  # (21, 3) float32 metres, camera frame, NaN rows = not annotated
    name: str  # the source frame (path relative to the dataset root), for messages
    kind: str  # "clean" or "interacting"

    @property
    def annotated(self) -> np.ndarray:
        """(21,) bool: joints with a label."""
        return np.isfinite(self.joints).all(axis=1)


class Reader:
    """What the readers share: ``frames()``, ``len()``, iteration."""

    dataset: str = ""
    root: Path
    intrinsics: Intrinsics
    # What the reader found on disk but leaves out (frames of half a pair, sequences not
    # found), one line each; ``convert`` says them on stderr and keeps them in the manifest.
    notes: tuple[str, ...] = ()

    def frames(self) -> Iterator[Frame]:
        raise NotImplementedError

    def __iter__(self) -> Iterator[Frame]:
        return self.frames()

    def __len__(self) -> int:
        raise NotImplementedError

    def options(self) -> dict:
        """The reader's settings, for manifests."""
        return {}


def read_depth_png(
    path: str | os.PathLike, scale: float = MM, shape: tuple[int, int] | None = None
) -> np.ndarray:
    """A single-channel 16-bit PNG -> (H, W) float32 metres (stored value * ``scale``).

    Raises:
        EstimatorError: naming the file when it is missing, not a PNG, not 16-bit grey, or
            not of ``shape`` (H, W).
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(33)
    except FileNotFoundError:
        raise EstimatorError(f"{path}: no such depth image") from None
    except OSError as e:
        raise EstimatorError(f"{path}: cannot read depth image ({e.strerror or e})") from None
    if len(head) < 33 or not head.startswith(_PNG_SIGNATURE) or head[12:16] != b"IHDR":
        raise EstimatorError(f"{path}: not a PNG file")
    bits, colour = head[24], head[25]
    if bits != 16 or colour != 0:
        raise EstimatorError(
            f"{path}: depth must be a single-channel 16-bit PNG, this one is "
            f"{bits}-bit {_COLOUR_TYPES.get(colour, f'type {colour}')}"
        )
    from PIL import Image

    try:
        with Image.open(path) as im:
            arr = np.asarray(im)
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as e:
        raise EstimatorError(f"{path}: unreadable PNG ({e})") from None
    if arr.ndim != 2:
        raise EstimatorError(f"{path}: depth must be a single-channel image, got {arr.shape}")
    if shape is not None and arr.shape != tuple(shape):
        raise EstimatorError(
            f"{path}: depth image is {arr.shape[1]}x{arr.shape[0]}, expected {shape[1]}x{shape[0]}"
        )
    return arr.astype(np.float32) * np.float32(scale)


def parse_numbers(tokens: list[str], where: str) -> np.ndarray:
    """Text tokens -> float64 array; ``where`` ("file:line") names the place of a bad one.
    Only finite numbers are accepted: ``nan``, ``inf`` or a number too large for a float is an
    error too (the datasets mark a missing joint otherwise, never with NaN)."""
    try:
        values = np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        bad = next(t for t in tokens if not _is_number(t))
        raise EstimatorError(f"{where}: not a number: {bad!r}") from None
    finite = np.isfinite(values)
    if not finite.all():
        bad = tokens[int(np.flatnonzero(~finite)[0])]
        raise EstimatorError(f"{where}: not a finite number: {bad!r}")
    return values


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_text(path: Path, what: str) -> str:
    """A text file's contents; a missing or unreadable file is an ``EstimatorError``."""
    try:
        return path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise EstimatorError(f"{path}: no such {what}") from None
    except OSError as e:
        raise EstimatorError(f"{path}: cannot read {what} ({e.strerror or e})") from None


def mirror_joints(joints: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Joints (..., 3) of a horizontally flipped image (module docstring): x' = (W - 1 - 2 cx)
    z / fx - x, y and z kept; NaN stays NaN. Its own inverse."""
    j = np.asarray(joints, dtype=np.float64).copy()
    k = (intrinsics.width - 1 - 2.0 * intrinsics.cx) / intrinsics.fx
    j[..., 0] = k * j[..., 2] - j[..., 0]
    return j.astype(np.float32)


def mirror_frame(frame: Frame) -> Frame:
    """The frame seen in a mirror: image columns reversed (u' = W - 1 - u), same intrinsics,
    joints by ``mirror_joints``; a left hand becomes a right hand."""
    return frame._replace(
        depth_m=np.ascontiguousarray(frame.depth_m[:, ::-1]),
        joints=mirror_joints(frame.joints, frame.intrinsics),
    )


def left_out(paths: list[Path], root: Path, what: str) -> str:
    """A note for ``Reader.notes``: how many frames are left out for ``what``, naming the
    first file (relative to ``root``)."""
    n = len(paths)
    first = paths[0].relative_to(root).as_posix()
    return f"{n} frame{'s' if n != 1 else ''} left out: {what} (first: {first})"


__all__ = [
    "MM",
    "Frame",
    "Reader",
    "left_out",
    "mirror_frame",
    "mirror_joints",
    "parse_numbers",
    "read_depth_png",
    "read_text",
]
