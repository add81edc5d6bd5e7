"""The carry smoothing: the carried hand's shape is low-passed, its place passes, and nothing
changes while the object is not carried."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.skeleton import PALM
from teleop import TeleopError
from teleop.carry import CarrySmoothing, check_carry
from teleop.perception import EstimateSettings
from teleop.snap import RAISED

REST = 0.05  # m: the object's centre height at rest
DT = 1 / 30


def _hand(rng) -> np.ndarray:
    return rng.normal(scale=0.04, size=(21, 3)) + [0.0, 0.0, 0.2]


def _pose(height: float) -> np.ndarray:
    return np.array([0.0, 0.0, height, 1.0, 0.0, 0.0, 0.0])


def test_joints_pass_as_seen_unless_the_grip_carries_the_object():
    rng = np.random.default_rng(0)
    carry = CarrySmoothing(REST, tau=0.3)
    for engaged, height in ((False, REST + 0.1), (True, REST), (True, REST + 0.5 * RAISED)):
        for _ in range(3):
            joints = _hand(rng)
            assert np.array_equal(carry(joints, engaged, _pose(height), DT), joints)
    assert carry.frames == 0
    assert carry(None, True, _pose(REST + 0.1), DT) is None


def test_the_carried_hand_keeps_its_place_and_its_shape_jitters_less():
    rng = np.random.default_rng(1)
    shape = _hand(rng)
    carry = CarrySmoothing(REST, tau=0.3)
    seen, out = [], []
    for i in range(60):
        lift = np.array([0.0, 0.0, 0.003 * i])  # the hand rises 9 cm/s
        joints = shape + lift + rng.normal(scale=0.004, size=shape.shape)  # 4 mm of jitter
        smoothed = carry(joints, True, _pose(REST + 0.02 + 0.003 * i), DT)
        palm = list(PALM)
        # its place is the seen one, whatever the smoothing does to the shape
        np.testing.assert_allclose(smoothed[palm].mean(axis=0), joints[palm].mean(axis=0))
        seen.append(joints - joints[palm].mean(axis=0))  # the shapes, each at its palm
        out.append(smoothed - smoothed[palm].mean(axis=0))
    assert carry.frames == 60
    jitter_seen = np.linalg.norm(np.diff(seen, axis=0), axis=2).mean()
    jitter_out = np.linalg.norm(np.diff(out, axis=0), axis=2).mean()
    assert jitter_out < 0.4 * jitter_seen


def test_a_hand_that_opens_is_followed_and_a_release_starts_afresh():
    rng = np.random.default_rng(2)
    closed = _hand(rng)
    opened = closed * 1.5  # the fingers spread from the centre
    carry = CarrySmoothing(REST, tau=0.3)
    carried = _pose(REST + 0.05)
    carry(closed, True, carried, DT)
    for _ in range(30):  # one second: more than three time constants
        out = carry(opened, True, carried, DT)
    assert np.abs(out - opened).max() < 0.05 * np.abs(opened - closed).max()
    assert np.array_equal(carry(closed, False, carried, DT), closed)  # released: as seen
    np.testing.assert_allclose(carry(closed, True, carried, DT), closed)  # engaged anew


@pytest.mark.parametrize("tau", [-0.1, float("nan"), float("inf")])
def test_a_bad_time_constant_is_one_line(tau):
    with pytest.raises(TeleopError, match="--carry-smoothing must be seconds >= 0"):
        check_carry(tau)
    with pytest.raises(TeleopError, match="--carry-smoothing"):
        EstimateSettings(carry_smoothing=tau).check()
