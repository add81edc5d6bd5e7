"""Every command-line entry point, given a bad file, prints one line on stderr and exits 1.

The modules run in this process as ``python -m`` runs them (``runpy`` with ``__main__``), so
that each one's own error handling is what is tested, without an interpreter start per case.
"""

from __future__ import annotations

import json
import pickle
import runpy
import sys

import numpy as np
import pytest

from estimator.errors import EstimatorError
from estimator.io import read_npz, write_npz
from teleop.recording import Recording, save_recording


class _Exploit:
    def __reduce__(self):
        return (print, ("unpickled code ran",))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """One bad file of each kind, and the good ones the commands need beside it."""
    root = tmp_path_factory.mktemp("bad_input")
    paths = {"root": root, "missing": root / "missing", "empty": root / "empty"}
    paths["empty"].mkdir()
    paths["text"] = root / "notes.txt"
    paths["text"].write_text("not what you think\n")
    paths["junk_pt"] = root / "junk.pt"
    paths["junk_pt"].write_bytes(b"PK\x03\x04 a torn zip")
    paths["evil_pt"] = root / "evil.pt"
    paths["evil_pt"].write_bytes(pickle.dumps({"format_version": 1, "x": _Exploit()}, 2))
    rng = np.random.default_rng(0)
    shards = root / "shards"
    shards.mkdir()
    write_npz(
        shards / "clean-00000.npz",
        {
            "points": (rng.normal(size=(4, 32, 3)) * 0.03 + [0, 0, 0.5]).astype(np.float32),
            "joints": (rng.normal(size=(4, 21, 3)) * 0.03 + [0, 0, 0.5]).astype(np.float32),
            "kind": np.array("clean"),
            "intrinsics": np.array([475.62, 475.62, 311.1, 246.0]),
        },
    )
    paths["shards"] = shards
    bad_shards = root / "bad_shards"
    bad_shards.mkdir()
    write_npz(
        bad_shards / "clean-00000.npz",
        {**read_npz(shards / "clean-00000.npz"), "kind": np.array("bogus")},
    )
    paths["bad_shards"] = bad_shards
    depth = np.full((2, 4, 4), 600, np.uint16)
    paths["recording"] = root / "rec.npz"
    save_recording(
        Recording(
            depth,
            np.array([4.0, 4.0, 1.5, 1.5]),
            np.array([0.0, 0.1]),
            joints=np.zeros((2, 21, 3), np.float32),
            camera_to_world=np.eye(4),
        ),
        paths["recording"],
    )
    pngs = root / "pngs"
    pngs.mkdir()
    (pngs / "intrinsics.json").write_text(json.dumps({"fx": 4, "fy": 4, "cx": 1.5}))
    (pngs / "frame_0000.png").write_bytes(b"\x89PNG not really")
    paths["pngs"] = pngs
    hand = root / "hand"
    hand.mkdir()
    paths["escaping_toml"] = hand / "hand.toml"
    paths["escaping_toml"].write_text(
        '[model]\nfile = "../../../../etc/passwd"\nroot = "palm"\npalm = "palm"\n'
    )
    paths["deep_toml"] = hand / "deep.toml"
    paths["deep_toml"].write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    paths["nan_obj"] = root / "nan.obj"
    paths["nan_obj"].write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n")
    paths["grasps"] = root / "grasps.npz"
    np.savez(
        paths["grasps"],
        hand=np.array(str(paths["escaping_toml"])),
        object=np.array(["box_001"]),
        object_pose=np.zeros((1, 7)),
        robot_joint_names=np.array(["a"]),
        robot_qpos=np.zeros((1, 1)),
    )
    return paths


# (module, arguments with {placeholders} from ``files``, words the error must hold)
CASES = [
    ("estimator.evaluate", ["--data", "{missing}"], "not a dataset folder"),
    (
        "estimator.evaluate",
        ["--data", "{shards}", "--checkpoint", "{junk_pt}"],
        "not a loadable checkpoint",
    ),
    (
        "estimator.train",
        [
            "--data",
            "{shards}",
            "--out",
            "{root}/t1",
            "--init",
            "{evil_pt}",
            "--steps",
            "1",
            "--quiet",
        ],
        "not a loadable checkpoint",
    ),
    (
        "estimator.train",
        ["--data", "{bad_shards}", "--out", "{root}/t2", "--steps", "1", "--quiet"],
        "kind: expected one of clean, interacting",
    ),
    (
        "estimator.experiments",
        ["table1", "--data", "{text}", "--test", "{shards}", "--out", "{root}/x"],
        "not a dataset folder",
    ),
    (
        "estimator.datasets",
        ["convert", "--dataset", "hands2017", "--root", "{missing}", "--out", "{root}/c"],
        "no such Hands2017 folder",
    ),
    (
        "estimator.synth",
        [
            "generate",
            "--kind",
            "interacting",
            "--objects",
            "{empty}",
            "--count",
            "1",
            "--workers",
            "1",
            "--out",
            "{root}/g",
            "--quiet",
        ],
        "no .obj, .stl or .ply meshes",
    ),
    ("teleop.recording", ["check", "{text}"], "not an .npz archive"),
    ("teleop.run", ["--input", "{pngs}", "--out", "{root}/r1"], "missing key 'cy'"),
    (
        "teleop.run",
        [
            "--input",
            "{recording}",
            "--source",
            "truth",
            "--hand",
            "{escaping_toml}",
            "--out",
            "{root}/r2",
            "--quiet",
        ],
        "leaves",
    ),
    (
        "teleop.run",
        ["--input", "{recording}", "--checkpoint", "{evil_pt}", "--out", "{root}/r3", "--quiet"],
        "not a loadable checkpoint",
    ),
    (
        "teleop.run",
        [
            "--input",
            "{recording}",
            "--source",
            "truth",
            "--object-mesh",
            "{text}",
            "--out",
            "{root}/r4",
            "--quiet",
        ],
        "not a mesh file by its name",
    ),
    (
        "teleop.record_synthetic",
        ["--object-mesh", "{nan_obj}", "--out", "{root}/s.npz"],
        "non-finite vertex coordinates",
    ),
    ("teleop.retarget", ["bench", "--hand", "{deep_toml}"], "nested too deeply"),
    ("teleop.retarget", ["bench", "--frames", "5"], "at least 30 frames"),
    ("teleop.envs", ["bench", "--hand", "{escaping_toml}"], "leaves"),
    ("teleop.grasp_eval", ["--grasps", "{grasps}"], "is not a shipped hand"),
    ("teleop.grasp_eval", ["--grasps", "{junk_pt}"], "not a readable .npz archive"),
    (
        "teleop.imitation.collect",
        ["--recordings", "{missing}", "--out", "teleop/x-v0"],
        "no such folder",
    ),
    (
        "teleop.imitation.bc",
        ["--dataset", "teleop/none-v0", "--root", "{empty}"],
        "no Minari dataset",
    ),
    ("teleop.imitation.bc", ["eval", "--policy", "{junk_pt}"], "not a loadable policy file"),
    ("teleop.imitation.bc", ["eval", "--policy", "{evil_pt}"], "policy file (UnpicklingError"),
]


@pytest.mark.filterwarnings("ignore:.*found in sys.modules:RuntimeWarning")
@pytest.mark.parametrize(("module", "args", "words"), CASES, ids=[f"{m} {w}" for m, _, w in CASES])
def test_a_bad_file_is_one_line_on_stderr_and_exit_1(
    files, module, args, words, capsys, monkeypatch
):
    argv = [a.format(**files) for a in args]
    monkeypatch.setattr(sys, "argv", [module, *argv])
    with pytest.raises(SystemExit) as e:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert e.value.code == 1, err
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], err
    assert "unpickled code ran" not in out


def test_read_npz_says_what_a_file_is_instead(tmp_path):
    np.save(tmp_path / "a.npy", np.zeros(2))
    (tmp_path / "b.npz").write_text("hello")
    (tmp_path / "c.npz").write_bytes(pickle.dumps({"a": 1}))
    for name, expected in (
        ("a.npy", "a .npy array"),
        ("b.npz", "no zip file"),
        ("c.npz", "no zip file"),
        ("d.npz", "no such file"),
    ):
        with pytest.raises(EstimatorError) as e:
            read_npz(tmp_path / name)
        text = str(e.value)
        assert text.startswith(f"{tmp_path / name}: ") and expected in text
        assert "pickle" not in text
