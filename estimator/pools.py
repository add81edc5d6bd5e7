"""The samples that ``--data`` names, held in memory by kind, for training and evaluation.

    pools = load_pools(["data/clean-train", "synthhands:/data/SynthHands_Release"])
    pools["clean"].points  # (n, P, 3) camera frame, metres

A folder is a dataset of shards (``estimator.shards``); ``NAME:ROOT`` is a real dataset,
converted into shards once and then cached (``estimator.datasets.resolve``). Every shard is
checked (``estimator.shards.check_shard``) and the shards of one kind are concatenated, so they
must share the camera's focal lengths and the number of points per sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from estimator.datasets import resolve
from estimator.errors import EstimatorError
from estimator.io import read_npz
from estimator.shards import check_shard, list_shards


@dataclass
class Pool:
    """Samples of one kind held in memory."""

    points: torch.Tensor  # (n, P, 3) camera frame metres
    joints: torch.Tensor  # (n, 21, 3)
    clean: torch.Tensor | None  # (n, P, 3) for interacting samples
    fx: float
    fy: float
    # (n,) 1 where ``clean`` is a real reconstruction target, 0 where it is a converted real
    # dataset's placeholder (``estimator.datasets``: ``clean_points_placeholder``)
    clean_weight: torch.Tensor | None = None
    # (n, P) bool, which input points are the object's, where every shard of the kind has
    # ``is_object`` (the synthetic interacting ones do; ``estimator.handmask`` learns it)
    is_object: torch.Tensor | None = None

    def __len__(self) -> int:
        return len(self.points)


def load_pools(folders: list[str] | tuple[str, ...], progress: bool = True) -> dict[str, Pool]:
    """Shards of the given folders, by kind ("clean", "interacting"). A folder may also be a
    real dataset as ``synthhands:ROOT``, ``hands2017:ROOT`` or ``egodexter:ROOT``
    (``estimator.datasets.resolve``: converted once, then cached; ``progress``: the
    conversion's progress bar)."""
    parts: dict[str, list[tuple[Path, dict]]] = {}
    for folder in folders:
        shards = list_shards(resolve(folder, progress=progress))
        if not shards:
            raise EstimatorError(f"--data {folder}: no shards in it")
        for path in shards:
            z = read_npz(path)
            check_shard(path, z)
            parts.setdefault(str(z["kind"]), []).append((path, z))
    pools = {}
    for kind, shards in parts.items():
        first_path, first = shards[0]
        fx, fy = float(first["intrinsics"][0]), float(first["intrinsics"][1])
        for path, z in shards:
            if not np.allclose(z["intrinsics"][:2], (fx, fy)):
                raise EstimatorError(
                    f"{path}: focal lengths {z['intrinsics'][:2]}, those of "
                    f"{first_path.name} {(fx, fy)}: train on one camera at a "
                    "time"
                )
            if z["points"].shape[1] != first["points"].shape[1]:
                raise EstimatorError(
                    f"{path}: {z['points'].shape[1]} points per sample, "
                    f"{first_path.name} {first['points'].shape[1]}: remake one"
                )
            if kind == "interacting" and "clean_points" not in z:
                raise EstimatorError(f"{path}: an interacting shard lacks 'clean_points'")
        zs = [z for _, z in shards]
        pools[kind] = Pool(
            torch.from_numpy(np.concatenate([z["points"] for z in zs])),
            torch.from_numpy(np.concatenate([z["joints"] for z in zs])),
            torch.from_numpy(np.concatenate([z["clean_points"] for z in zs]))
            if kind == "interacting"
            else None,
            fx,
            fy,
            torch.cat(
                [
                    torch.full(
                        (len(z["points"]),),
                        0.0 if bool(z.get("clean_points_placeholder", False)) else 1.0,
                    )
                    for z in zs
                ]
            )
            if kind == "interacting"
            else None,
            torch.from_numpy(np.concatenate([z["is_object"] for z in zs]))
            if all("is_object" in z for z in zs)
            else None,
        )
    return pools


__all__ = ["Pool", "load_pools"]
