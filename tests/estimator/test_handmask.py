"""The learned hand mask: training on tiny synthetic shards, its file, its use in perception."""

from dataclasses import replace

import numpy as np
import pytest
import torch

import estimator.infer
from estimator.cli import run as run_cli
from estimator.errors import EstimatorError
from estimator.handmask import HandMaskNet, evaluate, load_mask, main, save_mask, train
from estimator.io import read_npz
from estimator.shards import list_shards
from tests.estimator.tiny import tiny_shards


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tiny_shards(tmp_path_factory.mktemp("maskdata"), clean=12, interacting=12)


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("mask")
    return train([str(data / "inter"), str(data / "clean")], out, steps=300, progress=False)


def test_a_trained_mask_tells_object_points_from_the_hands_better_than_keeping_all(data, trained):
    mask = load_mask(trained)
    assert mask.info["steps"] == 300 and mask.info["data"][0].endswith("inter")
    figures = evaluate(mask, [str(data / "inter")])
    object_share = np.mean([read_npz(p)["is_object"].mean() for p in list_shards(data / "inter")])
    # keeping every point is right on the hand's share of them; the mask must beat that
    assert figures["accuracy"] > 1 - object_share + 0.03
    assert 0 < figures["object_recall"] <= 1 and figures["hand_points_dropped"] < 0.2


def test_a_killed_training_resumes_bit_for_bit(data, tmp_path, monkeypatch):
    folders = [str(data / "inter"), str(data / "clean")]
    whole = load_mask(train(folders, tmp_path / "whole", steps=12, progress=False))
    forward = HandMaskNet.forward
    calls = []

    def dies_at_the_eighth_step(self, x):
        calls.append(1)
        if len(calls) == 8:
            raise KeyboardInterrupt
        return forward(self, x)

    monkeypatch.setattr(HandMaskNet, "forward", dies_at_the_eighth_step)
    with pytest.raises(KeyboardInterrupt):
        train(folders, tmp_path / "cut", steps=12, progress=False, save_every=5)
    assert (tmp_path / "cut" / "hand-mask.partial.pt").is_file()
    monkeypatch.setattr(HandMaskNet, "forward", forward)
    with pytest.raises(EstimatorError, match="other settings"):
        train(folders, tmp_path / "cut", steps=13, progress=False, save_every=5)
    resumed = load_mask(train(folders, tmp_path / "cut", steps=12, progress=False, save_every=5))
    assert not (tmp_path / "cut" / "hand-mask.partial.pt").exists()
    for k, v in whole.net.state_dict().items():
        assert torch.equal(v, resumed.net.state_dict()[k]), k


def test_keep_drops_the_objects_points_and_keeps_a_crop_it_would_empty(data, trained):
    mask = load_mask(trained)
    points = read_npz(list_shards(data / "inter")[0])["points"][0]
    keep = mask.keep(points)
    assert keep.dtype == bool and keep.shape == (len(points),) and 0 < keep.sum() < len(points)
    everything_object = replace(mask, config=replace(mask.config, threshold=-1.0))
    assert everything_object.keep(points).all()  # under min_kept left: the crop stays whole
    assert mask.keep(np.zeros((0, 3), np.float32)).shape == (0,)
    big = np.concatenate([points, points + 0.001, points - 0.001])  # 3,072 points
    kept = mask.keep(big)
    assert 0 < kept.sum() <= mask.config.max_points and np.array_equal(kept, mask.keep(big))


def test_a_mask_file_round_trips_and_a_bad_one_is_one_line(trained, tmp_path, capsys):
    mask = load_mask(trained)
    again = tmp_path / "again.pt"
    save_mask(again, mask.net, mask.config, mask.info)
    points = np.random.default_rng(0).normal(0, 0.03, (300, 3)).astype(np.float32) + [0, 0, 0.4]
    assert np.array_equal(load_mask(again).keep(points), mask.keep(points))
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a mask")
    with pytest.raises(EstimatorError, match=r"bad\.pt"):
        load_mask(bad)
    assert run_cli(main, ["evaluate", "--data", str(tmp_path), "--mask", str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert "bad.pt" in err and "\n" not in err


def test_grow_mask_perception_drops_what_the_mask_drops(monkeypatch):
    """``--separation grow-mask``: the shipped mask runs after the growth, on what it kept."""
    from estimator.camera import Intrinsics
    from estimator.preprocess import HandPoints
    from teleop import perception

    sep = perception.separation_named("grow-mask")
    assert sep.mask and perception._hand_mask().info["steps"] > 0
    seen = {}

    class Estimator:
        def find_hand(self, depth, intrinsics, center):
            pts = np.random.default_rng(0).normal(0, 0.02, (400, 3)).astype(np.float32) + [
                0,
                0,
                0.4,
            ]
            return HandPoints(pts, np.zeros(3), np.zeros((400, 2), int))

        def predict_points(self, clouds):
            seen["points"] = len(clouds[0])
            return ["pose"]

    p = perception.Perception(Intrinsics(300, 300, 160, 120, 320, 240), np.eye(4), Estimator(), sep)
    p._joints = np.zeros((21, 3))
    monkeypatch.setattr(estimator.infer, "separate", lambda found, *a: found)  # keeps all
    monkeypatch.setattr(p.mask, "keep", lambda pts: np.arange(len(pts)) % 2 == 0)
    assert p._predict_separated(np.zeros((240, 320)), np.zeros(3)) == "pose"
    assert seen["points"] == 200
