"""EgoDexter (Mueller et al., 2017): real egocentric hands interacting with objects, fingertips
only; 1,485 frames in all.

Layout: ``ROOT/data/{Desk,Fruits,Kitchen,Rotunda}/`` with ``depth/image_{idx:05d}_depth.png``,
``annotation.txt_3D.txt`` (and ``color/``, ``color_on_depth/``, ``annotation.txt``: not read).
``root`` may also be the ``data`` folder itself.

- ``annotation.txt_3D.txt``: line i (counting from 1) belongs to the depth image of index
  i - 1, whatever other images exist: frames are paired by index, not by position, so a
  missing image leaves its line unused (said in ``notes`` when the line is annotated) and
  shifts no label. A line is five ``x, y, z;`` triples (thumb, index, middle, ring, little
  tips), millimetres, depth-camera frame (OpenCV); separators may carry spaces. A tip of all
  zeros (also ``-0``) is missing (NaN). An empty line, a line of fewer than 15 numbers or of
  five missing tips, or no line at all for a frame means the frame has no annotation; more
  than 15 numbers, a token that is no finite number (``nan``, ``inf``), a non-empty line
  beyond the last depth image, or two depth images of one index, is an error naming the file
  (and line).
- Tips map to the project's joints 4, 8, 12, 16, 20 (``estimator.skeleton.TIPS``); the other
  16 are NaN. The metric is the mean fingertip error over annotated tips.
- Depth: single-channel 16-bit PNG, millimetres; SynthHands' intrinsics (``SYNTHHANDS``).
- All hands are left hands: ``mirror=True`` (the default) flips every frame into a right hand
  for the project's model (``estimator.datasets.mirror_frame``: columns u -> W - 1 - u, joints
  x -> (W - 1 - 2 cx) z / fx - x).
- Kitchen has many wrong labels and is excluded by default, as the paper does.
- Sequences: by default those of the paper's three that the folder holds (a partial copy is
  read, ``notes`` saying which were found and which not; none of them is an error); sequences
  named explicitly must all exist.

All frames are kind "interacting".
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
    mirror_frame,
    parse_numbers,
    read_depth_png,
    read_text,
)
from estimator.errors import EstimatorError
from estimator.skeleton import TIPS

EGODEXTER_SEQUENCES: Final = ("Desk", "Fruits", "Rotunda")  # the paper's; Kitchen optional
ALL_SEQUENCES: Final = ("Desk", "Fruits", "Kitchen", "Rotunda")
ANNOTATION_3D: Final = "annotation.txt_3D.txt"
_DEPTH_RE: Final = re.compile(r"^image_(\d+)_depth\.png$")
_SEPARATORS: Final = re.compile(r"[;,\s]+")


def parse_tips_line(line: str, where: str) -> np.ndarray | None:
    """One ``annotation.txt_3D.txt`` line -> (21, 3) float32 metres (tips only, the rest NaN),
    or None when the line carries no annotation (empty or short)."""
    tokens = [t for t in _SEPARATORS.split(line) if t]
    values = parse_numbers(tokens, where)
    if values.size < 15:
        return None
    if values.size > 15:
        raise EstimatorError(
            f"{where}: expected five 'x, y, z;' fingertips (15 numbers), "
            f"found {values.size} numbers"
        )
    tips = values.reshape(5, 3)
    joints = np.full((21, 3), np.nan, dtype=np.float32)
    present = ~np.all(tips == 0, axis=1)  # -0 == 0 too
    if not present.any():
        return None
    joints[np.array(TIPS)[present]] = tips[present] * MM
    return joints


class EgoDexter(Reader):
    """EgoDexter frames (module docstring).

    Parameters
    ----------
    root : the dataset folder holding ``data/`` (or ``data/`` itself).
    sequences : which sequences, in this order, each of which must exist; by default those of
        Desk, Fruits, Rotunda that exist (add "Kitchen" to a list to include it).
    mirror : flip every frame into a right hand (default True).
    unannotated : "skip" frames without any annotated tip (default, for evaluation) or yield
        them with all-NaN joints ("nan").
    intrinsics : the depth camera (default ``SYNTHHANDS``).
    depth_scale : metres per stored depth unit (0.001: millimetres).
    """

    dataset = "egodexter"

    def __init__(
        self,
        root: str | os.PathLike,
        sequences: tuple[str, ...] | None = None,
        mirror: bool = True,
        unannotated: str = "skip",
        intrinsics: Intrinsics = SYNTHHANDS,
        depth_scale: float = MM,
    ):
        if unannotated not in ("skip", "nan"):
            raise EstimatorError(f"unannotated must be 'skip' or 'nan', got {unannotated!r}")
        self.root = Path(root)
        data = self.root / "data" if (self.root / "data").is_dir() else self.root
        if not self.root.is_dir():
            raise EstimatorError(f"{self.root}: no such EgoDexter folder")
        if isinstance(sequences, str):
            sequences = (sequences,)
        self.sequences = self._present(data, sequences)
        self.mirror = bool(mirror)
        self.unannotated = unannotated
        self.intrinsics = intrinsics
        self.depth_scale = float(depth_scale)
        self._items: list[tuple[Path, np.ndarray | None]] = []
        for seq in self.sequences:
            depth = _depth_images(data / seq / "depth")
            labels, orphans = self._read_annotation(data / seq / ANNOTATION_3D, depth)
            for index, path in sorted(depth.items()):
                joints = labels[index] if index < len(labels) else None
                if joints is not None or unannotated == "nan":
                    self._items.append((path, joints))
            if orphans:
                missing = [data / seq / "depth" / f"image_{i:05d}_depth.png" for i in orphans]
                self.notes += (
                    left_out(missing, self.root, "an annotated frame without its depth image"),
                )

    def _present(self, data: Path, sequences: tuple[str, ...] | None) -> tuple[str, ...]:
        """The sequences to read: all of ``sequences`` (each must exist), or by default the
        paper's three that ``data`` holds (at least one), noting those not found."""
        wanted = EGODEXTER_SEQUENCES if sequences is None else tuple(sequences)
        if not wanted:
            raise EstimatorError("no EgoDexter sequences chosen")
        for seq in wanted if sequences is not None else ():
            if not (data / seq / "depth").is_dir():
                raise EstimatorError(
                    f"{data / seq / 'depth'}: no such EgoDexter depth folder "
                    f"(sequences: {', '.join(ALL_SEQUENCES)})"
                )
        found = tuple(s for s in wanted if (data / s / "depth").is_dir())
        if not found:
            raise EstimatorError(
                f"{data}: holds none of the EgoDexter sequences "
                f"{', '.join(wanted)} (folders with a depth/ folder)"
            )
        if len(found) < len(wanted):
            lost = [s for s in wanted if s not in found]
            self.notes = (
                f"a partial copy: sequences {', '.join(found)} found, {', '.join(lost)} not found",
            )
        return found

    @staticmethod
    def _read_annotation(
        path: Path, depth: dict[int, Path]
    ) -> tuple[list[np.ndarray | None], list[int]]:
        """The labels of the annotation file's lines (line i + 1 for the frame of index i), and
        the indices of annotated lines that have no depth image."""
        lines = read_text(path, "annotation file").splitlines()
        last = max(depth, default=-1)
        for n in range(last + 1, len(lines)):
            if lines[n].strip():
                after = (
                    f"the last depth image ({depth[last].name})"
                    if depth
                    else "the depth images (there are none)"
                )
                raise EstimatorError(
                    f"{path}:{n + 1}: an annotation line for frame {n}, beyond {after}"
                )
        labels = [parse_tips_line(line, f"{path}:{n}") for n, line in enumerate(lines, 1)]
        orphans = [i for i, joints in enumerate(labels) if joints is not None and i not in depth]
        return labels, orphans

    def __len__(self) -> int:
        return len(self._items)

    def options(self) -> dict:
        return {
            "sequences": list(self.sequences),
            "mirror": self.mirror,
            "unannotated": self.unannotated,
            "depth_scale": self.depth_scale,
        }

    def frames(self) -> Iterator[Frame]:
        shape = (self.intrinsics.height, self.intrinsics.width)
        nan = np.full((21, 3), np.nan, dtype=np.float32)
        for path, joints in self._items:
            frame = Frame(
                read_depth_png(path, self.depth_scale, shape),
                self.intrinsics,
                nan.copy() if joints is None else joints.copy(),
                path.relative_to(self.root).as_posix(),
                "interacting",
            )
            yield mirror_frame(frame) if self.mirror else frame


def _depth_images(folder: Path) -> dict[int, Path]:
    """The depth images of a sequence by frame index; two files of one index are refused."""
    found: dict[int, Path] = {}
    for path in sorted(folder.iterdir()):
        if m := _DEPTH_RE.match(path.name):
            index = int(m.group(1))
            if index in found:
                raise EstimatorError(
                    f"{folder}: two depth images of frame {index}: "
                    f"{found[index].name} and {path.name}"
                )
            found[index] = path
    return found


__all__ = ["ALL_SEQUENCES", "ANNOTATION_3D", "EGODEXTER_SEQUENCES", "EgoDexter", "parse_tips_line"]
