"""The procedural objects: eleven categories, made from a fixed seed (no download).

Every instance is the same on every machine. Sizes span 3-20 cm.

| category     | parts                                     | split                         |
|--------------|-------------------------------------------|-------------------------------|
| box          | one box                                   | train; instances 4 mod 5 test |
| cylinder     | one cylinder                              | as box                        |
| sphere       | one sphere                                | as box                        |
| capsule      | one capsule                               | as box                        |
| superquadric | one convex superellipsoid mesh            | as box                        |
| convex_hull  | hull of 8-30 random points                | as box                        |
| mug          | 16 wall boxes, a base, a handle arc       | as box                        |
| ring         | 12 capsules round a circle (a torus)      | as box                        |
| composite    | hammer / T / L shapes of boxes, cylinders | as box                        |
| ellipsoid    | one ellipsoid                             | test only (unseen category)   |
| bowl         | 16 tilted wall boxes and a base           | test only (unseen category)   |

So the test split holds whole categories never seen in training and unseen instances of the
training categories, as EgoDexter's objects were unseen (``procedural_split``).
"""

from __future__ import annotations

from typing import Final

import mujoco
import numpy as np

from estimator.errors import EstimatorError
from estimator.objects.parts import Part, SynthObject

CATEGORIES: Final = (
    "box",
    "cylinder",
    "sphere",
    "capsule",
    "superquadric",
    "convex_hull",
    "mug",
    "ring",
    "composite",
    "ellipsoid",
    "bowl",
)
TEST_CATEGORIES: Final = frozenset({"ellipsoid", "bowl"})
INSTANCES_PER_CATEGORY: Final = 40
LIBRARY_SEED: Final = 20_171_001  # fixed: every machine makes the same objects


def procedural_split(category: str, instance: int) -> str:
    """``"test"`` for the held-out categories and every instance 4 mod 5, else ``"train"``."""
    return "test" if category in TEST_CATEGORIES or instance % 5 == 4 else "train"


def _quat_about(axis, angle: float) -> tuple[float, float, float, float]:
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    s = np.sin(angle / 2)
    return (float(np.cos(angle / 2)), *(float(a) for a in axis * s))


def _ring_of_boxes(
    n: int, radius: float, height: float, thickness: float, z0: float, tilt: float = 0.0
) -> list[Part]:
    """``n`` boxes standing round a circle: a cylindrical (or, tilted, conical) wall."""
    top = radius + np.sin(tilt) * height  # the widest circle the wall reaches
    half_width = max(radius, top) * np.tan(np.pi / n) * 1.08  # a little overlap, no gaps
    parts = []
    for k in range(n):
        phi = 2 * np.pi * k / n
        # Rotate about z to face outwards, then tilt outwards about the tangent.
        qz = np.array(_quat_about([0, 0, 1], phi))
        qt = np.array(_quat_about([0, 1, 0], tilt))
        q = np.empty(4)
        mujoco.mju_mulQuat(q, qz, qt)
        r = radius + np.sin(tilt) * height / 2
        parts.append(
            Part(
                "box",
                (thickness / 2, half_width, height / 2),
                (r * np.cos(phi), r * np.sin(phi), z0 + np.cos(tilt) * height / 2),
                tuple(q),
            )
        )
    return parts


def _superquadric_vertices(a, b, c, e1, e2, n=20) -> np.ndarray:
    eta = np.linspace(-np.pi / 2, np.pi / 2, n)
    omega = np.linspace(-np.pi, np.pi, 2 * n, endpoint=False)
    eta, omega = np.meshgrid(eta, omega)

    def spow(x, e):
        return np.sign(x) * np.abs(x) ** e

    x = a * spow(np.cos(eta), e1) * spow(np.cos(omega), e2)
    y = b * spow(np.cos(eta), e1) * spow(np.sin(omega), e2)
    z = c * spow(np.sin(eta), e1)
    return np.unique(np.round(np.stack([x, y, z], -1).reshape(-1, 3), 9), axis=0)


def _make_parts(category: str, rng: np.random.Generator) -> list[Part]:
    u = rng.uniform
    if category == "box":
        dims = np.sort([u(0.03, 0.08), u(0.04, 0.14), u(0.05, 0.20)])
        return [Part("box", tuple(rng.permutation(dims) / 2))]
    if category == "cylinder":
        return [Part("cylinder", (u(0.015, 0.045), u(0.015, 0.10), 0.0))]
    if category == "sphere":
        return [Part("sphere", (u(0.015, 0.05), 0.0, 0.0))]
    if category == "capsule":
        return [Part("capsule", (u(0.012, 0.035), u(0.01, 0.08), 0.0))]
    if category == "ellipsoid":
        return [Part("ellipsoid", tuple(np.sort([u(0.015, 0.04), u(0.025, 0.06), u(0.03, 0.09)])))]
    if category == "superquadric":
        verts = _superquadric_vertices(
            u(0.02, 0.06), u(0.02, 0.06), u(0.02, 0.08), u(0.25, 1.8), u(0.25, 1.8)
        )
        return [Part("mesh", (0.0, 0.0, 0.0), vertices=verts)]
    if category == "convex_hull":
        axes = np.array([u(0.02, 0.07), u(0.02, 0.07), u(0.02, 0.09)])
        pts = rng.normal(size=(int(rng.integers(8, 31)), 3))
        pts = pts / np.linalg.norm(pts, axis=1, keepdims=True) * u(0.6, 1.0, (len(pts), 1))
        return [Part("mesh", (0.0, 0.0, 0.0), vertices=pts * axes)]
    if category == "mug":
        radius, height, wall = u(0.03, 0.045), u(0.07, 0.12), 0.006
        parts = _ring_of_boxes(16, radius - wall / 2, height, wall, -height / 2)
        parts.append(Part("cylinder", (radius - wall / 2, 0.004, 0.0), (0, 0, -height / 2 + 0.004)))
        handle_r, thick = u(0.02, 0.03), u(0.005, 0.008)
        cx = radius  # the handle's ends meet the wall
        for k in range(5):  # a half circle of capsules on the +x side
            a0, a1 = np.pi * (-0.5 + k / 5), np.pi * (-0.5 + (k + 1) / 5)
            p0 = np.array([cx + handle_r * np.cos(a0), 0.0, handle_r * np.sin(a0)])
            p1 = np.array([cx + handle_r * np.cos(a1), 0.0, handle_r * np.sin(a1)])
            parts.append(_capsule_between(p0, p1, thick))
        return parts
    if category == "ring":
        major, minor = u(0.03, 0.07), u(0.006, 0.015)
        n = 12
        pts = [
            np.array([major * np.cos(2 * np.pi * k / n), major * np.sin(2 * np.pi * k / n), 0])
            for k in range(n + 1)
        ]
        return [_capsule_between(pts[k], pts[k + 1], minor) for k in range(n)]
    if category == "bowl":
        radius, depth, wall = u(0.05, 0.09), u(0.03, 0.06), 0.006
        base = radius * u(0.4, 0.6)
        tilt = np.arctan2(radius - base, depth)
        slant = np.hypot(radius - base, depth)
        parts = _ring_of_boxes(16, base, slant, wall, -depth / 2, tilt)
        parts.append(Part("cylinder", (base, wall / 2, 0.0), (0, 0, -depth / 2 + wall / 2)))
        return parts
    if category == "composite":
        shape = rng.integers(3)
        handle_r, handle_h = u(0.012, 0.02), u(0.04, 0.075)
        if shape == 0:  # hammer: a handle and a head across its end
            head = (u(0.015, 0.025), u(0.04, 0.07), u(0.015, 0.025))
            return [
                Part("cylinder", (handle_r, handle_h, 0.0)),
                Part("box", head, (0.0, 0.0, handle_h + head[2])),
            ]  # long side across
        if shape == 1:  # T: two crossed boxes
            a = (u(0.01, 0.02), u(0.01, 0.02), u(0.04, 0.08))
            b = (u(0.05, 0.08), a[1], u(0.01, 0.02))
            return [Part("box", a), Part("box", b, (0.0, 0.0, a[2] + b[2]))]
        a = (u(0.01, 0.02), u(0.015, 0.03), u(0.04, 0.08))  # L
        b = (u(0.03, 0.06), a[1], a[0])
        return [Part("box", a), Part("box", b, (b[0] - a[0], 0.0, a[2] + b[2]))]
    raise EstimatorError(f"unknown object category {category!r}; known: {', '.join(CATEGORIES)}")


def _capsule_between(p0: np.ndarray, p1: np.ndarray, radius: float) -> Part:
    axis = p1 - p0
    quat = np.empty(4)
    mujoco.mju_quatZ2Vec(quat, axis)
    return Part(
        "capsule",
        (radius, float(np.linalg.norm(axis)) / 2, 0.0),
        tuple(0.5 * (p0 + p1)),
        tuple(quat),
    )


def _centre_parts(parts: list[Part]) -> list[Part]:
    """Shift the parts so that the object's bounding box is centred on the origin."""
    bounds = np.array([p.trimesh().bounds for p in parts])
    centre = 0.5 * (bounds[:, 0].min(axis=0) + bounds[:, 1].max(axis=0))
    return [
        Part(p.kind, p.size, tuple(np.asarray(p.pos) - centre), p.quat, p.vertices) for p in parts
    ]


def procedural_object(category: str, instance: int) -> SynthObject:
    """Instance ``instance`` of a procedural category: the same on every machine."""
    if category not in CATEGORIES:
        raise EstimatorError(f"unknown object category {category!r}; known: {CATEGORIES}")
    rng = np.random.default_rng([LIBRARY_SEED, CATEGORIES.index(category), instance])
    split = procedural_split(category, instance)
    parts = _centre_parts(_make_parts(category, rng))
    return SynthObject(f"{category}_{instance:03d}", category, split, tuple(parts))


__all__ = [
    "CATEGORIES",
    "INSTANCES_PER_CATEGORY",
    "LIBRARY_SEED",
    "TEST_CATEGORIES",
    "procedural_object",
    "procedural_split",
]
