"""Training, checkpoints and inference on tiny synthetic data."""

import os
import pickle
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import torch

from estimator.camera import SYNTHHANDS
from estimator.errors import EstimatorError
from estimator.infer import SHIPPED_CHECKPOINT, HandPoseEstimator
from estimator.resources import asset_path
from estimator.synth.generate import GenerateConfig, generate
from estimator.train import TrainConfig, export_checkpoint, load_checkpoint, train


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    generate(GenerateConfig(count=24, shard_size=12, seed=5), root / "clean", progress=False)
    generate(GenerateConfig(kind="interacting", count=6, shard_size=6, seed=6),
             root / "inter", progress=False)
    return root


def _config(data, **kw):
    base = dict(steps=6, batch=8, train_points=64, test_points=96,
                data=(str(data / "clean"), str(data / "inter")), val=(str(data / "clean"),),
                checkpoint_minutes=1e-9, emd_subset=16)
    base.update(kw)
    return TrainConfig(**base)


def test_resume_continues_bit_identically(data, tmp_path):
    train(_config(data), tmp_path / "full", progress=False)
    # the same run, stopped after 3 of its 6 steps, then resumed
    train(_config(data), tmp_path / "part", progress=False, stop_after_steps=3)
    assert load_checkpoint(tmp_path / "part" / "checkpoint.pt")["step"] == 3
    train(_config(data), tmp_path / "part", resume=True, progress=False)
    full = load_checkpoint(tmp_path / "full" / "checkpoint.pt")
    resumed = load_checkpoint(tmp_path / "part" / "checkpoint.pt")
    assert resumed["step"] == full["step"] == 6
    for key, value in full["model_state"].items():
        assert torch.equal(value, resumed["model_state"][key]), key
    assert "clean" in full["metrics"] and full["metrics"]["clean"]["frames"] == 24
    with pytest.raises(EstimatorError, match="--resume"):
        train(_config(data), tmp_path / "full", progress=False)


def test_checkpoint_round_trip_and_inference(data, tmp_path):
    train(_config(data, interacting_ratio=0.5), tmp_path / "run", progress=False)
    export_checkpoint(tmp_path / "run" / "checkpoint.pt", tmp_path / "ship.pt",
                      {"clean": 24, "interacting": 6})
    shipped = load_checkpoint(tmp_path / "ship.pt")
    assert "optimizer_state" not in shipped and shipped["training_data"]["clean"] == 24
    est = HandPoseEstimator.from_checkpoint(tmp_path / "ship.pt")
    again = HandPoseEstimator.from_checkpoint(tmp_path / "run" / "checkpoint.pt")
    rng = np.random.default_rng(0)
    cloud = (rng.normal(size=(500, 3)) * 0.03 + [0, 0, 0.5]).astype(np.float32)
    a, b = est.predict_points([cloud])[0], again.predict_points([cloud])[0]
    np.testing.assert_allclose(a.joints, b.joints, atol=1e-6)
    assert a.joints.shape == (21, 3) and a.reconstruction.shape == (256, 3)
    assert 0.0 <= a.confidence <= 1.0
    # a depth frame with a hand-sized blob in it, and one with nothing
    depth = np.zeros((SYNTHHANDS.height, SYNTHHANDS.width), np.float32)
    depth[200:260, 280:340] = 0.5
    pose = est.predict(depth, SYNTHHANDS)
    assert np.all(np.isfinite(pose.joints))
    assert abs(np.median(pose.joints[:, 2]) - 0.5) < 0.3
    frames = est.predict_batch(np.stack([depth, np.zeros_like(depth)]), SYNTHHANDS)
    assert frames[0] is not None and frames[1] is None
    with pytest.raises(EstimatorError, match="no hand"):
        est.predict(np.zeros_like(depth), SYNTHHANDS)


def test_bad_checkpoints_are_one_clear_error(tmp_path):
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(EstimatorError, match="not a loadable checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"format_version": 99, "model_state": {}}, tmp_path / "future.pt")
    with pytest.raises(EstimatorError, match="format 99"):
        load_checkpoint(tmp_path / "future.pt")
    with pytest.raises(EstimatorError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


@pytest.fixture(scope="module")
def shipped_payload():
    return torch.load(asset_path(SHIPPED_CHECKPOINT), map_location="cpu", weights_only=True)


def _edit(key, change):
    def edit(payload):
        payload[key] = change(payload[key])
    return edit


def _first_weight(change):
    def edit(payload):
        state = dict(payload["model_state"])
        first = next(iter(state))
        state[first] = change(state[first])
        payload["model_state"] = state
    return edit


BAD_PAYLOADS = {
    "not a dict": (lambda p: p.clear(), "checkpoint format None"),
    "format 2": (_edit("format_version", lambda v: 2), "checkpoint format 2"),
    "no model_config": (lambda p: p.pop("model_config"), "lacks 'model_config'"),
    "model_state a list": (_edit("model_state", lambda v: list(v.values())),
                           "model_state must be a dict of tensors"),
    "a weight that is no tensor": (_first_weight(lambda v: 3.0), "dict of tensors"),
    "a missing weight": (_edit("model_state", lambda v: dict(list(v.items())[1:])),
                         "model_state lacks 1 of the tensors"),
    "an extra weight": (_edit("model_state", lambda v: {**v, "extra": torch.zeros(2)}),
                        "1 tensors model_config does not make ('extra'"),
    "a weight of the wrong shape": (_first_weight(lambda v: torch.zeros(7, 7)),
                                    "has shape (7, 7), model_config needs"),
    "a NaN weight": (_first_weight(lambda v: torch.full_like(v, float("nan"))), "non-finite"),
    "a sparse weight": (_first_weight(lambda v: v.to_sparse()), "sparse"),
    "model_config a string": (_edit("model_config", lambda v: "cpu"),
                              "model_config must be a dict"),
    "a negative width": (_edit("model_config", lambda v: {**v, "latent": -1}),
                         "malformed model config"),
    "absurd widths": (_edit("model_config", lambda v: {**v, "fold": [10**9] * 3}),
                      "model_config needs (1000000000,"),
    "train_config without reconstruct": (_edit("train_config", lambda v: {}),
                                         "'reconstruct' must be true or false"),
    "test_points text": (_edit("train_config", lambda v: {**v, "test_points": "many"}),
                         "'test_points' must be a positive integer"),
}


@pytest.mark.parametrize("case", BAD_PAYLOADS)
def test_malformed_checkpoints_are_one_line_naming_the_file(tmp_path, shipped_payload, case):
    change, expected = BAD_PAYLOADS[case]
    payload = dict(shipped_payload)
    change(payload)
    path = tmp_path / "bad.pt"
    torch.save(payload, path)
    with pytest.raises(EstimatorError) as e:
        HandPoseEstimator.from_checkpoint(path)
    text = str(e.value)
    assert text.startswith(f"{path}: ") and "\n" not in text and expected in text, text


def test_damaged_checkpoint_files_are_one_line(tmp_path):
    shipped = asset_path(SHIPPED_CHECKPOINT).read_bytes()
    (tmp_path / "truncated.pt").write_bytes(shipped[:len(shipped) // 2])
    with zipfile.ZipFile(tmp_path / "other.pt", "w") as z:  # a zip, but not torch's layout
        z.writestr("notes.txt", "hello")
    (tmp_path / "folder.pt").mkdir()
    for name, expected in (("truncated.pt", "not a loadable checkpoint"),
                           ("other.pt", "not a loadable checkpoint"),
                           ("folder.pt", "no such checkpoint")):
        with pytest.raises(EstimatorError) as e:
            HandPoseEstimator.from_checkpoint(tmp_path / name)
        text = str(e.value)
        assert text.startswith(str(tmp_path / name)) and "\n" not in text and expected in text


class _Exploit:
    """Unpickling this runs a shell command that creates ``marker``."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_crafted_pickle_checkpoint_is_refused(tmp_path):
    live = tmp_path / "unpickled"
    pickle.loads(pickle.dumps(_Exploit(live)))  # the payload is live: plain pickle runs it
    assert live.exists()
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pt"
    with open(path, "wb") as f:
        pickle.dump({"format_version": 1, "model_state": _Exploit(marker)}, f, protocol=2)
    torch.save({"format_version": 1, "model_state": {"x": _Exploit(marker)}},
               tmp_path / "evil2.pt")
    for p in (path, tmp_path / "evil2.pt"):
        with pytest.raises(EstimatorError, match="not a loadable checkpoint"):
            load_checkpoint(p)
        with pytest.raises(EstimatorError, match="not a loadable checkpoint"):
            HandPoseEstimator.from_checkpoint(p)
    assert not marker.exists()


def test_nan_loss_stops_with_one_line_and_keeps_the_checkpoint(data, tmp_path, monkeypatch):
    from estimator import train as train_mod

    train(_config(data, steps=4), tmp_path / "run", progress=False, stop_after_steps=2)
    real = train_mod.total_loss

    def poisoned(*args, **kwargs):
        losses = real(*args, **kwargs)
        return losses._replace(total=losses.total * float("nan"))

    monkeypatch.setattr(train_mod, "total_loss", poisoned)
    before = (tmp_path / "run" / "checkpoint.pt").read_bytes()
    with pytest.raises(EstimatorError, match="non-finite loss at step 2"):
        train(_config(data, steps=4), tmp_path / "run", resume=True, progress=False)
    assert (tmp_path / "run" / "checkpoint.pt").read_bytes() == before


def test_ddp_with_two_processes_runs(data, tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2",
           "--master_port=29533", "-m", "estimator.train", "--data", str(data / "clean"),
           "--data", str(data / "inter"), "--out", str(tmp_path / "ddp"), "--steps", "3",
           "--batch", "8", "--points", "64", "--quiet"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert load_checkpoint(tmp_path / "ddp" / "checkpoint.pt")["step"] == 3


def test_train_cli_errors_are_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "estimator.train", "--data", str(tmp_path),
                           "--out", str(tmp_path / "o"), "--steps", "1"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert proc.stderr.strip().count("\n") == 0 and "no shards" in proc.stderr


def _shard(**changes) -> dict:
    rng = np.random.default_rng(0)
    arrays = {"points": (rng.normal(size=(4, 32, 3)) * 0.03 + [0, 0, 0.5]).astype(np.float32),
              "joints": (rng.normal(size=(4, 21, 3)) * 0.03 + [0, 0, 0.5]).astype(np.float32),
              "kind": np.array("clean"), "intrinsics": SYNTHHANDS.as_array()}
    arrays.update(changes)
    return arrays


BAD_SHARDS = {
    "no points": ({"points": None}, "missing key 'points'"),
    "float64 points": ({"points": _shard()["points"].astype(np.float64)}, "points: expected"),
    "flat points": ({"points": _shard()["points"][..., 0]}, "points: expected float32 (M, P, 3)"),
    "NaN points": ({"points": np.full((4, 32, 3), np.nan, np.float32)}, "non-finite"),
    "joints of other frames": ({"joints": _shard()["joints"][:2]},
                               "joints: expected float32 (4, 21, 3)"),
    "unknown kind": ({"kind": np.array("bogus")}, "kind: expected one of clean, interacting"),
    "text intrinsics": ({"intrinsics": np.array(["a", "b"])}, "intrinsics: expected"),
    "other focal length": ({"intrinsics": SYNTHHANDS.as_array() * 2}, "focal lengths"),
    "interacting without clean cloud": ({"kind": np.array("interacting")}, "lacks 'clean_points'"),
}


@pytest.mark.parametrize("case", BAD_SHARDS)
def test_a_malformed_shard_is_one_line_naming_the_file(tmp_path, case):
    from estimator.io import write_npz
    from estimator.train import load_pools

    changes, expected = BAD_SHARDS[case]
    write_npz(tmp_path / "clean-00000.npz", _shard())
    bad = tmp_path / "clean-00001.npz"  # the name does not decide the kind; the key does
    write_npz(bad, {k: v for k, v in _shard(**changes).items() if v is not None})
    with pytest.raises(EstimatorError) as e:
        load_pools([str(tmp_path)])
    text = str(e.value)
    assert text.startswith(f"{bad}: ") and expected in text and "\n" not in text, text
