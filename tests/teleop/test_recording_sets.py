"""The seeded recording set: made once, resumed, a smaller set a prefix of a larger one."""

from __future__ import annotations

import json

from teleop import TeleopError
from teleop.record_synthetic import SET_ROUNDS
from teleop.recording_sets import seeded_set, set_name


def test_the_set_is_made_once_resumes_and_notes_what_failed(tmp_path, monkeypatch, tiny):
    import teleop.record_synthetic

    monkeypatch.setenv("HOME", str(tmp_path))
    counts = {"train": 2, "test": 1}
    made = []

    def record(obj, seed, *args, **kwargs):
        made.append(seed)
        # the search the set was made with: a third round would change which attempts succeed
        assert kwargs["rounds"] == SET_ROUNDS == 2
        if seed % 3 == 1:
            raise TeleopError(f"no grasp of {obj.name}")
        return tiny()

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


def test_the_no_grasp_kind_is_recorded_open_from_both_splits(tmp_path, monkeypatch, tiny):
    import teleop.record_synthetic
    from estimator.objects import ObjectLibrary
    from teleop.recording_sets import REACH

    monkeypatch.setenv("HOME", str(tmp_path))
    asked = []

    def record(obj, seed, *args, grasp=True, **kwargs):
        asked.append((obj.name, grasp))
        return tiny()

    monkeypatch.setattr(teleop.record_synthetic, "record", record)
    files = seeded_set({REACH: 6}, progress=False)
    assert [f.parent.name for f in files] == [REACH] * 6
    assert all(grasp is False for _, grasp in asked)
    test = set(ObjectLibrary.procedural().names("test"))
    splits = {name in test for name, _ in asked}
    assert splits == {True, False}  # objects of both splits


def test_the_end_kind_grasps_one_end_of_long_objects_only(tmp_path, monkeypatch, tiny):
    import teleop.record_synthetic
    from estimator.objects import ObjectLibrary
    from teleop.record_synthetic import long_axis
    from teleop.recording_sets import END

    monkeypatch.setenv("HOME", str(tmp_path))
    asked = []

    def record(obj, seed, *args, at="middle", **kwargs):
        asked.append((obj.name, at))
        return tiny()

    monkeypatch.setattr(teleop.record_synthetic, "record", record)
    files = seeded_set({END: 4}, progress=False)
    assert [f.parent.name for f in files] == [END] * 4
    assert all(at == "end" for _, at in asked)
    library = ObjectLibrary.procedural()
    for name, _ in asked:
        long_axis(library.get(name))  # each has ends: no error
