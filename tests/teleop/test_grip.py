"""The grip presses only where two of the human's fingertips touch the object."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.objects import load_object
from estimator.skeleton import FINGER_CHAINS, PALM, TIPS
from teleop import TeleopError
from teleop.grip import CLOSURE_WINDOW, Grip, HandClosure, ObjectProximity
from teleop.hands import GripSettings

BOX = load_object("box_001", None)
POSE = np.array([0.1, 0.2, 0.05, 1.0, 0.0, 0.0, 0.0])
THUMB = TIPS.index(FINGER_CHAINS["thumb"][-1])
SETTINGS = GripSettings(squeeze=0.3, close={"a": 1.0, "b": -1.0}, ramp=0.1)


def _joints(tip_distance: dict[int, float]) -> np.ndarray:
    """21 joints far above the box, with the named tips that far outside its +x face."""
    joints = np.tile(POSE[:3] + [0.0, 0.0, 0.3], (21, 1))
    half = BOX.meshes[0].bounds[1][0]
    for k, d in tip_distance.items():
        joints[TIPS[k]] = POSE[:3] + [half + d, 0.0, 0.0]
    return joints


def test_distances_to_the_surface_are_signed():
    half = BOX.meshes[0].bounds[1][0]
    points = POSE[:3] + np.array([[half + 0.02, 0, 0], [half - 0.005, 0, 0], [0, 0, 1.0]])
    d = ObjectProximity(BOX).distances(points, POSE)
    assert d[0] == pytest.approx(0.02, abs=1e-4) and d[1] < 0 and d[2] == pytest.approx(0.2)


def test_it_engages_on_thumb_and_finger_ramps_in_and_lets_go():
    grip = Grip(SETTINGS, BOX, ["robot/a", "robot/b", "robot/c"])
    assert not grip.offsets(_joints({THUMB: 0.005}), POSE, 0.05).any()  # one fingertip
    assert not grip.offsets(_joints({1: 0.005, 2: 0.02}), POSE, 0.05).any()  # one near
    half = grip.offsets(_joints({THUMB: 0.005, 1: 0.005}), POSE, 0.05)
    assert half == pytest.approx([0.15, -0.15, 0.0])  # half-way through the ramp
    full = grip.offsets(_joints({THUMB: 0.03, 1: 0.005}), POSE, 0.05)  # within release
    assert full == pytest.approx([0.3, -0.3, 0.0])
    assert not grip.offsets(_joints({THUMB: 0.06, 1: 0.005}), POSE, 0.05).any()  # let go
    again = grip.offsets(_joints({1: 0.005, 2: 0.005}), POSE, 0.05)  # two fingers
    assert again == pytest.approx([0.15, -0.15, 0.0])  # the ramp starts again
    assert grip.hold() == pytest.approx(again)  # a held frame keeps the press
    assert not grip.offsets(None, POSE, 0.05).any()  # no hand: let go
    assert not grip.hold().any()
    assert grip.frames_pressed == 4


def test_the_press_waits_for_the_robot_to_oppose_the_fingers():
    """Engaged by the human's fingertips, a grip with ``oppose`` presses from the first frame
    on which the robot's thumb or palm touches the object, keeps pressing after it, waits
    again once it has let go, and presses anyway ``oppose`` seconds after engaging."""
    waits = GripSettings(squeeze=0.3, close={"a": 1.0, "b": -1.0}, ramp=0.1, oppose=0.2)
    grip = Grip(waits, BOX, ["robot/a", "robot/b", "robot/c"])
    near, off = _joints({THUMB: 0.005, 1: 0.005}), _joints({THUMB: 0.06, 1: 0.06})
    assert not grip.offsets(near, POSE, 0.05, opposed=lambda: False).any()
    assert grip.engaged_s is not None and grip.level == 0.0  # engaged, not pressing
    assert grip.offsets(near, POSE, 0.05, opposed=lambda: True) == pytest.approx([0.15, -0.15, 0.0])
    assert grip.offsets(near, POSE, 0.05, opposed=lambda: False) == pytest.approx([0.3, -0.3, 0.0])
    assert grip.frames_pressed == 2
    assert not grip.offsets(off, POSE, 0.05, opposed=lambda: True).any()  # let go
    assert not grip.offsets(near, POSE, 0.05, opposed=lambda: False).any()  # waits again
    assert grip.level == 0.0 and grip.frames_pressed == 2
    for _ in range(2):  # 0.1, 0.15 s engaged
        assert not grip.offsets(near, POSE, 0.05, opposed=lambda: False).any()
    assert grip.offsets(near, POSE, 0.05, opposed=lambda: False).any()  # 0.2 s: it presses anyway

    def unasked():
        raise AssertionError("asked while the grip was not waiting to press")

    assert grip.offsets(near, POSE, 0.05, opposed=unasked).any()  # pressing: not asked
    assert not grip.offsets(off, POSE, 0.05, opposed=unasked).any()  # not engaged: not asked


def _spread_hand(spread: float) -> np.ndarray:
    """Thumb and index tips 5 mm off the box's +x face; the palm's joints 10 cm beyond them,
    the other three tips placed so that the mean tip-to-palm distance is ``spread``."""
    joints = _joints({THUMB: 0.005, 1: 0.005})
    palm = joints[TIPS[1]] + [0.1, 0.0, 0.0]
    joints[list(PALM)] = palm
    near = np.linalg.norm(joints[[TIPS[THUMB], TIPS[1]]] - palm, axis=1).sum()
    for k in (2, 3, 4):
        joints[TIPS[k]] = palm + [0.0, 0.0, (5 * spread - near) / 3]
    return joints


def test_hand_closure_is_the_spread_below_its_widest_in_the_window():
    closure = HandClosure(window=1.0, median=3)
    assert closure.update(_spread_hand(0.10), 0.1) == pytest.approx(0.0)
    assert closure.update(_spread_hand(0.08), 0.1) == pytest.approx(0.01)  # median of 0.1, 0.08
    assert closure.update(_spread_hand(0.08), 0.1) == pytest.approx(0.02)  # 0.08 of three
    assert closure.update(None, 0.1) is None  # no hand: no figure, the time goes on
    for _ in range(10):  # a second on, the wider frames have left the window
        last = closure.update(_spread_hand(0.08), 0.1)
    assert last == pytest.approx(0.0)


def test_a_grip_with_closing_engages_once_the_hand_has_closed_on_the_object():
    """Two fingertips on the object engage a grip with ``closing`` only once the hand's spread
    is that far below its widest of the last ``CLOSURE_WINDOW`` seconds: an open hand that
    touches the object is not a grasp."""
    waits = GripSettings(squeeze=0.3, close={"a": 1.0, "b": -1.0}, ramp=0.1, closing=0.01)
    grip = Grip(waits, BOX, ["robot/a", "robot/b", "robot/c"])
    for _ in range(10):  # open, on the object
        assert not grip.offsets(_spread_hand(0.10), POSE, 0.05).any()
    assert grip.engaged_s is None
    assert not grip.offsets(_spread_hand(0.085), POSE, 0.05).any()  # the median: still 0.1
    assert grip.offsets(_spread_hand(0.085), POSE, 0.05).any()  # closed 15 mm: engaged
    assert grip.offsets(_spread_hand(0.10), POSE, 0.05).any()  # engaged, it stays so
    plain = Grip(SETTINGS, BOX, ["robot/a", "robot/b", "robot/c"])
    assert plain.offsets(_spread_hand(0.10), POSE, 0.05).any()  # without closing: at once
    assert CLOSURE_WINDOW > 1.0  # longer than a reach's closing


def test_the_followed_fingertips_decide_the_release():
    """Engaged by the fingertips seen, the grip holds while those the robot follows (snapped to
    the object) stay on it, though the seen ones drift off, and lets go when they leave."""
    grip = Grip(SETTINGS, BOX, ["robot/a", "robot/b", "robot/c"])
    near, off = _joints({THUMB: 0.005, 1: 0.005}), _joints({THUMB: 0.06, 1: 0.06})
    assert not grip.offsets(off, POSE, 0.05, followed=near).any()  # engaging is the seen's
    assert grip.offsets(near, POSE, 0.05, followed=near).any()
    assert grip.offsets(off, POSE, 0.05, followed=near).any()  # held by the followed ones
    assert not grip.offsets(near, POSE, 0.05, followed=off).any()  # they left: let go


def test_a_close_joint_the_hand_lacks_is_one_line():
    with pytest.raises(TeleopError, match=r"h\.toml: grip\.close names joints .*'b'"):
        Grip(SETTINGS, BOX, ["robot/a"], "h.toml")


def test_the_human_hand_lifts_with_its_grip_and_not_without(tmp_path):
    from estimator.resources import asset_path
    from teleop.run import run

    demo = asset_path("recordings", "demo.npz")
    got = {
        grip: run(
            str(demo),
            "human",
            str(tmp_path / str(grip)),
            video=False,
            source="truth",
            progress=False,
            grip=grip,
        )
        for grip in (True, False)
    }
    assert got[True]["grip_frames"] > 0 and got[False]["grip_frames"] == 0
    assert got[True]["grasp_success"] and not got[False]["grasp_success"]
    # the same hand as the human's, pressing where the human touched
    assert got[True]["contact_frames"]["both"] > 0 and got[True]["contact_distance_mm"] < 15


def test_contact_places_are_compared_in_the_objects_frame():
    from teleop.grip import ContactPlaces

    places = ContactPlaces(BOX)
    half = BOX.meshes[0].bounds[1][0]
    human = _joints({THUMB: 0.005, 1: 0.005})
    places.add(human, POSE, np.empty((0, 3)), POSE)  # the robot touches nothing
    # the simulated object moved and turned a quarter about z: the robot's contact 1 cm from
    # the human's place in the object's own frame
    turned = np.r_[POSE[:3] + [0.3, 0.0, 0.0], np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]
    robot = turned[:3] + [0.0, half, 0.01]  # object +x is world +y after the turn
    places.add(human, POSE, robot[None], turned)
    places.add(_joints({THUMB: 0.05}), POSE, robot[None], turned)  # the human does not touch
    figures = places.figures()
    assert figures["contact_frames"] == {"human": 2, "both": 1}
    assert figures["contact_distance_mm"] == pytest.approx(10.0, abs=0.2)
    # the robot's contact in the object's frame: on its +x face, 1 cm up
    assert figures["robot_contact_point_m"] == pytest.approx([half, 0.0, 0.01], abs=1e-4)


def test_the_level_follows_the_ramp_and_drops_when_the_grip_lets_go():
    grip = Grip(SETTINGS, BOX, ["robot/a", "robot/b", "robot/c"])
    assert grip.level == 0.0
    grip.offsets(_joints({THUMB: 0.005, 1: 0.005}), POSE, 0.05)
    assert grip.level == pytest.approx(0.5)
    grip.hold()
    assert grip.level == pytest.approx(0.5)  # a held frame keeps it
    grip.offsets(_joints({THUMB: 0.005, 1: 0.005}), POSE, 0.05)
    assert grip.level == pytest.approx(1.0)
    grip.offsets(_joints({THUMB: 0.06, 1: 0.06}), POSE, 0.05)
    assert grip.level == 0.0
