"""Readers for the paper's real datasets as their files lie on disk, and their conversion to
shards of the synthetic contract (``python -m estimator.datasets convert --help``).

Readers (one module each; facts from the public loaders, see ``/work/shared/DATASETS.md``):

=================  ===========================================  =========================
reader             frames                                       kind
=================  ===========================================  =========================
``SynthHands``     ``ROOT/{male,female}_{noobject,object}/...``  clean / interacting
``Hands2017``      ``ROOT/training/images/image_D*.png``        clean
``EgoDexter``      ``ROOT/data/{Desk,Fruits,Rotunda}/depth/``   interacting (tips only)
=================  ===========================================  =========================

Every reader yields ``Frame``: depth in metres (H, W) float32 (0 = no reading), the depth
camera's ``Intrinsics``, joints (21, 3) float32 metres in the OpenCV camera frame and the
project's joint order (``estimator.skeleton``), NaN rows for joints the dataset does not
annotate. Depth files are single-channel 16-bit PNGs in millimetres (``depth_scale``, metres
per stored unit, 0.001 by default, is an option because SynthHands' encoding is unconfirmed);
anything else is an ``EstimatorError`` naming the file.

Mirroring (``mirror_frame``, EgoDexter's left hands -> the project's right hand): the image is
flipped about its vertical centre line, column u -> u' = W - 1 - u, with the intrinsics kept;
a camera point (x, y, z) that projects to u = fx x / z + cx maps to the point that projects to
u' at the same depth: x' = ((W - 1 - u) - cx) z / fx = (W - 1 - 2 cx) z / fx - x, y' = y,
z' = z. This is an involution (applying it twice is the identity) and consistent with
back-projecting the flipped image with the same intrinsics, but not a rigid reflection unless
cx = (W - 1) / 2: with SynthHands' cx it shears x by k = (W - 1 - 2 cx) / fx = 0.035 of z,
so lengths of bones with a depth extent change by up to 3.5 % of that extent. Map predictions
back with the same function before scoring against unmirrored labels.

Converted shards (``convert``) follow the shard format of ``estimator.shards`` (its docstring
has the table of keys): the keys every shard holds, and those of real data (``joint_valid``,
``frame_names``, ``source``, ``mirrored``, ``clean_points_placeholder``); ``joints`` has NaN
rows for joints the dataset does not annotate.

Real data has no clean cloud of an interacting hand, but ``estimator.pools.load_pools``
refuses interacting shards without ``clean_points``; so interacting shards carry the input
cloud as a placeholder and ``clean_points_placeholder = True``, which ``load_pools`` reads:
those samples get zero reconstruction weight in training (pose and KL only), as
``--no-interacting-reconstruction`` gives every interacting sample.
The synthetic keys real data lacks (shape, angles, wrist_pose, family, blend_family, blend,
view, family_names, shape_names, angle_names, is_object and the object keys) are omitted:
neither ``load_pools`` nor ``estimator.evaluate`` reads them. ``manifest.json`` describes the
source, options and counts. EgoDexter shards (NaN joints but the tips) are for
``estimator.evaluate``, which scores annotated joints only; training on them gives NaN losses.

Without converting by hand: ``resolve("synthhands:/data/SynthHands_Release")`` (also
``hands2017:`` and ``egodexter:``; what ``--data`` of ``estimator.train`` and
``estimator.evaluate`` pass through it) converts the dataset with the defaults above once, into
``$AAE_DATA_CACHE`` (default ``~/.cache/aae-teleop/datasets``), a folder named by the dataset
and a hash of its absolute root, written whole or not at all; later calls reuse it. Any other
string is returned as it is (a shard folder).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Final, NamedTuple

import numpy as np

from estimator.camera import Intrinsics
from estimator.errors import EstimatorError
from estimator.preprocess import CropConfig

MM: Final = 1e-3  # metres per millimetre
KINDS: Final = ("clean", "interacting")
CENTER_MODES: Final = ("auto", "joints", "detect")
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

    def frames(self) -> Iterator[Frame]:
        raise NotImplementedError

    def __iter__(self) -> Iterator[Frame]:
        return self.frames()

    def __len__(self) -> int:
        raise NotImplementedError

    def options(self) -> dict:
        """The reader's settings, for manifests."""
        return {}


def read_depth_png(path: str | os.PathLike, scale: float = MM,
                   shape: tuple[int, int] | None = None) -> np.ndarray:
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
        raise EstimatorError(f"{path}: depth must be a single-channel 16-bit PNG, this one is "
                             f"{bits}-bit {_COLOUR_TYPES.get(colour, f'type {colour}')}")
    from PIL import Image

    try:
        with Image.open(path) as im:
            arr = np.asarray(im)
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as e:
        raise EstimatorError(f"{path}: unreadable PNG ({e})") from None
    if arr.ndim != 2:
        raise EstimatorError(f"{path}: depth must be a single-channel image, got {arr.shape}")
    if shape is not None and arr.shape != tuple(shape):
        raise EstimatorError(f"{path}: depth image is {arr.shape[1]}x{arr.shape[0]}, expected "
                             f"{shape[1]}x{shape[0]}")
    return arr.astype(np.float32) * np.float32(scale)


def parse_numbers(tokens: list[str], where: str) -> np.ndarray:
    """Text tokens -> float64 array; ``where`` ("file:line") names the place of a bad one."""
    try:
        return np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        bad = next(t for t in tokens if not _is_number(t))
        raise EstimatorError(f"{where}: not a number: {bad!r}") from None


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
    return frame._replace(depth_m=np.ascontiguousarray(frame.depth_m[:, ::-1]),
                          joints=mirror_joints(frame.joints, frame.intrinsics))


def frame_center(frame: Frame, mode: str = "auto") -> np.ndarray | None:
    """The crop centre for ``frame``: the mean of its true joints ("joints": of the annotated
    ones), None to let ``hand_points`` find the nearest blob ("detect"); "auto" is "joints"
    when all 21 are annotated, else "detect"."""
    if mode not in CENTER_MODES:
        raise EstimatorError(f"unknown centre mode {mode!r}; use {', '.join(CENTER_MODES)}")
    ok = frame.annotated
    if mode == "detect" or not ok.any() or (mode == "auto" and not ok.all()):
        return None
    return frame.joints[ok].astype(np.float64).mean(axis=0)


# ---------------------------------------------------------------------------------------------
# Conversion to shards.


class ConvertResult(NamedTuple):
    out: Path
    frames: int  # frames read
    written: dict[str, int]  # samples by kind
    skipped: dict[str, int]  # "no_annotation", "no_hand"
    shards: list[str]


def _frame_rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def convert(reader: Reader, out: str | os.PathLike, *, points: int = 1024,
            limit: int | None = None, seed: int = 0, shard_size: int = 250,
            center: str = "auto", clean_placeholder: bool = True,
            crop: CropConfig | None = None, progress: bool = True) -> ConvertResult:
    """Write the first ``limit`` frames of ``reader`` (all when None) to ``out`` as shards.

    Each frame is cut out by ``estimator.preprocess.hand_points`` around ``frame_center``
    (``center`` mode) and ``points`` of its points are drawn by ``sample_indices`` with a
    generator seeded by (``seed``, frame index), so the bytes depend only on the inputs.
    Frames without any annotated joint, or where no hand is found, are skipped and counted.
    One shard series per kind; ``clean_placeholder`` adds the input cloud as
    ``clean_points`` to interacting shards (module docstring). ``out`` must hold no shards.
    """
    from tqdm import tqdm

    from estimator.io import ensure_writable_dir, write_json, write_npz
    from estimator.preprocess import hand_points, sample_indices
    from estimator.shards import MANIFEST, SHARD_FORMAT_VERSION, list_shards, shard_name

    for name, value in (("points", points), ("shard_size", shard_size)):
        if not isinstance(value, int) or value <= 0:
            raise EstimatorError(f"{name} must be a positive integer, got {value!r}")
    crop = CropConfig() if crop is None else crop
    if center not in CENTER_MODES:
        raise EstimatorError(f"unknown centre mode {center!r}; use {', '.join(CENTER_MODES)}")
    out = ensure_writable_dir(out)
    if list_shards(out) or (out / MANIFEST).exists():
        raise EstimatorError(f"{out}: already holds a dataset; convert into an empty folder")
    total = len(reader) if limit is None else min(limit, len(reader))
    pending: dict[str, list[dict]] = {k: [] for k in KINDS}
    written = {k: 0 for k in KINDS}
    next_shard = {k: 0 for k in KINDS}
    skipped = {"no_annotation": 0, "no_hand": 0}
    shards: list[str] = []
    camera: Intrinsics | None = None
    mirrored = bool(reader.options().get("mirror", False))

    def flush(kind: str) -> None:
        samples = pending[kind]
        if not samples:
            return
        arrays = {key: np.stack([s[key] for s in samples]) for key in samples[0]}
        if kind == "interacting" and clean_placeholder:
            arrays["clean_points"] = arrays["points"].copy()
        arrays.update(
            format_version=np.int64(SHARD_FORMAT_VERSION),
            kind=np.array(kind),
            shard=np.int64(next_shard[kind]),
            seed=np.int64(seed),
            intrinsics=camera.as_array(),
            image_size=np.array([camera.width, camera.height], dtype=np.int32),
            source=np.array(reader.dataset),
            mirrored=np.bool_(mirrored),
            clean_points_placeholder=np.bool_(kind == "interacting" and clean_placeholder),
        )
        name = shard_name(kind, next_shard[kind])
        write_npz(out / name, arrays)
        shards.append(name)
        written[kind] += len(samples)
        next_shard[kind] += 1
        pending[kind] = []

    bar = tqdm(total=total, desc=f"convert {reader.dataset}", unit="frame", disable=not progress,
               dynamic_ncols=True)
    frames = 0
    try:
        for index, frame in enumerate(reader.frames()):
            if index >= total:
                break
            frames += 1
            bar.update(1)
            if frame.kind not in KINDS:
                raise EstimatorError(f"{frame.name}: unknown kind {frame.kind!r}")
            if camera is None:
                camera = frame.intrinsics
            elif frame.intrinsics != camera:
                raise EstimatorError(f"{frame.name}: intrinsics {frame.intrinsics} differ from "
                                     f"the first frame's {camera}")
            if not frame.annotated.any():
                skipped["no_annotation"] += 1
                continue
            try:
                seen = hand_points(frame.depth_m, frame.intrinsics,
                                   center=frame_center(frame, center), config=crop)
            except EstimatorError:
                skipped["no_hand"] += 1
                continue
            pick = sample_indices(len(seen.points), points, _frame_rng(seed, index))
            pending[frame.kind].append({
                "points": seen.points[pick],
                "joints": frame.joints.astype(np.float32),
                "joint_valid": frame.annotated,
                "num_points": np.int32(len(seen.points)),
                "crop_center": np.asarray(seen.center, dtype=np.float32),
                "frame_names": np.array(frame.name),
            })
            if len(pending[frame.kind]) >= shard_size:
                flush(frame.kind)
        for kind in KINDS:
            flush(kind)
    finally:
        bar.close()
    write_json(out / MANIFEST, {
        "format_version": SHARD_FORMAT_VERSION,
        "complete": True,
        "source": {"dataset": reader.dataset, "root": str(reader.root), **reader.options()},
        "convert": {"points": points, "limit": limit, "seed": seed, "shard_size": shard_size,
                    "center": center, "clean_placeholder": clean_placeholder,
                    "crop": asdict(crop)},
        "intrinsics": None if camera is None else {
            "fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy,
            "width": camera.width, "height": camera.height},
        "frames_read": frames,
        "samples": {k: v for k, v in written.items() if v},
        "skipped": skipped,
        "shards": shards,
    })
    return ConvertResult(out, frames, {k: v for k, v in written.items() if v}, skipped, shards)


def _sorted_numbered(folder: Path, pattern: re.Pattern) -> list[Path]:
    """Files of ``folder`` whose names match ``pattern`` (group 1 an index), by index."""
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := pattern.match(p.name))]
    return [p for _, p in sorted(found)]


from estimator.datasets.egodexter import EGODEXTER_SEQUENCES, EgoDexter  # noqa: E402
from estimator.datasets.hands2017 import HANDS2017_TO_PROJECT, Hands2017  # noqa: E402
from estimator.datasets.synthhands import SYNTHHANDS_SUBSETS, SynthHands  # noqa: E402

READERS: Final = {"synthhands": SynthHands, "hands2017": Hands2017, "egodexter": EgoDexter}

__all__ = [
    "CENTER_MODES",
    "EGODEXTER_SEQUENCES",
    "HANDS2017_TO_PROJECT",
    "MM",
    "READERS",
    "SYNTHHANDS_SUBSETS",
    "ConvertResult",
    "EgoDexter",
    "Frame",
    "Hands2017",
    "Reader",
    "SynthHands",
    "convert",
    "frame_center",
    "mirror_frame",
    "mirror_joints",
    "read_depth_png",
]


READERS: Final = {"synthhands": SynthHands, "hands2017": Hands2017, "egodexter": EgoDexter}
CACHE_ENV: Final = "AAE_DATA_CACHE"


def cache_root() -> Path:
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "aae-teleop" / "datasets")


def resolve(spec: str | os.PathLike, progress: bool = True) -> str:
    """``NAME:ROOT`` (NAME a key of ``READERS``) -> a shard folder converted from that dataset
    (module docstring); anything else unchanged."""
    import hashlib
    import shutil

    name, sep, root = str(spec).partition(":")
    if not sep or name not in READERS:
        return str(spec)
    if not root:
        raise EstimatorError(f"--data {spec}: give the dataset's folder after '{name}:'")
    root_path = Path(root).expanduser().resolve()
    if not root_path.is_dir():
        raise EstimatorError(f"--data {spec}: {root_path} is not a folder")
    from estimator.shards import MANIFEST

    digest = hashlib.sha1(f"{name}\0{root_path}".encode()).hexdigest()[:12]
    target = cache_root() / f"{name}-{digest}"
    if (target / MANIFEST).exists():
        return str(target)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    reader = (EgoDexter(root_path, unannotated="nan") if name == "egodexter"
              else READERS[name](root_path))
    try:
        convert(reader, tmp, progress=progress)
        if target.exists() and not (target / MANIFEST).exists():
            shutil.rmtree(target, ignore_errors=True)  # not a conversion: nothing reads it
        try:
            os.replace(tmp, target)
        except OSError:
            # another process (a torchrun rank) finished first: its folder is the same bytes
            if not (target / MANIFEST).exists():
                raise EstimatorError(f"--data {spec}: cannot write {target}") from None
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return str(target)
