"""The seeded recording set: made once, resumed, a smaller set a prefix of a larger one."""

from __future__ import annotations

import json

import numpy as np

from teleop import TeleopError
from teleop.recording import Recording
from teleop.recording_sets import seeded_set, set_name


def _joints(frames: int) -> np.ndarray:
    return np.zeros((frames, 21, 3)) + [0.0, 0.0, 0.5]


def _tiny(joints: bool = True, pose: bool = True, phases: bool = True) -> Recording:
    frames = 3
    return Recording(
        depth=np.zeros((frames, 8, 8), np.uint16),
        intrinsics=np.array([10.0, 10.0, 3.5, 3.5]),
        timestamps=np.arange(frames) / 30.0,
        joints=_joints(frames).astype(np.float32) if joints else None,
        camera_to_world=np.eye(4) if pose else None,
        meta={
            "object": {"name": "x", "split": "train"},
            **({"phases": ["approach"] * frames} if phases else {}),
        },
    )


def test_the_set_is_made_once_resumes_and_notes_what_failed(tmp_path, monkeypatch):
    import teleop.record_synthetic

    monkeypatch.setenv("HOME", str(tmp_path))
    counts = {"train": 2, "test": 1}
    made = []

    def record(obj, seed, *args, **kwargs):
        made.append(seed)
        if seed % 3 == 1:
            raise TeleopError(f"no grasp of {obj.name}")
        return _tiny()

    monkeypatch.setattr(teleop.record_synthetic, "record", record)
    files = seeded_set(counts, progress=False)
    root = tmp_path / ".cache" / "aae-teleop" / "recordings" / set_name()
    assert [f.parent for f in files] == [root / "train"] * 2 + [root / "test"]
    assert [f.name[:8] for f in files] == ["rec_000_", "rec_001_", "rec_000_"]
    skipped = json.loads((root / "train" / "skipped.json").read_text())
    assert [s["seed"] for s in skipped] == [100]  # the first attempt (seed 100) failed
    tried = len(made)
    assert seeded_set(counts, progress=False) == files and len(made) == tried  # all reused
    files[1].unlink()
    assert seeded_set(counts, progress=False) == files and len(made) == tried + 1  # only it
    # a larger set starts with the same files
    more = seeded_set({"train": 3, "test": 1}, progress=False)
    assert more[:2] == files[:2] and more[3:] == files[2:]
