"""The shard format: what the data generator and the dataset converter write, and training and
evaluation read.

A dataset is a folder of shards ``{kind}-{k:05d}.npz`` (``shard_name``; ``kind`` is "clean", a
hand alone, or "interacting", a hand holding an object) and a ``manifest.json`` (``MANIFEST``)
that describes how it was made, with ``"complete": true`` once every shard is written. Shards
are written atomically and byte-reproducibly (``estimator.io.write_npz``). A shard holds M
samples of P points (format_version 1, ``SHARD_FORMAT_VERSION``):

| key            | shape, dtype        | meaning                                            |
|----------------|---------------------|----------------------------------------------------|
| points         | (M, P, 3) float32   | hand points, camera frame (OpenCV), metres         |
| joints         | (M, 21, 3) float32  | true joints, camera frame, project joint order     |
| kind           | str                 | "clean" or "interacting"                           |
| intrinsics     | (4,) float64        | fx, fy, cx, cy of the full camera                  |
| clean_points   | (M, P, 3) float32   | interacting: the hand alone from the same view     |
| num_points     | (M,) int32          | distinct points seen before sampling P of them     |
| crop_center    | (M, 3) float32      | centre of the crop box, camera frame               |
| image_size     | (2,) int32          | width, height of the full camera                   |
| format_version, shard, seed (int64 scalars)                                               |

``check_shard`` refuses a shard without the first four keys or whose ``points``, ``joints``,
``clean_points``, ``kind`` or ``intrinsics`` differ from the table, naming the file and key;
``estimator.pools.load_pools`` also wants one focal length and one P per kind, and
``clean_points`` in every interacting shard. The other keys are for people and tools.

Synthetic shards (``estimator.synth``) add, per sample:

| key            | shape, dtype        | meaning                                            |
|----------------|---------------------|----------------------------------------------------|
| shape          | (M, 12) float32     | ``HandShape`` factors, order of ``shape_names``    |
| angles         | (M, 22) float32     | joint angles, radians, order of ``angle_names``    |
| wrist_pose     | (M, 7) float32      | palm position and quaternion (w, x, y, z), camera  |
| family         | (M,) int8           | pose family (index into ``family_names``)          |
| blend_family   | (M,) int8           | second family of a blend, -1 for none              |
| blend          | (M,) float32        | weight of the second family                        |
| view           | (M,) int8           | 0 egocentric, 1 third person                       |
| family_names, shape_names, angle_names (str arrays)                                       |

and interacting ones (``estimator.synth.interacting``):

| key           | shape, dtype        | meaning                                             |
|---------------|---------------------|-----------------------------------------------------|
| is_object     | (M, P) bool         | input point seen on the object                      |
| object_id     | (M,) int16          | index into ``object_names``                         |
| object_pose   | (M, 7) float32      | object position and quaternion, camera frame        |
| penetration   | (M,) float32        | deepest hand-object interpenetration, metres        |
| contacts      | (M,) int16          | hand bodies touching the object                     |
| object_names, object_categories (K,) str; object_source str                          |

Shards converted from a real dataset (``estimator.datasets``) add:

| key                      | shape, dtype   | meaning                                           |
|--------------------------|----------------|---------------------------------------------------|
| joint_valid              | (M, 21) bool   | annotated joints (``joints`` has NaN rows where   |
|                          |                | not)                                              |
| frame_names              | (M,) str       | source frame, relative to the dataset's root      |
| source                   | str            | the dataset ("synthhands", ...)                   |
| mirrored                 | bool           | frames flipped from left to right hands           |
| clean_points_placeholder | bool           | ``clean_points`` is a copy of ``points`` (real    |
|                          |                | data has no clean cloud): no reconstruction target|
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Final

import numpy as np

from estimator.errors import EstimatorError

SHARD_FORMAT_VERSION: Final = 1
KINDS: Final = ("clean", "interacting")
MANIFEST: Final = "manifest.json"
SHARD_RE: Final = re.compile(r"^(?P<kind>[a-z]+)-(?P<shard>\d{5})\.npz$")


def shard_name(kind: str, shard: int) -> str:
    return f"{kind}-{shard:05d}.npz"


def list_shards(folder: str | os.PathLike) -> list[Path]:
    """The shard files of a dataset folder, in order."""
    folder = Path(folder)
    if not folder.is_dir():
        raise EstimatorError(f"{folder}: not a dataset folder")
    return sorted(p for p in folder.iterdir() if SHARD_RE.match(p.name))


def check_shard(path: Path, z: dict[str, np.ndarray]) -> None:
    """Refuse a shard whose arrays training and evaluation cannot use, naming file and key."""
    for key in ("points", "joints", "kind", "intrinsics"):
        if key not in z:
            raise EstimatorError(f"{path}: missing key {key!r}")
    if z["kind"].shape != () or str(z["kind"]) not in KINDS:
        raise EstimatorError(
            f"{path}: kind: expected one of {', '.join(KINDS)}, got {z['kind'].tolist()!r}"
        )
    points = z["points"]
    if points.dtype != np.float32 or points.ndim != 3 or points.shape[2] != 3 or not len(points):
        raise EstimatorError(
            f"{path}: points: expected float32 (M, P, 3) with M >= 1, got "
            f"{points.dtype} {points.shape}"
        )
    if not np.isfinite(points).all():
        raise EstimatorError(f"{path}: points: non-finite values")
    expected = {"joints": (len(points), 21, 3), "clean_points": points.shape}
    for key, shape in expected.items():
        if key in z and (z[key].dtype != np.float32 or z[key].shape != shape):
            raise EstimatorError(
                f"{path}: {key}: expected float32 {shape}, got {z[key].dtype} {z[key].shape}"
            )
    intrinsics = z["intrinsics"]
    if (
        intrinsics.dtype.kind != "f"
        or intrinsics.shape != (4,)
        or not np.isfinite(intrinsics).all()
        or (intrinsics[:2] <= 0).any()
    ):
        raise EstimatorError(
            f"{path}: intrinsics: expected finite (4,) fx, fy, cx, cy with "
            f"fx, fy > 0, got {intrinsics.dtype} {intrinsics.tolist()!r:.80}"
        )


__all__ = [
    "KINDS",
    "MANIFEST",
    "SHARD_FORMAT_VERSION",
    "SHARD_RE",
    "check_shard",
    "list_shards",
    "shard_name",
]
