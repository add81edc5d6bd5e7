"""A reader's frames -> shards of the project's format (``estimator.shards``).

    convert(SynthHands("/data/SynthHands_Release"), "data/synthhands", points=1024)

Per frame: the hand is cut out by ``estimator.preprocess.hand_points`` around ``frame_center``,
``points`` of its points are drawn, and the sample goes to the shard series of its kind; a
series is written whenever it holds ``shard_size`` samples, and at the end. What the reader
left out (``Reader.notes``: frames of half a pair, sequences not found) is printed on stderr as
``note: DATASET: ...`` lines, also with ``progress=False``, and kept in the manifest and the
result. The package docstring (``estimator.datasets``) says what converted shards hold and
why interacting ones carry a placeholder clean cloud.
"""

from __future__ import annotations

import os
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Final, NamedTuple

import numpy as np
from tqdm import tqdm

from estimator.camera import Intrinsics
from estimator.datasets.frames import Frame, Reader
from estimator.errors import EstimatorError
from estimator.geometry import sample_indices
from estimator.io import ensure_writable_dir, write_json, write_npz
from estimator.preprocess import CropConfig, HandPoints, hand_points
from estimator.shards import KINDS, MANIFEST, SHARD_FORMAT_VERSION, list_shards, shard_name

CENTER_MODES: Final = ("auto", "joints", "detect")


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


class ConvertResult(NamedTuple):
    out: Path
    frames: int  # frames read
    written: dict[str, int]  # samples by kind
    skipped: dict[str, int]  # "no_annotation", "no_hand"
    shards: list[str]
    notes: tuple[str, ...] = ()  # the reader's: what it left out


def _frame_rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


class _ShardSeries:
    """The converted samples of each kind, written as a shard whenever ``shard_size`` of them
    are pending (``flush``). ``camera`` is the first frame's; every frame must share it."""

    def __init__(
        self, out: Path, reader: Reader, seed: int, shard_size: int, clean_placeholder: bool
    ):
        self.out, self.seed, self.shard_size = out, seed, shard_size
        self.clean_placeholder = clean_placeholder
        self.source = reader.dataset
        self.mirrored = bool(reader.options().get("mirror", False))
        self.camera: Intrinsics | None = None
        self.pending: dict[str, list[dict]] = {k: [] for k in KINDS}
        self.written = {k: 0 for k in KINDS}
        self.next_shard = {k: 0 for k in KINDS}
        self.shards: list[str] = []

    def add(self, kind: str, sample: dict) -> None:
        self.pending[kind].append(sample)
        if len(self.pending[kind]) >= self.shard_size:
            self.flush(kind)

    def flush(self, kind: str) -> None:
        samples = self.pending[kind]
        if not samples:
            return
        arrays = {key: np.stack([s[key] for s in samples]) for key in samples[0]}
        placeholder = kind == "interacting" and self.clean_placeholder
        if placeholder:
            arrays["clean_points"] = arrays["points"].copy()
        arrays.update(
            format_version=np.int64(SHARD_FORMAT_VERSION),
            kind=np.array(kind),
            shard=np.int64(self.next_shard[kind]),
            seed=np.int64(self.seed),
            intrinsics=self.camera.as_array(),
            image_size=np.array([self.camera.width, self.camera.height], dtype=np.int32),
            source=np.array(self.source),
            mirrored=np.bool_(self.mirrored),
            clean_points_placeholder=np.bool_(placeholder),
        )
        name = shard_name(kind, self.next_shard[kind])
        write_npz(self.out / name, arrays)
        self.shards.append(name)
        self.written[kind] += len(samples)
        self.next_shard[kind] += 1
        self.pending[kind] = []

    def samples(self) -> dict[str, int]:
        """Samples written, by kind (kinds with none left out)."""
        return {k: v for k, v in self.written.items() if v}


def _check_frame(frame: Frame, series: _ShardSeries) -> None:
    """A frame's kind must be known and its camera the first frame's (which it sets)."""
    if frame.kind not in KINDS:
        raise EstimatorError(f"{frame.name}: unknown kind {frame.kind!r}")
    if series.camera is None:
        series.camera = frame.intrinsics
    elif frame.intrinsics != series.camera:
        raise EstimatorError(
            f"{frame.name}: intrinsics {frame.intrinsics} differ from "
            f"the first frame's {series.camera}"
        )


def _sample(frame: Frame, seen: HandPoints, points: int, rng: np.random.Generator) -> dict:
    """The per-sample arrays of a converted frame: ``points`` of the hand's points."""
    pick = sample_indices(len(seen.points), points, rng)
    return {
        "points": seen.points[pick],
        "joints": frame.joints.astype(np.float32),
        "joint_valid": frame.annotated,
        "num_points": np.int32(len(seen.points)),
        "crop_center": np.asarray(seen.center, dtype=np.float32),
        "frame_names": np.array(frame.name),
    }


def _convert_frames(
    reader: Reader,
    total: int,
    series: _ShardSeries,
    *,
    points: int,
    seed: int,
    center: str,
    crop: CropConfig,
    progress: bool,
) -> tuple[int, dict[str, int]]:
    """Convert the first ``total`` frames into ``series`` and write what is pending; returns
    the frames read and the skipped ones by reason."""
    skipped = {"no_annotation": 0, "no_hand": 0}
    bar = tqdm(
        total=total,
        desc=f"convert {reader.dataset}",
        unit="frame",
        disable=not progress,
        dynamic_ncols=True,
    )
    frames = 0
    try:
        for index, frame in enumerate(reader.frames()):
            if index >= total:
                break
            frames += 1
            bar.update(1)
            _check_frame(frame, series)
            if not frame.annotated.any():
                skipped["no_annotation"] += 1
                continue
            try:
                seen = hand_points(
                    frame.depth_m, frame.intrinsics, center=frame_center(frame, center), config=crop
                )
            except EstimatorError:
                skipped["no_hand"] += 1
                continue
            series.add(frame.kind, _sample(frame, seen, points, _frame_rng(seed, index)))
        for kind in KINDS:
            series.flush(kind)
    finally:
        bar.close()
    return frames, skipped


def _manifest(
    reader: Reader, options: dict, series: _ShardSeries, frames: int, skipped: dict[str, int]
) -> dict:
    """What ``manifest.json`` of a converted dataset says: source, options and counts."""
    camera = series.camera
    return {
        "format_version": SHARD_FORMAT_VERSION,
        "complete": True,
        "source": {"dataset": reader.dataset, "root": str(reader.root), **reader.options()},
        "convert": options,
        "intrinsics": None
        if camera is None
        else {
            "fx": camera.fx,
            "fy": camera.fy,
            "cx": camera.cx,
            "cy": camera.cy,
            "width": camera.width,
            "height": camera.height,
        },
        "frames_read": frames,
        "samples": series.samples(),
        "skipped": skipped,
        "notes": list(reader.notes),
        "shards": series.shards,
    }


def convert(
    reader: Reader,
    out: str | os.PathLike,
    *,
    points: int = 1024,
    limit: int | None = None,
    seed: int = 0,
    shard_size: int = 250,
    center: str = "auto",
    clean_placeholder: bool = True,
    crop: CropConfig | None = None,
    progress: bool = True,
) -> ConvertResult:
    """Write the first ``limit`` frames of ``reader`` (all when None) to ``out`` as shards.

    Each frame is cut out by ``estimator.preprocess.hand_points`` around ``frame_center``
    (``center`` mode) and ``points`` of its points are drawn by ``sample_indices`` with a
    generator seeded by (``seed``, frame index), so the bytes depend only on the inputs.
    Frames without any annotated joint, or where no hand is found, are skipped and counted;
    the reader's ``notes`` (what it left out) are printed on stderr and kept in the manifest.
    One shard series per kind; ``clean_placeholder`` adds the input cloud as
    ``clean_points`` to interacting shards (package docstring). ``out`` must hold no shards.
    """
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
    series = _ShardSeries(out, reader, seed, shard_size, clean_placeholder)
    frames, skipped = _convert_frames(
        reader, total, series, points=points, seed=seed, center=center, crop=crop, progress=progress
    )
    options = {
        "points": points,
        "limit": limit,
        "seed": seed,
        "shard_size": shard_size,
        "center": center,
        "clean_placeholder": clean_placeholder,
        "crop": asdict(crop),
    }
    write_json(out / MANIFEST, _manifest(reader, options, series, frames, skipped))
    for note in reader.notes:
        print(f"note: {reader.dataset}: {note}", file=sys.stderr)
    return ConvertResult(out, frames, series.samples(), skipped, series.shards, reader.notes)


__all__ = ["CENTER_MODES", "ConvertResult", "convert", "frame_center"]
