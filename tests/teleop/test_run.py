"""The main job end to end on a short synthetic recording, and its refusals."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from estimator.objects import load_object
from estimator.resources import asset_path
from teleop import TeleopError
from teleop.carry import TAU as CARRY_TAU
from teleop.record_synthetic import record
from teleop.recording import Recording, load_recording, save_recording
from teleop.run import run
from teleop.snap import MAX_SHIFT, RAISED


def test_synthetic_recording_follows_the_contract(short_recording):
    rec = load_recording(short_recording)
    assert 25 <= rec.frames <= 35 and rec.joints is not None
    assert rec.meta["object"]["name"] == "mug_001"
    poses = np.array(rec.meta["object_poses"])
    assert poses.shape == (rec.frames, 7)
    assert poses[-1, 2] - poses[0, 2] == pytest.approx(0.15, abs=1e-6)  # lifted with the hand
    # the true joints project onto the depth image where the hand is seen
    k = rec.intrinsics_obj()
    uv = np.round(k.project(rec.joints[0].astype(np.float64))).astype(int)
    seen = rec.depth[0][uv[:, 1].clip(0, k.height - 1), uv[:, 0].clip(0, k.width - 1)]
    assert (seen > 0).mean() > 0.8


def test_run_end_to_end_with_video(short_recording, tmp_path):
    out = tmp_path / "run"
    metrics = run(str(short_recording), "adroit", str(out), video=True, progress=False)
    assert {p.name for p in out.iterdir()} == {"video.mp4", "trajectory.npz", "metrics.json"}
    assert (out / "video.mp4").stat().st_size > 10_000
    saved = json.loads((out / "metrics.json").read_text())
    for key in (
        "pose_error_mm",
        "fingertip_retarget_error_mm",
        "grasp_success",
        "frames",
        "frames_held",
        "frames_shape_held",
        "loop_fps",
        "render_fps",
    ):
        assert key in saved
    assert saved["frames"] == metrics["frames"] == load_recording(short_recording).frames
    assert len(saved["pose_error_mm"]["per_frame"]) == saved["frames"]
    assert 0 < saved["pose_error_mm"]["mean"] < 80  # an estimate, not the truth
    with np.load(out / "trajectory.npz", allow_pickle=False) as t:
        assert t["joints"].shape == (saved["frames"], 21, 3)
        assert t["robot_qpos"].shape[0] == saved["frames"]
        assert np.isfinite(t["object_pose"]).all()


def test_the_shape_hold_changes_what_the_robot_is_sent(short_recording, tmp_path):
    def go(threshold: float):
        out = tmp_path / f"hold{threshold}"
        metrics = run(
            str(short_recording),
            "adroit",
            str(out),
            video=False,
            progress=False,
            shape_confidence=threshold,
        )
        with np.load(out / "trajectory.npz") as t:
            return metrics, t["robot_target"], t["confidence"]

    off, target_off, confidence = go(0.0)
    threshold = float(np.median(confidence))
    on, target_on, same = go(threshold)
    assert off["frames_shape_held"] == 0 and on["shape_confidence"] == threshold
    np.testing.assert_array_equal(same, confidence)  # perception does not see the robot
    # every frame under the threshold after the first one at or over it keeps that shape ...
    first = int(np.argmax(confidence >= threshold))
    assert on["frames_shape_held"] == int((confidence[first:] < threshold).sum()) > 0
    # ... and the robot is sent the held shape, not the estimate
    assert np.abs(target_on - target_off).max() > 0.05


def test_the_contact_snap_moves_the_estimate_near_the_object_and_only_the_estimate(
    short_recording, tmp_path
):
    def go(name: str, **flags):
        out = tmp_path / name
        metrics = run(
            str(short_recording), "adroit", str(out), video=False, progress=False, **flags
        )
        with np.load(out / "trajectory.npz") as t:
            return metrics, t["robot_target"]

    (on, target_on), (off, target_off) = go("on"), go("off", contact_snap=0.0)
    assert on["contact_snap"] == MAX_SHIFT and off["contact_snap"] == 0.0
    assert 0 < on["frames_snapped"] < on["frames"] and "frames_snapped" not in off
    assert 0 < on["snap_shift_mm"]["max"] <= 1000 * MAX_SHIFT + 1e-6
    assert on["frames_tips_kept_out"] >= 0 and "frames_tips_kept_out" not in off
    assert np.abs(target_on - target_off).max() > 0.005  # the robot was sent elsewhere
    truth, _ = go("truth", source="truth")
    assert "frames_snapped" not in truth  # true joints are followed as they are


def test_the_carry_smoothing_acts_while_the_estimate_driven_robot_carries(tmp_path):
    demo = str(asset_path("recordings", "demo.npz"))

    def go(name: str, **flags):
        out = tmp_path / name
        metrics = run(demo, "adroit", str(out), video=False, progress=False, **flags)
        with np.load(out / "trajectory.npz") as t:
            return metrics, t["robot_target"], t["object_pose"][:, 2]

    (on, target_on, z), (off, target_off, _) = go("on"), go("off", carry_smoothing=0.0)
    assert on["carry_smoothing"] == CARRY_TAU and off["carry_smoothing"] == 0.0
    # it smooths the frames of the carry, those after the object rose, and no others
    carried = int((z > z[0] + RAISED).sum())
    assert on["grasp_success"] and 0 < on["frames_carry_smoothed"] <= carried
    assert "frames_carry_smoothed" not in off
    first = int(np.argmax(z > z[0] + RAISED))
    np.testing.assert_array_equal(target_on[:first], target_off[:first])
    assert np.abs(target_on - target_off).max() > 0.005
    truth, _, _ = go("truth", source="truth")
    assert "frames_carry_smoothed" not in truth  # true joints are followed as they are


def test_truth_drives_the_robot_to_lift_the_mug(tmp_path):
    # at full speed: the short recording's 3x faster lift slips out of Adroit's hand
    path = tmp_path / "mug.npz"
    save_recording(record(load_object("mug_001", None), seed=0), path)
    metrics = run(
        str(path), "adroit", str(tmp_path / "truth"), video=False, source="truth", progress=False
    )
    assert metrics["pose_error_mm"]["mean"] == 0.0
    assert metrics["object_lift_m"] > 0.05 and metrics["grasp_success"]
    # the finger servos reach the IK's pose, couplings kept (1.6 mm measured; 5 without them)
    assert metrics["tracking_error_mm"]["fingertips_in_palm"]["mean"] < 4.0


def test_a_diverged_frame_is_reset_flagged_and_counted(short_recording, tmp_path, monkeypatch):
    from teleop.sim import RobotScene

    step, calls = RobotScene.step, []

    def exploding_step(self, targets, seconds):  # the steps of frames 5 and 6 blow up
        calls.append(len(calls))
        if calls[-1] in (5, 6):
            self.data.qvel[:] = 1e12
        return step(self, targets, seconds)

    monkeypatch.setattr(RobotScene, "step", exploding_step)
    out = tmp_path / "run"
    metrics = run(
        str(short_recording), "adroit", str(out), video=False, source="truth", progress=False
    )
    assert metrics["diverged_steps"] == 2
    assert json.loads((out / "metrics.json").read_text())["diverged_steps"] == 2
    with np.load(out / "trajectory.npz", allow_pickle=False) as t:
        assert np.flatnonzero(t["diverged"]).tolist() == [5, 6]
        # what is written for them is the last good state, not the blown-up one or MuJoCo's reset
        np.testing.assert_array_equal(t["robot_qpos"][5], t["robot_qpos"][4])
        np.testing.assert_array_equal(t["robot_qpos"][6], t["robot_qpos"][4])
        assert np.isfinite(t["robot_qpos"]).all() and np.isfinite(t["object_pose"]).all()
        assert not np.array_equal(t["robot_qpos"][7], t["robot_qpos"][4])  # and it goes on


def test_existing_folder_is_refused_and_a_failed_run_leaves_nothing(short_recording, tmp_path):
    out = tmp_path / "run"
    run(str(short_recording), "adroit", str(out), video=False, source="truth", progress=False)
    with pytest.raises(TeleopError, match="--overwrite"):
        run(str(short_recording), "adroit", str(out), video=False, progress=False)
    rec = load_recording(short_recording)
    bare = Recording(rec.depth, rec.intrinsics, rec.timestamps)  # no camera_to_world
    save_recording(bare, tmp_path / "bare.npz")
    with pytest.raises(TeleopError, match="camera_to_world"):
        run(str(tmp_path / "bare.npz"), "adroit", str(tmp_path / "bare_run"), progress=False)
    assert not (tmp_path / "bare_run").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bare.npz", "run"]  # no temp folder


def test_overwrite_sweeps_what_a_killed_run_left(short_recording, tmp_path):
    out = tmp_path / "run"
    run(str(short_recording), "adroit", str(out), video=False, source="truth", progress=False)
    # a run killed while writing, and one killed while swapping its folder for the old one
    (tmp_path / ".run.abc123.tmp").mkdir()
    (tmp_path / ".run.old-4242.tmp").mkdir()
    run(
        str(short_recording),
        "adroit",
        str(out),
        video=False,
        source="truth",
        progress=False,
        overwrite=True,
    )
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_cli_bad_recording_is_one_line_and_no_folder(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, depth=np.zeros((2, 4, 4), np.uint16))
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "teleop.run", "--input", str(bad), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "bad.npz" in lines[0]
    assert not out.exists()


def test_a_mesh_object_comes_from_the_command_line_not_the_recording(tmp_path):
    import trimesh

    mesh = tmp_path / "brick.obj"
    trimesh.creation.box(extents=(0.05, 0.08, 0.05)).export(mesh)
    path = tmp_path / "brick.npz"
    save_recording(record(load_object(None, str(mesh)), seed=0, time_scale=0.3), path)
    assert load_recording(path).meta["object"] == {
        "name": "brick",
        "category": "mesh",
        "split": "user",
    }
    with_mesh = run(
        str(path),
        "adroit",
        str(tmp_path / "a"),
        video=False,
        source="truth",
        progress=False,
        object_mesh=str(mesh),
    )
    without = run(
        str(path), "adroit", str(tmp_path / "b"), video=False, source="truth", progress=False
    )
    assert with_mesh["object"] == "brick" and without["object"] is None


@pytest.mark.parametrize(
    "meta",
    [
        {"object": {"name": "/etc/passwd", "category": "mesh", "file": "/etc/passwd"}},
        {"object": {"name": "../../../etc/passwd", "category": "box"}},
        {"object": {"name": "mug_001", "category": "mesh", "mesh": "../mug.obj"}},
        {"object": {"name": ["mug_001"]}},
        {"object": "mug_001"},
    ],
)
def test_a_recording_cannot_make_the_run_read_a_file(meta, monkeypatch):
    from estimator.objects import library, meshes
    from teleop.recording import recorded_object

    def no_file(*args, **kwargs):
        raise AssertionError("a file was read because a recording named it")

    for module in (library, meshes):
        monkeypatch.setattr(module, "mesh_parts", no_file)
    monkeypatch.setattr(meshes, "load_mesh", no_file)
    assert recorded_object(meta) is None


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        ({"min_confidence": float("nan")}, "--min-confidence must be in [0, 1]"),
        ({"min_confidence": 1.5}, "--min-confidence must be in [0, 1]"),
        ({"shape_confidence": -0.1}, "--shape-confidence must be in [0, 1]"),
        ({"contact_snap": float("nan")}, "--contact-snap must be in [0, 0.1] m"),
        ({"contact_snap": 0.5}, "--contact-snap must be in [0, 0.1] m"),
        ({"carry_smoothing": -1.0}, "--carry-smoothing must be seconds >= 0"),
    ],
)
def test_nonsense_thresholds_are_refused_before_anything_runs(tmp_path, flags, message):
    import re

    with pytest.raises(TeleopError, match=re.escape(message)):
        run(
            str(asset_path("recordings", "demo.npz")),
            out=str(tmp_path / "out"),
            video=False,
            **flags,
        )
    assert not (tmp_path / "out").exists()


def test_a_hand_with_a_palm_margin_keeps_its_ik_palm_off_the_object(short_recording):
    """quad16's ``[retarget] palm_margin``: until the grip engages, every IK pose of the loop
    has the palm that far from the simulated object, where it is."""
    from teleop.hands import load_hand
    from teleop.perception import EstimateSettings
    from teleop.recording import recorded_object
    from teleop.run import _Stages

    margin = load_hand("quad16").retarget.palm_margin
    assert margin > 0
    rec = load_recording(short_recording)
    stages = _Stages(
        rec, "quad16", "truth", EstimateSettings(), 0.3, True, recorded_object(rec.meta)
    )
    gaps = []
    for t in range(len(rec.depth)):
        stages.step(t, 1 / 30)
        gap = stages.retargeter.palm_gap()
        if gap is not None:
            gaps.append(gap)
    assert stages.gripper.frames_pressed > 0  # the grasp engaged the grip: the limit went off
    assert len(gaps) < len(rec.depth) and min(gaps) > margin - 0.001, gaps
    assert stages.figures()["frames_palm_kept_off"] > 0  # it came near: the limit acted
    assert stages.figures()["ik_keep_off_relaxed"] == 0  # it could always back out


def test_a_hand_that_closes_frees_the_fingers_before_the_grip_engages(short_recording, tmp_path):
    """``[retarget] finger_release``: the IK keeps quad16's fingers off the object while the
    human's hand is open, lets them go on the frames the hand has closed that far, before the
    grip engages, and keeps the palm off until the grip engages."""
    import shutil

    from teleop.grip import HandClosure
    from teleop.hands import load_hand
    from teleop.perception import EstimateSettings
    from teleop.recording import recorded_object
    from teleop.run import _Stages

    shipped = load_hand("quad16")
    shutil.copytree(shipped.source.parent / "quad16", tmp_path / "quad16")
    toml = shipped.source.read_text()
    release = f"finger_release = {shipped.retarget.finger_release}"
    assert release in toml
    hand = tmp_path / "quad16.toml"  # the short recording's hand closes 6 mm in one frame
    hand.write_text(toml.replace(release, "finger_release = 0.001"))
    rec = load_recording(short_recording)
    stages = _Stages(
        rec, str(hand), "truth", EstimateSettings(), 0.3, True, recorded_object(rec.meta)
    )
    closure, kept, closed, palm_kept = HandClosure(), [], [], []
    for t in range(len(rec.depth)):
        closed.append((closure.update(rec.joints[t], 1 / 30) or 0.0) >= 0.001)
        stages.step(t, 1 / 30)
        if stages.gripper.engaged_s is not None:
            break
        kept.append(stages.retargeter.fingers_kept_off)
        palm_kept.append(stages.retargeter.palm_gap() is not None)
    assert any(closed[: len(kept)]), "the hand closed before the grip engaged"
    assert kept == [not c for c in closed[: len(kept)]]
    assert all(palm_kept)
    # counted on every frame stepped before the grip engaged, the one it engaged on too
    assert stages.figures()["frames_fingers_released"] == sum(closed) > 0


def truth_run(recording, out) -> dict:
    """The metrics of a truth-driven Adroit run of ``recording`` into ``out``, without video."""
    return run(str(recording), "adroit", str(out), video=False, source="truth", progress=False)


def test_the_robot_starts_at_the_first_hand_it_sees_not_from_its_reference_pose(
    short_recording, tmp_path
):
    """The robot is brought to the hand's pose at the first frame with a hand, so that its
    first frame's simulated pose is the one commanded, not a sweep towards it; before that
    frame it waits where it is."""
    metrics = truth_run(short_recording, tmp_path / "t")
    assert metrics["robot_start_frame"] == 0 and metrics["robot_start_s"] >= 0
    with np.load(tmp_path / "t" / "trajectory.npz") as t:
        assert np.abs(t["robot_qpos"][0] - t["robot_target"][0]).max() < 0.02
    rec = load_recording(short_recording)
    rec.depth[:3] = 0  # no hand in the first three frames
    late = tmp_path / "late.npz"
    save_recording(rec, late)
    metrics = run(str(late), "adroit", str(tmp_path / "e"), video=False, progress=False)
    assert metrics["frames_held"] >= 3 and metrics["robot_start_frame"] == 3
    with np.load(tmp_path / "e" / "trajectory.npz") as t:
        assert np.abs(t["robot_qpos"][:3] - t["robot_qpos"][0]).max() < 0.01  # it waited


def test_a_start_pose_the_ik_cannot_solve_starts_from_the_reference_pose(
    short_recording, tmp_path, monkeypatch
):
    """Where the IK finds no start pose within its limits, the run does not stop: the robot
    starts from its reference pose and the stream drives it from there."""
    from teleop.retarget import Retargeter
    from teleop.retarget.retargeter import NO_SOLUTION

    def infeasible(self, *args, **kwargs):
        raise TeleopError(f"cannot retarget: {NO_SOLUTION}")

    monkeypatch.setattr(Retargeter, "solve", infeasible)
    metrics = truth_run(short_recording, tmp_path / "t")
    assert metrics["robot_start_frame"] is None and metrics["frames_held"] == 0
    with np.load(tmp_path / "t" / "trajectory.npz") as t:
        moved = np.abs(t["robot_qpos"][-1] - t["robot_qpos"][0]).max()
        assert np.abs(t["robot_qpos"][-1] - t["robot_target"][-1]).max() < 0.2 < moved
