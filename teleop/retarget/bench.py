"""The figures of ``python -m teleop.retarget bench``: mink's retargeting speed and accuracy on
the natural pose stream (``teleop.retarget.stream``).

``bench --baseline scipy`` also runs ``least_squares_ik`` on the same stream: a plain SciPy
least-squares IK towards the same position targets (same filter, same mapping), solved to its
tolerance each frame from the last frame's solution. ``fingertip_target_error_mm`` (world
distance of the robot fingertips from the targets a solver was given) says how well each met
its targets; ``fingertip_error_mm`` (in the palm frame) also counts a tilted palm, which the
baseline, having no orientation term, trades for positions.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from teleop import TeleopError
from teleop.hands import RobotHand, load_robot
from teleop.retarget.baseline import least_squares_ik, qpos_bounds
from teleop.retarget.retargeter import Retargeter
from teleop.retarget.stream import pose_stream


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
    robot = load_robot(hand)
    stream = pose_stream(robot, frames, seed=seed)
    r = Retargeter(robot)
    times, tips, tip_targets, pinches, limits, cols = [], [], [], [], 0, 0
    couplings = []
    r.step(stream[0], 1 / 30)
    for k, joints in enumerate(stream[1:]):
        t0 = time.perf_counter()
        r.step(joints, 1 / 30)
        times.append(time.perf_counter() - t0)
        if k % 5 == 0:  # what the stream delivers, measured outside the timing
            tips.append(r.fingertip_error(joints))
            p = r.pinch_error(joints)
            if p is not None:
                pinches.append(p)
            tip_targets.append(r.fingertip_target_error())
            limits += r.limit_violations()
            cols += r.collisions()
            couplings.append(r.coupling_errors_deg())
    converged = []
    for joints in stream[::20]:
        r.solve(joints)
        converged.append(r.fingertip_error(joints))
    ms = 1000.0 * np.array(times)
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
        "scale": round(r.current_scale(stream[0]), 4),
    }
    if baseline == "scipy":
        result["scipy_baseline"] = _scipy_stream(robot, stream)
        result["scipy_over_mink_p50"] = round(
            result["scipy_baseline"]["retarget_ms_p50"] / result["retarget_ms_p50"], 2
        )
    return result
