"""``python -m estimator.infer``: a recording or a PNG folder in, the joints of every frame out."""

from __future__ import annotations

import json
import runpy
import sys

import numpy as np
import pytest
from PIL import Image

from estimator import infer
from estimator.cli import run
from estimator.io import read_npz, write_npz
from estimator.resources import asset_path
from teleop.recording import save_recording
from tests.teleop.conftest import tiny_recording


@pytest.fixture(scope="module")
def two_frames(tmp_path_factory):
    """The first two frames of the shipped demo recording (a hand in view), as a recording and
    as a PNG folder."""
    folder = tmp_path_factory.mktemp("infer")
    demo = read_npz(asset_path("recordings", "demo.npz"))
    keep = {k: demo[k][:2] for k in ("depth", "timestamps", "joints")}
    write_npz(
        folder / "two.npz",
        {"format_version": np.int64(1), **keep, "intrinsics": demo["intrinsics"]},
    )
    pngs = folder / "pngs"
    pngs.mkdir()
    for t, frame in enumerate(keep["depth"]):
        Image.fromarray(frame).save(pngs / f"{t:04d}.png")
    fx, fy, cx, cy = demo["intrinsics"].tolist()
    (pngs / "intrinsics.json").write_text(json.dumps({"fx": fx, "fy": fy, "cx": cx, "cy": cy}))
    return folder, keep


@pytest.mark.filterwarnings("ignore:.*found in sys.modules:RuntimeWarning")
def test_help_prints_the_usage(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["estimator.infer", "--help"])
    with pytest.raises(SystemExit) as e:
        runpy.run_module("estimator.infer", run_name="__main__", alter_sys=True)
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: python -m estimator.infer") and "--out FILE" in out


def test_joints_of_a_recording_and_of_the_same_frames_as_pngs(two_frames, capsys):
    folder, truth = two_frames
    assert run(infer.main, [str(folder / "two.npz"), "--out", str(folder / "j.json")]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["frames"] == 2 and summary["found"] == 2
    doc = json.loads((folder / "j.json").read_text())
    joints = np.array(doc["joints"])
    assert joints.shape == (2, 21, 3) and doc["joint_names"][0] == "wrist"
    assert doc["timestamps"] == truth["timestamps"].tolist()
    error_mm = np.linalg.norm(joints - truth["joints"], axis=-1).mean() * 1000
    assert error_mm < 40  # the shipped checkpoint: about 20 mm on these frames
    assert all(0 < c <= 1 for c in doc["confidence"])
    # the PNG folder of the same frames gives the same joints, into an .npz
    assert run(infer.main, [str(folder / "pngs"), "--out", str(folder / "j.npz"), "--quiet"]) == 0
    out = read_npz(folder / "j.npz")
    assert out["found"].tolist() == [True, True] and "timestamps" not in out
    np.testing.assert_allclose(out["joints"], joints, atol=1e-5)
    assert not list(folder.glob(".*.tmp"))  # written atomically, nothing left beside


def test_frames_without_a_hand_are_nan(tmp_path, capsys):
    save_recording(tiny_recording(), tmp_path / "tiny.npz")  # 3 frames of nothing
    assert (
        run(infer.main, [str(tmp_path / "tiny.npz"), "--out", str(tmp_path / "j.npz"), "--quiet"])
        == 0
    )
    out = read_npz(tmp_path / "j.npz")
    assert out["joints"].shape == (3, 21, 3) and np.isnan(out["joints"]).all()
    assert np.isnan(out["confidence"]).all() and not out["found"].any()
    np.testing.assert_array_equal(out["timestamps"], np.arange(3) / 30.0)
    assert json.loads(capsys.readouterr().out)["found"] == 0


def test_bad_input_is_one_line(tmp_path, capsys):
    save_recording(tiny_recording(), tmp_path / "tiny.npz")
    write_npz(tmp_path / "nodepth.npz", {"intrinsics": np.ones(4)})
    write_npz(tmp_path / "float.npz", {"depth": np.zeros((1, 4, 4)), "intrinsics": np.ones(4)})
    write_npz(
        tmp_path / "focal.npz",
        {"depth": np.zeros((1, 4, 4), np.uint16), "intrinsics": np.array([0.0, 1, 2, 2])},
    )
    (tmp_path / "noint").mkdir()
    rgb = tmp_path / "rgb"
    rgb.mkdir()
    Image.new("RGB", (4, 4)).save(rgb / "0.png")
    (rgb / "intrinsics.json").write_text('{"fx": 1, "fy": 1, "cx": 2, "cy": 2}')
    cases = [
        (["missing.npz", "--out", "j.npz"], "missing.npz: no such recording or folder"),
        (["tiny.npz", "--out", "j.txt"], "j.txt: name a .npz or .json file"),
        (["nodepth.npz", "--out", "j.npz"], "nodepth.npz: no 'depth'"),
        (["float.npz", "--out", "j.npz"], "'depth' must be uint16 (T, H, W)"),
        (["focal.npz", "--out", "j.npz"], "focal.npz: intrinsics: focal lengths must be"),
        (["noint", "--out", "j.npz"], "noint: no intrinsics.json"),
        (["rgb", "--out", "j.npz"], "0.png: not a 16-bit depth PNG (Pillow mode RGB"),
    ]
    for argv, words in cases:
        argv = [str(tmp_path / a) if i in (0, 2) else a for i, a in enumerate(argv)]
        assert run(infer.main, argv) == 1, argv
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1 and words in err, err
    assert not (tmp_path / "j.npz").exists()
