"""Synthetic samples one at a time: the dataset's config, each sample's own generator, what
every kind's sampler shares (``ShardMaker``) and the sampler of clean hands.

A clean sample: a random hand shape, a pose from the prior, a view; the hand is rendered as
metric depth in a window around it (``render.py``), optionally with sensor noise, and cut out
by the same ``estimator.preprocess.hand_points`` that inference uses. Interacting samples are
``estimator.synth.interacting``'s; ``estimator.synth.generate`` writes either as shards
(``estimator.shards`` has the table of keys).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Final, NamedTuple

import numpy as np

from estimator.camera import SYNTHHANDS, Intrinsics
from estimator.errors import EstimatorError
from estimator.geometry import quat_from_matrix, sample_indices
from estimator.preprocess import CropConfig, hand_points
from estimator.shards import KINDS, SHARD_FORMAT_VERSION
from estimator.synth.hand import (
    HAND_JOINT_NAMES,
    PALM_CENTRE,
    HandModel,
    HandShape,
    build_hand_spec,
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
        SYNTHHANDS.fx,
        SYNTHHANDS.fy,
        SYNTHHANDS.cx,
        SYNTHHANDS.cy,
        SYNTHHANDS.width,
        SYNTHHANDS.height,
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
        d["prior"] = {
            k: (list(map(list, v)) if k == "weights" else v) for k, v in asdict(self.prior).items()
        }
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
    return bool(
        joints[:, 2].min() >= min_depth
        and uv.min() >= 0
        and uv[:, 0].max() <= camera.width - 1
        and uv[:, 1].max() <= camera.height - 1
    )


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
        samples = [
            self.sample(sample_rng(cfg.seed, shard, i)) for i in range(cfg.shard_count(shard))
        ]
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

    def place_hand(
        self, rng: np.random.Generator, kind: ViewKind | None = None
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
            window = hand_window(
                self.camera, center, self.crop.half_extent, placed.joints, cfg.window
            )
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
        raise EstimatorError(
            f"no valid sample in {self.MAX_ATTEMPTS} attempts; check the "
            "camera intrinsics (is the image large enough for a hand?)"
        )

    def close(self) -> None:
        self.renderer.close()


__all__ = ["GenerateConfig", "PlacedHand", "Sampler", "ShardMaker", "fits_image", "sample_rng"]
