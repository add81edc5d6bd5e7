"""The carry smoothing: while the robot carries the object, the estimated hand's shape is
smoothed and its place is not.

The estimate jitters from frame to frame (the input points are drawn anew each frame), and
while the hand holds the object the IK turns that jitter of the fingers' keypoints into a
jitter of the palm's orientation, since the fingertips, weighted more than the wrist, place
the palm. Over frames 55-90 (the grasp's last frames, the lift, the hold's first frames) of 12
estimate-driven runs of the seeded set (9 that lifted the object 7-16 cm and dropped it before
the end, 3 that held it), the arm's rotation targets shook 16-92 mrad per frame squared (their
RMS second difference) against 0.1-1.6 driven by truth; the runs that dropped the object
touched it at fewer places.

Per frame (``CarrySmoothing``), while the grip presses (``teleop.grip``) and the object is
``teleop.snap.RAISED`` above its rest, the joints are their palm's position (the mean of the
wrist and the four finger MCPs, as seen) plus the joints' offsets from it low-passed with time
constant ``tau``: the hand follows the human's hand as it lifts and carries, with no lag, while
its shape and orientation change only as fast as a held grasp does. Once the grip lets go, or
the object is back on its rest, the joints pass as seen again.

The human decides: the smoothing acts only on a grasp the grip already holds, a hand that opens
lets the grip go (its release reads the joints the robot follows, and the offsets follow the
opening within ``tau``), and nothing touches the object but the robot's fingers.

On the 96 grasp recordings of the seeded set's version 3, estimate-driven Adroit lifts 59 with
it against 48 without (pushed before the grasp 6% and no-grasp objects left on the table 15 of
16 either way); with the MJCF's skin, 53 against 45 (8 gained, none lost), and ``tau`` 0.15 s
lifts 51 and 0.6 s 52 (RESULTS.md "Grasp transfer on the seeded set"). It acts on the estimate
only: true joints do not jitter.
"""

from __future__ import annotations

import math

import numpy as np

from estimator.skeleton import PALM
from teleop import TeleopError
from teleop.snap import raised

TAU = 0.3  # s: the default time constant (teleop.run --carry-smoothing)


def check_carry(tau: float) -> None:
    """One line for a time constant that is not a number of seconds >= 0."""
    if not (math.isfinite(tau) and tau >= 0):
        raise TeleopError(f"--carry-smoothing must be seconds >= 0 (0: off), not {tau}")


class CarrySmoothing:
    """The carried hand's shape low-passed (module docstring); ``frames`` counts the frames it
    smoothed."""

    def __init__(self, rest_height: float, tau: float = TAU):
        """``rest_height``: the object's centre height (m, world z) where it rests."""
        check_carry(tau)
        self.rest_height, self.tau = rest_height, tau
        self._offsets: np.ndarray | None = None  # (21, 3) the smoothed joints - palm
        self.frames = 0

    def __call__(
        self, joints: np.ndarray | None, engaged: bool, object_pose: np.ndarray, dt: float
    ) -> np.ndarray | None:
        carried = engaged and raised(object_pose, self.rest_height)
        if joints is None or not carried or not np.isfinite(joints).all():
            self._offsets = None
            return joints
        palm = joints[list(PALM)].mean(axis=0)
        offsets = joints - palm
        if self._offsets is None:
            self._offsets = offsets
        else:
            alpha = 1.0 - math.exp(-dt / self.tau) if self.tau > 0 else 1.0
            self._offsets = self._offsets + alpha * (offsets - self._offsets)
        self.frames += 1
        return palm + self._offsets

    def figures(self) -> dict:
        return {"frames_carry_smoothed": self.frames}


__all__ = ["TAU", "CarrySmoothing", "check_carry"]
