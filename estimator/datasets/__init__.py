"""Readers for the paper's real datasets as their files lie on disk, and their conversion to
shards of the project's format (``python -m estimator.datasets convert --help``).

Readers (one module each, whose docstring gives the folder layout and file formats it expects,
as the datasets' public loaders read them):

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
``mirror_frame`` turns EgoDexter's left hands into right hands (``estimator.datasets.frames``
gives the mapping and what it does to bone lengths).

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
source, options and counts, and what the reader left out (``notes``: files of half a frame,
sequences not found; also printed on stderr as ``note:`` lines). EgoDexter shards (NaN joints
but the tips) are for ``estimator.evaluate``, which scores annotated joints only; training on
them gives NaN losses.

Without converting by hand: ``resolve("synthhands:/data/SynthHands_Release")`` (also
``hands2017:`` and ``egodexter:``; what ``--data`` of ``estimator.train`` and
``estimator.evaluate`` pass through it) converts the dataset with the defaults above once, into
``$AAE_DATA_CACHE`` (default ``~/.cache/aae-teleop/datasets``), a folder written whole or not
at all and named ``NAME-ROOTHASH-CONTENTHASH``: a hash of the absolute root, and one of the
root's content, the relative path, size and modification time of every file under it (every
call walks the folder and stats each file: about ten seconds for Hands2017's million images
with the file system's cache warm). Later calls reuse a
conversion while the content is unchanged; after a file is added, removed, replaced or touched
the dataset is converted again and the conversions of the root's earlier content are deleted.
``progress=False`` (``--quiet``) silences the conversion's progress bar; its notes of frames
left out are still printed. Any other string is returned as it is (a shard folder).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Final

from estimator.datasets.conversion import CENTER_MODES, ConvertResult, convert, frame_center
from estimator.datasets.egodexter import EGODEXTER_SEQUENCES, EgoDexter
from estimator.datasets.frames import MM, Frame, Reader, mirror_frame, mirror_joints, read_depth_png
from estimator.datasets.hands2017 import HANDS2017_TO_PROJECT, Hands2017
from estimator.datasets.synthhands import SYNTHHANDS_SUBSETS, SynthHands
from estimator.errors import EstimatorError
from estimator.resources import cache_path
from estimator.shards import MANIFEST

READERS: Final = {"synthhands": SynthHands, "hands2017": Hands2017, "egodexter": EgoDexter}
CACHE_ENV: Final = "AAE_DATA_CACHE"


def cache_root() -> Path:
    return Path(os.environ.get(CACHE_ENV) or cache_path("datasets"))


def _content_hash(root: Path) -> str:
    """A hash of what lies under ``root``: every file's relative path, size and modification
    time, in sorted order (symbolic links followed, each folder walked once)."""
    import hashlib

    digest = hashlib.sha1()
    visited: set[tuple[int, int]] = set()

    def walk(folder: Path, rel: str) -> None:
        info = folder.stat()
        if (info.st_dev, info.st_ino) in visited:
            return
        visited.add((info.st_dev, info.st_ino))
        try:
            with os.scandir(folder) as it:
                entries = sorted(it, key=lambda e: e.name)
        except OSError as e:
            raise EstimatorError(
                f"{folder}: cannot list the dataset folder ({e.strerror or e})"
            ) from None
        for entry in entries:
            name = f"{rel}{entry.name}"
            try:
                if entry.is_dir():
                    walk(Path(entry.path), name + "/")
                elif entry.is_file():
                    st = entry.stat()
                    digest.update(
                        f"{name}\0{st.st_size}\0{st.st_mtime_ns}\n".encode(
                            "utf-8", "surrogateescape"
                        )
                    )
            except OSError:  # a dangling link or a file removed meanwhile: not content
                continue

    walk(root, "")
    return digest.hexdigest()[:12]


def resolve(spec: str | os.PathLike, progress: bool = True) -> str:
    """``NAME:ROOT`` (NAME a key of ``READERS``) -> a shard folder converted from that dataset
    as it is now (module docstring); anything else unchanged. ``progress``: the conversion's
    progress bar."""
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
    where = hashlib.sha1(f"{name}\0{root_path}".encode("utf-8", "surrogateescape"))
    stem = f"{name}-{where.hexdigest()[:12]}"
    target = cache_root() / f"{stem}-{_content_hash(root_path)}"
    if (target / MANIFEST).exists():
        return str(target)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    reader = (
        EgoDexter(root_path, unannotated="nan") if name == "egodexter" else READERS[name](root_path)
    )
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
    for stale in cache_root().glob(f"{stem}-*"):  # the root's earlier content
        if stale != target:
            shutil.rmtree(stale, ignore_errors=True)
    return str(target)


__all__ = [
    "CACHE_ENV",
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
    "cache_root",
    "convert",
    "frame_center",
    "mirror_frame",
    "mirror_joints",
    "read_depth_png",
    "resolve",
]
