"""Objects for hands to hold: a procedural library and folders of user meshes.

Every object is a union of convex parts in its own frame (metres, centred on its bounding box):
MuJoCo collides convex geoms exactly, and the union's surface is what a depth camera sees.
Both the synthetic-data generator (``estimator.synth``) and the robot side (``teleop``) take
their objects from here.

=============  ==================================================================================
``parts``      ``Part`` and ``SynthObject``: the convex parts, surface points, the MuJoCo body
``procedural`` eleven categories, 40 instances each, from a fixed seed: no download, the same
               objects on every machine; their train/test split
``meshes``     OBJ/STL/PLY files: checks, scaling, hull or CoACD decomposition, the cache
               (``~/.cache/aae-teleop/objects``)
``library``    ``ObjectLibrary`` (procedural or a mesh folder, with their splits),
               ``open_library`` (a name or a folder), ``load_object`` (a name or a mesh file)
=============  ==================================================================================
"""

from estimator.objects.library import (
    SPLITS,
    ObjectLibrary,
    load_object,
    mesh_name,
    open_library,
    procedural_point_bank,
)
from estimator.objects.meshes import (
    MAX_COORDINATE,
    MAX_MESH_BYTES,
    MESH_SUFFIXES,
    TARGET_EXTENT,
    load_mesh,
    mesh_parts,
)
from estimator.objects.parts import (
    OBJECT_CONAFFINITY,
    OBJECT_CONTYPE,
    OBJECT_GEOM_GROUP,
    Part,
    SynthObject,
)
from estimator.objects.procedural import (
    CATEGORIES,
    INSTANCES_PER_CATEGORY,
    LIBRARY_SEED,
    TEST_CATEGORIES,
    procedural_object,
    procedural_split,
)

__all__ = [
    "CATEGORIES",
    "INSTANCES_PER_CATEGORY",
    "LIBRARY_SEED",
    "MAX_COORDINATE",
    "MAX_MESH_BYTES",
    "MESH_SUFFIXES",
    "OBJECT_CONAFFINITY",
    "OBJECT_CONTYPE",
    "OBJECT_GEOM_GROUP",
    "SPLITS",
    "TARGET_EXTENT",
    "TEST_CATEGORIES",
    "ObjectLibrary",
    "Part",
    "SynthObject",
    "load_mesh",
    "load_object",
    "mesh_name",
    "mesh_parts",
    "open_library",
    "procedural_object",
    "procedural_point_bank",
    "procedural_split",
]
