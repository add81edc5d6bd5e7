"""The paper's object augmentation (Fig. 3): clean hands become hands occluded by objects.

For a batch of clean hand clouds (camera frame, metres) and their joints:

0. Before the object, points and joints together: a random translation of up to ±15 mm per
   axis, a scale in [0.75, 1.25] about the joints' centroid and a rotation about the camera z
   axis (through that centroid) in [-pi, pi].
1. A random object (surface points from ``ObjectLibrary.point_bank``), randomly rotated and
   scaled, is put near a random joint (Gaussian offset, sigma 30 mm, as the authors' code), or,
   for a share ``apart_probability`` of the objects, apart from the hand: moved from a random
   joint along a random direction, in 2 cm steps up to 30 cm, until a gap drawn in ``apart_gap``
   separates it (64 of its points) from every hand point (128 of them). These are the hands of
   a reach, where the object stands in the crop but is not touched yet; the network learns that
   a separate blob is not a finger. As for objects near a joint, points outside the z-buffer's
   square are dropped but depth is not cut, so an object moved along the camera axis stays whole
   (in front of the hand it hides part of it).
2. Hand and object points are projected into a virtual depth image and only what is nearest
   to the camera in each pixel survives (z-buffer).
3. The survivors are the occluded cloud. They are back-projected exactly, i.e. kept at their own
   3-D positions instead of being snapped to pixel centres, which only removes quantisation.

Sparse points make a z-buffer leak: a hand point behind the object survives when no object point
happens to land in its pixel. So each point also covers its 8 neighbouring pixels in the buffer
of the *other* body (a splat of one pixel), and a point survives only if it is nearer than every
splatted point of the other body in its pixel; within the object, only points within
``self_tolerance`` of the object's nearest point in the pixel survive (its far side is hidden).
The pixel is sized in metres at the hand's depth (``pixel_size``), so the buffer has the same
density whatever the distance.

Everything is batched torch on the CPU, seeded by a ``torch.Generator``, and safe to call from
DataLoader workers. ``python -m estimator.augment bench --json`` measures it;
``python -m estimator.augment preview --out aug.png`` shows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from estimator.errors import EstimatorError
from estimator.model import TEST_POINTS, TRAIN_POINTS


@dataclass(frozen=True)
class AugmentConfig:
    """Attributes:
    translation: per-axis translation bound, metres (paper: 15 mm).
    scale: scale range (paper: 0.75-1.25).
    rotation: rotation bound about the camera z axis, radians (paper: pi).
    object_probability: share of samples that get an object (authors' code: 70%).
    object_scale: factor on the library object's own size.
    near_joint_sigma: object placement around a random joint, metres (authors: 30 mm).
    apart_probability: share of the objects placed apart from the hand instead.
    apart_gap: range of the gap between such an object and the nearest hand point, metres.
    pixel_size: z-buffer pixel, metres at the hand's depth.
    grid: z-buffer size in pixels (square, centred on the hand); points outside are dropped
        (80 pixels of 4 mm: the 32 cm of the crop box of ``estimator.preprocess``).
    self_tolerance: how far behind the object's nearest point in a pixel an object point may
        lie and still be seen, metres.
    """

    translation: float = 0.015
    scale: tuple[float, float] = (0.75, 1.25)
    rotation: float = math.pi
    object_probability: float = 0.7
    object_scale: tuple[float, float] = (0.75, 1.25)
    near_joint_sigma: float = 0.03
    apart_probability: float = 0.4
    apart_gap: tuple[float, float] = (0.01, 0.08)
    pixel_size: float = 0.004
    grid: int = 80
    self_tolerance: float = 0.004

    def __post_init__(self) -> None:
        if not 0 <= self.object_probability <= 1:
            raise EstimatorError("object_probability must lie in [0, 1]")
        if not 0 <= self.apart_probability <= 1:
            raise EstimatorError("apart_probability must lie in [0, 1]")
        if not 0 <= self.apart_gap[0] <= self.apart_gap[1]:
            raise EstimatorError(f"apart_gap must be 0 <= lo <= hi, got {self.apart_gap}")
        if self.pixel_size <= 0 or self.grid <= 2:
            raise EstimatorError("pixel_size must be positive and grid larger than 2")


class Augmented(NamedTuple):
    points: torch.Tensor  # (B, N, 3) the occluded input cloud, camera frame, metres
    clean: torch.Tensor  # (B, N, 3) the transformed clean hand (reconstruction target)
    joints: torch.Tensor  # (B, 21, 3) transformed with the hand
    is_object: torch.Tensor  # (B, N) bool, which input points are object
    has_object: torch.Tensor  # (B,) bool


def _rand(shape, generator, lo=0.0, hi=1.0) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(shape, generator=generator)


def random_rotations(n: int, generator: torch.Generator) -> torch.Tensor:
    """Uniform random rotation matrices (n, 3, 3) (normalised Gaussian quaternions)."""
    q = torch.randn(n, 4, generator=generator)
    q = q / q.norm(dim=1, keepdim=True)
    w, x, y, z = q.unbind(1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        dim=1,
    ).reshape(n, 3, 3)


def sample_rows(mask: torch.Tensor, n: int, generator: torch.Generator) -> torch.Tensor:
    """Indices (B, n) of ``n`` entries where ``mask`` (B, M) is true, per row: a random
    subset when the row has enough, else its true entries cycled in a random order.

    One random permutation of the columns serves the whole batch (rows are independent
    samples), which keeps this a cumulative sum instead of a per-row sort. A row with no true
    entry yields index 0.
    """
    b, m = mask.shape
    perm = torch.randperm(m, generator=generator)
    permuted = mask[:, perm]
    rank = permuted.long().cumsum(dim=1) - 1
    count = permuted.sum(dim=1).clamp(min=1)
    rows, cols = (permuted & (rank < n)).nonzero(as_tuple=True)
    first = torch.zeros(b, n, dtype=torch.long)
    first[rows, rank[rows, cols]] = perm[cols]
    return first.gather(1, torch.arange(n)[None, :] % count[:, None])


class Augmenter:
    """Object augmentation over a bank of object surface clouds.

    Args:
        object_points: (K, Q, 3) object surface points, object frame, metres.
        intrinsics: fx, fy of the camera (the z-buffer uses its projection).
        config: the augmentation parameters.
    """

    def __init__(
        self,
        object_points: np.ndarray | torch.Tensor,
        fx: float,
        fy: float,
        config: AugmentConfig = AugmentConfig(),
    ):
        bank = torch.from_numpy(np.array(object_points, dtype=np.float32))  # a private copy
        if bank.ndim != 3 or bank.shape[-1] != 3 or len(bank) == 0:
            raise EstimatorError(f"object points must be (K, Q, 3), got {tuple(bank.shape)}")
        self.bank = bank
        self.fx, self.fy = float(fx), float(fy)
        self.config = config

    # -- step 0 -----------------------------------------------------------------------------
    def jitter(
        self, points: torch.Tensor, joints: torch.Tensor, generator: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Translation, scale about the centroid and rotation about the camera z axis."""
        cfg = self.config
        b = points.shape[0]
        centre = joints.mean(dim=1, keepdim=True)  # (B, 1, 3)
        angle = _rand(b, generator, -cfg.rotation, cfg.rotation)
        c, s = torch.cos(angle), torch.sin(angle)
        zeros, ones = torch.zeros_like(c), torch.ones_like(c)
        rot = torch.stack([c, -s, zeros, s, c, zeros, zeros, zeros, ones], 1).reshape(b, 3, 3)
        scale = _rand((b, 1, 1), generator, *cfg.scale)
        shift = _rand((b, 1, 3), generator, -cfg.translation, cfg.translation)

        def apply(x: torch.Tensor) -> torch.Tensor:
            return (x - centre) @ rot.transpose(1, 2) * scale + centre + shift

        return apply(points), apply(joints)

    # -- steps 1-3 --------------------------------------------------------------------------
    def place_objects(
        self, joints: torch.Tensor, generator: torch.Generator, hand: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Object clouds (B, Q, 3) in the camera frame, near a random joint each, or apart
        from ``hand`` (B, P, 3) for the share ``apart_probability`` (not without ``hand``)."""
        cfg = self.config
        b = joints.shape[0]
        which = torch.randint(len(self.bank), (b,), generator=generator)
        obj = self.bank[which] @ random_rotations(b, generator).transpose(1, 2)
        obj = obj * _rand((b, 1, 1), generator, *cfg.object_scale)  # (B, Q, 3)
        joint = joints[torch.arange(b), torch.randint(joints.shape[1], (b,), generator=generator)]
        centre = joint + cfg.near_joint_sigma * torch.randn(b, 3, generator=generator)
        if hand is not None and cfg.apart_probability > 0:
            apart = torch.rand(b, generator=generator) < cfg.apart_probability
            centre = self._apart(obj, joint, hand, apart, centre, generator)
        return obj + centre[:, None]

    def _apart(
        self,
        obj: torch.Tensor,
        joint: torch.Tensor,
        hand: torch.Tensor,
        apart: torch.Tensor,
        centre: torch.Tensor,
        generator: torch.Generator,
        reach: float = 0.3,
        steps: int = 16,
    ) -> torch.Tensor:
        """``centre`` (B, 3) with the rows ``apart`` moved: from ``joint`` along a random
        direction, the first of ``steps`` positions up to ``reach`` m where the object (a
        subset of its points) clears every hand point (a subset) by the drawn gap; the last
        one if none does. The draws are made for every row, so that the generator's sequence
        does not depend on how many rows are apart."""
        b = obj.shape[0]
        direction = torch.randn(b, 3, generator=generator)
        direction = direction / direction.norm(dim=1, keepdim=True).clamp(min=1e-9)
        gap = _rand((b, 1), generator, *self.config.apart_gap)
        o = obj[:, torch.randperm(obj.shape[1], generator=generator)[:64]]
        h = hand[:, torch.randperm(hand.shape[1], generator=generator)[:128]]
        rows = apart.nonzero(as_tuple=True)[0]
        if len(rows) == 0:
            return centre
        t = torch.linspace(0.0, reach, steps)
        centres = joint[rows, None] + t[None, :, None] * direction[rows, None]  # (R, T, 3)
        placed = (centres[:, :, None] + o[rows, None]).reshape(len(rows), -1, 3)
        clearance = torch.cdist(placed, h[rows]).reshape(len(rows), steps, -1).amin(dim=2)
        ok = clearance >= gap[rows]
        first = torch.where(ok.any(dim=1), ok.float().argmax(dim=1), steps - 1)
        centre = centre.clone()
        centre[rows] = centres[torch.arange(len(rows)), first]
        return centre

    def occlude(
        self, hand: torch.Tensor, obj: torch.Tensor, reference: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Z-buffer hand (B, P, 3) against object (B, Q, 3).

        Returns the survivors' mask over the concatenated points (B, P + Q) and the
        concatenated points. ``reference`` (B, 3) centres the virtual image (the hand).
        """
        cfg = self.config
        b, p, _ = hand.shape
        q = obj.shape[1]
        pts = torch.cat([hand, obj], dim=1)  # (B, M, 3)
        is_obj = torch.zeros(b, p + q, dtype=torch.bool)
        is_obj[:, p:] = True
        z = pts[..., 2].clamp(min=1e-3)
        # Pixel coordinates of a virtual camera with the real camera's aspect, pixels of
        # pixel_size metres at the reference depth, centred on the reference's projection.
        zr = reference[:, 2:3].clamp(min=1e-3)
        ku = self.fx * cfg.pixel_size / zr  # real pixels per virtual pixel (B, 1)
        kv = self.fy * cfg.pixel_size / zr
        u = (self.fx * pts[..., 0] / z - self.fx * reference[:, 0:1] / zr) / ku
        v = (self.fy * pts[..., 1] / z - self.fy * reference[:, 1:2] / zr) / kv
        g = cfg.grid
        iu = torch.floor(u).long() + g // 2
        iv = torch.floor(v).long() + g // 2
        inside = (iu >= 0) & (iu < g) & (iv >= 0) & (iv < g) & (pts[..., 2] > 1e-3)
        pixel = (iv * g + iu).clamp(0, g * g - 1)

        far = torch.tensor(1e9)  # "nothing here" (finite: inf takes slow paths)

        def zbuffer(select: torch.Tensor) -> torch.Tensor:
            """Nearest depth per pixel of the selected points, (B, g * g)."""
            buf = torch.full((b, g * g), 1e9)
            zz = torch.where(select & inside, pts[..., 2], far)
            return buf.scatter_reduce_(1, pixel, zz, reduce="amin")

        def splat(buf: torch.Tensor) -> torch.Tensor:
            """Each pixel takes the nearest depth of its 3 x 3 neighbourhood (separable)."""
            img = torch.nn.functional.pad(buf.view(b, g, g), (1, 1, 1, 1), value=1e9)
            rows = torch.minimum(torch.minimum(img[:, :, :-2], img[:, :, 1:-1]), img[:, :, 2:])
            cols = torch.minimum(torch.minimum(rows[:, :-2], rows[:, 1:-1]), rows[:, 2:])
            return cols.reshape(b, -1)

        obj_near = zbuffer(is_obj)
        obj_splat = splat(obj_near).gather(1, pixel)
        hand_splat = splat(zbuffer(~is_obj)).gather(1, pixel)
        obj_near = obj_near.gather(1, pixel)
        zs = pts[..., 2]
        hand_ok = ~is_obj & (zs < obj_splat)
        obj_ok = is_obj & (zs < hand_splat) & (zs <= obj_near + cfg.self_tolerance)
        return (hand_ok | obj_ok) & inside, pts

    def __call__(
        self,
        points: torch.Tensor,
        joints: torch.Tensor,
        n: int,
        generator: torch.Generator,
        clean_points: int | None = None,
    ) -> Augmented:
        """Augment a batch: clean hand points (B, P, 3) and joints (B, 21, 3) -> ``Augmented``
        with ``n`` points per input cloud and ``clean_points`` (default ``n``) per clean one."""
        points = torch.as_tensor(points, dtype=torch.float32)
        joints = torch.as_tensor(joints, dtype=torch.float32)
        if points.ndim != 3 or points.shape[-1] != 3 or joints.shape[-2:] != (21, 3):
            raise EstimatorError(
                f"expected points (B, P, 3) and joints (B, 21, 3), got "
                f"{tuple(points.shape)} and {tuple(joints.shape)}"
            )
        b, p, _ = points.shape
        hand, joints = self.jitter(points, joints, generator)
        has_object = torch.rand(b, generator=generator) < self.config.object_probability
        obj = self.place_objects(joints, generator, hand)
        reference = joints.mean(dim=1)
        keep, merged = self.occlude(hand, obj, reference)
        # Samples without an object, or whose hand the object hid entirely, keep the clean hand.
        hand_left = keep[:, :p].sum(dim=1)
        use_object = has_object & (hand_left >= 32)
        keep = torch.where(
            use_object[:, None],
            keep,
            torch.cat(
                [
                    torch.ones(b, p, dtype=torch.bool),
                    torch.zeros(b, obj.shape[1], dtype=torch.bool),
                ],
                1,
            ),
        )
        idx = sample_rows(keep, n, generator)
        out = merged.gather(1, idx[..., None].expand(-1, -1, 3))
        is_object = idx >= p
        # Shard points are stored in random order, so a random cyclic window is a random
        # subset (cheaper than a permutation per row).
        start = torch.randint(p, (b, 1), generator=generator)
        clean_idx = (start + torch.arange(clean_points or n)[None, :]) % p
        clean = hand.gather(1, clean_idx[..., None].expand(-1, -1, 3))
        return Augmented(out, clean, joints, is_object, use_object)


__all__ = ["AugmentConfig", "Augmented", "Augmenter", "random_rotations", "sample_rows"]


# ---------------------------------------------------------------------------------------------
# Command line: python -m estimator.augment {bench,preview}


def _clean_batch(count: int, seed: int) -> tuple[np.ndarray, np.ndarray, object]:
    from estimator.synth.sampler import GenerateConfig, Sampler, sample_rng

    config = GenerateConfig(count=count, seed=seed)
    with Sampler(config) as sampler:
        samples = [sampler.sample(sample_rng(seed, 0, i)) for i in range(count)]
    return (
        np.stack([s["points"] for s in samples]),
        np.stack([s["joints"] for s in samples]),
        config.camera,
    )


def _augmenter(camera, split: str = "train") -> Augmenter:
    from estimator.objects import ObjectLibrary

    bank, _ = ObjectLibrary.procedural().point_bank(split, 512)
    return Augmenter(bank, camera.fx, camera.fy)


def write_preview(out: str, seed: int = 0, count: int = 6, size: int = 240) -> str:
    """Clean clouds after step 0 (left) and with the object (right), one pair per row; hand
    points skin-coloured, object points blue, darker further from the camera."""
    import os

    from PIL import Image

    from estimator.synth.preview import draw_cloud

    points, joints, camera = _clean_batch(count, seed)
    aug = _augmenter(camera)
    g = torch.Generator().manual_seed(seed)
    config = AugmentConfig(object_probability=1.0)
    aug.config = config
    result = aug(torch.from_numpy(points), torch.from_numpy(joints), TEST_POINTS["paper"], g)
    rows = []
    for i in range(count):
        clean, occl = result.clean[i].numpy(), result.points[i].numpy()
        uv = camera.project(np.concatenate([clean, occl]))
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        side = float(max(hi - lo)) * 1.1 + 10
        box = ((lo + hi) / 2 - side / 2, side)
        skin = np.array([235, 190, 160])

        def shade(p, base):
            t = (p[:, 2] - p[:, 2].min()) / max(np.ptp(p[:, 2]), 1e-6)
            return base[None] * (1.0 - 0.6 * t[:, None])

        left = draw_cloud(clean, shade(clean, skin), camera, box, size)
        colours = np.where(
            result.is_object[i].numpy()[:, None],
            shade(occl, np.array([90, 150, 255])),
            shade(occl, skin),
        )
        right = draw_cloud(occl, colours, camera, box, size)
        rows.append(np.concatenate([left, np.full((size, 4, 3), 80, np.uint8), right], axis=1))
    picture = np.concatenate(rows, axis=0)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    Image.fromarray(picture).save(out)
    return out


def main(argv: list[str] | None = None) -> int:
    import json
    import os
    import time

    from estimator.cli import ArgumentParser, positive_int

    parser = ArgumentParser(
        prog="python -m estimator.augment",
        description="The paper's object augmentation: bench and preview.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)
    bench = sub.add_parser("bench", help="augmented samples per second")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument("--batch", type=positive_int, default=256)
    bench.add_argument(
        "--points", type=positive_int, default=TRAIN_POINTS["paper"], help="N per cloud"
    )
    bench.add_argument("--seconds", type=float, default=3.0)
    bench.add_argument("--seed", type=int, default=0)
    prev = sub.add_parser("preview", help="clean vs augmented clouds side by side")
    prev.add_argument("--out", default="aug.png")
    prev.add_argument("--seed", type=int, default=0)
    prev.add_argument("--count", type=positive_int, default=6)
    args = parser.parse_args(argv)
    if args.command == "preview":
        print(f"preview written to {write_preview(args.out, args.seed, args.count)}")
        return 0
    points, joints, camera = _clean_batch(args.batch, args.seed)
    aug = _augmenter(camera)
    p, j = torch.from_numpy(points), torch.from_numpy(joints)
    g = torch.Generator().manual_seed(args.seed)
    aug(p, j, args.points, g)  # warm up
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < args.seconds:
        aug(p, j, args.points, g)
        n += args.batch
    rate = n / (time.perf_counter() - start)
    report = {
        "augment_samples_per_s": round(rate, 1),
        "batch": args.batch,
        "points": args.points,
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
    }
    print(json.dumps(report) if args.json else "\n".join(f"{k}: {v}" for k, v in report.items()))
    return 0


if __name__ == "__main__":
    import sys

    from estimator.cli import run

    sys.exit(run(main))
