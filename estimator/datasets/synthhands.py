"""SynthHands (Mueller et al., ICCV 2017): the paper's real-rendered clean and interacting sets.

Layout: ``ROOT/{male,female}_{noobject,object}/seqNN/camNN/PP/`` holding, per frame index
(0-499, some missing: skipped), ``{idx:08d}_depth.png`` and ``{idx:08d}_joint_pos.txt``
(also ``_color.png`` and ``_color_on_depth.png``, not read).

- ``_noobject`` subsets are clean hands (kind "clean"), ``_object`` ones a hand with an object
  (kind "interacting").
- Joint file: one line of 63 comma-separated numbers (whitespace around them allowed): 21
  joints x, y, z in millimetres, depth-camera frame without axis flip (u = fx x / z + cx),
  order W, T0-T3, I0-I3, M0-M3, R0-R3, L0-L3, which is the project's order: read as is.
- Depth: 640 x 480 single channel, millimetres; a 16-bit PNG (unconfirmed: ``depth_scale``
  sets metres per stored unit). Intrinsics fx = fy = 475.62, cx = 311.125, cy = 245.965
  (``estimator.camera.SYNTHHANDS``).

Frames come in the order subset (as given), seq, cam, partition, index. A depth image without
its joint file, or the reverse, leaves its frame out: counted in ``unpaired`` and said in
``notes`` (by reason, with the first such file), which ``convert`` prints and keeps in the
manifest.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Final

import numpy as np

from estimator.camera import SYNTHHANDS, Intrinsics
from estimator.datasets.frames import (
    MM,
    Frame,
    Reader,
    left_out,
    parse_numbers,
    read_depth_png,
    read_text,
)
from estimator.errors import EstimatorError

SYNTHHANDS_SUBSETS: Final = ("male_noobject", "male_object", "female_noobject", "female_object")
_DEPTH_RE: Final = re.compile(r"^(\d{8})_depth\.png$")
_JOINTS_RE: Final = re.compile(r"^(\d{8})_joint_pos\.txt$")
_JOINTS_SUFFIX: Final = "_joint_pos.txt"


def read_joint_pos(path: str | os.PathLike) -> np.ndarray:
    """A ``*_joint_pos.txt`` file -> (21, 3) float32 metres, project order."""
    path = Path(path)
    lines = [
        (n, line)
        for n, line in enumerate(read_text(path, "joint file").splitlines(), 1)
        if line.strip()
    ]
    if not lines:
        raise EstimatorError(f"{path}:1: empty joint file, expected 63 comma-separated numbers")
    if len(lines) > 1:
        raise EstimatorError(
            f"{path}:{lines[1][0]}: expected one line of 63 numbers, found {len(lines)} lines"
        )
    n, line = lines[0]
    tokens = [t for t in re.split(r"[,\s]+", line) if t]
    values = parse_numbers(tokens, f"{path}:{n}")
    if values.size != 63:
        raise EstimatorError(
            f"{path}:{n}: expected 63 numbers (21 joints x, y, z in mm), found {values.size}"
        )
    return (values.reshape(21, 3) * MM).astype(np.float32)


class SynthHands(Reader):
    """SynthHands frames (module docstring).

    Parameters
    ----------
    root : folder holding the subset folders (``male_noobject``, ...).
    subsets : which subsets, in this order; by default all four that exist. A subset named
        here must exist.
    intrinsics : the depth camera (default ``SYNTHHANDS``).
    depth_scale : metres per stored depth unit (0.001: millimetres).
    """

    dataset = "synthhands"

    def __init__(
        self,
        root: str | os.PathLike,
        subsets: tuple[str, ...] | None = None,
        intrinsics: Intrinsics = SYNTHHANDS,
        depth_scale: float = MM,
    ):
        self.root = Path(root)
        self.intrinsics = intrinsics
        self.depth_scale = float(depth_scale)
        if not self.root.is_dir():
            raise EstimatorError(f"{self.root}: no such SynthHands folder")
        if isinstance(subsets, str):
            subsets = (subsets,)
        explicit = subsets is not None
        subsets = tuple(SYNTHHANDS_SUBSETS if subsets is None else subsets)
        for s in subsets:
            if s not in SYNTHHANDS_SUBSETS:
                raise EstimatorError(
                    f"unknown SynthHands subset {s!r}; known: {', '.join(SYNTHHANDS_SUBSETS)}"
                )
        present = []
        for s in subsets:
            if (self.root / s).is_dir():
                present.append(s)
            elif explicit:
                raise EstimatorError(f"{self.root / s}: no such SynthHands subset folder")
        if not present:
            raise EstimatorError(
                f"{self.root}: holds none of the SynthHands subsets {', '.join(SYNTHHANDS_SUBSETS)}"
            )
        self.subsets = tuple(present)
        self._items: list[tuple[Path, Path, str]] = []  # depth, joints, kind
        depth_only: list[Path] = []
        joints_only: list[Path] = []
        for s in self.subsets:
            kind = "interacting" if s.endswith("_object") else "clean"
            for part in sorted(p for p in (self.root / s).glob("seq*/cam*/*") if p.is_dir()):
                names = {p.name for p in part.iterdir()}
                indices = {m.group(1) for n in names if (m := _DEPTH_RE.match(n))}
                joints = {m.group(1) for n in names if (m := _JOINTS_RE.match(n))}
                depth_only += [part / f"{i}_depth.png" for i in sorted(indices - joints)]
                joints_only += [part / f"{i}{_JOINTS_SUFFIX}" for i in sorted(joints - indices)]
                for idx in sorted(indices & joints, key=int):
                    self._items.append(
                        (part / f"{idx}_depth.png", part / f"{idx}{_JOINTS_SUFFIX}", kind)
                    )
        self.unpaired = len(depth_only) + len(joints_only)
        self.notes = tuple(
            left_out(paths, self.root, what)
            for paths, what in (
                (depth_only, "a depth image without its joint file"),
                (joints_only, "a joint file without its depth image"),
            )
            if paths
        )

    def __len__(self) -> int:
        return len(self._items)

    def options(self) -> dict:
        return {"subsets": list(self.subsets), "depth_scale": self.depth_scale}

    def frames(self) -> Iterator[Frame]:
        shape = (self.intrinsics.height, self.intrinsics.width)
        for depth_path, joint_path, kind in self._items:
            yield Frame(
                read_depth_png(depth_path, self.depth_scale, shape),
                self.intrinsics,
                read_joint_pos(joint_path),
                depth_path.relative_to(self.root).as_posix()[: -len("_depth.png")],
                kind,
            )


__all__ = ["SYNTHHANDS_SUBSETS", "SynthHands", "read_joint_pos"]
