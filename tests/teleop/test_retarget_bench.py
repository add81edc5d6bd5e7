"""``python -m teleop.retarget bench``'s wrist figures and mount check: every shipped hand is
mounted to work palm down over the table, and a hand mounted upside down, whose stream follows
it, is caught (``teleop.retarget.bench``)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from teleop import TeleopError
from teleop.hands import PALM_DOWN, hand_names, hands_dir, load_robot, rotation_angle
from teleop.retarget import Retargeter
from teleop.retarget.__main__ import main
from teleop.retarget.bench import (
    MIN_FRAMES,
    MOUNT_ORIENTATION_DEG,
    MOUNT_POSITION_MM,
    bench,
    mount_problem,
)
from teleop.retarget.stream import HumanHand, reference_palm

GOOD_WRIST = {
    "mount_wrist_orientation_error_deg_p95": 3.0,
    "mount_wrist_position_error_mm_p95": 10.0,
}


def _copy(tmp_path, hand: str, old: str, new: str):
    """A copy of a shipped hand's TOML (one read from the installed package, so that it loads
    from anywhere) with one line replaced."""
    text = (hands_dir() / f"{hand}.toml").read_text()
    assert text.count(old) == 1, old
    path = tmp_path / f"{hand}-copy.toml"
    path.write_text(text.replace(old, new))
    return path


def test_the_shipped_hands_include_the_shadow_hand():
    assert hand_names() == ["adroit", "human", "quad16", "shadow"]


@pytest.mark.parametrize("hand", hand_names())
def test_every_shipped_hand_passes_the_mount_check(hand):
    result = bench(hand, frames=MIN_FRAMES)
    assert result["mount_ok"] is True and result["mount_problem"] is None, result
    assert result["reference_palm_error_deg"] < 6.0
    assert 0 < result["mount_wrist_orientation_error_deg_p95"] < MOUNT_ORIENTATION_DEG
    assert 0 < result["mount_wrist_position_error_mm_p95"] < MOUNT_POSITION_MM
    assert result["wrist_position_error_mm"] <= result["wrist_position_error_mm_p95"]
    # the TOML's own weights may let the palm give way to the fingertips, never follow it better
    assert result["wrist_position_error_mm"] >= result["mount_wrist_position_error_mm"] - 1.0


# The shipped mounts turned by pi about the forearm, which points along world +y: palm up.
UPSIDE_DOWN = [
    ("adroit", "euler = [-1.57, 0.0, 3.14]", "euler = [-1.57, 0.0, 0.0]"),  # on its arm
    ("shadow", "euler = [-1.5707963, 0.0, 3.14159265]", "euler = [-1.5707963, 0.0, 0.0]"),
]


@pytest.mark.parametrize("hand, old, new", UPSIDE_DOWN, ids=[u[0] for u in UPSIDE_DOWN])
def test_a_hand_mounted_upside_down_fails_the_mount_check(tmp_path, capsys, hand, old, new):
    path = _copy(tmp_path, hand, old, new)
    frame, _ = reference_palm(load_robot(path))
    assert frame[2, 2] > 0.99  # the palm frame's normal points up
    assert main(["bench", "--hand", str(path), "--frames", str(MIN_FRAMES), "--json"]) == 0
    out, err = capsys.readouterr()
    result = json.loads(out)
    assert result["mount_ok"] is False and result["reference_palm_error_deg"] > 170
    assert (
        "from palm down" in result["mount_problem"] and "[model] euler" in (result["mount_problem"])
    )
    # the stream turns with the reference palm, and the arm or base follows it: only the
    # reference pose tells this mount from a good one
    assert result["mount_wrist_orientation_error_deg_p95"] < MOUNT_ORIENTATION_DEG
    lines = err.strip().splitlines()
    assert lines == [f"warning: {path}: mount check failed: {result['mount_problem']}"]


def test_a_good_mount_prints_no_warning(capsys):
    assert main(["bench", "--hand", "human", "--frames", str(MIN_FRAMES)]) == 0
    out, err = capsys.readouterr()
    assert "mount_ok: True" in out and err == ""


def test_a_palm_that_misses_the_stream_fails():
    robot = load_robot("adroit")
    assert mount_problem(robot, GOOD_WRIST) is None
    bad_turn = {**GOOD_WRIST, "mount_wrist_orientation_error_deg_p95": MOUNT_ORIENTATION_DEG + 1}
    assert re.search(
        r"misses the human palm frame by 11 deg \(p95; at most 10\)", mount_problem(robot, bad_turn)
    )
    bad_reach = {**GOOD_WRIST, "mount_wrist_position_error_mm_p95": MOUNT_POSITION_MM + 5}
    assert "by 35 mm (p95" in mount_problem(robot, bad_reach)


def test_a_palm_mounted_under_the_table_fails(tmp_path):
    path = _copy(tmp_path, "shadow", "pos = [0.0, -0.41, 0.3]", "pos = [0.0, -0.41, -0.3]")
    problem = mount_problem(load_robot(path), GOOD_WRIST)
    assert "is not above the table top" in problem and "[model] pos" in problem


def test_a_bench_needs_one_second_of_stream():
    with pytest.raises(TeleopError, match=f"at least {MIN_FRAMES} frames"):
        bench("adroit", frames=MIN_FRAMES - 1)


def test_wrist_error_is_the_distance_and_angle_between_palm_frames():
    robot = load_robot("human")
    r = Retargeter(robot)
    frame, origin = reference_palm(robot)
    human = HumanHand()
    angles = np.zeros(22)
    joints = human.joints(angles, frame, origin).astype(np.float64)
    r.solve(joints)
    position, angle = r.wrist_error(joints)
    assert position < 1e-3 and np.degrees(angle) < 0.5
    moved = human.joints(angles, frame, origin + [0.0, 0.03, 0.04]).astype(np.float64)
    assert r.wrist_error(moved)[0] == pytest.approx(0.05, abs=1e-3)
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    turned = human.joints(angles, np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ frame, origin)
    assert np.degrees(r.wrist_error(turned.astype(np.float64))[1]) == pytest.approx(20, abs=0.5)


def test_palm_down_is_fingers_along_y_and_the_normal_down():
    assert np.allclose(PALM_DOWN @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(PALM_DOWN @ [0, 0, 1], [0, 0, -1])
    assert np.linalg.det(PALM_DOWN) == pytest.approx(1.0)
    flipped = PALM_DOWN @ np.diag([-1.0, 1.0, -1.0])
    assert np.degrees(rotation_angle(PALM_DOWN, flipped)) == pytest.approx(180.0)
