"""Training (resume, export, DDP, non-finite losses) and inference on tiny synthetic data."""

import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from estimator.camera import SYNTHHANDS
from estimator.checkpoint import export_checkpoint, load_checkpoint
from estimator.errors import EstimatorError
from estimator.infer import HandPoseEstimator
from estimator.train import TrainConfig, train
from tests.estimator.tiny import tiny_shards


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tiny_shards(tmp_path_factory.mktemp("data"), clean=24, interacting=6)


def _config(data, **kw):
    base = dict(
        steps=6,
        batch=8,
        train_points=64,
        test_points=96,
        data=(str(data / "clean"), str(data / "inter")),
        val=(str(data / "clean"),),
        checkpoint_minutes=1e-9,
        emd_subset=16,
    )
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
    export_checkpoint(
        tmp_path / "run" / "checkpoint.pt", tmp_path / "ship.pt", {"clean": 24, "interacting": 6}
    )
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
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        "--master_port=29533",
        "-m",
        "estimator.train",
        "--data",
        str(data / "clean"),
        "--data",
        str(data / "inter"),
        "--out",
        str(tmp_path / "ddp"),
        "--steps",
        "3",
        "--batch",
        "8",
        "--points",
        "64",
        "--quiet",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert load_checkpoint(tmp_path / "ddp" / "checkpoint.pt")["step"] == 3


def test_train_cli_errors_are_one_line(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "estimator.train",
            "--data",
            str(tmp_path),
            "--out",
            str(tmp_path / "o"),
            "--steps",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1
    assert proc.stderr.strip().count("\n") == 0 and "no shards" in proc.stderr


def test_resume_from_a_malformed_checkpoint_is_one_line(tmp_path, capsys):
    from estimator.checkpoint import save_checkpoint
    from estimator.cli import run
    from estimator.train import _Run, main

    # a run's checkpoint before its first step (what resume reads is all there)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    ckpt = run_dir / "checkpoint.pt"
    cfg = _config(tmp_path, steps=2)
    save_checkpoint(ckpt, _Run.start(cfg, ckpt, 0, 1, "cpu").payload())
    good = load_checkpoint(ckpt)
    bad_configs = [
        ({"colour": "red"}, "train_config: unknown key 'colour'"),
        ({"steps": "many"}, "train_config: 'steps' must be a positive integer, got 'many'"),
        ({"steps": 0}, "train_config: 'steps' must be a positive integer, got 0"),
        ({"data": 5}, "train_config: 'data' must be a list of folders, got 5"),
        ({"augment": "yes"}, "train_config: 'augment' must be true or false, got 'yes'"),
        ({"lr_start": float("nan")}, "train_config: 'lr_start' must be a positive number"),
        ({"emd_subset": 2.5}, "train_config: 'emd_subset' must be a positive integer or null"),
    ]
    for change, expected in bad_configs:
        save_checkpoint(ckpt, {**good, "train_config": {**good["train_config"], **change}})
        with pytest.raises(EstimatorError) as e:
            train(cfg, run_dir, resume=True, progress=False)
        assert str(e.value).startswith(f"{ckpt}: {expected}"), str(e.value)
    state = dict(good["model_state"])
    state.pop(next(iter(state)))
    for payload, expected in (
        ({**good, "model_state": state}, "model_state lacks 1 of the tensors"),
        ({**good, "generator_states": "x"}, "generator_states must be a list"),
        ({**good, "step": "two"}, r"cannot resume from it \(ValueError"),
    ):
        save_checkpoint(ckpt, payload)
        with pytest.raises(EstimatorError, match=expected):
            train(cfg, run_dir, resume=True, progress=False)
    # on the command line: one line, exit status 1
    save_checkpoint(ckpt, {**good, "train_config": {**good["train_config"], "colour": "red"}})
    argv = [
        "--data",
        str(tmp_path / "clean"),
        "--out",
        str(run_dir),
        "--steps",
        "2",
        "--batch",
        "8",
        "--points",
        "64",
        "--resume",
        "--quiet",
    ]
    assert run(main, argv) == 1
    assert capsys.readouterr().err == f"error: {ckpt}: train_config: unknown key 'colour'\n"


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _train_as_rank(rank: int, port: int, out, answer) -> None:
    """One DDP process (forked: torch is already imported): train into ``out``, and send
    the error it stopped with through pipe end ``answer``."""
    os.environ.update(
        RANK=str(rank),
        LOCAL_RANK=str(rank),
        WORLD_SIZE="2",
        MASTER_ADDR="127.0.0.1",
        MASTER_PORT=str(port),
    )
    try:
        train(TrainConfig(steps=1, batch=8, data=(str(out / "none"),)), out, progress=False)
        answer.send("trained")
    except EstimatorError as e:
        answer.send(str(e))
    finally:
        os._exit(0)  # not pytest's teardown, in a forked copy of it


def test_ddp_every_rank_refuses_an_existing_checkpoint(tmp_path):
    import multiprocessing

    (tmp_path / "checkpoint.pt").write_bytes(b"a finished run")
    ctx = multiprocessing.get_context("fork")
    port = _free_port()
    pipes = [ctx.Pipe(duplex=False) for _ in range(2)]
    procs = [
        ctx.Process(target=_train_as_rank, args=(rank, port, tmp_path, pipes[rank][1]))
        for rank in (0, 1)
    ]
    for p in procs:
        p.start()
    try:
        # a rank left waiting for the others sends nothing
        got = [end.recv() if end.poll(60) else "no answer" for end, _ in pipes]
    finally:
        for p in procs:
            p.join(timeout=5)
            p.kill()
    expected = (
        f"{tmp_path / 'checkpoint.pt'} exists: pass --resume to continue it, or use another --out"
    )
    assert got == [expected, expected]
