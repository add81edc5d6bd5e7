"""Libraries of objects by name, and the one way to open a library or an object.

A library (``ObjectLibrary``) names its objects, each with a category and a split (``SPLITS``),
and makes them when first asked. There are two kinds:

- ``ObjectLibrary.procedural()``: the 440 procedural objects (``estimator.objects.procedural``).
- ``ObjectLibrary.from_folder(folder)``: the OBJ/STL/PLY meshes under a folder (ShapeNet, YCB),
  each made into convex parts by ``estimator.objects.meshes``. The category is the mesh's
  folder; about one mesh in five (by a CRC32 hash of its path) is a test instance, and with
  five or more categories, those whose name hashes to 0 mod 5 (about one in five) are held out
  whole. A broken mesh is skipped with a one-line warning naming the file.

``open_library(source)`` opens either from a name (``"procedural"``) or a folder, and
``load_object(name, mesh)`` gives one object: a procedural one by name, or a mesh file made into
one (category ``"mesh"``, split ``"user"``).
"""

from __future__ import annotations

import functools
import logging
import os
import zlib
from pathlib import Path
from typing import Final

import numpy as np

from estimator.errors import EstimatorError
from estimator.objects.meshes import MESH_SUFFIXES, TARGET_EXTENT, mesh_parts
from estimator.objects.parts import SynthObject
from estimator.objects.procedural import (
    CATEGORIES,
    INSTANCES_PER_CATEGORY,
    procedural_object,
    procedural_split,
)
from estimator.resources import cache_path

_log = logging.getLogger(__name__)

SPLITS: Final = ("train", "test", "all")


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
                entries[f"{category}_{i:03d}"] = (category, procedural_split(category, i))

        def factory(name: str) -> SynthObject:
            category, index = name.rsplit("_", 1)
            return procedural_object(category, int(index))

        return cls(entries, factory, "procedural")

    @classmethod
    def from_folder(
        cls,
        folder: str | os.PathLike,
        target_extent: float = TARGET_EXTENT,
        cache_dir: str | os.PathLike | None = None,
    ) -> ObjectLibrary:
        """A library of the OBJ/STL/PLY meshes under ``folder`` (see the module docstring).

        Meshes are loaded and checked now, so that broken ones are reported once, up front.
        """
        folder = Path(folder)
        if not folder.is_dir():
            raise EstimatorError(f"--objects {folder}: not a folder")
        files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in MESH_SUFFIXES)
        if not files:
            raise EstimatorError(f"--objects {folder}: no .obj, .stl or .ply meshes in it")
        cache = Path(cache_dir) if cache_dir else cache_path("objects")
        categories = sorted({_category_of(folder, f) for f in files})
        held_out = (
            {c for c in categories if zlib.crc32(c.encode()) % 5 == 0}
            if len(categories) >= 5
            else set()
        )
        objects: dict[str, SynthObject] = {}
        for f in files:
            rel = f.relative_to(folder).as_posix()
            category = _category_of(folder, f)
            split = "test" if category in held_out or zlib.crc32(rel.encode()) % 5 == 0 else "train"
            try:
                parts = mesh_parts(f, target_extent, cache)
            except EstimatorError as e:
                _log.warning("skipping mesh %s: %s", f, e)
                continue
            name = mesh_name(rel)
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

    def point_bank(
        self, split: str, points: int = 512, seed: int = 0
    ) -> tuple[np.ndarray, list[str]]:
        """Surface points of every object of a split, (K, points, 3) float32, and the names."""
        names = self.names(split)
        if not names:
            raise EstimatorError(f"the {self.source} library has no {split} objects")
        rng = np.random.default_rng([seed, zlib.crc32(split.encode())])
        bank = np.stack([self.get(n).surface_points(points, rng) for n in names])
        return bank, names


@functools.lru_cache(maxsize=4)
def procedural_point_bank(
    split: str, points: int = 512, seed: int = 0
) -> tuple[np.ndarray, tuple[str, ...]]:
    """``ObjectLibrary.procedural().point_bank``, made once per process (it takes seconds)."""
    bank, names = ObjectLibrary.procedural().point_bank(split, points, seed)
    bank.setflags(write=False)
    return bank, tuple(names)


def _category_of(root: Path, file: Path) -> str:
    parent = file.parent.relative_to(root)
    return parent.parts[0] if parent.parts else "mesh"


def open_library(source: str | os.PathLike) -> ObjectLibrary:
    """The library ``source`` names: ``"procedural"``, else the mesh folder at that path."""
    if str(source) == "procedural":
        return ObjectLibrary.procedural()
    return ObjectLibrary.from_folder(source)


def mesh_name(rel: str) -> str:
    """The object name of a mesh at ``rel`` (posix path inside its folder): the path without
    its suffix, ``/`` as ``__``."""
    return rel.rsplit(".", 1)[0].replace("/", "__")


def load_object(name: str | None, mesh: str | os.PathLike | None = None) -> SynthObject:
    """The procedural object ``name``, or, given ``mesh``, that mesh file made into an object
    named by its stem (category ``"mesh"``, split ``"user"``, convex parts as ``from_folder``
    makes them, cached alike)."""
    if mesh is not None:
        path = Path(mesh)
        if not path.is_file():
            raise EstimatorError(f"--object-mesh {path}: no such file")
        try:
            parts = mesh_parts(path)
        except EstimatorError as e:
            raise EstimatorError(f"--object-mesh {path}: {e}") from None
        return SynthObject(path.stem, "mesh", "user", tuple(parts))
    library = ObjectLibrary.procedural()
    if name not in library.names():
        raise EstimatorError(
            f"--object {name!r}: not in the procedural library (e.g. "
            f"{', '.join(library.names('train')[:4])} ...; test split: "
            f"{', '.join(library.names('test')[:3])} ...)"
        )
    return library.get(name)


__all__ = [
    "SPLITS",
    "ObjectLibrary",
    "load_object",
    "mesh_name",
    "open_library",
    "procedural_point_bank",
]
