"""Hand-object separation: keep the cropped surfaces that are connected to the hand's palm.

A crop around the hand (``estimator.preprocess.hand_points``) also holds whatever stands near
it: an object on the table before the hand reaches it, a second object, clutter. ``separate``
keeps only the surfaces of the crop that are depth-connected to a few seed points known to be on
the hand (a tracker's last estimate of the palm: ``estimator.skeleton.PALM``), with no labels and
nothing known of the object:

1. the crop's pixels form a depth image over their bounding window;
2. two 4-neighbouring pixels belong to different surfaces when their depths differ by more than
   ``max(jump_min, jump_px * z / fx)`` (``z`` the nearer one's depth: ``jump_px`` pixel widths
   at that depth, so a surface sloping away from the camera stays whole at any distance); the
   farther pixel of such a pair is the hidden side of an occluding edge and is set aside;
3. the rest is labelled into 4-connected components (``scipy.ndimage.label``), and each pixel
   set aside joins the component of a 4-neighbour on its own side of the jump, if it has one
   (so the hand's own occluding edges, a finger in front of the palm, lose no pixels);
4. the components holding a crop point within ``seed_radius`` of a seed are kept, with their
   points and pixels.

The crop comes back whole (nothing is separated) when what would be kept is fewer than
``min_points`` or under ``min_kept`` of the crop: a seed that fell off the hand, or a hand that
the object hides.

Growth cannot part a held object from the fingers that touch it. ``grow-mask`` then runs a
learned per-point hand mask (``estimator.handmask``, trained on the labels that interacting and
augmented samples carry) over what growth kept, and drops the points it reads as the object's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from scipy import ndimage

from estimator.camera import Intrinsics
from estimator.preprocess import HandPoints
from estimator.skeleton import PALM


@dataclass(frozen=True)
class Separation:
    """The settings of ``separate`` (module docstring).

    Attributes:
        jump_px: a depth jump between neighbouring pixels larger than this many pixel widths at
            their depth separates two surfaces.
        jump_min: and never less than this, metres.
        seed_joints: which of a tracker's 21 joints are the seeds (``Perception`` takes them from
            its last estimate).
        seed_radius: crop points this near a seed (metres) mark their surface as the hand's.
        min_kept: keep the whole crop when the separated hand would be under this fraction of it.
        min_points: or under this many points.
        mask: whether the learned hand mask (the shipped one, ``estimator.handmask``) then drops
            the points it reads as the object's from what was kept.
    """

    jump_px: float = 16.0
    jump_min: float = 0.016
    seed_joints: tuple[int, ...] = PALM
    seed_radius: float = 0.03
    min_kept: float = 0.2
    min_points: int = 50
    mask: bool = False


# The named settings a command line offers (``--separation NAME``); "none" separates nothing.
# ``grow`` is the best of a sweep of the jump on 48 teleoperation recordings (RESULTS.md,
# "Recording evaluation"): about 30 mm at 0.45 m. Tighter, the estimates once the hand holds the
# object (lift, hold) are worse; looser, an object just under the fingers stays (descend, close).
SEPARATIONS: Final[dict[str, Separation | None]] = {
    "none": None,
    "grow": Separation(),
    "grow-tight": Separation(jump_px=4.0, jump_min=0.005),
    "grow-loose": Separation(jump_px=32.0, jump_min=0.032),
    "grow-mask": Separation(mask=True),
}


def occluding_edges(z: np.ndarray, fx: float, jump_px: float, jump_min: float) -> np.ndarray:
    """The far pixels of depth jumps (H, W) bool: a valid pixel with a valid 4-neighbour nearer
    by more than ``max(jump_min, jump_px * z_near / fx)``; ``z`` (H, W) metres, 0 = none."""
    far = np.zeros(z.shape, dtype=bool)
    for a, b, far_a, far_b in (
        (z[:-1], z[1:], far[:-1], far[1:]),  # vertical neighbours
        (z[:, :-1], z[:, 1:], far[:, :-1], far[:, 1:]),  # horizontal neighbours
    ):
        both = (a > 0) & (b > 0)
        limit = np.maximum(jump_min, jump_px * np.minimum(a, b) / fx)
        far_a |= both & (a - b > limit)  # views: ``far`` is written in place
        far_b |= both & (b - a > limit)
    return far


def attach_edges(
    labels: np.ndarray, z: np.ndarray, fx: float, jump_px: float, jump_min: float
) -> np.ndarray:
    """``labels`` (H, W) with each valid pixel of label 0 given the label of a 4-neighbour on its
    own surface (depth within ``max(jump_min, jump_px * z_near / fx)`` of its own), if any."""
    out = labels.copy()
    open_ = (z > 0) & (labels == 0)
    h, w = z.shape
    zp, lp = np.pad(z, 1), np.pad(labels, 1)
    for dr, dc in ((0, 1), (2, 1), (1, 0), (1, 2)):  # up, down, left, right
        zn, ln = zp[dr : dr + h, dc : dc + w], lp[dr : dr + h, dc : dc + w]
        limit = np.maximum(jump_min, jump_px * np.minimum(z, zn) / fx)
        take = open_ & (ln > 0) & (np.abs(z - zn) <= limit)
        out[take] = ln[take]
        open_ &= ~take
    return out


def connected_to(
    pixels: np.ndarray,
    points: np.ndarray,
    seeds: np.ndarray,
    intrinsics: Intrinsics,
    config: Separation = Separation(),
) -> np.ndarray:
    """Which of the crop's points (M,) lie on a surface connected to a seed (module docstring,
    steps 1-4); ``pixels`` (M, 2) row, column and ``points`` (M, 3) camera frame of the crop,
    ``seeds`` (K, 3) camera frame."""
    rows, cols = pixels[:, 0], pixels[:, 1]
    r0, c0 = rows.min(), cols.min()
    rows, cols = rows - r0, cols - c0
    z = np.zeros((rows.max() + 1, cols.max() + 1), dtype=np.float32)
    z[rows, cols] = points[:, 2]
    surface = (z > 0) & ~occluding_edges(z, intrinsics.fx, config.jump_px, config.jump_min)
    labels, _ = ndimage.label(surface)  # 4-connected
    labels = attach_edges(labels, z, intrinsics.fx, config.jump_px, config.jump_min)
    label = labels[rows, cols]  # (M,), 0 on an occluding edge with no surface of its own
    near = near_seeds(points, seeds, config.seed_radius)
    hand = np.unique(label[near][label[near] > 0])
    return np.isin(label, hand)


def near_seeds(points: np.ndarray, seeds: np.ndarray, radius: float) -> np.ndarray:
    """Indices of the points (M, 3) within ``radius`` of a seed (K, 3)."""
    x, y, z = np.ascontiguousarray(np.asarray(points, dtype=np.float32).T)
    near = np.zeros(len(x), dtype=bool)
    r2 = np.float32(radius**2)
    for sx, sy, sz in np.asarray(seeds, dtype=np.float32).reshape(-1, 3):
        near |= (x - sx) ** 2 + (y - sy) ** 2 + (z - sz) ** 2 <= r2
    return np.flatnonzero(near)


def separate(
    found: HandPoints,
    seeds: np.ndarray,
    intrinsics: Intrinsics,
    config: Separation = Separation(),
) -> HandPoints:
    """The crop ``found`` with only its surfaces connected to ``seeds`` (K, 3) camera frame;
    ``found`` itself when that would keep too little (module docstring)."""
    if len(found.points) == 0:
        return found
    keep = connected_to(found.pixels, found.points, seeds, intrinsics, config)
    kept = int(keep.sum())
    if kept < config.min_points or kept < config.min_kept * len(keep):
        return found
    return HandPoints(found.points[keep], found.center, found.pixels[keep])


__all__ = [
    "SEPARATIONS",
    "Separation",
    "attach_edges",
    "connected_to",
    "near_seeds",
    "occluding_edges",
    "separate",
]
