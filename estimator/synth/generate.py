"""Synthetic depth samples of hands with their 21 true joints, written as npz shards.

A sample: a random hand shape, a pose from the prior, a view; the hand is rendered as metric
depth in a window around it (``render.py``), optionally with sensor noise, and cut out by the
same ``estimator.preprocess.hand_points`` that inference uses.

Reproducibility: sample ``i`` of shard ``k`` draws everything from its own generator, seeded by
``(seed, k, i)``, and a shard's bytes depend only on the config and ``k``; so the same seed
gives the same files whatever the number of workers, and an interrupted run resumes by making
only the shards that are missing. Shards are written atomically (``estimator.io``).

Shards follow ``estimator.shards``' format (its docstring has the table of keys): the keys
every shard holds, and the synthetic ones, which ``Sampler.sample`` and ``ShardMaker.make_shard``
write.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Final, NamedTuple

import numpy as np
from tqdm import tqdm

from estimator.camera import SYNTHHANDS, Intrinsics
from estimator.errors import EstimatorError
from estimator.io import ensure_writable_dir, read_npz, write_json, write_npz
from estimator.preprocess import CropConfig, hand_points, sample_indices
from estimator.shards import KINDS, MANIFEST, SHARD_FORMAT_VERSION, shard_name
from estimator.synth.hand import (
    HAND_JOINT_NAMES,
    PALM_CENTRE,
    HandModel,
    HandShape,
    build_hand_spec,
    quat_from_matrix,
)
from estimator.synth.prior import FAMILY_NAMES, PosePrior, PoseSample
from estimator.synth.render import DepthNoise, DepthRenderer, add_depth_camera, hand_window
from estimator.synth.views import View, ViewKind, ViewSampler


@dataclass(frozen=True)
class GenerateConfig:
    """What a dataset is made of; saved in its manifest and checked on resume.

    Attributes:
        kind: "clean" (a hand alone) or "interacting" (a hand holding an object, grasped in
            physics; see ``estimator.synth.interacting``).
        count: number of samples.
        seed: the dataset's seed.
        shard_size: samples per shard file.
        points: points stored per sample (sampled from what the camera saw).
        noise: apply the sensor model (``DepthNoise``) to the rendered depth.
        window: resolution of the rendered window around the hand (square).
        egocentric_probability: share of egocentric views.
        intrinsics: fx, fy, cx, cy, width, height of the full camera.
        objects: "procedural" or a folder of meshes (interacting only).
        split: which objects, "train", "test" or "all" (interacting only).
    """

    kind: str = "clean"
    count: int = 1000
    seed: int = 0
    shard_size: int = 250
    points: int = 1024
    noise: bool = True
    window: int = 160
    egocentric_probability: float = 0.5
    intrinsics: tuple[float, float, float, float, int, int] = (
        SYNTHHANDS.fx, SYNTHHANDS.fy, SYNTHHANDS.cx, SYNTHHANDS.cy,
        SYNTHHANDS.width, SYNTHHANDS.height,
    )
    prior: PosePrior = field(default_factory=PosePrior)
    objects: str = "procedural"
    split: str = "train"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise EstimatorError(f"unknown kind {self.kind!r}; known kinds: {', '.join(KINDS)}")
        for name in ("count", "shard_size", "points", "window"):
            value = getattr(self, name)
            if not isinstance(value, int) or value <= 0:
                raise EstimatorError(f"{name} must be a positive integer, got {value!r}")
        if self.objects != "procedural" and not Path(self.objects).is_dir():
            raise EstimatorError(f"--objects {self.objects}: not a folder (or 'procedural')")
        if self.split not in ("train", "test", "all"):
            raise EstimatorError(f"unknown split {self.split!r}; use train, test or all")
        if not 0.0 <= self.egocentric_probability <= 1.0:
            raise EstimatorError("the egocentric share (--egocentric) must lie in [0, 1]")
        self.camera  # validates the intrinsics  # noqa: B018

    @property
    def camera(self) -> Intrinsics:
        fx, fy, cx, cy, w, h = self.intrinsics
        return Intrinsics(fx, fy, cx, cy, int(w), int(h))

    @property
    def num_shards(self) -> int:
        return -(-self.count // self.shard_size)

    def shard_count(self, shard: int) -> int:
        return min(self.shard_size, self.count - shard * self.shard_size)

    def to_json(self) -> dict:
        d = asdict(self)
        d["intrinsics"] = list(self.intrinsics)
        d["prior"] = {k: (list(map(list, v)) if k == "weights" else v)
                      for k, v in asdict(self.prior).items()}
        return d


class PlacedHand(NamedTuple):
    shape: HandShape
    pose: PoseSample
    view: View
    joints: np.ndarray  # (21, 3) float32, camera frame
    wrist_pose: np.ndarray  # (7,) palm position and quaternion, camera frame


def fits_image(camera: Intrinsics, joints: np.ndarray, min_depth: float = 0.1) -> bool:
    """Whether every joint (camera frame) projects inside the image, at least ``min_depth``
    metres in front of the camera."""
    uv = camera.project(joints)
    return bool(joints[:, 2].min() >= min_depth and uv.min() >= 0
                and uv[:, 0].max() <= camera.width - 1 and uv[:, 1].max() <= camera.height - 1)


def sample_rng(seed: int, shard: int, index: int) -> np.random.Generator:
    """The generator of sample ``index`` of shard ``shard``: independent of everything else."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(shard, index)))


class ShardMaker:
    """What every kind's sampler shares: shards from per-sample generators.

    Subclasses implement ``sample(rng)`` (the per-sample arrays) and may add shard-level
    arrays in ``shard_metadata``. Call ``close()`` (or use ``with``) to release renderers.
    """

    config: GenerateConfig
    camera: Intrinsics

    def sample(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def shard_metadata(self) -> dict[str, np.ndarray]:
        return {}

    def make_shard(self, shard: int) -> dict[str, np.ndarray]:
        cfg = self.config
        samples = [self.sample(sample_rng(cfg.seed, shard, i))
                   for i in range(cfg.shard_count(shard))]
        arrays = {key: np.stack([s[key] for s in samples]) for key in samples[0]}
        arrays.update(
            format_version=np.int64(SHARD_FORMAT_VERSION),
            kind=np.array(cfg.kind),
            shard=np.int64(shard),
            seed=np.int64(cfg.seed),
            intrinsics=self.camera.as_array(),
            image_size=np.array([self.camera.width, self.camera.height], dtype=np.int32),
            family_names=np.array(FAMILY_NAMES),
            shape_names=np.array(HandShape.NAMES),
            angle_names=np.array(HAND_JOINT_NAMES),
            **self.shard_metadata(),
        )
        return arrays

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_sampler(config: GenerateConfig) -> ShardMaker:
    """The sampler of ``config.kind``."""
    if config.kind == "interacting":
        from estimator.synth.interacting import InteractingSampler

        return InteractingSampler(config)
    return Sampler(config)


class Sampler(ShardMaker):
    """Clean samples in one process: one hand model, one window renderer."""

    MIN_POINTS: Final = 256  # fewer seen points than this and the sample is drawn again
    MAX_ATTEMPTS: Final = 50

    def __init__(self, config: GenerateConfig):
        self.config = config
        self.camera = config.camera
        spec = build_hand_spec()
        add_depth_camera(spec, self.camera)
        self.hand = HandModel(spec=spec)
        self.renderer = DepthRenderer(self.hand.model, config.window, config.window)
        self.views = ViewSampler(egocentric_probability=config.egocentric_probability)
        self.noise = DepthNoise() if config.noise else None
        self.crop = CropConfig()

    def place_hand(self, rng: np.random.Generator, kind: ViewKind | None = None
                   ) -> PlacedHand | None:
        """Draw a shape, a pose and a view and pose the hand model; None when the hand does
        not fit in the image (draw again)."""
        shape = HandShape.sample(rng)
        self.hand.set_shape(shape)
        pose = self.config.prior.sample(rng, self.hand)
        view = self.views.sample(rng, self.camera, kind)
        wrist_pos = view.palm_centre - view.rotation @ (PALM_CENTRE * shape.scale)
        quat = quat_from_matrix(view.rotation)
        self.hand.set_pose(pose.angles, wrist_pos, quat)
        joints = self.hand.keypoints()
        if not fits_image(self.camera, joints):
            return None
        return PlacedHand(shape, pose, view, joints, np.concatenate([wrist_pos, quat]))

    def sample(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """One sample (the per-sample arrays of the shard contract)."""
        cfg = self.config
        for _ in range(self.MAX_ATTEMPTS):
            placed = self.place_hand(rng)
            if placed is None:
                continue
            center = placed.joints.mean(axis=0).astype(np.float64)
            window = hand_window(self.camera, center, self.crop.half_extent, placed.joints,
                                 cfg.window)
            if window is None:
                continue
            depth = self.renderer.render(self.hand.data, window.intrinsics)
            if self.noise is not None:
                depth = self.noise.apply(depth, rng)
            try:
                seen = hand_points(depth, window.intrinsics, center=center, config=self.crop)
            except EstimatorError:
                continue
            if len(seen.points) < self.MIN_POINTS:
                continue
            pick = sample_indices(len(seen.points), cfg.points, rng)
            return {
                "points": seen.points[pick],
                "joints": placed.joints,
                "num_points": np.int32(len(seen.points)),
                "crop_center": center.astype(np.float32),
                "shape": placed.shape.as_array(),
                "angles": placed.pose.angles.astype(np.float32),
                "wrist_pose": placed.wrist_pose.astype(np.float32),
                "family": np.int8(placed.pose.family),
                "blend_family": np.int8(placed.pose.blend_family),
                "blend": np.float32(placed.pose.blend),
                "view": np.int8(placed.view.kind),
            }
        raise EstimatorError(f"no valid sample in {self.MAX_ATTEMPTS} attempts; check the "
                             "camera intrinsics (is the image large enough for a hand?)")

    def close(self) -> None:
        self.renderer.close()


# ---------------------------------------------------------------------------------------------
# Worker processes.

_WORKER: ShardMaker | None = None
_WORKER_OUT: Path | None = None
_WORKER_ERROR: EstimatorError | None = None


def _init_worker(config: GenerateConfig, out: Path) -> None:
    global _WORKER, _WORKER_OUT, _WORKER_ERROR
    # One software-rasteriser thread per worker: the workers already fill the cores.
    os.environ.setdefault("LP_NUM_THREADS", "1")
    _WORKER_OUT = out
    try:
        _WORKER = make_sampler(config)
    except Exception as e:  # reported by the first task instead of a pool respawning forever
        _WORKER_ERROR = e if isinstance(e, EstimatorError) else EstimatorError(
            f"worker start-up failed: {type(e).__name__}: {e}")


def _work(shard: int) -> tuple[int, int]:
    if _WORKER_ERROR is not None:
        raise _WORKER_ERROR
    assert _WORKER is not None and _WORKER_OUT is not None
    arrays = _WORKER.make_shard(shard)
    write_npz(_WORKER_OUT / shard_name(_WORKER.config.kind, shard), arrays)
    return shard, len(arrays["points"])


def _remove_temporaries(out: Path) -> None:
    for tmp in out.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def _shard_is_complete(path: Path, config: GenerateConfig, shard: int) -> bool:
    try:
        z = read_npz(path)
    except EstimatorError:
        return False
    return (int(z.get("format_version", -1)) == SHARD_FORMAT_VERSION
            and int(z.get("seed", -1)) == config.seed
            and len(z.get("points", ())) == config.shard_count(shard))


@dataclass
class GenerateResult:
    out: Path
    shards_written: int
    shards_kept: int
    samples: int
    seconds: float

    @property
    def samples_per_s(self) -> float:
        return self.samples / self.seconds if self.seconds > 0 else float("nan")


def generate(config: GenerateConfig, out: str | os.PathLike, workers: int = 1,
             progress: bool = True) -> GenerateResult:
    """Make (or finish) the dataset of ``config`` in folder ``out``.

    An existing manifest must describe the same config: then the shards already complete are
    kept and only the missing ones are made.
    """
    if workers <= 0:
        raise EstimatorError(f"workers must be a positive integer, got {workers}")
    out = ensure_writable_dir(out)
    _remove_temporaries(out)
    manifest_path = out / MANIFEST
    # Compared as JSON reads it back (tuples become lists).
    wanted = json.loads(json.dumps({"format_version": SHARD_FORMAT_VERSION,
                                    "config": config.to_json()}))
    if manifest_path.exists():
        try:
            existing = json.loads(manifest_path.read_text())
        except (OSError, ValueError) as e:
            raise EstimatorError(f"{manifest_path}: unreadable manifest ({e})") from None
        if not isinstance(existing, dict):
            raise EstimatorError(f"{manifest_path}: a manifest is a JSON object")
        if {k: existing.get(k) for k in wanted} != wanted:
            raise EstimatorError(
                f"{out} holds a dataset made with other settings (see {manifest_path}); "
                "use another --out or the same settings to resume"
            )
    write_json(manifest_path, {**wanted, "complete": False})

    pending = [k for k in range(config.num_shards)
               if not _shard_is_complete(out / shard_name(config.kind, k), config, k)]
    kept = config.num_shards - len(pending)
    done_samples = sum(config.shard_count(k) for k in range(config.num_shards)
                       if k not in set(pending))
    start = time.perf_counter()
    bar = tqdm(total=config.count, initial=done_samples, unit="sample", disable=not progress,
               desc=f"{config.kind} -> {out}", dynamic_ncols=True)
    made = 0
    try:
        if workers == 1 or len(pending) <= 1:
            with make_sampler(config) as sampler:
                for k in pending:
                    arrays = sampler.make_shard(k)
                    write_npz(out / shard_name(config.kind, k), arrays)
                    made += len(arrays["points"])
                    bar.update(len(arrays["points"]))
        else:
            ctx = mp.get_context("spawn")  # a fresh GL context per worker
            with ctx.Pool(min(workers, len(pending)), initializer=_init_worker,
                          initargs=(config, out)) as pool:
                try:
                    for _, n in pool.imap_unordered(_work, pending):
                        made += n
                        bar.update(n)
                except BaseException:
                    pool.terminate()
                    raise
    finally:
        bar.close()
        _remove_temporaries(out)
    seconds = time.perf_counter() - start
    write_json(manifest_path, {
        **wanted, "complete": True,
        "shards": [shard_name(config.kind, k) for k in range(config.num_shards)],
        "samples": config.count,
    })
    return GenerateResult(out, len(pending), kept, made, seconds)


__all__ = ["GenerateConfig", "GenerateResult", "PlacedHand", "Sampler", "ShardMaker", "generate",
           "make_sampler", "sample_rng"]
