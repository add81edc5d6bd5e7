"""The checkpoint format: loading checks, one-line errors, no code run on load, and an
inference load that leaves the trainer unimported."""

import os
import pickle
import subprocess
import sys
import zipfile

import pytest
import torch

from estimator.checkpoint import load_checkpoint
from estimator.errors import EstimatorError
from estimator.infer import SHIPPED_CHECKPOINT, HandPoseEstimator
from estimator.resources import asset_path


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
    "model_state a list": (
        _edit("model_state", lambda v: list(v.values())),
        "model_state must be a dict of tensors",
    ),
    "a weight that is no tensor": (_first_weight(lambda v: 3.0), "dict of tensors"),
    "a missing weight": (
        _edit("model_state", lambda v: dict(list(v.items())[1:])),
        "model_state lacks 1 of the tensors",
    ),
    "an extra weight": (
        _edit("model_state", lambda v: {**v, "extra": torch.zeros(2)}),
        "1 tensors model_config does not make ('extra'",
    ),
    "a weight of the wrong shape": (
        _first_weight(lambda v: torch.zeros(7, 7)),
        "has shape (7, 7), model_config needs",
    ),
    "a NaN weight": (_first_weight(lambda v: torch.full_like(v, float("nan"))), "non-finite"),
    "a sparse weight": (_first_weight(lambda v: v.to_sparse()), "sparse"),
    "model_config a string": (
        _edit("model_config", lambda v: "cpu"),
        "model_config must be a dict",
    ),
    "a negative width": (
        _edit("model_config", lambda v: {**v, "latent": -1}),
        "malformed model config",
    ),
    "absurd widths": (
        _edit("model_config", lambda v: {**v, "fold": [10**9] * 3}),
        "model_config needs (1000000000,",
    ),
    "train_config without reconstruct": (
        _edit("train_config", lambda v: {}),
        "'reconstruct' must be true or false",
    ),
    "test_points text": (
        _edit("train_config", lambda v: {**v, "test_points": "many"}),
        "'test_points' must be a positive integer",
    ),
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
    (tmp_path / "truncated.pt").write_bytes(shipped[: len(shipped) // 2])
    with zipfile.ZipFile(tmp_path / "other.pt", "w") as z:  # a zip, but not torch's layout
        z.writestr("notes.txt", "hello")
    (tmp_path / "folder.pt").mkdir()
    for name, expected in (
        ("truncated.pt", "not a loadable checkpoint"),
        ("other.pt", "not a loadable checkpoint"),
        ("folder.pt", "no such checkpoint"),
    ):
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
    torch.save({"format_version": 1, "model_state": {"x": _Exploit(marker)}}, tmp_path / "evil2.pt")
    for p in (path, tmp_path / "evil2.pt"):
        with pytest.raises(EstimatorError, match="not a loadable checkpoint"):
            load_checkpoint(p)
        with pytest.raises(EstimatorError, match="not a loadable checkpoint"):
            HandPoseEstimator.from_checkpoint(p)
    assert not marker.exists()


def test_loading_the_shipped_checkpoint_imports_no_training_code():
    code = (
        "import sys\n"
        "from estimator.infer import HandPoseEstimator\n"
        "HandPoseEstimator.from_checkpoint()\n"
        "loaded = [m for m in ('estimator.train', 'estimator.augment', 'estimator.losses')\n"
        "          if m in sys.modules]\n"
        "print(loaded)\n"
        "sys.exit(1 if loaded else 0)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-2000:]


def test_export_command_keeps_the_weights_and_stores_the_training_data(tmp_path, capsys):
    from estimator.checkpoint import main
    from estimator.cli import run

    src = asset_path(SHIPPED_CHECKPOINT)
    info = tmp_path / "data.json"
    info.write_text('{"clean": "20000 samples, seed 0"}')
    dst = tmp_path / "out.pt"
    assert run(main, ["export", str(src), str(dst), "--training-data", str(info)]) == 0
    exported, shipped = load_checkpoint(dst), load_checkpoint(src)
    assert exported["training_data"] == {"clean": "20000 samples, seed 0"}
    assert exported["model_state"].keys() == shipped["model_state"].keys()
    assert all(
        torch.equal(exported["model_state"][k], v) for k, v in shipped["model_state"].items()
    )
    info.write_text("[1, 2]")
    assert (
        run(main, ["export", str(src), str(tmp_path / "bad.pt"), "--training-data", str(info)]) == 1
    )
    assert "not a JSON object" in capsys.readouterr().err
    assert not (tmp_path / "bad.pt").exists()
