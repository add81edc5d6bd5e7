import logging

import mujoco
import numpy as np
import pytest
import trimesh

from estimator.errors import EstimatorError
from estimator.synth.objects import (
    CATEGORIES,
    TEST_CATEGORIES,
    ObjectLibrary,
    procedural_object,
)


@pytest.fixture(scope="module")
def library():
    return ObjectLibrary.procedural()


def test_the_test_split_shares_no_object_or_held_out_category_with_train(library):
    train, test = set(library.names("train")), set(library.names("test"))
    assert train and test and not train & test
    assert len(train) + len(test) == len(library)
    assert not TEST_CATEGORIES & set(library.categories("train"))
    assert TEST_CATEGORIES <= set(library.categories("test"))
    # unseen instances of the training categories are in the test split too
    assert set(library.categories("train")) <= set(library.categories("test"))
    # fixed: the same objects on every call
    a, b = procedural_object("mug", 3), procedural_object("mug", 3)
    assert [p.pos for p in a.parts] == [p.pos for p in b.parts]


@pytest.mark.parametrize("category", CATEGORIES)
def test_every_category_makes_graspable_objects_that_compile(category):
    for instance in (0, 1):
        obj = procedural_object(category, instance)
        assert 0.03 <= obj.extents.max() <= 0.20, obj.extents
        np.testing.assert_allclose(
            0.5 * (np.min([m.bounds[0] for m in obj.meshes], 0)
                   + np.max([m.bounds[1] for m in obj.meshes], 0)), 0, atol=1e-9)
        spec = mujoco.MjSpec()
        obj.add_to_spec(spec)
        model = spec.compile()
        assert model.ngeom == len(obj.parts)


@pytest.mark.parametrize("category", ["mug", "box", "composite", "ring"])
def test_surface_points_lie_on_the_union_surface(category):
    obj = procedural_object(category, 2)
    points = obj.surface_points(400, np.random.default_rng(0))
    # convex parts: max over a part's face planes is the signed distance outside it and a
    # lower bound on depth inside; on the union surface: inside no part, on some part.
    per_part = np.stack([(points @ pl[:, :3].T + pl[:, 3]).max(axis=1) for pl in obj.planes])
    assert np.all(per_part > -1e-3)  # not buried inside any part
    assert np.abs(per_part).min(axis=0).max() < 1e-3


def test_a_mesh_folder_with_broken_files_is_a_library(tmp_path, caplog):
    (tmp_path / "cups").mkdir()
    (tmp_path / "toys").mkdir()
    trimesh.creation.box(extents=[0.05, 0.08, 0.1]).export(tmp_path / "cups" / "box.obj")
    trimesh.creation.icosphere(radius=2.0).export(tmp_path / "toys" / "big_ball.ply")
    (tmp_path / "toys" / "broken.obj").write_text("v 1 2\nf 1 2 3\ngarbage\n")
    (tmp_path / "toys" / "empty.stl").write_bytes(b"")
    (tmp_path / "toys" / "nan.obj").write_text(
        "v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    with caplog.at_level(logging.WARNING):
        lib = ObjectLibrary.from_folder(tmp_path, cache_dir=tmp_path / "cache")
    assert sorted(lib.names()) == ["cups__box", "toys__big_ball"]
    assert lib.categories() == ["cups", "toys"]
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 3
    assert any("broken.obj" in m for m in messages)
    assert any("empty.stl" in m and "empty" in m for m in messages)
    assert any("nan.obj" in m and "non-finite" in m for m in messages)
    assert all("\n" not in m for m in messages)
    # a 4 m ball is rescaled to a graspable 12 cm; a 10 cm box keeps its size
    np.testing.assert_allclose(lib.get("toys__big_ball").extents.max(), 0.12, rtol=1e-3)
    np.testing.assert_allclose(sorted(lib.get("cups__box").extents), [0.05, 0.08, 0.1],
                               rtol=1e-6)
    with pytest.raises(EstimatorError, match="not a folder"):
        ObjectLibrary.from_folder(tmp_path / "nope")


def test_a_concave_mesh_becomes_a_convex_decomposition(tmp_path):
    trimesh.creation.torus(major_radius=0.05, minor_radius=0.012).export(tmp_path / "t.stl")
    lib = ObjectLibrary.from_folder(tmp_path, cache_dir=tmp_path / "cache")
    obj = lib.get("t")
    assert len(obj.parts) > 3
    hull_volume = sum(m.volume for m in obj.meshes)
    torus_volume = 2 * np.pi**2 * 0.05 * 0.012**2
    assert hull_volume < 2.0 * torus_volume  # nothing like the convex hull of a ring
    # cached: the second load reads the decomposition back
    assert len(ObjectLibrary.from_folder(tmp_path, cache_dir=tmp_path / "cache").get("t").parts
               ) == len(obj.parts)


TETRAHEDRON_FACES = "f 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
BAD_MESHES = {
    "text.obj": ("this is no mesh\n", "empty mesh"),
    "empty.ply": ("", "empty file"),
    "garbage.stl": (bytes(range(256)) * 4, "unreadable mesh"),
    "bad_index.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 30\n", "unreadable mesh"),
    "nan.obj": ("v 0 nan 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n" + TETRAHEDRON_FACES, "non-finite"),
    "flat.obj": ("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nf 1 2 3\nf 2 4 3\n",
                 "degenerate mesh (extents [0.1, 0.1, 0.0])"),
    "huge.obj": ("v -1e300 0 0\nv 1e300 0 0\nv 0 1e300 0\nv 0 0 1e300\n" + TETRAHEDRON_FACES,
                 "vertex coordinates reach 1e+300"),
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


BOX_OBJ = ("v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0.05 0.05 0\nv 0 0 0.05\nv 0.05 0 0.05\n"
           "v 0 0.05 0.05\nv 0.05 0.05 0.05\nf 1 3 2\nf 2 3 4\nf 5 6 7\nf 6 8 7\nf 1 2 5\n"
           "f 2 6 5\nf 3 7 4\nf 4 7 8\nf 1 5 3\nf 3 5 7\nf 2 4 6\nf 4 8 6\n")


def test_mesh_files_are_parsed_from_bytes_and_name_no_other_file(tmp_path, monkeypatch):
    from estimator.synth import objects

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
    monkeypatch.setattr(objects, "MAX_MESH_BYTES", 100)
    with pytest.raises(EstimatorError, match="too large for an object mesh"):
        objects.load_mesh(tmp_path / "meshes" / "box.obj", 0.12)
