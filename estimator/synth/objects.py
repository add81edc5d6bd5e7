"""Objects for hands to hold: a procedural library and folders of user meshes.

Every object is a union of convex parts in its own frame (metres, centred on its bounding box):
MuJoCo collides convex geoms exactly, and the union's surface is what a depth camera sees.

The procedural library needs no download: eleven categories, 40 instances each, made from a
fixed seed so that every machine has the same objects. Sizes span 3-20 cm.

| category     | parts                                   | split                        |
|--------------|-----------------------------------------|------------------------------|
| box          | one box                                 | train; instances 4 mod 5 test |
| cylinder     | one cylinder                            | as box                       |
| sphere       | one sphere                              | as box                       |
| capsule      | one capsule                             | as box                       |
| superquadric | one convex superellipsoid mesh          | as box                       |
| convex_hull  | hull of 8-30 random points              | as box                       |
| mug          | 16 wall boxes, a base, a handle arc     | as box                       |
| ring         | 12 capsules round a circle (a torus)    | as box                       |
| composite    | hammer / T / L shapes of boxes, cylinders| as box                      |
| ellipsoid    | one ellipsoid                           | test only (unseen category)  |
| bowl         | 16 tilted wall boxes and a base         | test only (unseen category)  |

So the test split holds whole categories never seen in training and unseen instances of the
training categories, as EgoDexter's objects were unseen.

A folder of OBJ/STL/PLY meshes (``ObjectLibrary.from_folder``; ShapeNet, YCB) is a library too:
each mesh is centred and scaled to a graspable size, and becomes one convex part (its hull) when
nearly convex, else a convex decomposition (CoACD), cached in ``~/.cache/aae-teleop``. The category
is the mesh's folder; about one mesh in five (by a CRC32 hash of its path) is a test instance,
and with five or more categories, those whose name hashes to 0 mod 5 (about one in five) are held
out whole. A broken mesh (unreadable, empty,
non-finite, degenerate, over ``MAX_MESH_BYTES`` or with coordinates beyond ``MAX_COORDINATE``)
is skipped with a one-line warning naming the file. Meshes are parsed from their bytes, so a
file they name (an OBJ's ``mtllib``, a texture) is never read.
"""

from __future__ import annotations

import functools
import hashlib
import io
import logging
import os
import zipfile
import zlib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Final

import mujoco
import numpy as np
import trimesh

from estimator.errors import EstimatorError
from estimator.geometry import sample_indices

_log = logging.getLogger(__name__)

CATEGORIES: Final = ("box", "cylinder", "sphere", "capsule", "superquadric", "convex_hull",
                     "mug", "ring", "composite", "ellipsoid", "bowl")
TEST_CATEGORIES: Final = frozenset({"ellipsoid", "bowl"})
INSTANCES_PER_CATEGORY: Final = 40
LIBRARY_SEED: Final = 20_171_001  # fixed: every machine makes the same objects
MESH_SUFFIXES: Final = (".obj", ".stl", ".ply")
MAX_MESH_BYTES: Final = 256 * 2**20  # a graspable object's mesh needs no more
MAX_COORDINATE: Final = 1e6  # in any unit (m, mm), a graspable object's vertices lie within this
SPLITS: Final = ("train", "test", "all")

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
    def extents(self) -> np.ndarray:
        bounds = np.array([m.bounds for m in self.meshes])
        return bounds[:, 1].max(axis=0) - bounds[:, 0].min(axis=0)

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

    def add_to_spec(self, spec: mujoco.MjSpec, body_name: str = "object",
                    density: float = 400.0, friction: tuple[float, float, float] = (1.0, 0.02,
                                                                                    0.001),
                    free: bool = True, mocap: bool = False, group: int = OBJECT_GEOM_GROUP,
                    collide: bool = True) -> mujoco.MjsBody:
        """Add the object as a body whose geoms are the parts: free (physics), mocap (posed by
        ``data.mocap_pos``/``mocap_quat``, for rendering) or fixed."""
        body = spec.worldbody.add_body(name=body_name, mocap=mocap)
        if free and not mocap:
            body.add_freejoint(name=f"{body_name}_free")
        types = {"box": mujoco.mjtGeom.mjGEOM_BOX, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
                 "sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
                 "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID, "mesh": mujoco.mjtGeom.mjGEOM_MESH}
        for i, part in enumerate(self.parts):
            kwargs = {}
            if part.kind == "mesh":
                mesh_name = f"{body_name}_mesh{i}"
                spec.add_mesh(name=mesh_name, uservert=np.asarray(part.vertices,
                                                                  dtype=np.float64).ravel())
                kwargs["meshname"] = mesh_name
            body.add_geom(name=f"{body_name}_part{i}", type=types[part.kind],
                          size=list(part.size), pos=list(part.pos), quat=list(part.quat),
                          density=density, friction=list(friction), condim=4,
                          solref=[0.004, 1.0],
                          contype=OBJECT_CONTYPE if collide else 0,
                          conaffinity=OBJECT_CONAFFINITY if collide else 0,
                          group=group, rgba=[0.35, 0.55, 0.8, 1.0], **kwargs)
        return body


# ---------------------------------------------------------------------------------------------
# Procedural objects.


def _quat_about(axis, angle: float) -> tuple[float, float, float, float]:
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    s = np.sin(angle / 2)
    return (float(np.cos(angle / 2)), *(float(a) for a in axis * s))


def _ring_of_boxes(n: int, radius: float, height: float, thickness: float, z0: float,
                   tilt: float = 0.0) -> list[Part]:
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
        parts.append(Part("box", (thickness / 2, half_width, height / 2),
                          (r * np.cos(phi), r * np.sin(phi), z0 + np.cos(tilt) * height / 2),
                          tuple(q)))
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
        return [Part("ellipsoid", tuple(np.sort([u(0.015, 0.04), u(0.025, 0.06),
                                                 u(0.03, 0.09)])))]
    if category == "superquadric":
        verts = _superquadric_vertices(u(0.02, 0.06), u(0.02, 0.06), u(0.02, 0.08),
                                       u(0.25, 1.8), u(0.25, 1.8))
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
        pts = [np.array([major * np.cos(2 * np.pi * k / n), major * np.sin(2 * np.pi * k / n), 0])
               for k in range(n + 1)]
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
            return [Part("cylinder", (handle_r, handle_h, 0.0)),
                    Part("box", head, (0.0, 0.0, handle_h + head[2]))]  # long side across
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
    return Part("capsule", (radius, float(np.linalg.norm(axis)) / 2, 0.0),
                tuple(0.5 * (p0 + p1)), tuple(quat))


def _centre_parts(parts: list[Part]) -> list[Part]:
    """Shift the parts so that the object's bounding box is centred on the origin."""
    bounds = np.array([p.trimesh().bounds for p in parts])
    centre = 0.5 * (bounds[:, 0].min(axis=0) + bounds[:, 1].max(axis=0))
    return [Part(p.kind, p.size, tuple(np.asarray(p.pos) - centre), p.quat, p.vertices)
            for p in parts]


def procedural_object(category: str, instance: int) -> SynthObject:
    """Instance ``instance`` of a procedural category: the same on every machine."""
    if category not in CATEGORIES:
        raise EstimatorError(f"unknown object category {category!r}; known: {CATEGORIES}")
    rng = np.random.default_rng([LIBRARY_SEED, CATEGORIES.index(category), instance])
    split = "test" if category in TEST_CATEGORIES or instance % 5 == 4 else "train"
    parts = _centre_parts(_make_parts(category, rng))
    return SynthObject(f"{category}_{instance:03d}", category, split, tuple(parts))


# ---------------------------------------------------------------------------------------------
# Libraries.


class ObjectLibrary:
    """A set of objects by name, each with a category and a split; objects are made lazily."""

    def __init__(self, entries: dict[str, tuple[str, str]], factory, source: str):
        self._entries = entries  # name -> (category, split)
        self._factory = factory
        self._cache: dict[str, SynthObject] = {}
        self.source = source

    @classmethod
    def procedural(cls) -> ObjectLibrary:
        entries = {}
        for category in CATEGORIES:
            for i in range(INSTANCES_PER_CATEGORY):
                split = "test" if category in TEST_CATEGORIES or i % 5 == 4 else "train"
                entries[f"{category}_{i:03d}"] = (category, split)

        def factory(name: str) -> SynthObject:
            category, index = name.rsplit("_", 1)
            return procedural_object(category, int(index))

        return cls(entries, factory, "procedural")

    @classmethod
    def from_folder(cls, folder: str | os.PathLike, target_extent: float = 0.12,
                    cache_dir: str | os.PathLike | None = None) -> ObjectLibrary:
        """A library of the OBJ/STL/PLY meshes under ``folder`` (see the module docstring).

        Meshes are loaded and checked now, so that broken ones are reported once, up front.
        """
        folder = Path(folder)
        if not folder.is_dir():
            raise EstimatorError(f"--objects {folder}: not a folder")
        files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in MESH_SUFFIXES)
        if not files:
            raise EstimatorError(f"--objects {folder}: no .obj, .stl or .ply meshes in it")
        cache = Path(cache_dir) if cache_dir else Path.home() / ".cache" / "aae-teleop" / "objects"
        categories = sorted({_category_of(folder, f) for f in files})
        held_out = ({c for c in categories if zlib.crc32(c.encode()) % 5 == 0}
                    if len(categories) >= 5 else set())
        objects: dict[str, SynthObject] = {}
        for f in files:
            rel = f.relative_to(folder).as_posix()
            category = _category_of(folder, f)
            split = ("test" if category in held_out or zlib.crc32(rel.encode()) % 5 == 0
                     else "train")
            try:
                parts = mesh_parts(f, target_extent, cache)
            except EstimatorError as e:
                _log.warning("skipping mesh %s: %s", f, e)
                continue
            name = rel.rsplit(".", 1)[0].replace("/", "__")
            objects[name] = SynthObject(name, category, split, tuple(parts))
        if not objects:
            raise EstimatorError(f"--objects {folder}: none of its {len(files)} meshes is usable")
        entries = {n: (o.category, o.split) for n, o in objects.items()}
        return cls(entries, objects.__getitem__, str(folder))

    def names(self, split: str = "all") -> list[str]:
        if split not in SPLITS:
            raise EstimatorError(f"unknown split {split!r}; use train, test or all")
        return [n for n, (_, s) in self._entries.items() if split == "all" or s == split]

    def categories(self, split: str = "all") -> list[str]:
        return sorted({self._entries[n][0] for n in self.names(split)})

    def get(self, name: str) -> SynthObject:
        if name not in self._entries:
            raise EstimatorError(f"no object {name!r} in the {self.source} library")
        if name not in self._cache:
            self._cache[name] = self._factory(name)
        return self._cache[name]

    def __len__(self) -> int:
        return len(self._entries)

    def point_bank(self, split: str, points: int = 512, seed: int = 0
                   ) -> tuple[np.ndarray, list[str]]:
        """Surface points of every object of a split, (K, points, 3) float32, and the names."""
        names = self.names(split)
        if not names:
            raise EstimatorError(f"the {self.source} library has no {split} objects")
        rng = np.random.default_rng([seed, zlib.crc32(split.encode())])
        bank = np.stack([self.get(n).surface_points(points, rng) for n in names])
        return bank, names


@functools.lru_cache(maxsize=4)
def procedural_point_bank(split: str, points: int = 512, seed: int = 0
                          ) -> tuple[np.ndarray, tuple[str, ...]]:
    """``ObjectLibrary.procedural().point_bank``, made once per process (it takes seconds)."""
    bank, names = ObjectLibrary.procedural().point_bank(split, points, seed)
    bank.setflags(write=False)
    return bank, tuple(names)


def _category_of(root: Path, file: Path) -> str:
    parent = file.parent.relative_to(root)
    return parent.parts[0] if parent.parts else "mesh"


def mesh_parts(path: Path, target_extent: float, cache_dir: Path) -> list[Part]:
    """Convex parts of a mesh file, centred and scaled; cached by file content."""
    raw = _read_mesh_file(path)
    key = hashlib.sha1(raw + f"{target_extent:.6f}".encode()).hexdigest()
    cached = cache_dir / f"{key}.npz"
    if cached.exists():
        try:
            with np.load(cached, allow_pickle=False) as z:
                return [Part("mesh", (0.0, 0.0, 0.0), vertices=z[k]) for k in sorted(z.files)]
        except (OSError, ValueError, zipfile.BadZipFile):
            cached.unlink(missing_ok=True)
    mesh = load_mesh(path, target_extent, raw)
    hull = mesh.convex_hull
    convex = mesh.is_watertight and mesh.volume > 0 and hull.volume / mesh.volume < 1.1
    if convex or not mesh.is_watertight:
        pieces = [hull.vertices]
    else:
        pieces = _decompose(mesh)
    try:
        from estimator.io import write_npz

        cache_dir.mkdir(parents=True, exist_ok=True)
        write_npz(cached, {f"part{i:03d}": np.asarray(v) for i, v in enumerate(pieces)})
    except OSError:
        pass  # a cache we cannot write only costs time
    return [Part("mesh", (0.0, 0.0, 0.0), vertices=np.asarray(v)) for v in pieces]


def _read_mesh_file(path: Path) -> bytes:
    try:
        size = path.stat().st_size
        if size > MAX_MESH_BYTES:
            raise EstimatorError(f"too large for an object mesh ({size / 2**20:.0f} MB; at most "
                                 f"{MAX_MESH_BYTES // 2**20} MB)")
        return path.read_bytes()
    except OSError as e:
        raise EstimatorError(f"unreadable ({e.strerror or e})") from None


def load_mesh(path: Path, target_extent: float, data: bytes | None = None) -> trimesh.Trimesh:
    """Load, check, centre on the bounding box and scale a mesh file (``data``: its bytes, if
    read already).

    Meshes already between 3 and 20 cm keep their size (they are in metres); any other is
    scaled so that its longest side is ``target_extent`` (ShapeNet's unit boxes, millimetre CAD).
    """
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise EstimatorError(f"not a mesh file by its name (expected "
                             f"{', '.join(MESH_SUFFIXES)})")
    data = _read_mesh_file(path) if data is None else data
    if not data.strip():
        raise EstimatorError("empty file")
    kind = path.suffix.lower().lstrip(".")
    try:  # from bytes: without the file's name trimesh resolves no file the mesh names
        mesh = trimesh.load(io.BytesIO(data), file_type=kind, force="mesh", process=False)
    except ImportError:  # a parser's optional helper, wanted only by files it cannot parse
        raise EstimatorError(f"unreadable mesh (not a {kind.upper()} file trimesh can parse)"
                             ) from None
    except Exception as e:  # trimesh raises many types for bad files
        raise EstimatorError(f"unreadable mesh ({type(e).__name__}: {e})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or len(mesh.vertices) < 4:
        raise EstimatorError("empty mesh (no faces)")
    if not np.all(np.isfinite(mesh.vertices)):
        raise EstimatorError("non-finite vertex coordinates")
    largest = float(np.abs(mesh.vertices).max())
    if largest > MAX_COORDINATE:
        raise EstimatorError(f"vertex coordinates reach {largest:.3g}, beyond the "
                             f"{MAX_COORDINATE:g} of a graspable object in any unit")
    mesh.process(validate=True)
    if len(mesh.faces) == 0:
        raise EstimatorError("degenerate mesh (no faces left after cleaning)")
    extents = mesh.extents
    if extents.max() <= 0 or extents.min() < 1e-6 * extents.max() or mesh.area <= 0:
        raise EstimatorError(f"degenerate mesh (extents {np.round(extents, 6).tolist()})")
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    if not 0.03 <= extents.max() <= 0.20:
        mesh.apply_scale(target_extent / extents.max())
    return mesh


def _decompose(mesh: trimesh.Trimesh) -> list[np.ndarray]:
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), threshold=0.05,
                            max_convex_hull=16, seed=0)
    return [np.asarray(v) for v, _ in parts if len(v) >= 4]


__all__ = [
    "CATEGORIES",
    "MAX_COORDINATE",
    "MAX_MESH_BYTES",
    "OBJECT_CONAFFINITY",
    "OBJECT_CONTYPE",
    "OBJECT_GEOM_GROUP",
    "TEST_CATEGORIES",
    "ObjectLibrary",
    "Part",
    "SynthObject",
    "load_mesh",
    "procedural_object",
    "procedural_point_bank",
]
