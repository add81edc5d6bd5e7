"""The contact snap: an estimated hand near the simulated object is moved, never reshaped, to put
its fingertips on the object's surface."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.objects import load_object
from estimator.skeleton import TIPS
from teleop.snap import MAX_SHIFT, RAISED, REACH, SKIN, ContactSnap

SPHERE = load_object("sphere_003", None)
CENTRE = np.array([0.0, 0.0, 0.05])
POSE = np.r_[CENTRE, 1.0, 0.0, 0.0, 0.0]
THUMB, INDEX, MIDDLE = TIPS[0], TIPS[1], TIPS[2]


def hand(tips: dict[int, tuple[np.ndarray, float]]) -> np.ndarray:
    """A hand whose fingertips named in ``tips`` lie along a direction at a distance from the
    sphere's surface; the other joints stay beyond ``REACH``."""
    rng = np.random.default_rng(0)
    joints = CENTRE + [0.0, 0.0, 0.2] + rng.normal(0.0, 0.02, (21, 3))
    for tip, (direction, gap) in tips.items():
        joints[tip] = CENTRE + direction / np.linalg.norm(direction) * (SPHERE.radius + gap)
    return joints


def surface_gap(joints: np.ndarray, tip: int) -> float:
    return float(np.linalg.norm(joints[tip] - CENTRE) - SPHERE.radius)


def settle(snap: ContactSnap, joints: np.ndarray, frames: int = 60) -> np.ndarray:
    for _ in range(frames):
        out = snap(joints, POSE)
    return out


def pairwise(joints: np.ndarray) -> np.ndarray:
    return np.linalg.norm(joints[:, None] - joints[None], axis=2)


def test_fingertips_beside_the_object_are_moved_onto_its_surface_the_hand_unchanged():
    seen = hand(
        {INDEX: (np.array([1.0, 0.1, 0.0]), 0.02), MIDDLE: (np.array([1.0, -0.1, 0.0]), 0.02)}
    )
    snap = ContactSnap(SPHERE, CENTRE[2])
    out = settle(snap, seen)
    for tip in (INDEX, MIDDLE):
        assert surface_gap(out, tip) == pytest.approx(SKIN, abs=1e-3)
    np.testing.assert_allclose(pairwise(out), pairwise(seen), atol=1e-9)  # moved, not reshaped
    shift = out - seen
    # one translation for every joint
    np.testing.assert_allclose(shift, np.repeat(shift[:1], 21, axis=0), atol=1e-9)
    assert shift[0, 0] < -0.01  # towards the sphere, along -x
    figures = snap.figures()
    assert figures["frames_snapped"] == 60
    assert figures["snap_shift_mm"]["max"] == pytest.approx(
        1000 * np.linalg.norm(shift[0]), abs=0.01
    )


def test_the_hand_moves_at_most_max_shift():
    seen = hand(
        {
            INDEX: (np.array([1.0, 0.1, 0.0]), REACH - 0.001),
            MIDDLE: (np.array([1.0, -0.1, 0.0]), REACH - 0.001),
        }
    )
    cap = 0.02  # under the REACH - SKIN that these keypoints would move
    out = settle(ContactSnap(SPHERE, CENTRE[2], max_shift=cap), seen)
    assert np.linalg.norm(out[0] - seen[0]) == pytest.approx(cap, abs=1e-4)
    # short of where it would go (SKIN off the surface): the cap held it back
    assert surface_gap(out, INDEX) == pytest.approx(REACH - 0.001 - cap, abs=5e-4)


def test_the_default_cap_is_a_reach_away_at_most():
    assert 0 < MAX_SHIFT <= REACH


def test_a_hand_away_from_the_object_or_near_it_with_one_fingertip_is_left_as_seen():
    far = hand({INDEX: (np.array([1.0, 0.0, 0.0]), REACH + 0.01)})
    one = hand({INDEX: (np.array([1.0, 0.0, 0.0]), 0.01)})
    for seen in (far, one):
        snap = ContactSnap(SPHERE, CENTRE[2])
        np.testing.assert_array_equal(settle(snap, seen), seen)
        assert snap.frames == 0


def test_a_grasp_around_the_object_is_neither_opened_nor_closed_without_keep_out():
    # thumb and index 1 cm inside opposite sides: the snap has nothing to move
    seen = hand(
        {THUMB: (np.array([1.0, 0.0, 0.0]), -0.01), INDEX: (np.array([-1.0, 0.0, 0.0]), -0.01)}
    )
    snap = ContactSnap(SPHERE, CENTRE[2])
    out = settle(snap, seen)  # keep_out off: the grip engaged, or the hand has none
    assert np.linalg.norm(out[0] - seen[0]) < 1e-3
    assert surface_gap(out, THUMB) == pytest.approx(-0.01, abs=1e-3)
    assert snap.frames_kept_out == 0


def test_before_the_grip_engages_no_fingertip_is_put_in_the_object():
    """With ``keep_out`` (a grip that has not engaged) fingertips the estimate puts in the
    object stay a touching fingertip's ``SKIN`` outside it; the rest of the hand is not
    reshaped."""
    seen = hand(
        {THUMB: (np.array([1.0, 0.0, 0.0]), -0.01), INDEX: (np.array([-1.0, 0.0, 0.0]), 0.004)}
    )
    snap = ContactSnap(SPHERE, CENTRE[2])
    for _ in range(60):
        out = snap(seen, POSE, keep_out=True)
    for tip in (THUMB, INDEX):
        assert surface_gap(out, tip) == pytest.approx(SKIN, abs=1e-6)
    assert snap.figures()["frames_tips_kept_out"] == 60
    others = [j for j in range(21) if j not in (THUMB, INDEX)]
    np.testing.assert_allclose(pairwise(out[others]), pairwise(seen[others]), atol=1e-9)
    # on the line from the sphere's centre through where the estimate put it
    thumb = (out[THUMB] - CENTRE) / np.linalg.norm(out[THUMB] - CENTRE)
    np.testing.assert_allclose(thumb, [1.0, 0.0, 0.0], atol=1e-6)


def test_a_frame_without_a_hand_lets_the_snap_go():
    seen = hand(
        {INDEX: (np.array([1.0, 0.1, 0.0]), 0.02), MIDDLE: (np.array([1.0, -0.1, 0.0]), 0.02)}
    )
    snap = ContactSnap(SPHERE, CENTRE[2])
    settle(snap, seen)
    assert snap(None, POSE) is None
    far = hand({INDEX: (np.array([1.0, 0.0, 0.0]), REACH + 0.01)})
    np.testing.assert_array_equal(snap(far, POSE), far)  # no shift carried over the gap


def test_once_the_object_is_carried_the_hand_keeps_its_place_on_it():
    seen = hand(
        {INDEX: (np.array([1.0, 0.1, 0.0]), 0.02), MIDDLE: (np.array([1.0, -0.1, 0.0]), 0.02)}
    )
    snap = ContactSnap(SPHERE, CENTRE[2])
    held = settle(snap, seen) - seen
    # raised off its rest and slid 1 cm in the robot's hand: the snap does not chase it
    carried = POSE + [-0.01, 0.0, RAISED + 0.005, 0, 0, 0, 0]
    for _ in range(30):
        out = snap(seen, carried)
    np.testing.assert_allclose(out - seen, held, atol=1e-12)


def test_a_frame_without_a_hand_while_the_object_is_carried_keeps_the_translation():
    seen = hand(
        {INDEX: (np.array([1.0, 0.1, 0.0]), 0.02), MIDDLE: (np.array([1.0, -0.1, 0.0]), 0.02)}
    )
    snap = ContactSnap(SPHERE, CENTRE[2])
    held = settle(snap, seen) - seen
    carried = POSE + [0.0, 0.0, RAISED + 0.005, 0, 0, 0, 0]
    assert snap(None, carried) is None
    np.testing.assert_allclose(snap(seen, carried) - seen, held, atol=1e-12)
    assert np.linalg.norm(held[0]) > 0.005  # a translation that a reset would have lost
