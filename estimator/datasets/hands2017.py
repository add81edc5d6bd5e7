"""Hands2017Challenge / BigHand2.2M: the paper's large clean set.

Layout: ``ROOT/training/Training_Annotation.txt`` and ``ROOT/training/images/image_D{idx:08d}.png``
(numbered from 1; 957,032 frames). The test split (``frame/images``, ``frame/BoundingBox.txt``)
has no joints and is not read.

- Annotation line: the image name, then 63 numbers, separated by whitespace or tabs: 21 joints
  x, y, z in millimetres, camera frame with u = x fx / z + cx, v = y fy / z + cy (v down),
  i.e. OpenCV's. Empty lines are ignored.
- BigHand's order: Wrist, TMCP, IMCP, MMCP, RMCP, PMCP, TPIP, TDIP, TTIP, IPIP, IDIP, ITIP,
  MPIP, MDIP, MTIP, RPIP, RDIP, RTIP, PPIP, PDIP, PTIP. The project's joint j is BigHand's
  ``HANDS2017_TO_PROJECT[j]``; BigHand's thumb MCP, PIP, DIP, TIP are the project's thumb
  CMC, MCP, IP, tip (one to one).
- Depth: 640 x 480 single-channel 16-bit PNG, millimetres. Intrinsics fx = 475.065948,
  fy = 475.065857, cx = 315.944855, cy = 245.287079 (``HANDS2017``).

The annotation is streamed line by line (it is large): a malformed line is an error when it
is reached, naming the file and line. An image annotated on two lines is refused (naming both
lines) before any frame is read, rather than deduplicated: the two labels need not agree, and
a frame read twice would be scored twice. All frames are kind "clean".
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Final

import numpy as np

from estimator.camera import Intrinsics
from estimator.datasets.frames import MM, Frame, Reader, parse_numbers, read_depth_png
from estimator.errors import EstimatorError

HANDS2017: Final = Intrinsics(
    fx=475.065948, fy=475.065857, cx=315.944855, cy=245.287079, width=640, height=480
)
HANDS2017_TO_PROJECT: Final = (
    0,
    1,
    6,
    7,
    8,
    2,
    9,
    10,
    11,
    3,
    12,
    13,
    14,
    4,
    15,
    16,
    17,
    5,
    18,
    19,
    20,
)
SPLITS: Final = ("training",)
ANNOTATION: Final = {"training": "Training_Annotation.txt"}


def parse_annotation_line(line: str, where: str) -> tuple[str, np.ndarray]:
    """One annotation line -> (image name, (21, 3) float32 metres in the project's order)."""
    tokens = line.split()
    if (
        not tokens
        or not tokens[0].lower().endswith(".png")
        or "/" in tokens[0]
        or "\\" in tokens[0]
    ):
        raise EstimatorError(f"{where}: expected an image file name (*.png) then 63 numbers")
    values = parse_numbers(tokens[1:], where)
    if values.size != 63:
        raise EstimatorError(
            f"{where}: expected 63 numbers (21 joints x, y, z in mm) after "
            f"the image name, found {values.size}"
        )
    joints = values.reshape(21, 3)[list(HANDS2017_TO_PROJECT)] * MM
    return tokens[0], joints.astype(np.float32)


class Hands2017(Reader):
    """Hands2017Challenge frames (module docstring).

    Parameters
    ----------
    root : the folder holding ``training/``.
    split : "training" (the one split with joints).
    intrinsics : the depth camera (default ``HANDS2017``).
    depth_scale : metres per stored depth unit (0.001: millimetres).
    """

    dataset = "hands2017"

    def __init__(
        self,
        root: str | os.PathLike,
        split: str = "training",
        intrinsics: Intrinsics = HANDS2017,
        depth_scale: float = MM,
    ):
        if split not in SPLITS:
            raise EstimatorError(
                f"unknown Hands2017 split {split!r}; only {', '.join(SPLITS)} has joint annotations"
            )
        self.root = Path(root)
        self.split = split
        self.intrinsics = intrinsics
        self.depth_scale = float(depth_scale)
        self.annotation = self.root / split / ANNOTATION[split]
        self.images = self.root / split / "images"
        if not self.root.is_dir():
            raise EstimatorError(f"{self.root}: no such Hands2017 folder")
        if not self.annotation.is_file():
            raise EstimatorError(f"{self.annotation}: no such annotation file")
        if not self.images.is_dir():
            raise EstimatorError(f"{self.images}: no such image folder")
        self._len: int | None = None

    def _lines(self) -> Iterator[tuple[int, str]]:
        try:
            with open(self.annotation, encoding="utf-8", errors="replace") as f:
                for n, line in enumerate(f, 1):
                    if line.strip():
                        yield n, line
        except OSError as e:
            raise EstimatorError(f"{self.annotation}: cannot read ({e.strerror or e})") from None

    def __len__(self) -> int:
        if self._len is None:
            self._len = self._scan()
        return self._len

    def _scan(self) -> int:
        """The annotated frames, counted in one pass over the file; an image named on two
        lines is an ``EstimatorError`` naming both."""
        seen: set[str] = set()
        count = 0
        for n, line in self._lines():
            name = line.split(None, 1)[0]
            if name in seen:
                first = next(m for m, other in self._lines() if other.split(None, 1)[0] == name)
                raise EstimatorError(
                    f"{self.annotation}:{n}: {name} is annotated again (first "
                    f"on line {first}); keep one of the two lines"
                )
            seen.add(name)
            count += 1
        return count

    def options(self) -> dict:
        return {"split": self.split, "depth_scale": self.depth_scale}

    def frames(self) -> Iterator[Frame]:
        shape = (self.intrinsics.height, self.intrinsics.width)
        len(self)  # refuses an image annotated twice before the first frame
        for n, line in self._lines():
            name, joints = parse_annotation_line(line, f"{self.annotation}:{n}")
            path = self.images / name
            yield Frame(
                read_depth_png(path, self.depth_scale, shape),
                self.intrinsics,
                joints,
                path.relative_to(self.root).as_posix(),
                "clean",
            )


__all__ = ["HANDS2017", "HANDS2017_TO_PROJECT", "Hands2017", "parse_annotation_line"]
