"""What an object is: convex parts in the object's own frame (metres), and how it enters MuJoCo.

MuJoCo collides convex geoms exactly, and the union of the parts' surfaces is what a depth
camera sees.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Final

import mujoco
import numpy as np
import trimesh

from estimator.errors import EstimatorError
from estimator.geometry import sample_indices

# Object geoms collide with the hand (contype 1) and the world (4), not with each other.
OBJECT_CONTYPE: Final = 2
OBJECT_CONAFFINITY: Final = 1 | 4
OBJECT_GEOM_GROUP: Final = 3  # rendering hides this group for the clean hand


@dataclass(frozen=True)
class Part:
    """One convex piece: a MuJoCo primitive (``size`` as MuJoCo reads it) or a convex mesh."""

    kind: str  # box | cylinder | sphere | capsule | ellipsoid | mesh
    size: tuple[float, float, float]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    vertices: np.ndarray | None = None  # (V, 3) for meshes, in the part frame

    def trimesh(self) -> trimesh.Trimesh:
        """A closed convex mesh of the part in the object frame."""
        s = self.size
        if self.kind == "box":
            mesh = trimesh.creation.box(extents=2 * np.asarray(s))
        elif self.kind == "cylinder":
            mesh = trimesh.creation.cylinder(radius=s[0], height=2 * s[1], sections=32)
        elif self.kind == "sphere":
            mesh = trimesh.creation.icosphere(subdivisions=3, radius=s[0])
        elif self.kind == "capsule":
            mesh = trimesh.creation.capsule(height=2 * s[1], radius=s[0], count=[16, 16])
        elif self.kind == "ellipsoid":
            mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
            mesh.apply_scale(np.asarray(s))
        elif self.kind == "mesh":
            mesh = trimesh.Trimesh(vertices=self.vertices).convex_hull
        else:
            raise EstimatorError(f"unknown part kind {self.kind!r}")
        transform = np.eye(4)
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, np.asarray(self.quat, dtype=np.float64))
        transform[:3, :3] = mat.reshape(3, 3)
        transform[:3, 3] = self.pos
        mesh.apply_transform(transform)
        return mesh


@dataclass(frozen=True)
class SynthObject:
    """An object: a name, a category, its split and its convex parts (object frame, metres)."""

    name: str
    category: str
    split: str
    parts: tuple[Part, ...]

    @cached_property
    def meshes(self) -> list[trimesh.Trimesh]:
        return [p.trimesh() for p in self.parts]

    @cached_property
    def planes(self) -> list[np.ndarray]:
        """Per part, the unique face planes (F, 4) n.x + d = 0 with outward normals."""
        out = []
        for mesh in self.meshes:
            n = mesh.face_normals
            d = -np.einsum("fk,fk->f", n, mesh.triangles[:, 0])
            out.append(np.unique(np.round(np.column_stack([n, d]), 7), axis=0))
        return out

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) the lowest and highest corner of the box holding every part (object frame)."""
        corners = np.array([m.bounds for m in self.meshes])
        return np.array([corners[:, 0].min(axis=0), corners[:, 1].max(axis=0)])

    @property
    def extents(self) -> np.ndarray:
        lo, hi = self.bounds
        return hi - lo

    @property
    def radius(self) -> float:
        """Radius of the smallest origin-centred ball holding the object."""
        return float(max(np.linalg.norm(m.vertices, axis=1).max() for m in self.meshes))

    def surface_points(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """``count`` points uniform on the surface of the union of the parts, (count, 3)."""
        meshes = self.meshes
        areas = np.array([m.area for m in meshes])
        want = max(count * 3, 64)
        per_part = rng.multinomial(want, areas / areas.sum())
        pts = []
        for mesh, k in zip(meshes, per_part, strict=True):
            if k == 0:
                continue
            seed = int(rng.integers(2**31))
            p, _ = trimesh.sample.sample_surface(mesh, int(k), seed=seed)
            pts.append(p)
        points = np.concatenate(pts)
        # Drop points buried inside another part: what remains is the union's surface.
        outside = np.ones(len(points), dtype=bool)
        if len(meshes) > 1:
            for planes in self.planes:
                signed = points @ planes[:, :3].T + planes[:, 3]  # (P, F), < 0 inside
                outside &= ~np.all(signed < -1e-4, axis=1)
        points = points[outside]
        return points[sample_indices(len(points), count, rng)].astype(np.float32)

    def add_to_spec(
        self,
        spec: mujoco.MjSpec,
        body_name: str = "object",
        density: float = 400.0,
        friction: tuple[float, float, float] = (1.0, 0.02, 0.001),
        free: bool = True,
        mocap: bool = False,
        group: int = OBJECT_GEOM_GROUP,
        collide: bool = True,
    ) -> mujoco.MjsBody:
        """Add the object as a body whose geoms are the parts: free (physics), mocap (posed by
        ``data.mocap_pos``/``mocap_quat``, for rendering) or fixed."""
        body = spec.worldbody.add_body(name=body_name, mocap=mocap)
        if free and not mocap:
            body.add_freejoint(name=f"{body_name}_free")
        types = {
            "box": mujoco.mjtGeom.mjGEOM_BOX,
            "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
            "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
            "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
            "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            "mesh": mujoco.mjtGeom.mjGEOM_MESH,
        }
        for i, part in enumerate(self.parts):
            kwargs = {}
            if part.kind == "mesh":
                mesh_name = f"{body_name}_mesh{i}"
                spec.add_mesh(
                    name=mesh_name, uservert=np.asarray(part.vertices, dtype=np.float64).ravel()
                )
                kwargs["meshname"] = mesh_name
            body.add_geom(
                name=f"{body_name}_part{i}",
                type=types[part.kind],
                size=list(part.size),
                pos=list(part.pos),
                quat=list(part.quat),
                density=density,
                friction=list(friction),
                condim=4,
                solref=[0.004, 1.0],
                contype=OBJECT_CONTYPE if collide else 0,
                conaffinity=OBJECT_CONAFFINITY if collide else 0,
                group=group,
                rgba=[0.35, 0.55, 0.8, 1.0],
                **kwargs,
            )
        return body


__all__ = ["OBJECT_CONAFFINITY", "OBJECT_CONTYPE", "OBJECT_GEOM_GROUP", "Part", "SynthObject"]
