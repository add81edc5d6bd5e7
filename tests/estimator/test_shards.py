"""The shard format: names and listing, and one-line errors for shards training cannot use."""

import numpy as np
import pytest

from estimator.camera import SYNTHHANDS
from estimator.errors import EstimatorError
from estimator.io import write_npz
from estimator.pools import load_pools
from estimator.shards import list_shards, shard_name


def test_list_shards_lists_shard_files_in_order_and_nothing_else(tmp_path):
    for name in (
        shard_name("interacting", 0),
        shard_name("clean", 12),
        shard_name("clean", 3),
        "manifest.json",
        "clean-3.npz",
        ".clean-00004.npz.x.tmp",
        "notes.npz",
    ):
        (tmp_path / name).write_bytes(b"")
    assert [p.name for p in list_shards(tmp_path)] == [
        "clean-00003.npz",
        "clean-00012.npz",
        "interacting-00000.npz",
    ]
    with pytest.raises(EstimatorError, match="not a dataset folder"):
        list_shards(tmp_path / "missing")


def _shard(**changes) -> dict:
    rng = np.random.default_rng(0)
    arrays = {
        "points": (rng.normal(size=(4, 32, 3)) * 0.03 + [0, 0, 0.5]).astype(np.float32),
        "joints": (rng.normal(size=(4, 21, 3)) * 0.03 + [0, 0, 0.5]).astype(np.float32),
        "kind": np.array("clean"),
        "intrinsics": SYNTHHANDS.as_array(),
    }
    arrays.update(changes)
    return arrays


BAD_SHARDS = {
    "no points": ({"points": None}, "missing key 'points'"),
    "float64 points": ({"points": _shard()["points"].astype(np.float64)}, "points: expected"),
    "flat points": ({"points": _shard()["points"][..., 0]}, "points: expected float32 (M, P, 3)"),
    "NaN points": ({"points": np.full((4, 32, 3), np.nan, np.float32)}, "non-finite"),
    "joints of other frames": (
        {"joints": _shard()["joints"][:2]},
        "joints: expected float32 (4, 21, 3)",
    ),
    "unknown kind": ({"kind": np.array("bogus")}, "kind: expected one of clean, interacting"),
    "text intrinsics": ({"intrinsics": np.array(["a", "b"])}, "intrinsics: expected"),
    "other focal length": ({"intrinsics": SYNTHHANDS.as_array() * 2}, "focal lengths"),
    "interacting without clean cloud": ({"kind": np.array("interacting")}, "lacks 'clean_points'"),
}


@pytest.mark.parametrize("case", BAD_SHARDS)
def test_a_malformed_shard_is_one_line_naming_the_file(tmp_path, case):
    changes, expected = BAD_SHARDS[case]
    write_npz(tmp_path / "clean-00000.npz", _shard())
    bad = tmp_path / "clean-00001.npz"  # the name does not decide the kind; the key does
    write_npz(bad, {k: v for k, v in _shard(**changes).items() if v is not None})
    with pytest.raises(EstimatorError) as e:
        load_pools([str(tmp_path)])
    text = str(e.value)
    assert text.startswith(f"{bad}: ") and expected in text and "\n" not in text, text
