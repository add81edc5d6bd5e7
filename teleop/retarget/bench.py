"""The figures of ``python -m teleop.retarget bench``: mink's retargeting speed and accuracy on
the natural pose stream (``teleop.retarget.stream``).

``bench --baseline scipy`` also runs ``least_squares_ik`` on the same stream: a plain SciPy
least-squares IK towards the same position targets (same filter, same mapping), solved to its
tolerance each frame from the last frame's solution. ``fingertip_target_error_mm`` (world
distance of the robot fingertips from the targets a solver was given) says how well each met
its targets; ``fingertip_error_mm`` (in the palm frame) also counts a tilted palm, which the
baseline, having no orientation term, trades for positions.

The wrist figures say how far the robot's palm frame is from the human's over the measured
frames: ``wrist_position_error_mm`` (origins' distance) and ``wrist_orientation_error_deg``
(the angle between the frames), mean and ``_p95``; the first ``WRIST_WARMUP`` frames, in which
the palm travels from the reference pose to where the stream starts (up to 5 cm away), are left
out. A bench needs ``MIN_FRAMES`` (one second of stream).

``mount_ok`` checks that the hand, as its TOML mounts it, works where a human hand works, palm
down over the table (``mount_problem``: why not, in one line; the command line also warns on
stderr):

1. at the reference pose (``model.qpos0``: the arm's or the floating base's joints at zero),
   the palm frame is within ``MOUNT_REFERENCE_DEG`` of palm down with the fingers along +y
   (``teleop.hands.PALM_DOWN``; ``reference_palm_error_deg``). The stream moves around the
   reference palm frame and a floating base can turn a hand any way, so this is what catches
   a hand mounted upside down or backwards;
2. the reference palm frame's origin lies above the table top, inside its edges;
3. over the stream (the human palm turned up to 20 degrees about each axis from that
   reference and moved up to 5 cm along each) the robot's palm can follow the human's: solved
   with the default task weights (``teleop.hands.RetargetSettings``: the wrist 10 and 2, the
   fingertips 5, the other keypoints 1), whatever weights the TOML sets, its
   ``mount_wrist_orientation_error_deg_p95`` is at most ``MOUNT_ORIENTATION_DEG`` and its
   ``mount_wrist_position_error_mm_p95`` at most ``MOUNT_POSITION_MM``, which an arm that
   cannot turn or reach as the human does misses. A TOML may weight the wrist lightly on
   purpose, so that the palm gives way and the fingertips land where the human's touched
   (quad16's palm then misses the human's by several centimetres); that is the ``wrist_*``
   figures', not the mount's.
"""

from __future__ import annotations

import time
from dataclasses import replace

import mujoco
import numpy as np

from teleop import TeleopError
from teleop.hands import PALM_DOWN, RetargetSettings, RobotHand, load_robot, rotation_angle
from teleop.retarget.baseline import least_squares_ik, qpos_bounds
from teleop.retarget.retargeter import Retargeter
from teleop.retarget.stream import pose_stream, reference_palm

# The mount check (module docstring). The recordings' palms stay within 35 degrees of palm
# down (``teleop.record_synthetic``); the shipped hands' reference palms are within 5 degrees,
# and on the 600-frame stream, solved with the default task weights, their palms miss the
# human's by at most 3.2 degrees and 18.2 mm (p95; mostly the one-euro filter's lag), where a
# palm that stood still would miss it by up to 35 degrees and 8.7 cm.
MOUNT_REFERENCE_DEG = 30.0
MOUNT_ORIENTATION_DEG = 10.0
MOUNT_POSITION_MM = 30.0
WRIST_WARMUP = 10  # stream frames left out of the wrist figures
MIN_FRAMES = 30


def _coupling_figures(errors_deg: list[np.ndarray], tol_deg: float = 0.5) -> dict:
    """What the measured frames did to the hand's joint couplings (``Retargeter.
    coupling_errors_deg`` per frame): how many couplings there are, the frames where one broke
    by more than ``tol_deg``, and the largest break."""
    e = np.array(errors_deg)  # (frames, couplings)
    broken = int((e > tol_deg).any(axis=1).sum()) if e.size else 0
    return {
        "couplings": int(e.shape[1]) if e.ndim == 2 else 0,
        "coupling_broken_frames": broken,
        "coupling_error_deg_max": round(float(e.max()), 2) if e.size else 0.0,
    }


def _wrist_figures(errors: list[tuple[float, float]]) -> dict:
    """Mean and p95 of the measured frames' ``Retargeter.wrist_error`` (m, rad), in mm and
    degrees."""
    e = np.array(errors).reshape(-1, 2) * [1000.0, 180.0 / np.pi]
    figures = {}
    for k, name in enumerate(("wrist_position_error_mm", "wrist_orientation_error_deg")):
        figures[name] = round(float(e[:, k].mean()), 2)
        figures[f"{name}_p95"] = round(float(np.percentile(e[:, k], 95)), 2)
    return figures


def _mounted(robot: RobotHand) -> RobotHand:
    """``robot`` with the default task weights (the module docstring's third check)."""
    d, s = RetargetSettings(), robot.config.retarget
    weights = {
        k: getattr(d, k)
        for k in ("wrist_position", "wrist_orientation", "fingertip", "intermediate")
    }
    return replace(robot, config=replace(robot.config, retarget=replace(s, **weights)))


def _vector(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:+.2f}" for x in v) + ")"


def mount_problem(robot: RobotHand, wrist: dict) -> str | None:
    """Why ``robot``, as mounted, cannot work palm down over the table (the module docstring's
    three checks; ``wrist``: the ``mount_wrist_...`` figures of its stream), or None."""
    frame, origin = reference_palm(robot)
    off = np.degrees(rotation_angle(frame, PALM_DOWN))
    if off > MOUNT_REFERENCE_DEG:
        return (
            f"at the reference pose the palm faces {_vector(frame[:, 2])} and the fingers "
            f"point {_vector(frame[:, 0])}, {off:.0f} deg from palm down with the fingers "
            f"along +y (at most {MOUNT_REFERENCE_DEG:g}): check [model] euler"
        )
    table = robot.model.geom("table")
    half, top = table.size[:2], table.pos[2] + table.size[2]
    if origin[2] <= top or np.any(np.abs(origin[:2] - table.pos[:2]) > half):
        return (
            f"at the reference pose the palm frame's origin {_vector(origin)} m is not "
            f"above the table top (z > {top:g}, |x|, |y| <= {half[0]:g}, {half[1]:g}): "
            "check [model] pos"
        )
    for key, limit, unit in (
        ("mount_wrist_orientation_error_deg_p95", MOUNT_ORIENTATION_DEG, "deg"),
        ("mount_wrist_position_error_mm_p95", MOUNT_POSITION_MM, "mm"),
    ):
        if wrist[key] > limit:
            return (
                f"over the stream the palm misses the human palm frame by {wrist[key]:g} "
                f"{unit} (p95; at most {limit:g}): the arm or base cannot follow a hand "
                "turning and moving palm down over the table; check [model] pos and euler"
            )
    return None


def _scipy_stream(robot: RobotHand, stream: np.ndarray) -> dict:
    """``least_squares_ik`` over ``stream``, warm-started frame to frame, with the targets of a
    fresh ``Retargeter`` (the same filter and mapping as the mink run) and its measures."""
    r = Retargeter(robot)  # sets targets and measures; its mink solver never runs
    data = mujoco.MjData(r.model)
    bounds = qpos_bounds(r.model)
    r.stream_targets(stream[0], 1 / 30)
    q, _ = least_squares_ik(r, r.model.qpos0, data, bounds)
    times, tips, tip_targets, evaluations, limits, cols = [], [], [], [], 0, 0
    couplings = []
    for k, joints in enumerate(stream[1:]):
        t0 = time.perf_counter()
        r.stream_targets(joints, 1 / 30)
        q, nfev = least_squares_ik(r, q, data, bounds)
        times.append(time.perf_counter() - t0)
        evaluations.append(nfev)
        if k % 5 == 0:  # the frames the mink run measures
            r.configuration.update(q)
            tips.append(r.fingertip_error(joints))
            tip_targets.append(r.fingertip_target_error())
            limits += r.limit_violations()
            cols += r.collisions()
            couplings.append(r.coupling_errors_deg())
    ms = 1000.0 * np.array(times)
    return {
        "solver": "scipy.optimize.least_squares (trf), analytic Jacobian, warm-started",
        "retarget_ms_p50": round(float(np.percentile(ms, 50)), 3),
        "retarget_ms_p95": round(float(np.percentile(ms, 95)), 3),
        "fingertip_error_mm": round(1000 * float(np.mean(tips)), 2),
        "fingertip_target_error_mm": round(1000 * float(np.mean(tip_targets)), 2),
        "evaluations_per_frame": round(float(np.mean(evaluations)), 1),
        "measured_frames": len(tips),
        "joint_limit_violations": limits,
        "self_collisions": cols,
        **_coupling_figures(couplings),
    }


def bench(hand: str, frames: int = 600, seed: int = 0, baseline: str | None = None) -> dict:
    """The figures of ``python -m teleop.retarget bench``; ``baseline="scipy"`` adds those of
    ``least_squares_ik`` on the same stream (``scipy_baseline``) and ``scipy_over_mink_p50``."""
    if baseline not in (None, "scipy"):
        raise TeleopError(f"unknown baseline {baseline!r}; known: scipy")
    if frames < MIN_FRAMES:
        raise TeleopError(
            f"bench needs at least {MIN_FRAMES} frames (one second of stream), got {frames}"
        )
    robot = load_robot(hand)
    stream = pose_stream(robot, frames, seed=seed)
    r, mount = Retargeter(robot), Retargeter(_mounted(robot))
    times, tips, tip_targets, pinches, limits, cols = [], [], [], [], 0, 0
    couplings, wrists, mount_wrists = [], [], []
    r.step(stream[0], 1 / 30)
    mount.step(stream[0], 1 / 30)
    for k, joints in enumerate(stream[1:]):
        t0 = time.perf_counter()
        r.step(joints, 1 / 30)
        times.append(time.perf_counter() - t0)
        mount.step(joints, 1 / 30)
        if k % 5 == 0:  # what the stream delivers, measured outside the timing
            tips.append(r.fingertip_error(joints))
            p = r.pinch_error(joints)
            if p is not None:
                pinches.append(p)
            tip_targets.append(r.fingertip_target_error())
            if k + 1 >= WRIST_WARMUP:  # stream[k + 1]
                wrists.append(r.wrist_error(joints))
                mount_wrists.append(mount.wrist_error(joints))
            limits += r.limit_violations()
            cols += r.collisions()
            couplings.append(r.coupling_errors_deg())
    converged = []
    for joints in stream[::20]:
        r.solve(joints)
        converged.append(r.fingertip_error(joints))
    ms = 1000.0 * np.array(times)
    wrist = _wrist_figures(wrists)
    reference = reference_palm(robot)[0]
    mount_wrist = {f"mount_{k}": v for k, v in _wrist_figures(mount_wrists).items()}
    problem = mount_problem(robot, mount_wrist)
    result = {
        "hand": hand,
        "frames": frames,
        "iterations_per_frame": r.settings.iterations,
        "retarget_ms_p50": round(float(np.percentile(ms, 50)), 3),
        "retarget_ms_p95": round(float(np.percentile(ms, 95)), 3),
        "fingertip_error_mm": round(1000 * float(np.mean(tips)), 2),
        "fingertip_error_mm_converged": round(1000 * float(np.mean(converged)), 2),
        "fingertip_target_error_mm": round(1000 * float(np.mean(tip_targets)), 2),
        "pinch_error_mm": round(1000 * float(np.mean(pinches)), 2) if pinches else None,
        "pinch_frames": len(pinches),
        "measured_frames": len(tips),
        "joint_limit_violations": limits,
        "self_collisions": cols,
        **_coupling_figures(couplings),
        **wrist,
        **mount_wrist,
        "reference_palm_error_deg": round(np.degrees(rotation_angle(reference, PALM_DOWN)), 2),
        "mount_ok": problem is None,
        "mount_problem": problem,
        "scale": round(r.current_scale(stream[0]), 4),
    }
    if baseline == "scipy":
        result["scipy_baseline"] = _scipy_stream(robot, stream)
        result["scipy_over_mink_p50"] = round(
            result["scipy_baseline"]["retarget_ms_p50"] / result["retarget_ms_p50"], 2
        )
    return result
