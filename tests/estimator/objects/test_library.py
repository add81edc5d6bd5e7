import logging

import numpy as np
import pytest
import trimesh

from estimator.errors import EstimatorError
from estimator.objects import ObjectLibrary, load_object, open_library
from estimator.resources import cache_path


def test_a_mesh_folder_with_broken_files_is_a_library(tmp_path, caplog):
    (tmp_path / "cups").mkdir()
    (tmp_path / "toys").mkdir()
    trimesh.creation.box(extents=[0.05, 0.08, 0.1]).export(tmp_path / "cups" / "box.obj")
    trimesh.creation.icosphere(radius=2.0).export(tmp_path / "toys" / "big_ball.ply")
    (tmp_path / "toys" / "broken.obj").write_text("v 1 2\nf 1 2 3\ngarbage\n")
    (tmp_path / "toys" / "empty.stl").write_bytes(b"")
    (tmp_path / "toys" / "nan.obj").write_text(
        "v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
    )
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
    np.testing.assert_allclose(sorted(lib.get("cups__box").extents), [0.05, 0.08, 0.1], rtol=1e-6)
    with pytest.raises(EstimatorError, match="not a folder"):
        ObjectLibrary.from_folder(tmp_path / "nope")


def test_open_library_takes_a_name_or_a_folder(tmp_path):
    assert open_library("procedural").source == "procedural"
    assert len(open_library("procedural")) == len(ObjectLibrary.procedural())
    trimesh.creation.box(extents=[0.05, 0.08, 0.1]).export(tmp_path / "box.obj")
    library = open_library(tmp_path)
    assert library.source == str(tmp_path) and library.names() == ["box"]
    with pytest.raises(EstimatorError, match="not a folder"):
        open_library(tmp_path / "procedural")


def test_load_object_by_name_or_mesh_file_caches_in_the_project_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    mug = load_object("mug_001")
    assert (mug.name, mug.category, mug.split) == ("mug_001", "mug", "train")
    with pytest.raises(EstimatorError, match=r"--object 'cup_001': not in the procedural library"):
        load_object("cup_001")
    mesh = tmp_path / "brick.stl"
    trimesh.creation.box(extents=[0.05, 0.08, 0.05]).export(mesh)
    brick = load_object(None, mesh)
    assert (brick.name, brick.category, brick.split) == ("brick", "mesh", "user")
    np.testing.assert_allclose(sorted(brick.extents), [0.05, 0.05, 0.08], rtol=1e-6)
    assert len(list(cache_path("objects").glob("*.npz"))) == 1
    with pytest.raises(EstimatorError, match=r"--object-mesh .*nope\.obj: no such file"):
        load_object(None, tmp_path / "nope.obj")
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nf 1 2 3\n")
    with pytest.raises(EstimatorError, match=r"--object-mesh .*flat\.obj: empty mesh"):
        load_object(None, tmp_path / "flat.obj")
