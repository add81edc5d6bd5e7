"""The checkpoint format: one ``torch.save`` file per trained network.

    payload = load_checkpoint("runs/aae-cpu/checkpoint.pt")   # a dict, checked
    model = build_model(payload, "runs/aae-cpu/checkpoint.pt")
    export_checkpoint("runs/aae-cpu/checkpoint.pt", "aae-cpu.pt", {"clean": "..."})

A checkpoint is a dict (``format_version`` 1, ``CHECKPOINT_FORMAT``):

======================  ========================================================================
key                     value
======================  ========================================================================
format_version          int, 1; any other value is refused
model_state             dict of name -> dense tensor: the network's weights (CPU)
model_config            dict: ``estimator.model.ModelConfig.to_dict()``
preset                  str: the ``estimator.model`` preset it was trained with
train_config            dict: ``estimator.train.TrainConfig.to_dict()``; inference reads
                        ``reconstruct`` (the network has a FoldingNet) and ``test_points``
step                    int: optimiser steps taken
train_seconds           float: training time so far
history                 str: JSON list of {step, seconds, lr, total, pose, chamfer, emd, kl}
metrics                 dict: by kind, the held-out scores (``estimator.train.evaluate_pool``)
                        at the run's last step; empty before it or without ``--val``
optimizer_state         training only: Adam's state dict
generator_states        training only: list, per process, of the batch generator's state
model_generator_states  training only: list, per process, of the latent noise generator's state
training_data           exported only: dict describing the data it was trained on
======================  ========================================================================

``train`` writes ``CHECKPOINT_NAME`` in its run folder with every key but ``training_data``;
``export_checkpoint`` writes the shippable copy: the weights, configs and metrics, without the
optimiser and random state (``--resume`` needs those, inference does not).

Writing is atomic (``estimator.io.atomic_write``): a process killed while saving leaves the
previous checkpoint whole. Reading uses ``torch.load(weights_only=True)``, which rebuilds only
tensors and plain values (dicts, lists, strings, numbers, booleans, None) and refuses a pickle
that would run code: a checkpoint from elsewhere cannot execute anything on load, and a file
holding any other object is "not a loadable checkpoint". ``build_model`` checks the weights
against the network ``model_config`` makes before loading them (``check_weights``), so a
damaged or hand-edited file is one ``EstimatorError`` naming the file and key.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import torch

from estimator.errors import EstimatorError
from estimator.io import atomic_write, load_weights_only
from estimator.model import AugmentedAutoencoder, ModelConfig

CHECKPOINT_FORMAT = 1
CHECKPOINT_NAME = "checkpoint.pt"
# What ``export_checkpoint`` keeps of a training checkpoint (it adds ``training_data``).
EXPORTED_KEYS = (
    "format_version",
    "model_state",
    "model_config",
    "preset",
    "train_config",
    "step",
    "train_seconds",
    "metrics",
)


def save_checkpoint(path: Path, payload: dict) -> None:
    """Atomically write a checkpoint (tensors and plain values only)."""
    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write(path, lambda f: f.write(buf.getvalue()))


def load_checkpoint(path: str | os.PathLike) -> dict:
    """Load a checkpoint without unpickling code (``weights_only=True``); errors name the file."""
    path = Path(path)
    payload = load_weights_only(path, "checkpoint")
    if not isinstance(payload, dict) or payload.get("format_version") != CHECKPOINT_FORMAT:
        version = payload.get("format_version") if isinstance(payload, dict) else None
        raise EstimatorError(
            f"{path}: checkpoint format {version!r}, this code reads {CHECKPOINT_FORMAT}"
        )
    for key in ("model_state", "model_config", "train_config"):
        if key not in payload:
            raise EstimatorError(f"{path}: checkpoint lacks {key!r}")
    state = payload["model_state"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise EstimatorError(f"{path}: model_state must be a dict of tensors")
    for key in ("model_config", "train_config"):
        if not isinstance(payload[key], dict):
            raise EstimatorError(f"{path}: {key} must be a dict, got {type(payload[key]).__name__}")
    return payload


def check_weights(
    source: str | os.PathLike, cfg: ModelConfig, reconstruct: bool, state: dict
) -> None:
    """Raise ``EstimatorError`` (naming ``source``) unless ``state`` holds exactly the tensors
    of the network ``cfg`` makes, of their shapes and finite. The network is made on PyTorch's
    meta device, so a config of absurd widths costs no memory."""
    with torch.device("meta"):
        expected = AugmentedAutoencoder(cfg, reconstruct=reconstruct).state_dict()
    missing, extra = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    if missing:
        raise EstimatorError(
            f"{source}: model_state lacks {len(missing)} of the tensors "
            f"model_config makes ({missing[0]!r}, ...)"
        )
    if extra:
        raise EstimatorError(
            f"{source}: model_state holds {len(extra)} tensors model_config "
            f"does not make ({extra[0]!r}, ...)"
        )
    for key, ref in expected.items():
        value = state[key]
        if value.shape != ref.shape:
            raise EstimatorError(
                f"{source}: model_state: {key!r} has shape "
                f"{tuple(value.shape)}, model_config needs {tuple(ref.shape)}"
            )
        if value.layout != torch.strided:
            raise EstimatorError(
                f"{source}: model_state: {key!r} is a {value.layout} tensor, expected a dense one"
            )
        if value.is_floating_point() != ref.is_floating_point() or value.is_complex():
            raise EstimatorError(
                f"{source}: model_state: {key!r} has dtype {value.dtype}, expected {ref.dtype}"
            )
        if value.is_floating_point() and not torch.isfinite(value).all():
            raise EstimatorError(f"{source}: model_state: {key!r} holds non-finite values")


def build_model(payload: dict, source: str | os.PathLike = "checkpoint") -> AugmentedAutoencoder:
    """The network of a checkpoint ``load_checkpoint`` returned, weights loaded; errors name
    ``source``."""
    try:
        cfg = ModelConfig.from_dict(payload["model_config"])
    except EstimatorError as e:
        raise EstimatorError(f"{source}: {e}") from None
    reconstruct = payload["train_config"].get("reconstruct")
    if not isinstance(reconstruct, bool):
        raise EstimatorError(
            f"{source}: train_config: 'reconstruct' must be true or false, got {reconstruct!r}"
        )
    check_weights(source, cfg, reconstruct, payload["model_state"])
    model = AugmentedAutoencoder(cfg, reconstruct=reconstruct)
    model.load_state_dict(payload["model_state"])
    return model


def export_checkpoint(
    src: str | os.PathLike, dst: str | os.PathLike, training_data: dict | None = None
) -> None:
    """A shippable copy: weights, configs and metrics, without optimiser or random state."""
    payload = load_checkpoint(src)
    keep = {k: payload[k] for k in EXPORTED_KEYS}
    keep["model_state"] = {k: v.clone() for k, v in keep["model_state"].items()}
    keep["training_data"] = training_data or {}
    keep["history"] = payload.get("history", "[]")
    save_checkpoint(Path(dst), keep)


def main(argv: list[str] | None = None) -> int:
    """``python -m estimator.checkpoint export SRC DST [--training-data FILE.json]``."""
    import json

    from estimator.cli import ArgumentParser

    p = ArgumentParser(
        prog="python -m estimator.checkpoint",
        description="Export a training checkpoint as a shippable one.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("export", help="weights, configs, metrics and history; no optimiser state")
    e.add_argument("src", help="a training run's checkpoint.pt")
    e.add_argument("dst", help="the exported file (e.g. assets/checkpoints/aae-cpu.pt)")
    e.add_argument(
        "--training-data",
        default=None,
        help="a JSON file: how the training data was made (stored as training_data)",
    )
    args = p.parse_args(argv)
    training_data = None
    if args.training_data is not None:
        try:
            training_data = json.loads(Path(args.training_data).read_text())
        except (OSError, ValueError) as err:
            raise EstimatorError(f"--training-data {args.training_data}: {err}") from None
        if not isinstance(training_data, dict):
            raise EstimatorError(f"--training-data {args.training_data}: not a JSON object")
    export_checkpoint(args.src, args.dst, training_data)
    print(args.dst)
    return 0


__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_NAME",
    "EXPORTED_KEYS",
    "build_model",
    "check_weights",
    "export_checkpoint",
    "load_checkpoint",
    "save_checkpoint",
]


if __name__ == "__main__":
    import sys

    from estimator.cli import run

    sys.exit(run(main))
