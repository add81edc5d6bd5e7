"""The couplings a robot hand's MJCF declares between its joints, as a mink limit.

A fixed tendon whose length ``L(q) = sum_i c_i q_i`` is limited to ``[lo, hi]`` couples its
joints: Adroit's (and the Shadow hand's) ``T_FFJ1c`` holds ``0.00705 q_FFJ0 - 0.00805 q_FFJ1``
within +-1 mm, so the distal joint follows the middle one as a human finger's DIP follows its
PIP. The simulator enforces such a limit as a constraint; an IK that ignores it commands joint
targets the tendon will not let the servos reach, and the fingertip lands elsewhere than the IK
put it. ``TendonLimit`` gives the IK the same inequality, linearised like mink's
``ConfigurationLimit`` (exact here: ``L`` is linear in ``q``):

    -gain (L(q) - lo) <= c . dq <= gain (hi - L(q))

Only tendons that can bind are kept: one whose range holds every configuration of its joints'
ranges adds no row.
"""

from __future__ import annotations

from typing import NamedTuple

import mink
import mujoco
import numpy as np

_JOINT_WRAP = int(mujoco.mjtWrap.mjWRAP_JOINT)


class Coupling(NamedTuple):
    """One limited fixed tendon: ``lo <= coef . q[qpos] <= hi``."""

    name: str
    qpos: np.ndarray  # (k,) qpos addresses of its joints
    dofs: np.ndarray  # (k,) dof addresses of the same joints
    coef: np.ndarray  # (k,) metres of tendon per radian (or metre) of each joint
    lo: float
    hi: float


def couplings(model: mujoco.MjModel) -> list[Coupling]:
    """The limited fixed tendons of ``model`` that its joint ranges do not already satisfy."""
    out = []
    for t in range(model.ntendon):
        adr, num = int(model.tendon_adr[t]), int(model.tendon_num[t])
        if not model.tendon_limited[t] or num == 0:
            continue
        wraps = range(adr, adr + num)
        if any(int(model.wrap_type[w]) != _JOINT_WRAP for w in wraps):
            continue  # a spatial tendon: its length is not linear in q
        joints = np.array([model.wrap_objid[w] for w in wraps])
        coef = np.array([model.wrap_prm[w] for w in wraps], dtype=np.float64)
        lo, hi = (float(v) for v in model.tendon_range[t])
        ranges = np.where(
            model.jnt_limited[joints, None], model.jnt_range[joints], [-np.inf, np.inf]
        )
        ends = coef[:, None] * ranges  # each joint's contribution at its two limits
        with np.errstate(invalid="ignore"):
            reach = np.nansum(ends.min(axis=1)), np.nansum(ends.max(axis=1))
        if lo <= reach[0] and reach[1] <= hi:
            continue  # holds everywhere in the joints' box: it never binds
        out.append(
            Coupling(
                mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TENDON, t) or str(t),
                model.jnt_qposadr[joints].copy(),
                model.jnt_dofadr[joints].copy(),
                coef,
                lo,
                hi,
            )
        )
    return out


def tendon_lengths(coupled: list[Coupling], qpos: np.ndarray) -> np.ndarray:
    """(n,) each coupling's tendon length (m) at ``qpos``: ``coef . q``."""
    return np.array([c.coef @ qpos[c.qpos] for c in coupled])


def coupling_violation(coupled: list[Coupling], qpos: np.ndarray) -> np.ndarray:
    """(n,) how far (tendon metres) each coupling's length lies outside its range at ``qpos``
    (0 where it holds)."""
    length = tendon_lengths(coupled, qpos)
    lo = np.array([c.lo for c in coupled])
    hi = np.array([c.hi for c in coupled])
    return np.maximum(0.0, np.maximum(lo - length, length - hi)) if coupled else np.zeros(0)


def fill_coupled(model: mujoco.MjModel, qpos: np.ndarray, driven: np.ndarray) -> np.ndarray:
    """``qpos`` with each joint that no servo drives (its qpos address not in ``driven``) and
    that one coupling ties to driven joints set where that coupling holds it: its tendon at
    the middle of its range, within the joint's own range. Shadow's distal joints (J0) have
    no servo and follow the middle ones (J1) through ``T_*J1c``: a state that names only the
    driven joints leaves them straight, into whatever the finger holds."""
    out = np.array(qpos, dtype=np.float64)
    driven = set(int(a) for a in driven)
    for c in couplings(model):
        free = [i for i, a in enumerate(c.qpos) if int(a) not in driven]
        if len(free) != 1 or abs(c.coef[free[0]]) < 1e-12:
            continue
        i = free[0]
        rest = sum(c.coef[k] * out[c.qpos[k]] for k in range(len(c.qpos)) if k != i)
        q = (0.5 * (c.lo + c.hi) - rest) / c.coef[i]
        joint = int(np.flatnonzero(model.jnt_qposadr == c.qpos[i])[0])
        if model.jnt_limited[joint]:
            q = float(np.clip(q, *model.jnt_range[joint]))
        out[c.qpos[i]] = q
    return out


class TendonLimit(mink.Limit):
    """mink inequality rows keeping every binding fixed tendon of ``model`` in its range.

    Args:
        model: the IK's model.
        gain: share in (0, 1] of the remaining range a step may close, as in mink's
            ``ConfigurationLimit``.
    """

    def __init__(self, model: mujoco.MjModel, gain: float = 0.95):
        if not 0.0 < gain <= 1.0:
            raise ValueError(f"TendonLimit gain must be in (0, 1], not {gain}")
        self.couplings = couplings(model)
        self.gain = gain
        n = len(self.couplings)
        self._G = np.zeros((2 * n, model.nv))  # (2n, nv): upper rows, then lower rows
        for i, c in enumerate(self.couplings):
            self._G[i, c.dofs] = c.coef
            self._G[n + i, c.dofs] = -c.coef
        self._lo = np.array([c.lo for c in self.couplings])
        self._hi = np.array([c.hi for c in self.couplings])

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        del dt  # position limits do not depend on the step's duration
        if not self.couplings:
            return mink.Constraint()
        length = tendon_lengths(self.couplings, configuration.q)
        h = np.concatenate([self.gain * (self._hi - length), self.gain * (length - self._lo)])
        return mink.Constraint(G=self._G, h=h)


__all__ = ["Coupling", "TendonLimit", "coupling_violation", "couplings", "tendon_lengths"]
