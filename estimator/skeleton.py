"""The 21-joint hand skeleton: names, order, parents, finger chains and bones.

Order (MANO / MediaPipe): 0 wrist; thumb 1 CMC, 2 MCP, 3 IP, 4 tip; then index, middle,
ring and little, each MCP, PIP, DIP, tip. Joint arrays are ``(..., 21, 3)`` float32 metres.
"""

from __future__ import annotations

from typing import Final

import numpy as np

NUM_JOINTS: Final = 21
FINGERS: Final = ("thumb", "index", "middle", "ring", "little")

WRIST: Final = 0
# Per finger, the four joint indices from the palm outwards.
FINGER_CHAINS: Final[dict[str, tuple[int, int, int, int]]] = {
    "thumb": (1, 2, 3, 4),
    "index": (5, 6, 7, 8),
    "middle": (9, 10, 11, 12),
    "ring": (13, 14, 15, 16),
    "little": (17, 18, 19, 20),
}
_SEGMENTS: Final = {"thumb": ("cmc", "mcp", "ip", "tip")}
_FINGER_SEGMENTS: Final = ("mcp", "pip", "dip", "tip")

JOINT_NAMES: Final[tuple[str, ...]] = ("wrist",) + tuple(
    f"{finger}_{seg}" for finger in FINGERS for seg in _SEGMENTS.get(finger, _FINGER_SEGMENTS)
)

# parent[j] is the joint one step towards the wrist; the wrist has parent -1.
PARENTS: Final[tuple[int, ...]] = (-1,) + tuple(
    WRIST if k == 0 else chain[k - 1] for chain in FINGER_CHAINS.values() for k in range(4)
)

# (parent, child) pairs, one per bone: 20 bones.
BONES: Final[tuple[tuple[int, int], ...]] = tuple((p, c) for c, p in enumerate(PARENTS) if p >= 0)

TIPS: Final[tuple[int, ...]] = tuple(chain[-1] for chain in FINGER_CHAINS.values())

# The palm's joints: the wrist and the four finger MCPs (the thumb's CMC moves with the thumb).
PALM: Final[tuple[int, ...]] = (WRIST,) + tuple(FINGER_CHAINS[f][0] for f in FINGERS[1:])

JOINT_INDEX: Final[dict[str, int]] = {name: i for i, name in enumerate(JOINT_NAMES)}


def finger_of(joint: int) -> str | None:
    """The finger a joint belongs to, or None for the wrist."""
    for finger, chain in FINGER_CHAINS.items():
        if joint in chain:
            return finger
    return None


def tip_to_palm(joints: np.ndarray) -> np.ndarray:
    """‖tip − palm‖ (..., 5) of each fingertip of joints (..., 21, 3), the palm the mean of the
    ``PALM`` joints."""
    joints = np.asarray(joints)
    palm = joints[..., list(PALM), :].mean(axis=-2, keepdims=True)
    return np.linalg.norm(joints[..., list(TIPS), :] - palm, axis=-1)


__all__ = [
    "BONES",
    "FINGERS",
    "FINGER_CHAINS",
    "JOINT_INDEX",
    "JOINT_NAMES",
    "NUM_JOINTS",
    "PALM",
    "PARENTS",
    "TIPS",
    "WRIST",
    "finger_of",
    "tip_to_palm",
]
