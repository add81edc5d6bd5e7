import logging

import numpy as np
import pytest
import trimesh

from estimator.errors import EstimatorError
from estimator.objects import ObjectLibrary


def test_a_concave_mesh_becomes_a_convex_decomposition(tmp_path):
    trimesh.creation.torus(major_radius=0.05, minor_radius=0.012).export(tmp_path / "t.stl")
    lib = ObjectLibrary.from_folder(tmp_path, cache_dir=tmp_path / "cache")
    obj = lib.get("t")
    assert len(obj.parts) > 3
    hull_volume = sum(m.volume for m in obj.meshes)
    torus_volume = 2 * np.pi**2 * 0.05 * 0.012**2
    assert hull_volume < 2.0 * torus_volume  # nothing like the convex hull of a ring
    # cached: the second load reads the decomposition back
    assert len(
        ObjectLibrary.from_folder(tmp_path, cache_dir=tmp_path / "cache").get("t").parts
    ) == len(obj.parts)


@pytest.mark.parametrize("damage", ["truncated", "encrypted flag"])
def test_a_damaged_cache_file_is_made_again(tmp_path, damage):
    import struct

    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "box.obj").write_text(BOX_OBJ)
    first = ObjectLibrary.from_folder(tmp_path / "meshes", cache_dir=tmp_path / "cache")
    (cached,) = (tmp_path / "cache").glob("*.npz")
    data = bytearray(cached.read_bytes())
    if damage == "truncated":
        data = data[: len(data) // 2]
    else:  # a member whose flags say it is encrypted: zipfile refuses it with RuntimeError
        struct.pack_into("<H", data, data.index(b"PK\x01\x02") + 8, 1)
    cached.write_bytes(bytes(data))
    again = ObjectLibrary.from_folder(tmp_path / "meshes", cache_dir=tmp_path / "cache")
    assert np.allclose(again.get("box").parts[0].vertices, first.get("box").parts[0].vertices)
    assert cached.read_bytes() != bytes(data)  # written anew


TETRAHEDRON_FACES = "f 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
BAD_MESHES = {
    "text.obj": ("this is no mesh\n", "empty mesh"),
    "empty.ply": ("", "empty file"),
    "garbage.stl": (bytes(range(256)) * 4, "unreadable mesh"),
    "bad_index.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 30\n", "unreadable mesh"),
    "nan.obj": ("v 0 nan 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n" + TETRAHEDRON_FACES, "non-finite"),
    "flat.obj": (
        "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nf 1 2 3\nf 2 4 3\n",
        "degenerate mesh (extents [0.1, 0.1, 0.0])",
    ),
    "huge.obj": (
        "v -1e300 0 0\nv 1e300 0 0\nv 0 1e300 0\nv 0 0 1e300\n" + TETRAHEDRON_FACES,
        "vertex coordinates reach 1e+300",
    ),
}


@pytest.mark.parametrize("name", BAD_MESHES)
def test_a_bad_mesh_is_one_warning_line_naming_the_file(tmp_path, caplog, name):
    content, expected = BAD_MESHES[name]
    (tmp_path / "box.obj").write_text(BOX_OBJ)
    bad = tmp_path / name
    bad.write_bytes(content if isinstance(content, bytes) else content.encode())
    with caplog.at_level(logging.WARNING):
        lib = ObjectLibrary.from_folder(tmp_path, cache_dir=tmp_path / "cache")
    assert lib.names() == ["box"]
    (warning,) = [r.getMessage() for r in caplog.records]
    assert warning.startswith(f"skipping mesh {bad}: ") and expected in warning
    assert "\n" not in warning


BOX_OBJ = (
    "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0.05 0.05 0\nv 0 0 0.05\nv 0.05 0 0.05\n"
    "v 0 0.05 0.05\nv 0.05 0.05 0.05\nf 1 3 2\nf 2 3 4\nf 5 6 7\nf 6 8 7\nf 1 2 5\n"
    "f 2 6 5\nf 3 7 4\nf 4 7 8\nf 1 5 3\nf 3 5 7\nf 2 4 6\nf 4 8 6\n"
)


def test_mesh_files_are_parsed_from_bytes_and_name_no_other_file(tmp_path, monkeypatch):
    from estimator.objects import meshes

    secret = tmp_path / "secret.mtl"
    secret.write_text("newmtl red\nKd 1 0 0\n")
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "box.obj").write_text(f"mtllib {secret}\nusemtl red\n" + BOX_OBJ)
    opened = []
    real_open = open

    def spy(file, *args, **kwargs):
        opened.append(str(file))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr("builtins.open", spy)
    lib = ObjectLibrary.from_folder(tmp_path / "meshes", cache_dir=tmp_path / "cache")
    assert lib.names() == ["box"] and str(secret) not in opened
    monkeypatch.setattr(meshes, "MAX_MESH_BYTES", 100)
    with pytest.raises(EstimatorError, match="too large for an object mesh"):
        meshes.load_mesh(tmp_path / "meshes" / "box.obj", 0.12)
