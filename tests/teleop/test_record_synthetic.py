"""The synthetic recordings' world: objects set down only where they rest."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.geometry import quat_from_matrix
from estimator.objects import load_object
from teleop.record_synthetic import REST_POSES, _rests


def _set_down(obj, rest: np.ndarray):
    verts = np.concatenate([m.vertices for m in obj.meshes]) @ rest.T
    return np.array([0.0, 0.0, 0.001 - verts[:, 2].min()]), quat_from_matrix(rest)


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("ellipsoid_004", [False, False, True]),  # on its tip or edge it falls; flat it rests
        ("ring_021", [True, False, False]),  # flat it rests; on its rim it falls
        ("sphere_031", [True, True, True]),  # a ball rolls at a push but does not fall
    ],
)
def test_an_object_rests_only_where_a_nudge_does_not_make_it_fall(name, expected):
    obj = load_object(name, None)
    assert [_rests(obj, *_set_down(obj, rest), seconds=3.7) for rest in REST_POSES] == expected


def test_a_mesh_is_set_down_on_the_faces_it_rests_on_not_as_it_was_built(tmp_path):
    import trimesh

    from teleop.record_synthetic import rest_poses

    tilted = trimesh.creation.box((0.05, 0.07, 0.09))
    tilted.apply_transform(trimesh.transformations.euler_matrix(0.5, 0.3, 0.0))
    tilted.export(tmp_path / "tilted.stl")
    obj = load_object(None, tmp_path / "tilted.stl")
    rests = rest_poses(obj)
    assert not _rests(obj, *_set_down(obj, np.eye(3)), seconds=2.0)  # built on an edge
    assert len(rests) == 6 and all(_rests(obj, *_set_down(obj, r), seconds=2.0) for r in rests)
    assert rest_poses(load_object("ring_021", None)) is REST_POSES


def test_a_folder_of_meshes_is_recorded_with_the_first_seed_that_grasps(
    tmp_path, monkeypatch, tiny
):
    import json
    import re

    import trimesh

    import teleop.record_synthetic
    from teleop import TeleopError
    from teleop.record_synthetic import main

    meshes = tmp_path / "meshes"
    (meshes / "sub").mkdir(parents=True)
    trimesh.creation.box((0.05, 0.07, 0.09)).export(meshes / "box.stl")
    trimesh.creation.cylinder(0.03, 0.1).export(meshes / "sub" / "can.obj")
    (meshes / "broken.ply").write_text("not a mesh")
    asked = []

    def record(obj, seed, *args, **kwargs):
        asked.append((obj.name, seed))
        if obj.name == "can" and seed < 6:
            raise TeleopError(f"no grasp of {obj.name}: 3 of 150 simulated grasps held")
        return tiny()

    monkeypatch.setattr(teleop.record_synthetic, "record", record)
    out = tmp_path / "recs"
    args = ["--object-mesh", str(meshes), "--out", str(out), "--seed", "5", "--quiet"]
    assert main(args) == 0
    coverage = json.loads((out / "coverage.json").read_text())
    rows = {r["mesh"]: r for r in coverage["per_mesh"]}
    assert (coverage["meshes"], coverage["recorded"], coverage["seeds"]) == (3, 2, [5, 6, 7])
    assert rows["box.stl"]["seed"] == 5 and rows["sub/can.obj"]["seed"] == 6
    assert rows["sub/can.obj"]["failures"] == [
        "seed 5: no grasp of can: 3 of 150 simulated grasps held"
    ]
    assert (out / "sub__can.npz").is_file() and (out / "box.npz").is_file()
    assert not rows["broken.ply"]["recorded"] and "broken.ply" in rows["broken.ply"]["failures"][0]
    assert asked == [("box", 5), ("can", 5), ("can", 6)]
    # A rerun keeps every row (the recordings, the seeded failures) and records only what is
    # missing.
    (out / "box.npz").unlink()
    main(args)
    assert asked[3:] == [("box", 5)]
    assert json.loads((out / "coverage.json").read_text())["per_mesh"] == coverage["per_mesh"]
    with pytest.raises(TeleopError, match=r"holds recordings made with .*use another --out"):
        main(args + ["--no-grasp"])
    older = tmp_path / "older"  # a coverage made by an earlier grasp search is not resumed
    older.mkdir()
    (older / "coverage.json").write_text(json.dumps({**coverage, "search": 1}))
    with pytest.raises(TeleopError, match=r"'search': 1}, not .*'search': 3}; use another --out"):
        main([*args[:3], str(older), *args[4:]])
    with pytest.raises(TeleopError, match=r"recorded into a folder, not a file"):
        main(["--object-mesh", str(meshes), "--out", str(tmp_path / "r.npz")])
    with pytest.raises(TeleopError, match=re.escape("no .obj/.stl/.ply files")):
        main(["--object-mesh", str(out), "--out", str(tmp_path / "x")])
    with pytest.raises(TeleopError, match="--seeds and --quiet are for a folder"):
        main(
            [
                "--object-mesh",
                str(meshes / "box.stl"),
                "--out",
                str(tmp_path / "b.npz"),
                "--seeds",
                "2",
            ]
        )


def test_a_grasp_search_that_fails_says_what_it_tried(tmp_path):
    import re

    import trimesh

    from teleop import TeleopError
    from teleop.record_synthetic import plan_grasp

    trimesh.creation.box((0.2, 0.2, 0.004)).export(tmp_path / "plate.stl")
    with pytest.raises(TeleopError) as caught:
        plan_grasp(load_object(None, tmp_path / "plate.stl"), np.random.default_rng(0), attempts=10)
    counts = re.search(
        r"(\d+) of 30 simulated grasps held, (\d+) placements of them tried "
        r"\((\d+) with fingers under the table, (\d+) where the object does not "
        r"rest, (\d+) dropped when replayed\)",
        str(caught.value),
    )
    assert counts, str(caught.value)
    held, tried, under, fell, dropped = map(int, counts.groups())
    assert tried == under + fell + dropped and held <= 30


def test_a_grasp_is_recorded_only_if_the_human_hand_lifts_the_object_with_it():
    from dataclasses import replace

    from teleop import TeleopError
    from teleop.record_synthetic import lifted_when_replayed, plan_grasp

    box = load_object("box_028", None)
    plan = plan_grasp(box, np.random.default_rng(107))
    assert lifted_when_replayed(box, plan)
    slack = replace(plan, angles=0.2 * plan.angles)  # the fingers never close on it
    assert not lifted_when_replayed(box, slack)
    with pytest.raises(TeleopError, match=r"[1-9]\d* dropped when replayed"):
        plan_grasp(box, np.random.default_rng(107), attempts=2, accept=lambda plan: False)


def test_record_keeps_only_a_grasp_the_replay_lifts(monkeypatch):
    import teleop.record_synthetic as synthetic
    from teleop import TeleopError

    replayed = []

    def drops(obj, plan) -> bool:  # a human hand that drops every grasp
        replayed.append(obj.name)
        return False

    monkeypatch.setattr(synthetic, "lifted_when_replayed", drops)
    with pytest.raises(TeleopError, match=r"[1-9]\d* dropped when replayed"):
        synthetic.record(load_object("box_028", None), seed=107, time_scale=0.3)
    assert replayed and set(replayed) == {"box_028"}


def test_a_grasp_of_one_end_holds_the_object_there():
    from teleop import TeleopError
    from teleop.record_synthetic import END_HELD, end_side, plan_grasp

    cylinder = load_object("cylinder_002", None)
    end = plan_grasp(cylinder, np.random.default_rng(1), at="end")
    assert abs(end_side(cylinder, end.grasp_point)) >= END_HELD
    middle = plan_grasp(cylinder, np.random.default_rng(1))
    assert middle.grasp_point is None
    with pytest.raises(TeleopError, match="sphere_003 has no ends to grasp"):
        plan_grasp(load_object("sphere_003", None), np.random.default_rng(0), at="end")
