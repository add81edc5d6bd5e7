"""Tiny synthetic shard folders for the estimator's tests."""

from pathlib import Path

from estimator.synth.generate import generate
from estimator.synth.sampler import GenerateConfig


def tiny_shards(root: Path, clean: int, interacting: int) -> Path:
    """``root/clean`` (shards of 12) and ``root/inter`` (one shard) of that many samples."""
    generate(GenerateConfig(count=clean, shard_size=12, seed=5), root / "clean", progress=False)
    generate(
        GenerateConfig(kind="interacting", count=interacting, shard_size=interacting, seed=6),
        root / "inter",
        progress=False,
    )
    return root
