import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from estimator.errors import EstimatorError
from estimator.io import read_npz
from estimator.shards import list_shards
from estimator.synth import generate as gen
from estimator.synth.generate import generate
from estimator.synth.hand import HandModel, HandShape
from estimator.synth.sampler import GenerateConfig, Sampler, sample_rng


def _surface_distance(points: np.ndarray, hand: HandModel) -> np.ndarray:
    """Signed distance of points to the union of the hand's capsules."""
    start, end, radius = hand.capsules_world()
    p = points[:, None].astype(np.float64)
    axis = end - start
    t = np.clip(((p - start) * axis).sum(-1) / (axis * axis).sum(-1), 0, 1)
    closest = start + t[..., None] * axis
    return (np.linalg.norm(p - closest, axis=-1) - radius).min(axis=1)


def test_every_seen_point_lies_on_the_hand_surface():
    config = GenerateConfig(count=6, noise=False)
    hand = HandModel()
    with Sampler(config) as sampler:
        for i in range(6):
            s = sampler.sample(sample_rng(0, 0, i))
            hand.set_shape(HandShape.from_array(s["shape"]))
            hand.set_pose(s["angles"], s["wrist_pose"][:3], s["wrist_pose"][3:])
            np.testing.assert_allclose(hand.keypoints(), s["joints"], atol=1e-6)
            d = _surface_distance(s["points"], hand)
            assert np.abs(d).max() < 1.5e-3, f"sample {i}: {np.abs(d).max() * 1000:.2f} mm"
            assert s["num_points"] >= Sampler.MIN_POINTS


def test_noise_keeps_points_near_the_surface():
    config = GenerateConfig(count=4, noise=True)
    hand = HandModel()
    with Sampler(config) as sampler:
        s = sampler.sample(sample_rng(0, 0, 0))
    hand.set_shape(HandShape.from_array(s["shape"]))
    hand.set_pose(s["angles"], s["wrist_pose"][:3], s["wrist_pose"][3:])
    d = np.abs(_surface_distance(s["points"], hand))
    assert np.median(d) < 3e-3 and np.median(d) > 1e-5


def _bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in list_shards(folder)}


def test_same_seed_same_bytes_whatever_the_workers(tmp_path):
    config = GenerateConfig(count=10, shard_size=4, seed=7)
    generate(config, tmp_path / "one", workers=1, progress=False)
    generate(config, tmp_path / "two", workers=2, progress=False)
    one, two = _bytes(tmp_path / "one"), _bytes(tmp_path / "two")
    assert list(one) == ["clean-00000.npz", "clean-00001.npz", "clean-00002.npz"]
    assert one == two
    shard = read_npz(tmp_path / "one" / "clean-00002.npz")
    assert shard["points"].shape == (2, 1024, 3) and shard["points"].dtype == np.float32
    assert shard["joints"].shape == (2, 21, 3) and shard["joints"].dtype == np.float32
    assert shard["shape"].shape == (2, 12)
    np.testing.assert_allclose(shard["intrinsics"], [475.62, 475.62, 311.125, 245.965])
    other = GenerateConfig(count=10, shard_size=4, seed=8)
    generate(other, tmp_path / "other", workers=1, progress=False)
    assert _bytes(tmp_path / "other") != one


def test_interrupted_generation_leaves_no_partial_shard_and_resumes(tmp_path, monkeypatch):
    config = GenerateConfig(count=9, shard_size=3, seed=1)
    generate(config, tmp_path / "ref", workers=1, progress=False)

    real_write = gen.write_npz
    calls = {"n": 0}

    def write_then_die(path, arrays):
        calls["n"] += 1
        if calls["n"] == 2:  # die in the middle of writing the second shard

            def exploding():
                yield "points", arrays["points"]
                raise KeyboardInterrupt

            real_write(path, dict(exploding()))
        real_write(path, arrays)

    monkeypatch.setattr(gen, "write_npz", write_then_die)
    with pytest.raises(KeyboardInterrupt):
        generate(config, tmp_path / "run", workers=1, progress=False)
    left = sorted(p.name for p in (tmp_path / "run").iterdir())
    assert left == ["clean-00000.npz", "manifest.json"]  # no temporary, no half shard
    monkeypatch.setattr(gen, "write_npz", real_write)
    result = generate(config, tmp_path / "run", workers=1, progress=False)
    assert (result.shards_written, result.shards_kept) == (2, 1)
    assert _bytes(tmp_path / "run") == _bytes(tmp_path / "ref")


def test_other_settings_in_the_same_folder_are_refused(tmp_path):
    generate(GenerateConfig(count=2, shard_size=2), tmp_path, workers=1, progress=False)
    with pytest.raises(EstimatorError, match="other settings"):
        generate(GenerateConfig(count=2, shard_size=2, seed=5), tmp_path, workers=1, progress=False)


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "estimator.synth", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    "args, message",
    [
        (["generate", "--count", "-5", "--out", "OUT"], "positive integer"),
        (["generate", "--count", "10", "--kind", "bananas", "--out", "OUT"], "unknown kind"),
        (["generate", "--count", "10", "--out", "FILE/sub"], "cannot write to output folder"),
        (["generate", "--count", "10", "--out", "OUT", "--workers", "0"], "positive integer"),
        (["frobnicate"], "invalid choice"),
        (
            [
                "generate",
                "--kind",
                "interacting",
                "--count",
                "4",
                "--shard-size",
                "2",
                "--workers",
                "2",
                "--objects",
                "FILE/none",
                "--out",
                "OUT",
            ],
            "not a folder",
        ),
        (
            [
                "generate",
                "--kind",
                "interacting",
                "--count",
                "4",
                "--shard-size",
                "2",
                "--workers",
                "2",
                "--objects",
                "EMPTY",
                "--out",
                "OUT",
                "--quiet",
            ],
            "no .obj",
        ),  # fails in the workers
    ],
)
def test_bad_arguments_give_one_clear_line(tmp_path, args, message):
    (tmp_path / "FILE").write_text("not a folder")
    (tmp_path / "EMPTY").mkdir()
    args = [
        a.replace("OUT", str(tmp_path / "out"))
        .replace("FILE", str(tmp_path / "FILE"))
        .replace("EMPTY", str(tmp_path / "EMPTY"))
        for a in args
    ]
    proc = _cli(*args)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert message in lines[0]
    assert "Traceback" not in proc.stderr


def test_preview_and_bench_commands(tmp_path):
    out = tmp_path / "preview.png"
    proc = _cli("preview", "--out", str(out), "--columns", "2")
    assert proc.returncode == 0, proc.stderr
    from PIL import Image

    assert Image.open(out).size == (2 * 240, 4 * 240)
    proc = _cli("bench", "--json", "--count", "20", "--interacting-count", "4", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    import json

    report = json.loads(proc.stdout)
    assert report["clean_samples_per_s"] > 0 and report["workers"] == 1
    assert report["interacting_samples_per_s"] > 0
