"""The recording evaluation: its figures on hand-made joints with known answers, the default set
made once and resumed, bad input as one line, and the real perception end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

import teleop.perception_eval as pe
from estimator.infer import SEPARATIONS
from estimator.skeleton import JOINT_INDEX, PALM, TIPS
from teleop.cli import run as run_cli
from teleop.recording import save_recording


def _joints(frames: int = 4) -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.normal(0.0, 0.05, (frames, 21, 3)) + [0.0, 0.0, 0.5]


def test_joint_groups_follow_the_chains():
    errors = np.tile(np.arange(21, dtype=float), (3, 1))  # joint j is off by j mm
    groups = pe.group_errors_mm(errors)
    assert groups["wrist_mm"] == 0.0
    assert groups["mcp_mm"] == np.mean([1, 5, 9, 13, 17])  # thumb CMC with the MCPs
    assert groups["pip_mm"] == np.mean([2, 6, 10, 14, 18])  # thumb MCP with the PIPs
    assert groups["dip_mm"] == np.mean([3, 7, 11, 15, 19])  # thumb IP with the DIPs
    assert groups["tip_mm"] == np.mean(TIPS) and groups["mean_mm"] == 10.0
    assert pe.GROUPS["tip"] == list(TIPS)
    assert sorted(j for idx in pe.GROUPS.values() for j in idx) == list(range(21))


def test_a_shift_is_its_size_everywhere_and_frames_without_an_estimate_count():
    true = _joints()
    est = true + [0.003, 0.004, 0.0]  # 5 mm, the same for every joint and distance
    est[2] = np.nan
    out = pe.figures(est, true)
    assert out["frames"] == 4 and out["frames_without_estimate"] == 1
    for key in ("mean_mm", "wrist_mm", "mcp_mm", "pip_mm", "dip_mm", "tip_mm"):
        assert out[key] == pytest.approx(5.0)
    assert out["pinch_error_mm"] == pytest.approx(0.0, abs=1e-6)
    assert out["spread_error_mm"] == pytest.approx(0.0, abs=1e-6)
    # all of it is the hand's place, none its shape
    assert out["offset_mm"] == pytest.approx(5.0) and out["shape_mm"] == pytest.approx(
        0.0, abs=1e-6
    )
    none = pe.figures(np.full_like(true, np.nan), true)
    assert none == {"frames": 4, "frames_without_estimate": 4}


def test_a_shape_error_has_no_offset_and_an_offset_adds_to_it_as_its_place():
    true = _joints()
    bent = true.copy()
    bent[:, list(TIPS)] += [0.01, 0.0, 0.0]  # the tips 10 mm off: the shape
    bent[:, [0, 1, 2, 3]] -= [0.0125, 0.0, 0.0]  # balanced by four joints: no common offset
    out = pe.figures(bent, true)
    assert out["offset_mm"] == pytest.approx(0.0, abs=1e-9)
    assert out["shape_mm"] == pytest.approx(out["mean_mm"])
    moved = pe.figures(bent + [0.0, 0.0, 0.02], true)  # and the whole hand 2 cm off
    assert moved["offset_mm"] == pytest.approx(20.0)
    assert moved["shape_mm"] == pytest.approx(out["shape_mm"])
    assert moved["mean_mm"] > out["mean_mm"]


def test_pinch_and_spread_errors_have_their_known_answers():
    true = np.zeros((1, 21, 3))
    for tip in TIPS:
        true[0, tip] = [0.0, 0.1, 0.0]  # every tip 10 cm from the palm (all PALM at 0)
    # the thumb's tip 10 cm from the palm too and 6 cm from the index's: y = 0.082
    true[0, JOINT_INDEX["thumb_tip"]] = [np.sqrt(0.1**2 - 0.082**2), 0.082, 0.0]
    est = true.copy()
    est[0, list(TIPS)] *= 0.8  # the hand seen half closed: every tip 8 cm out
    out = pe.figures(est, true)
    assert out["spread_true_mm"] == pytest.approx(100.0)
    assert out["spread_est_mm"] == pytest.approx(80.0)
    assert out["spread_error_mm"] == pytest.approx(20.0)
    assert out["pinch_error_mm"] == pytest.approx(60.0 * 0.2)  # 60 mm seen as 48 mm
    np.testing.assert_allclose(pe.pinch_distances(true), [0.06])
    moved = true.copy()
    moved[0, list(PALM)] += [0.0, 0.0, 0.05]  # the palm point is their mean
    np.testing.assert_allclose(pe.tip_to_palm(moved)[0, 1:], np.hypot(0.1, 0.05))


def test_phases_split_the_frames_in_the_order_they_come():
    true = _joints(6)
    est = true.copy()
    est[:, :, 0] += np.array([1, 1, 2, 2, 2, 4])[:, None] / 1000  # mm by frame
    phases = np.array(["approach", "approach", "close", "close", "close", ""])
    out = pe.score(est, true, phases=phases)
    assert list(out["phases"]) == ["approach", "close"]  # "" is no phase
    assert out["phases"]["approach"]["tip_mm"] == pytest.approx(1.0)
    assert out["phases"]["close"]["mean_mm"] == pytest.approx(2.0)
    assert out["phases"]["close"]["frames"] == 3
    assert out["mean_mm"] == pytest.approx(2.0)  # (1 + 1 + 2 + 2 + 2 + 4) / 6
    table = pe.phase_table(out)
    assert table.splitlines()[2].startswith("| approach | 1.0 |")
    assert table.splitlines()[-1].startswith("| all | 2.0 |")


def test_confidence_that_falls_as_errors_rise_ranks_negatively():
    true = _joints(8)
    est = true + (np.arange(8) / 1000)[:, None, None]
    out = pe.figures(est, true, confidence=1.0 - np.arange(8) / 10)
    assert out["confidence_spearman"] == pytest.approx(-1.0)


def test_the_default_set_is_at_least_48_recordings_of_both_splits():
    assert sum(pe.DEFAULT_SET.values()) >= 48 and set(pe.DEFAULT_SET) == {"train", "test"}


def test_bad_input_is_one_line(tmp_path, capsys, tiny):
    save_recording(tiny(joints=False), tmp_path / "nojoints.npz")
    save_recording(tiny(pose=False), tmp_path / "nopose.npz")
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk.npz").write_text("not an archive")
    cases = {
        str(tmp_path / "missing.npz"): "no such file or folder",
        str(tmp_path / "nojoints.npz"): "no true joints",
        str(tmp_path / "nopose.npz"): "camera_to_world is missing",
        str(tmp_path / "empty"): "no recordings (*.npz) in it",
        str(tmp_path / "junk.npz"): "junk.npz",
    }
    for path, message in cases.items():
        assert run_cli(pe.main, ["--recordings", path, "--quiet"]) == 1
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    good = tmp_path / "good.npz"
    save_recording(tiny(), good)
    for flags in (["--separation", "sideways"], ["--source", "guess"]):
        assert run_cli(pe.main, ["--recordings", str(good), "--quiet", *flags]) == 1
        assert capsys.readouterr().err.count("\n") == 1


def test_every_separation_is_offered_by_both_commands(capsys):
    from teleop.run import main as run_main

    for main in (pe.main, run_main):
        with pytest.raises(SystemExit):
            main(["--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert all(name in text for name in SEPARATIONS)


def test_truth_scores_zero_and_the_estimator_finite_numbers(short_recording, tmp_path, capsys):
    out = tmp_path / "truth.json"
    assert (
        pe.main(
            [
                "--recordings",
                str(short_recording),
                "--source",
                "truth",
                "--json",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    truth = json.loads(out.read_text())
    assert truth["mean_mm"] == 0.0 and truth["spread_error_mm"] == 0.0
    assert truth["frames_without_estimate"] == 0
    assert list(truth["phases"]) == ["approach", "descend", "close", "lift", "hold"]
    assert truth["splits"]["train"]["frames"] == truth["frames"]
    capsys.readouterr()
    for separation in ("none", "grow", "grow-mask"):
        out = tmp_path / f"{separation}.json"
        assert (
            pe.main(
                [
                    "--recordings",
                    str(short_recording.parent),
                    "--json",
                    str(out),
                    "--separation",
                    separation,
                    "--quiet",
                ]
            )
            == 0
        )
        result = json.loads(out.read_text())
        assert result["frames"] == truth["frames"] and result["recordings"] == 1
        assert 0 < result["mean_mm"] < 80 and np.isfinite(result["confidence_spearman"])
        assert all(np.isfinite(result["phases"][p]["tip_mm"]) for p in truth["phases"])
        assert result["per_recording"][0]["object"] == "mug_001"
        assert ("separation_ms" in result) == (separation != "none")
        printed = capsys.readouterr().out.splitlines()
        assert printed[0].startswith("| phase |") and json.loads(printed[-1])["frames"]
