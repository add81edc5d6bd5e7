"""A pose prior of natural hands: a mixture of pose families, blended and perturbed.

Each family is a canonical pose in degrees: for the thumb (CMC abduction, CMC flexion, MCP, IP)
and for each finger (MCP abduction, MCP flexion, PIP); the DIP follows the PIP through the
tendon coupling of real fingers, DIP = k * PIP with k drawn per hand around 2/3.

| family     | what it is                                                       |
|------------|------------------------------------------------------------------|
| relaxed    | the rest posture: fingers gently curled, more so towards little  |
| open       | fingers straight and spread, thumb abducted                      |
| fist       | all fingers fully flexed, thumb over the middle phalanges        |
| point      | index extended, other fingers in a fist                          |
| power      | cylindrical wrap (a bottle, a handle), thumb closing over        |
| spherical  | fingers spread and curved around a ball                          |
| pinch      | thumb tip to index tip, other fingers loosely flexed             |
| tripod     | thumb, index and middle tips together (a pen, a small object)    |
| lateral    | key grip: thumb pad on the side of the curled index              |
| hook       | MCPs straight, PIP/DIP flexed (carrying a bag), thumb free       |
| flat       | the reaching hand: fingers straight and together, thumb adducted |
|            | alongside the index                                              |

And one transition that is not a family of its own:

| transition | what it is                                                       |
|------------|------------------------------------------------------------------|
| reach      | a hand on its way into a grasp: ``flat`` or ``open``, blended    |
|            | towards a grasp family by a closure drawn in ``reach_closure``   |

A sample is a reach with probability ``reach_probability``: its start (``REACH_STARTS``) and its
grasp (``GRASP_FAMILIES``) are drawn uniformly, whatever the weights, and it is stored as a blend
(``family`` the start, ``blend_family`` the grasp it is closing into, ``blend`` the closure).
Otherwise it draws a family by weight; with probability ``blend_probability`` it is blended with
a second family at a uniform ratio (so the space between families is covered too); grasp families
get an aperture factor (object size) that scales their flexion; then Gaussian noise per joint,
the DIP coupling, clipping to the anatomical limits, and rejection of poses whose capsules
interpenetrate more than ``max_penetration`` (checked on the actual hand shape).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, NamedTuple

import numpy as np

from estimator.errors import EstimatorError
from estimator.synth.hand import JOINT_LIMITS, NUM_FINGER_JOINTS, HandModel

# (thumb cmc_abd, cmc_flex, mcp, ip), then per finger (abd, mcp, pip); degrees.
_Family = tuple[tuple[float, float, float, float], tuple[tuple[float, float, float], ...]]

FAMILIES: Final[dict[str, _Family]] = {
    "relaxed": ((8, 12, 12, 12), ((3, 20, 30), (0, 25, 35), (-3, 30, 40), (-6, 35, 45))),
    "open": ((25, -8, 0, 0), ((12, 0, 3), (0, 0, 3), (-9, 0, 3), (-18, 0, 3))),
    "fist": ((-3, -5, 55, 55), ((0, 85, 100), (0, 88, 100), (0, 88, 100), (0, 90, 100))),
    "point": ((-5, 0, 40, 50), ((5, 0, 5), (0, 85, 100), (0, 88, 100), (0, 90, 100))),
    "power": ((-6, 2, 37, 12), ((0, 55, 65), (0, 58, 65), (0, 60, 65), (0, 62, 65))),
    "spherical": ((5, 20, 25, 15), ((10, 40, 45), (0, 40, 45), (-9, 42, 45), (-16, 45, 45))),
    "pinch": ((-4, 7, 22, 50), ((0, 45, 50), (0, 35, 40), (0, 40, 45), (0, 45, 50))),
    "tripod": ((-12, 40, 0, 5), ((3, 45, 45), (-3, 45, 45), (0, 55, 60), (0, 60, 65))),
    "lateral": ((-9, -15, 60, 0), ((0, 60, 80), (0, 65, 85), (0, 70, 90), (0, 75, 95))),
    "hook": ((20, 0, 5, 5), ((0, 5, 90), (0, 5, 95), (0, 5, 95), (0, 5, 95))),
    "flat": ((-10, -5, 3, 3), ((-5, 0, 3), (0, 0, 3), (5, 0, 3), (10, 0, 3))),
}
FAMILY_NAMES: Final[tuple[str, ...]] = tuple(FAMILIES)
GRASP_FAMILIES: Final = frozenset({"power", "spherical", "pinch", "tripod", "lateral", "hook"})
DEFAULT_WEIGHTS: Final[dict[str, float]] = {
    "relaxed": 0.12,
    "open": 0.12,
    "fist": 0.08,
    "point": 0.06,
    "power": 0.12,
    "spherical": 0.10,
    "pinch": 0.10,
    "tripod": 0.10,
    "lateral": 0.08,
    "hook": 0.06,
    "flat": 0.08,
}
REACH_STARTS: Final = ("flat", "open")

# Indices into the 20 finger angles.
_THUMB: Final = slice(0, 4)
_FINGER_BASE: Final = (4, 8, 12, 16)  # abd, mcp, pip, dip follow
# The flexion angles among them (the thumb's CMC flexion, MCP and IP; each finger's MCP and PIP;
# not the abductions or DIPs): what a grasp's aperture scales.
FLEXION_JOINTS: Final = np.array([1, 2, 3] + [b + k for b in _FINGER_BASE for k in (1, 2)])


def family_angles(name: str, dip_ratio: float = 2.0 / 3.0) -> np.ndarray:
    """The canonical 20 finger angles (radians) of a family."""
    if name not in FAMILIES:
        raise EstimatorError(f"unknown pose family {name!r}; known: {', '.join(FAMILY_NAMES)}")
    thumb, fingers = FAMILIES[name]
    out = np.zeros(NUM_FINGER_JOINTS)
    out[_THUMB] = thumb
    for base, (abd, mcp, pip) in zip(_FINGER_BASE, fingers, strict=True):
        out[base : base + 4] = (abd, mcp, pip, dip_ratio * pip)
    return np.deg2rad(out)


class PoseSample(NamedTuple):
    angles: np.ndarray  # (22,) radians: 20 finger joints then wrist flexion, deviation
    family: int  # index into FAMILY_NAMES
    blend_family: int  # second family, or -1
    blend: float  # weight of the second family
    tries: int  # how many draws the rejection took


@dataclass(frozen=True)
class PosePrior:
    """Natural hand poses (see the module docstring).

    Attributes:
        weights: family -> probability (normalised).
        blend_probability: chance that a sample blends two families.
        reach_probability: chance that a sample is a reach (``flat`` or ``open`` closing into
            a grasp family) instead of a family draw.
        reach_closure: range of a reach's closure, 0 the start pose, 1 the grasp.
        finger_sigma_deg: noise on finger flexion; abduction gets half of it.
        thumb_sigma_deg: noise on the thumb joints.
        aperture_range: flexion scale of grasp families (object size).
        dip_ratio_range: the DIP/PIP coupling ratio, drawn per sample.
        wrist_sigma_deg: (flexion, deviation) noise of the wrist hinges.
        max_penetration: rejection threshold for capsule interpenetration, metres (soft tissue
            yields a little).
        max_tries: draws before giving up with an error.
    """

    weights: tuple[tuple[str, float], ...] = tuple(DEFAULT_WEIGHTS.items())
    blend_probability: float = 0.3
    reach_probability: float = 0.15
    reach_closure: tuple[float, float] = (0.0, 0.7)
    finger_sigma_deg: float = 7.0
    thumb_sigma_deg: float = 6.0
    aperture_range: tuple[float, float] = (0.75, 1.15)
    dip_ratio_range: tuple[float, float] = (0.5, 0.85)
    wrist_sigma_deg: tuple[float, float] = (15.0, 7.0)
    max_penetration: float = 0.002
    max_tries: int = 100

    def __post_init__(self) -> None:
        names = [n for n, _ in self.weights]
        unknown = [n for n in names if n not in FAMILIES]
        if unknown:
            raise EstimatorError(f"unknown pose families {unknown}; known: {FAMILY_NAMES}")
        if any(w < 0 for _, w in self.weights) or sum(w for _, w in self.weights) <= 0:
            raise EstimatorError("pose family weights must be >= 0 and not all zero")
        for name in ("blend_probability", "reach_probability"):
            if not 0 <= getattr(self, name) <= 1:
                raise EstimatorError(f"{name} must lie in [0, 1], got {getattr(self, name)}")
        lo, hi = self.reach_closure
        if not 0 <= lo <= hi <= 1:
            raise EstimatorError(
                f"reach_closure must be 0 <= lo <= hi <= 1, got {self.reach_closure}"
            )

    def _probabilities(self) -> tuple[np.ndarray, np.ndarray]:
        ids = np.array([FAMILY_NAMES.index(n) for n, _ in self.weights])
        p = np.array([w for _, w in self.weights], dtype=np.float64)
        return ids, p / p.sum()

    def draw(self, rng: np.random.Generator) -> PoseSample:
        """One pose without the self-penetration check."""
        dip_ratio = rng.uniform(*self.dip_ratio_range)
        if rng.random() < self.reach_probability:
            family, blend_family, blend, angles = self._reach(rng, dip_ratio)
        else:
            family, blend_family, blend, angles = self._family_draw(rng, dip_ratio)
        noise = rng.standard_normal(NUM_FINGER_JOINTS) * np.deg2rad(self.finger_sigma_deg)
        noise[_THUMB] *= self.thumb_sigma_deg / self.finger_sigma_deg
        for base in _FINGER_BASE:
            noise[base] *= 0.5  # abduction varies less than flexion
        angles = angles + noise
        for base in _FINGER_BASE:  # tendon coupling, with a little independence
            angles[base + 3] = dip_ratio * angles[base + 2] + rng.normal(0, np.deg2rad(3))
        wrist = rng.standard_normal(2) * np.deg2rad(self.wrist_sigma_deg)
        full = np.clip(np.concatenate([angles, wrist]), JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])
        return PoseSample(full, family, blend_family, blend, 1)

    def _family_draw(self, rng: np.random.Generator, dip_ratio: float):
        """A family by weight, blended with a second one with ``blend_probability``."""
        ids, p = self._probabilities()
        family = int(rng.choice(ids, p=p))
        angles = self._family_pose(family, rng, dip_ratio)
        blend_family, blend = -1, 0.0
        if rng.random() < self.blend_probability:
            blend_family = int(rng.choice(ids, p=p))
            blend = float(rng.uniform())
            angles = (1 - blend) * angles + blend * self._family_pose(blend_family, rng, dip_ratio)
        return family, blend_family, blend, angles

    def _reach(self, rng: np.random.Generator, dip_ratio: float):
        """A start pose (``REACH_STARTS``) blended towards a grasp family by a closure."""
        start = FAMILY_NAMES.index(REACH_STARTS[rng.integers(len(REACH_STARTS))])
        grasps = sorted(GRASP_FAMILIES)
        goal = FAMILY_NAMES.index(grasps[rng.integers(len(grasps))])
        closure = float(rng.uniform(*self.reach_closure))
        angles = (1 - closure) * self._family_pose(
            start, rng, dip_ratio
        ) + closure * self._family_pose(goal, rng, dip_ratio)
        return start, goal, closure, angles

    def _family_pose(self, family: int, rng: np.random.Generator, dip_ratio: float) -> np.ndarray:
        name = FAMILY_NAMES[family]
        angles = family_angles(name, dip_ratio)
        if name in GRASP_FAMILIES:
            angles[FLEXION_JOINTS] *= rng.uniform(*self.aperture_range)
        return angles

    def sample(self, rng: np.random.Generator, hand: HandModel) -> PoseSample:
        """A pose whose capsules do not interpenetrate on ``hand`` (its current shape).

        Leaves ``hand`` posed at the wrist origin with the accepted angles.
        """
        for tries in range(1, self.max_tries + 1):
            pose = self.draw(rng)
            hand.set_pose(pose.angles)
            if hand.self_penetration() <= self.max_penetration:
                return pose._replace(tries=tries)
        raise EstimatorError(
            f"pose prior found no pose without self-penetration in {self.max_tries} draws; "
            f"loosen max_penetration ({self.max_penetration} m) or the family weights"
        )


__all__ = [
    "DEFAULT_WEIGHTS",
    "FAMILIES",
    "FAMILY_NAMES",
    "FLEXION_JOINTS",
    "GRASP_FAMILIES",
    "REACH_STARTS",
    "PosePrior",
    "PoseSample",
    "family_angles",
]
