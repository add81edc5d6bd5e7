"""Kill -9 in the middle of synthetic generation, training and a teleop run.

Each command runs as a subprocess until it has shown progress (a shard, a checkpoint, frames on
its progress bar), is killed with SIGKILL, as ``kill -9 <pid>`` does, and once it and whatever it
started have ended, the test checks that nothing corrupt is left where a reader looks, and that
the same command run again resumes (or starts afresh) to the result of a run never interrupted.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from estimator.checkpoint import load_checkpoint
from estimator.io import read_npz
from estimator.resources import asset_path
from estimator.shards import list_shards
from estimator.synth.generate import generate
from estimator.synth.sampler import GenerateConfig

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="SIGKILL and /proc: Linux")

# One thread everywhere: a resumed run and its reference must add floats in the same order.
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": "osmesa"}
WAIT = 120.0  # s, the longest any one wait may take on a loaded machine


def _run(args: list[str]) -> str:
    """Run a command that must succeed; its stdout."""
    proc = subprocess.run(
        [sys.executable, "-m", *args], env=ENV, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def _start(args: list[str], stderr=subprocess.DEVNULL) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", *args], env=ENV, stdout=subprocess.DEVNULL, stderr=stderr
    )


def _wait_until(condition, what: str, proc: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + WAIT
    while not condition():
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"the command ended (status {proc.returncode}) before {what}")
        if time.monotonic() > deadline:
            if proc is not None:
                proc.kill()
            pytest.fail(f"no {what} after {WAIT:.0f} s")
        time.sleep(0.02)


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` now (from /proc)."""
    parent_of = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:  # "pid (name) state ppid ...": the name may hold spaces and parentheses
            parent_of[int(stat.parent.name)] = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue  # ended meanwhile
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, parent in parent_of.items() if parent in frontier} - found
        found |= frontier
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _kill(proc: subprocess.Popen) -> None:
    """SIGKILL the command (only it: what it started is orphaned, not killed), then wait until
    those orphans have ended too (pool workers see their parent gone, ffmpeg ends its file)."""
    assert proc.poll() is None, "the command finished before it could be killed"
    orphans = _descendants(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait(WAIT) == -signal.SIGKILL
    _wait_until(
        lambda: not any(_alive(p) for p in orphans),
        f"end of the killed command's children {sorted(orphans)}",
    )


def _identity(path: Path) -> tuple[int, int]:
    """Inode and modification time: the same file, not rewritten."""
    st = path.stat()
    return st.st_ino, st.st_mtime_ns


def _folder_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_killed_generation_leaves_whole_shards_and_resumes_to_the_same_bytes(tmp_path):
    def command(out: Path, workers: int) -> list[str]:
        return [
            "estimator.synth",
            "generate",
            "--count",
            "480",
            "--shard-size",
            "4",
            "--points",
            "64",
            "--seed",
            "7",
            "--workers",
            str(workers),
            "--out",
            str(out),
            "--quiet",
        ]

    out = tmp_path / "killed"
    proc = _start(command(out, workers=2))  # two pool workers, as on these 2 cores by default
    _wait_until(lambda: out.is_dir() and list_shards(out), "first shard", proc)
    _kill(proc)

    shards = list_shards(out)
    assert 1 <= len(shards) < 120, "killed in the middle"
    assert json.loads((out / "manifest.json").read_text())["complete"] is False
    # every visible archive is a whole shard; a killed writer's file is hidden and not an .npz
    assert sorted(p.name for p in out.glob("*.npz")) == [p.name for p in shards]
    for p in out.iterdir():
        assert p in shards or p.name == "manifest.json" or re.fullmatch(r"\..+\.tmp", p.name)
    for path in shards:
        z = read_npz(path)
        assert int(z["format_version"]) == 1 and int(z["seed"]) == 7
        assert z["points"].shape == (4, 64, 3) and z["joints"].shape == (4, 21, 3)
        assert np.isfinite(z["points"]).all() and np.isfinite(z["joints"]).all()
    before = {p.name: _identity(p) for p in shards}

    # the same settings (the number of workers is none of them: the bytes do not depend on it)
    printed = _run(command(out, workers=1))
    assert f"{120 - len(shards)} shards written, {len(shards)} kept" in printed
    assert {name: _identity(out / name) for name in before} == before, "kept, not made again"

    reference = tmp_path / "uninterrupted"
    _run(command(reference, workers=1))
    assert _folder_bytes(out) == _folder_bytes(reference)


def _workers(pid: int) -> list[int]:
    """The spawned pool workers below ``pid`` (not multiprocessing's resource tracker)."""
    found = []
    for p in _descendants(pid):
        try:
            cmdline = Path(f"/proc/{p}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmdline:
            found.append(p)
    return found


def test_a_killed_generation_worker_ends_the_run_with_one_line_and_a_rerun_resumes(tmp_path):
    out = tmp_path / "out"
    args = ["estimator.synth", "generate", "--count", "480", "--shard-size", "4"]
    args += ["--points", "64", "--seed", "7", "--workers", "2", "--out", str(out), "--quiet"]
    proc = _start(args, stderr=subprocess.PIPE)
    _wait_until(lambda: out.is_dir() and list_shards(out), "first shard", proc)
    workers = _workers(proc.pid)
    assert workers, "no pool worker found"
    os.kill(workers[0], signal.SIGKILL)  # the OOM killer's way: the run itself is not told
    try:
        assert proc.wait(WAIT) != 0
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f"the run still waits for its killed worker after {WAIT:.0f} s")
    lines = proc.stderr.read().decode().strip().splitlines()
    assert len(lines) == 1 and "a worker process died" in lines[0], lines
    kept = len(list_shards(out))
    assert 1 <= kept < 120
    printed = _run(args[:-4] + ["1", "--out", str(out), "--quiet"])
    assert f"{120 - kept} shards written, {kept} kept" in printed


def test_killed_training_keeps_a_loadable_checkpoint_and_resumes_to_the_same_weights(tmp_path):
    data = tmp_path / "data"
    generate(GenerateConfig(count=16, shard_size=8, points=256, seed=3), data, progress=False)

    def command(out: Path) -> list[str]:
        # --checkpoint-minutes 0: a checkpoint every step, so that one exists before the kill
        return [
            "estimator.train",
            "--data",
            str(data),
            "--out",
            str(out),
            "--steps",
            "40",
            "--batch",
            "4",
            "--points",
            "64",
            "--interacting-ratio",
            "0",
            "--no-augment",
            "--checkpoint-minutes",
            "0",
            "--quiet",
        ]

    run = tmp_path / "killed"
    proc = _start(command(run))
    _wait_until(lambda: (run / "checkpoint.pt").exists(), "first checkpoint", proc)
    _kill(proc)

    killed = load_checkpoint(run / "checkpoint.pt")  # torch.load(weights_only=True)
    assert 1 <= killed["step"] < 40, "killed in the middle"
    for p in run.iterdir():
        assert p.name == "checkpoint.pt" or re.fullmatch(r"\.checkpoint\.pt\..+\.tmp", p.name)
    # What a kill during a save leaves (the kill above lands there only sometimes):
    (run / ".checkpoint.pt.killed.tmp").write_bytes(b"the first half of a checkpoint")

    _run([*command(run), "--resume"])
    assert [p.name for p in run.iterdir()] == ["checkpoint.pt"], "the temporaries are swept"
    reference = tmp_path / "uninterrupted"
    _run(command(reference))
    resumed = load_checkpoint(run / "checkpoint.pt")
    full = load_checkpoint(reference / "checkpoint.pt")
    assert resumed["step"] == full["step"] == 40
    assert resumed["model_state"].keys() == full["model_state"].keys()
    for key, value in full["model_state"].items():
        assert torch.equal(value, resumed["model_state"][key]), key


def test_killed_teleop_run_leaves_no_run_folder_and_a_rerun_succeeds(tmp_path):
    demo = asset_path("recordings", "demo.npz")  # 96 frames
    runs = tmp_path / "runs"
    out = runs / "demo"
    log = tmp_path / "stderr.txt"

    def frames_done() -> int:
        counts = re.findall(r"(\d+)/96 \[", log.read_text(errors="replace"))
        return int(counts[-1]) if counts else 0

    with log.open("w") as err:  # the progress bar goes there
        proc = _start(
            ["teleop.run", "--input", str(demo), "--out", str(out), "--source", "truth"], stderr=err
        )
        _wait_until(lambda: frames_done() >= 2, "frames simulated", proc)
        _kill(proc)
    assert frames_done() < 96, "killed in the middle"

    assert not out.exists()
    left = [p.name for p in runs.iterdir()]
    assert left and all(re.fullmatch(r"\.demo\..+\.tmp", name) for name in left), left

    _run(
        [
            "teleop.run",
            "--input",
            str(demo),
            "--out",
            str(out),
            "--source",
            "truth",
            "--no-video",
            "--quiet",
        ]
    )
    assert [p.name for p in runs.iterdir()] == ["demo"], "the killed run's folder is swept"
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "trajectory.npz"]
    assert json.loads((out / "metrics.json").read_text())["frames"] == 96
    assert len(read_npz(out / "trajectory.npz")["robot_qpos"]) == 96
