"""Object meshes from files: loading, checks, scaling, and convex parts with their cache.

An OBJ/STL/PLY mesh is centred on its bounding box and scaled to a graspable size
(``load_mesh``), and becomes one convex part (its hull) when nearly convex, else a convex
decomposition (CoACD), cached by file content in ``~/.cache/aae-teleop/objects``
(``mesh_parts``). A broken mesh (unreadable, empty, non-finite, degenerate, over
``MAX_MESH_BYTES`` or with coordinates beyond ``MAX_COORDINATE``) is an ``EstimatorError`` that
says why in one line. Meshes are parsed from their bytes, so a file they name (an OBJ's
``mtllib``, a texture) is never read.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path
from typing import Final

import numpy as np
import trimesh

from estimator.errors import EstimatorError
from estimator.io import ARCHIVE_ERRORS, write_npz
from estimator.objects.parts import Part
from estimator.resources import cache_path

MESH_SUFFIXES: Final = (".obj", ".stl", ".ply")
MAX_MESH_BYTES: Final = 256 * 2**20  # a graspable object's mesh needs no more
MAX_COORDINATE: Final = 1e6  # in any unit (m, mm), a graspable object's vertices lie within this
TARGET_EXTENT: Final = 0.12  # m: the longest side of a mesh scaled to a graspable size


def mesh_parts(
    path: Path, target_extent: float = TARGET_EXTENT, cache_dir: Path | None = None
) -> list[Part]:
    """Convex parts of a mesh file, centred and scaled; cached by file content in
    ``cache_dir`` (default ``~/.cache/aae-teleop/objects``)."""
    cache_dir = cache_path("objects") if cache_dir is None else Path(cache_dir)
    raw = _read_mesh_file(path)
    key = hashlib.sha1(raw + f"{target_extent:.6f}".encode()).hexdigest()
    cached = cache_dir / f"{key}.npz"
    if cached.exists():
        try:
            with np.load(cached, allow_pickle=False) as z:
                return [Part("mesh", (0.0, 0.0, 0.0), vertices=z[k]) for k in sorted(z.files)]
        except ARCHIVE_ERRORS:  # a damaged cache file is made again
            cached.unlink(missing_ok=True)
    mesh = load_mesh(path, target_extent, raw)
    hull = mesh.convex_hull
    convex = mesh.is_watertight and mesh.volume > 0 and hull.volume / mesh.volume < 1.1
    if convex or not mesh.is_watertight:
        pieces = [hull.vertices]
    else:
        pieces = _decompose(mesh)
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        write_npz(cached, {f"part{i:03d}": np.asarray(v) for i, v in enumerate(pieces)})
    except OSError:
        pass  # a cache we cannot write only costs time
    return [Part("mesh", (0.0, 0.0, 0.0), vertices=np.asarray(v)) for v in pieces]


def _read_mesh_file(path: Path) -> bytes:
    try:
        size = path.stat().st_size
        if size > MAX_MESH_BYTES:
            raise EstimatorError(
                f"too large for an object mesh ({size / 2**20:.0f} MB; at most "
                f"{MAX_MESH_BYTES // 2**20} MB)"
            )
        return path.read_bytes()
    except OSError as e:
        raise EstimatorError(f"unreadable ({e.strerror or e})") from None


def load_mesh(
    path: Path, target_extent: float = TARGET_EXTENT, data: bytes | None = None
) -> trimesh.Trimesh:
    """Load, check, centre on the bounding box and scale a mesh file (``data``: its bytes, if
    read already).

    Meshes already between 3 and 20 cm keep their size (they are in metres); any other is
    scaled so that its longest side is ``target_extent`` (ShapeNet's unit boxes, millimetre CAD).
    """
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise EstimatorError(f"not a mesh file by its name (expected {', '.join(MESH_SUFFIXES)})")
    data = _read_mesh_file(path) if data is None else data
    if not data.strip():
        raise EstimatorError("empty file")
    kind = path.suffix.lower().lstrip(".")
    try:  # from bytes: without the file's name trimesh resolves no file the mesh names
        mesh = trimesh.load(io.BytesIO(data), file_type=kind, force="mesh", process=False)
    except ImportError:  # a parser's optional helper, wanted only by files it cannot parse
        raise EstimatorError(
            f"unreadable mesh (not a {kind.upper()} file trimesh can parse)"
        ) from None
    except Exception as e:  # trimesh raises many types for bad files
        raise EstimatorError(f"unreadable mesh ({type(e).__name__}: {e})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or len(mesh.vertices) < 4:
        raise EstimatorError("empty mesh (no faces)")
    if not np.all(np.isfinite(mesh.vertices)):
        raise EstimatorError("non-finite vertex coordinates")
    largest = float(np.abs(mesh.vertices).max())
    if largest > MAX_COORDINATE:
        raise EstimatorError(
            f"vertex coordinates reach {largest:.3g}, beyond the "
            f"{MAX_COORDINATE:g} of a graspable object in any unit"
        )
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
    parts = coacd.run_coacd(
        coacd.Mesh(mesh.vertices, mesh.faces), threshold=0.05, max_convex_hull=16, seed=0
    )
    return [np.asarray(v) for v, _ in parts if len(v) >= 4]


__all__ = [
    "MAX_COORDINATE",
    "MAX_MESH_BYTES",
    "MESH_SUFFIXES",
    "TARGET_EXTENT",
    "load_mesh",
    "mesh_parts",
]
