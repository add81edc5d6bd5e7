"""A picture of what the generator makes: depth frames with the 21 joints and bones drawn.

Rows alternate egocentric and third-person views; each cell is the full camera's depth frame
(with the sensor model unless disabled), cropped around the hand and shaded so that its shape
reads at a glance, with the true skeleton on top (thumb red, index orange, middle green, ring
blue, little purple) and a label: pose family, view, distance.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from estimator.errors import EstimatorError
from estimator.skeleton import BONES, finger_of
from estimator.synth.prior import FAMILY_NAMES
from estimator.synth.render import DepthRenderer
from estimator.synth.sampler import GenerateConfig, Sampler, sample_rng
from estimator.synth.views import ViewKind

FINGER_COLOURS = {
    "thumb": (230, 60, 60),
    "index": (250, 160, 40),
    "middle": (70, 200, 90),
    "ring": (60, 140, 240),
    "little": (170, 90, 220),
    None: (255, 255, 255),
}
CELL = 240


def shade_depth(depth: np.ndarray, fx: float) -> np.ndarray:
    """Depth (H, W) metres -> RGB uint8: Lambert shading from surface normals, tinted by
    depth, black where there is no reading."""
    valid = depth > 0
    z = np.where(valid, depth, np.nan)
    gy, gx = np.gradient(z)
    # Surface normal from the depth gradient (pixel steps are z / fx metres wide).
    step = z / fx
    n = np.stack([-gx / step, -gy / step, -np.ones_like(z)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    light = np.array([0.4, -0.5, -0.77])
    light /= np.linalg.norm(light)
    lambert = np.clip(np.nan_to_num(n @ light, nan=0.0), 0.0, 1.0)
    zs = z[valid]
    near, far = (np.percentile(zs, 2), np.percentile(zs, 98)) if zs.size else (0.0, 1.0)
    t = np.clip((np.nan_to_num(z, nan=far) - near) / max(far - near, 1e-6), 0.0, 1.0)
    base = np.stack([1.0 - 0.45 * t, 0.85 - 0.35 * t, 0.7 + 0.2 * t], axis=-1)
    rgb = base * (0.25 + 0.75 * lambert[..., None])
    rgb[~valid] = 0.0
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def _cell(depth: np.ndarray, joints_uv: np.ndarray, fx: float, label: str) -> np.ndarray:
    lo = joints_uv.min(axis=0)
    hi = joints_uv.max(axis=0)
    side = max(hi - lo) * 1.35 + 20
    c = 0.5 * (lo + hi)
    u0, v0 = c - side / 2
    image = Image.fromarray(shade_depth(depth, fx))
    crop = image.crop((int(u0), int(v0), int(u0 + side), int(v0 + side)))
    crop = crop.resize((CELL, CELL), Image.Resampling.BILINEAR)
    k = CELL / int(side)
    uv = (joints_uv - [int(u0), int(v0)]) * k
    draw = ImageDraw.Draw(crop)
    for p, ch in BONES:
        draw.line([tuple(uv[p]), tuple(uv[ch])], fill=FINGER_COLOURS[finger_of(ch)], width=2)
    for j, (u, v) in enumerate(uv):
        col = FINGER_COLOURS[finger_of(j)]
        draw.ellipse([u - 2.5, v - 2.5, u + 2.5, v + 2.5], fill=col, outline=(0, 0, 0))
    draw.text((4, 3), label, fill=(255, 255, 120))
    return np.asarray(crop)


def write_preview(
    out: str | os.PathLike, seed: int = 0, columns: int = 6, rows: int = 4, noise: bool = True
) -> Path:
    """Render a rows x columns grid (rows alternate egocentric / third person) to ``out``."""
    out = Path(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise EstimatorError(f"cannot write preview to {out}: {e.strerror or e}") from None
    config = GenerateConfig(count=1, seed=seed, noise=noise)
    grid = []
    with (
        Sampler(config) as sampler,
        DepthRenderer(sampler.hand.model, sampler.camera.width, sampler.camera.height) as full,
    ):
        for r in range(rows):
            kind = ViewKind.EGOCENTRIC if r % 2 == 0 else ViewKind.THIRD_PERSON
            row = []
            for c in range(columns):
                rng = sample_rng(seed, 10_000 + r, c)
                placed = None
                while placed is None:
                    placed = sampler.place_hand(rng, kind)
                depth = full.render(sampler.hand.data, sampler.camera)
                if sampler.noise is not None:
                    depth = sampler.noise.apply(depth, rng)
                label = (
                    f"{FAMILY_NAMES[placed.pose.family]} "
                    f"{'ego' if kind == ViewKind.EGOCENTRIC else '3rd'} "
                    f"{np.linalg.norm(placed.view.palm_centre):.2f} m"
                )
                row.append(
                    _cell(depth, sampler.camera.project(placed.joints), sampler.camera.fx, label)
                )
            grid.append(np.concatenate(row, axis=1))
    picture = np.concatenate(grid, axis=0)
    tmp = out.with_name(f".{out.name}.tmp.png")
    Image.fromarray(picture).save(tmp)
    os.replace(tmp, out)
    return out


def draw_cloud(
    points: np.ndarray,
    colours: np.ndarray,
    camera,
    box,
    size: int,
    joints: np.ndarray | None = None,
) -> np.ndarray:
    """Points (camera frame) drawn as discs through ``camera`` into a ``size`` square showing
    ``box`` = ((u0, v0), side) of the image, far points first; optionally the skeleton."""
    image = Image.new("RGB", (size, size))
    draw = ImageDraw.Draw(image)
    (u0, v0), side = box

    def to_px(xyz):
        return (camera.project(xyz) - [u0, v0]) / side * size

    xy = to_px(points)
    order = np.argsort(-points[:, 2])
    for (x, y), c in zip(xy[order], colours[order], strict=True):
        draw.ellipse([x - 1.6, y - 1.6, x + 1.6, y + 1.6], fill=tuple(int(v) for v in c))
    if joints is not None:
        uv = to_px(joints)
        for p, ch in BONES:
            draw.line([tuple(uv[p]), tuple(uv[ch])], fill=FINGER_COLOURS[finger_of(ch)], width=2)
    return np.asarray(image)


def write_interacting_preview(
    out: str | os.PathLike, seed: int = 0, count: int = 8, size: int = 220
) -> Path:
    """Interacting samples: the input cloud (hand skin-coloured, object blue, with the true
    skeleton) beside the clean hand from the same view."""
    from estimator.synth.generate import make_sampler

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    config = GenerateConfig(kind="interacting", count=count, seed=seed)
    cells = []
    with make_sampler(config) as sampler:
        for i in range(count):
            s = sampler.sample(sample_rng(seed, 20_000, i))
            uv = sampler.camera.project(np.concatenate([s["points"], s["clean_points"]]))
            lo, hi = uv.min(axis=0), uv.max(axis=0)
            side = float(max(hi - lo)) * 1.1 + 10
            box = ((lo + hi) / 2 - side / 2, side)
            skin, blue = np.array([235, 190, 160]), np.array([90, 150, 255])
            colours = np.where(s["is_object"][:, None], blue, skin)
            left = draw_cloud(s["points"], colours, sampler.camera, box, size, s["joints"])
            right = draw_cloud(
                s["clean_points"],
                np.tile(skin, (len(s["clean_points"]), 1)),
                sampler.camera,
                box,
                size,
            )
            name = str(sampler.names[s["object_id"]])
            pair = Image.fromarray(np.concatenate([left, right], axis=1))
            ImageDraw.Draw(pair).text(
                (4, 3), f"{FAMILY_NAMES[s['family']]} {name}", fill=(255, 255, 120)
            )
            cells.append(np.asarray(pair))
    rows = [np.concatenate(cells[k : k + 2], axis=1) for k in range(0, len(cells) - 1, 2)]
    Image.fromarray(np.concatenate(rows, axis=0)).save(out)
    return out


__all__ = ["draw_cloud", "shade_depth", "write_interacting_preview", "write_preview"]
