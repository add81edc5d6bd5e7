"""The paper's metrics on known predictions, and the evaluate command on tiny shards."""

import json
import subprocess
import sys

import numpy as np
import pytest

from estimator.evaluate import score
from estimator.synth.generate import generate
from estimator.synth.sampler import GenerateConfig


def test_metrics_on_known_errors():
    rng = np.random.default_rng(0)
    true = rng.normal(size=(10, 21, 3)).astype(np.float32) * 0.05 + [0, 0, 0.5]
    perfect = score(true.copy(), true)
    assert perfect["mean_joint_error_mm"] == 0.0 and perfect["frames"] == 10
    assert perfect["correct_frame_proportion"]["proportion"] == [1.0] * 17
    shifted = true.copy()
    shifted[:5] += [0.0098, 0, 0]  # half the frames 9.8 mm off everywhere
    s = score(shifted, true)
    assert s["mean_joint_error_mm"] == pytest.approx(4.9, abs=1e-3)
    assert s["per_joint_error_mm"] == pytest.approx([4.9] * 21, abs=1e-3)
    cfp = dict(
        zip(
            s["correct_frame_proportion"]["thresholds_mm"],
            s["correct_frame_proportion"]["proportion"],
            strict=True,
        )
    )
    assert cfp[5] == 0.5 and cfp[10] == 1.0


def test_missing_joints_are_left_out_not_counted_as_zero():
    true = np.zeros((2, 21, 3), np.float32) + [0, 0, 0.5]
    true[:, :4] = np.nan  # annotated: all but the first four joints
    pred = np.where(np.isnan(true), 0.0, true + [0.02, 0, 0])
    s = score(pred.astype(np.float32), true)
    assert s["mean_joint_error_mm"] == pytest.approx(20.0, abs=1e-3)
    assert s["per_joint_error_mm"][:4] == [None] * 4


def test_confidence_that_tracks_error_reads_negative():
    rng = np.random.default_rng(1)
    true = rng.normal(size=(40, 21, 3)).astype(np.float32) * 0.05 + [0, 0, 0.5]
    off = np.linspace(0.001, 0.05, 40)
    pred = true + off[:, None, None] * np.array([1.0, 0, 0])
    s = score(pred.astype(np.float32), true, confidence=np.exp(-off / 0.01))
    assert s["confidence_spearman"] == pytest.approx(-1.0)
    assert s["error_mm_least_confident_quarter"] > s["error_mm_most_confident_quarter"]


def test_evaluate_cli_writes_json_and_plots(tmp_path):
    generate(GenerateConfig(count=12, shard_size=12, seed=9), tmp_path / "clean", progress=False)
    out, plots = tmp_path / "eval.json", tmp_path / "plots"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "estimator.evaluate",
            "--data",
            str(tmp_path / "clean"),
            "--json",
            str(out),
            "--plots",
            str(plots),
            "--quiet",
        ],
        check=True,
        timeout=300,
    )
    r = json.loads(out.read_text())["results"]["shipped"]["clean"]
    assert r["kind"] == "clean" and r["frames"] == 12 and len(r["per_joint_error_mm"]) == 21
    assert 0 < r["mean_joint_error_mm"] < 100
    assert {p.name for p in plots.iterdir()} == {
        "correct_frames.png",
        "per_joint_error.png",
        "gallery_shipped_clean.png",
    }
