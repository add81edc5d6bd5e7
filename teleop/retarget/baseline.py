"""A reference to compare the retargeter with: plain least-squares IK (SciPy), no mink."""

from __future__ import annotations

import mujoco
import numpy as np

from teleop import TeleopError
from teleop.hands import SCALAR_JOINTS
from teleop.retarget.retargeter import Retargeter


def qpos_bounds(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds (nq,) of every qpos: the joint's range where it is limited,
    unbounded where not. Only for models of hinge and slide joints (qpos = qvel coordinates)."""
    if model.nq != model.nv or any(int(t) not in SCALAR_JOINTS for t in model.jnt_type):
        raise TeleopError(
            "the least-squares baseline needs a model of hinge and slide joints "
            f"only (nq {model.nq}, nv {model.nv})"
        )
    lower, upper = np.full(model.nq, -np.inf), np.full(model.nq, np.inf)
    for j in range(model.njnt):
        if model.jnt_limited[j]:
            lower[model.jnt_qposadr[j]], upper[model.jnt_qposadr[j]] = model.jnt_range[j]
    return lower, upper


def least_squares_ik(
    r: Retargeter, q0: np.ndarray, data: mujoco.MjData, bounds: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, int]:
    """Plain least-squares IK towards the position targets ``r``'s tasks hold now (set by
    ``r.stream_targets``): the baseline ``bench`` compares mink with.

    Solves, with ``scipy.optimize.least_squares`` (trust-region reflective, its default
    tolerances),

        min_q  sum_k  w_k^2 |p_k(q) - p*_k|^2   subject to  lower <= q <= upper,

    where p_k are the world positions of the palm site and of the keypoint sites, p*_k the
    wrist task's target position and the keypoint targets, and w_k the same weights mink gives
    them (``wrist_position``, ``fingertip``, ``intermediate``: mink scales each residual row by
    its cost). The Jacobian is MuJoCo's (``mj_jacSite``; d qpos = d qvel for hinge and slide
    joints). No palm orientation, pinch, posture, velocity or collision terms: the IK one
    writes first. Warm-started from ``q0`` (clipped into the bounds); ``data`` is scratch.

    Returns:
        The solution (nq,) and the number of residual evaluations it took.
    """
    from scipy.optimize import least_squares

    model = r.model
    sites = np.r_[r.robot.palm_site, r.keypoints.a]  # (k,)
    target = np.vstack([r.wrist.transform_target_to_world.translation(), r.keypoints.target])
    weight = np.r_[r.settings.wrist_position, r.keypoints.cost[::3]][:, None]  # (k, 1)
    jac = np.zeros((len(sites), 3, model.nv))  # (k, 3, nv)

    def residuals(q: np.ndarray) -> np.ndarray:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        return (weight * (data.site_xpos[sites] - target)).ravel()

    def jacobian(q: np.ndarray) -> np.ndarray:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)  # the dof axes mj_jacSite reads
        for k, s in enumerate(sites):
            mujoco.mj_jacSite(model, data, jac[k], None, int(s))
        return (weight[:, :, None] * jac).reshape(-1, model.nv)

    x0 = np.clip(q0, *bounds)
    solution = least_squares(residuals, x0, jac=jacobian, bounds=bounds, method="trf")
    return solution.x, int(solution.nfev)
