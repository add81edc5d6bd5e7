"""Grasp transfer's figures (teleop.transfer): pushes before the grasp, rates, resume, the plot."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import teleop.transfer as tr
from teleop import TeleopError
from teleop.cli import run as run_cli
from teleop.perception import DEFAULT_SEPARATION, EstimateSettings


def _poses(
    frames: int, moved_at: int | None = None, shift=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0)
) -> np.ndarray:
    poses = np.tile([0.3, 0.3, 0.05, 1.0, 0.0, 0.0, 0.0], (frames, 1))
    if moved_at is not None:
        poses[moved_at:, :3] += shift
        poses[moved_at:, 3:] = quat
    return poses


def test_a_push_is_a_shift_or_a_turn_before_the_close_phase():
    phases = ["approach"] * 4 + ["descend"] * 2 + ["close"] * 2 + ["lift"] * 2
    assert tr.pushed_before_grasp(_poses(10), phases) is False
    assert tr.pushed_before_grasp(_poses(10, 3, shift=(0.02, 0, 0)), phases) is True
    assert tr.pushed_before_grasp(_poses(10, 3, shift=(0.005, 0, 0)), phases) is False
    half = np.radians(20) / 2  # a 20 degree turn about z
    turned = _poses(10, 5, quat=(np.cos(half), 0, 0, np.sin(half)))
    assert tr.pushed_before_grasp(turned, phases) is True
    # moved only once the hand closes or lifts: a grasp, not a push
    assert tr.pushed_before_grasp(_poses(10, 6, shift=(0, 0, 0.1)), phases) is False
    assert tr.pushed_before_grasp(_poses(10), None) is None
    assert tr.pushed_before_grasp(_poses(10), ["approach"] * 10) is None


def _row(split, category, success, pushed):
    return {
        "recording": f"{category}.npz",
        "source": "truth",
        "split": split,
        "category": category,
        "success": success,
        "pushed": pushed,
        "palm_tracking_mm": 10.0,
        "fingertip_tracking_mm": 1.0,
        "loop_fps": 100.0,
    }


def test_rates_over_all_splits_and_categories():
    rows = [
        _row("train", "box", True, False),
        _row("train", "mug", False, True),
        _row("test", "box", False, None),
        _row("test", "bowl", True, False),
    ]
    s = tr.summarise(rows)
    assert (s["success"], s["runs"], s["success_rate"]) == (2, 4, 0.5)
    assert s["pushed_before_grasp"] == pytest.approx(1 / 3, abs=1e-3)  # None: not counted
    assert s["splits"]["train"]["success"] == 1 and s["splits"]["test"]["runs"] == 2
    assert s["categories"]["box"] == {
        "runs": 2,
        "success": 1,
        "success_rate": 0.5,
        "pushed_before_grasp": 0.0,
    }
    assert s["palm_tracking_mm"] == 10.0 and s["loop_fps"] == 100.0


def test_a_bench_resumes_from_its_log_and_a_real_run_fills_a_row(
    short_recording, tmp_path, monkeypatch
):
    row = tr.run_one(short_recording, "adroit", "truth")
    assert row["recording"] == f"{short_recording.parent.name}/{short_recording.name}"
    assert row["split"] in ("train", "test") and row["intent"] == "grasp"
    assert isinstance(row["success"], bool) and row["pushed"] in (True, False)
    assert row["fingertip_tracking_mm"] < 5.0 and row["loop_fps"] > 0
    calls = []

    def fake_run(rec, hand, source, estimate, grasp_eval, grip, palm_clearance, object_mesh):
        calls.append((source, estimate.separation))
        settings = tr._settings(hand, source, estimate, grip, palm_clearance)
        return {**row, **settings, "source": source}

    monkeypatch.setattr(tr, "run_one", fake_run)
    out = tmp_path / "bench"
    first = tr.bench([short_recording], out=out, progress=False)
    default = DEFAULT_SEPARATION
    assert calls == [("truth", default), ("estimate", default)] and len(first["runs"]) == 2
    with (out / "runs.jsonl").open("a") as f:
        f.write('{"recording": "cut sh')  # a line a killed run left half written
    again = tr.bench([short_recording], out=out, progress=False)
    assert len(calls) == 2  # both reused
    assert again["sources"] == first["sources"]
    sep_none = EstimateSettings(separation="none")
    tr.bench([short_recording], out=out, progress=False, estimate=sep_none)
    assert calls[2:] == [("estimate", "none")]  # another separation: the estimate is run again
    assert json.loads((out / "runs.jsonl").read_text().splitlines()[0])["source"] == "truth"
    copy = tmp_path / short_recording.parent.name / short_recording.name  # the same key
    copy.parent.mkdir()
    copy.write_bytes(short_recording.read_bytes())
    tr.bench([copy], out=out, progress=False, estimate=sep_none)
    assert len(calls) == 3  # the same bytes: reused
    copy.write_bytes(short_recording.read_bytes() + b"\0")  # a recording made anew
    tr.bench([copy], out=out, progress=False, estimate=sep_none)
    assert calls[3:] == [("truth", "none"), ("estimate", "none")]
    snap_off = EstimateSettings(separation="none", contact_snap=0.0)
    tr.bench([copy], out=out, progress=False, estimate=snap_off)
    assert calls[5:] == [("estimate", "none")]  # another contact snap: the estimate alone
    tr.bench([copy], out=out, progress=False, estimate=snap_off, palm_clearance=0.0)
    assert calls[6:] == [("truth", "none"), ("estimate", "none")]  # the robot's: both again
    from teleop.hands import load_hand

    hand = tmp_path / "adroit.toml"
    hand.write_bytes(load_hand("adroit").source.read_bytes())
    runs = {"estimate": snap_off, "palm_clearance": 0.0, "progress": False, "out": out}
    tr.bench([copy], hand=str(hand), **runs)
    assert len(calls) == 10  # another hand
    tr.bench([copy], hand=str(hand), **runs)
    assert len(calls) == 10  # the same hand: reused
    hand.write_bytes(hand.read_bytes() + b"# edited\n")
    tr.bench([copy], hand=str(hand), **runs)
    assert calls[10:] == [("truth", "none"), ("estimate", "none")]  # an edited hand: again
    hands = load_hand("quad16").source.parent  # a hand of its own MJCF
    own = tmp_path / "own"
    shutil.copytree(hands / "quad16", own / "quad16")
    shutil.copy(hands / "quad16.toml", own / "quad16.toml")
    tr.bench([copy], hand=str(own / "quad16.toml"), **runs)
    tr.bench([copy], hand=str(own / "quad16.toml"), **runs)
    assert len(calls) == 14  # run once, then reused
    mjcf = own / "quad16" / "quad16.xml"
    mjcf.write_text(mjcf.read_text() + "<!-- edited -->\n")
    tr.bench([copy], hand=str(own / "quad16.toml"), **runs)
    assert calls[14:] == [("truth", "none"), ("estimate", "none")]  # an edited MJCF: again


def test_a_folder_of_meshes_is_recorded_once_and_run_with_its_meshes(
    short_recording, tmp_path, monkeypatch, capsys
):
    import trimesh

    import teleop.record_synthetic as rs

    monkeypatch.setenv("HOME", str(tmp_path))  # the cache
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box(extents=(0.05, 0.08, 0.05)).export(meshes / "brick.obj")
    recorded, real = [], rs.record

    def quick(obj, seed, **options):  # the recording at a third of its length
        recorded.append(obj.name)
        return real(obj, seed, time_scale=0.3, **options)

    monkeypatch.setattr(rs, "record", quick)
    args = ["bench", "--recordings", str(short_recording), "--objects", str(meshes)]
    args += ["--sources", "truth", "--json", "--quiet"]
    assert tr.main(args) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["objects"] == [{"folder": str(meshes), "meshes": 1, "recorded": 1}]
    brick = next(r for r in report["runs"] if r["object"] == "brick")
    assert (brick["category"], brick["split"]) == ("mesh", "user")
    assert report["recordings"] == 2 and recorded == ["brick"]
    assert tr.main(args) == 0 and recorded == ["brick"]  # recorded once, into the cache
    again = json.loads(capsys.readouterr().out)["runs"]
    assert [(r["object"], r["lift_m"]) for r in again] == [
        (r["object"], r["lift_m"]) for r in report["runs"]
    ]
    (meshes / "brick.obj").write_bytes((meshes / "brick.obj").read_bytes() + b"\n")
    assert tr.main(args) == 0 and recorded == ["brick", "brick"]  # another mesh: anew


def test_bad_sources_and_recordings_are_one_line(tmp_path, capsys):
    assert run_cli(tr.main, ["bench", "--recordings", str(tmp_path / "none.npz")]) == 1
    assert "no such file or folder" in capsys.readouterr().err
    assert (
        run_cli(tr.main, ["bench", "--sources", "truth,guess", "--recordings", str(tmp_path)]) == 1
    )
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "flags, said",
    [
        (["--shape-confidence", "2"], "--shape-confidence"),
        (["--contact-snap", "0.5"], "--contact-snap"),
        (["--palm-clearance", "-1"], "--palm-clearance"),
        (["--carry-smoothing", "-1"], "--carry-smoothing"),
        (["--separation", "grwo"], "grwo"),
        (["--objects", "/no/such/meshes"], "--objects /no/such/meshes: no such folder"),
        (["--no-set"], "--no-set leaves the seeded set out of --objects"),
    ],
)
def test_a_bad_setting_fails_before_the_seeded_set_is_made(monkeypatch, capsys, flags, said):
    import teleop.recording_sets as sets

    def made(*args, **kwargs):
        raise AssertionError("the seeded set was made before the settings were checked")

    monkeypatch.setattr(sets, "seeded_set", made)
    assert run_cli(tr.main, ["bench", "--quiet", *flags]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and said in err and len(err.strip().splitlines()) == 1


def test_no_grasp_recordings_are_scored_apart_by_whether_the_object_stayed():
    reach = {**_row("test", "mug", False, None), "intent": "reach", "disturbed": True}
    rows = [
        {**_row("train", "box", True, False), "frames_fingers_released": 2},
        {**reach, "stayed": True},
        {**reach, "stayed": False, "recording": "other.npz", "frames_fingers_released": 3},
    ]
    s = tr.summarise(rows)
    assert (s["success"], s["runs"]) == (1, 1)  # the grasp rows alone
    assert s["fingers_released"] == 1  # of the grasp rows: the reach's counts apart
    assert s["no_grasp"] == {
        "runs": 2,
        "stayed_on_table": 1,
        "stayed_rate": 0.5,
        "disturbed": 2,
        "gripped": 0,
        "fingers_released": 1,
    }
    assert tr.summarise(rows[1:])["runs"] == 0


def test_grasps_of_one_end_are_scored_apart_by_where_the_robot_held():
    from estimator.objects import load_object

    cylinder = load_object("cylinder_002", None)  # long axis z, 9.6 cm
    human = tr._human_end_side(cylinder, {"grasp_point": [0.0, 0.0, 0.025]})
    there = tr._end_row(
        cylinder, human, {"grasp_success": True, "robot_contact_point_m": [0.0, 0.02, 0.03]}
    )
    assert there["held_there"] and there["human_end_side"] == pytest.approx(0.52, abs=0.01)
    other = tr._end_row(
        cylinder, human, {"grasp_success": True, "robot_contact_point_m": [0.0, 0.02, -0.01]}
    )
    assert not other["held_there"] and other["robot_end_side"] < 0
    dropped = tr._end_row(
        cylinder, human, {"grasp_success": False, "robot_contact_point_m": [0.0, 0.0, 0.03]}
    )
    assert not dropped["held_there"]
    rows = [
        _row("train", "box", True, False),
        {**_row("train", "cylinder", True, False), **there, "recording": "e1.npz"},
        {**_row("test", "cylinder", True, False), **other, "recording": "e2.npz"},
    ]
    s = tr.summarise(rows)
    assert (s["success"], s["runs"]) == (1, 1)  # the ends apart from the success rate
    assert s["end_grasps"]["runs"] == 2 and s["end_grasps"]["held_there"] == 1
    with pytest.raises(TeleopError, match=r"r\.npz: meta 'grasp_point' must be 3 finite"):
        tr._human_end_side(cylinder, {"grasp_point": [0.0, "x"]}, "r.npz")


def test_a_recording_that_reaches_and_withdraws_open_leaves_the_object(tmp_path):
    from estimator.objects import load_object
    from teleop.record_synthetic import record
    from teleop.recording import save_recording

    rec = record(load_object("box_001", None), seed=0, time_scale=0.5, grasp=False)
    assert rec.meta["intent"] == "reach" and "close" not in rec.meta["phases"]
    assert rec.meta["phases"][-1] == "hold" and "withdraw" in rec.meta["phases"]
    poses = np.array(rec.meta["object_poses"])
    assert np.ptp(poses, axis=0).max() == 0.0  # the recorded object never moves
    path = tmp_path / "reach.npz"
    save_recording(rec, path)
    row = tr.run_one(path, "adroit", "truth")
    assert row["intent"] == "reach" and row["pushed"] is None
    assert row["stayed"] is True and row["success"] is False


def test_grasp_scores_are_summarised_over_the_scored_runs():
    rows = [
        {
            **_row("train", "box", True, False),
            "grasp_lift": True,
            "disturbance_held": 6,
            "directions_held": ["+x", "-x", "+y", "-y", "+z", "-z"],
            "fingers_touching": ["index", "thumb"],
            "penetration_mm": 1.0,
        },
        {
            **_row("test", "mug", True, False),
            "grasp_lift": False,
            "disturbance_held": 3,
            "directions_held": ["+x", "+z", "-z"],
            "fingers_touching": ["thumb"],
            "penetration_mm": 3.0,
            "at_rest": False,
        },
        _row("test", "mug", False, False),
    ]
    g = tr.summarise(rows)["grasp_eval"]
    assert (g["scored"], g["lift_passed"], g["disturbance_4_of_6"]) == (2, 1, 1)
    assert g["under_4_not_at_rest"] == 1
    assert g["penetration_p95_mm"] == pytest.approx(2.9)
    assert g["directions_held"] == {"+x": 2, "-x": 1, "+y": 1, "-y": 1, "+z": 2, "-z": 2}
    assert g["fingers_touching"] == {"index": 1, "thumb": 2}
    assert tr.summarise(rows[2:])["grasp_eval"]["penetration_p95_mm"] is None


def test_a_lifted_run_is_scored_by_grasp_eval(tmp_path):
    from estimator.resources import asset_path
    from teleop.run import run

    run(
        str(asset_path("recordings", "demo.npz")),
        out=str(tmp_path / "run"),
        video=False,
        source="truth",
        progress=False,
    )
    scores = tr._grasp_scores(str(tmp_path / "run"), "adroit")
    assert set(scores) == {
        "grasp_lift",
        "disturbance_held",
        "directions_held",
        "at_rest",
        "fingers_touching",
        "penetration_mm",
    }
    assert 0 <= scores["disturbance_held"] <= 6 and scores["penetration_mm"] >= 0
    assert len(scores["directions_held"]) == scores["disturbance_held"]
    assert set(scores["fingers_touching"]) <= {"thumb", "index", "middle", "ring", "little"}


def _bench_folder(folder, hand, rows):
    folder.mkdir()
    lines = [json.dumps({**r, "hand": hand}) for r in rows]
    (folder / "runs.jsonl").write_text("\n".join(lines) + "\n")
    return str(folder)


def test_the_plot_draws_each_hand_and_source_of_benches_folders(tmp_path):
    from teleop.transfer_plot import _bars, plot

    scored = {"grasp_lift": True, "disturbance_held": 5, "penetration_mm": 0.1}
    reach = {**_row("test", "mug", False, None), "intent": "reach", "stayed": True}
    rows = [
        {**_row("train", "box", True, False), **scored},
        {**_row("test", "mug", False, False), "recording": "mug2.npz"},
        {**reach, "recording": "reach.npz", "disturbed": False},
    ]
    adroit = _bench_folder(tmp_path / "adroit", "adroit", rows)
    again = _bench_folder(tmp_path / "again", "assets/hands/adroit.toml", rows[:2])
    groups = tr.bench_groups([adroit, again])
    assert list(groups) == ["adroit truth", "adroit truth (again)"]
    assert _bars(tr.summarise(groups["adroit truth"])) == [
        ("lifted, train", 1, 1),
        ("lifted, test", 0, 1),
        ("holding 4 of 6", 1, 1),
        ("no-grasp left", 1, 1),
    ]
    assert [b[0] for b in _bars(tr.summarise(groups["adroit truth (again)"]))] == [
        "lifted, train",
        "lifted, test",
        "holding 4 of 6",
    ]
    summaries = {label: tr.summarise(rows) for label, rows in groups.items()}
    out = plot(summaries, tmp_path / "figs" / "transfer.png")
    assert out.read_bytes().startswith(b"\x89PNG") and out.stat().st_size > 10_000
    assert [p.name for p in out.parent.iterdir()] == ["transfer.png"]  # no temporary left


def test_the_plot_of_a_folder_without_rows_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "runs.jsonl").write_text('{"recording": "cut sh')
    for folder, said in (
        (tmp_path / "none", "no runs.jsonl"),
        (tmp_path / "empty", "no complete row"),
    ):
        assert run_cli(tr.main, ["plot", str(folder), "--out", str(tmp_path / "t.png")]) == 1
        err = capsys.readouterr().err
        assert err.startswith("error: ") and said in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t.png").exists()
