"""A mink task on many robot sites at once: their world positions (or differences of two) towards
targets."""

from __future__ import annotations

import mink
import mujoco
import numpy as np


class KeypointTask(mink.Task):
    """World positions of robot sites, or of differences ``site_a - site_b``, towards targets.

    One task for all keypoints: one error vector and one Jacobian, instead of one 6-D frame
    task each. ``set_targets`` sets the targets (k, 3) and per-row weights (k,).
    """

    def __init__(self, model: mujoco.MjModel, sites_a, sites_b=None):
        self.a = np.asarray(sites_a, dtype=int)
        self.b = np.full_like(self.a, -1) if sites_b is None else np.asarray(sites_b, dtype=int)
        k = len(self.a)
        super().__init__(cost=np.ones(3 * k))
        self.target = np.zeros((k, 3))
        self._unique = np.unique(np.concatenate([self.a, self.b[self.b >= 0]]))
        row = {int(s): i for i, s in enumerate(self._unique)}
        self._rows_a = np.array([row[int(s)] for s in self.a])
        self._has_b = self.b >= 0
        self._rows_b = np.array([row[int(s)] for s in self.b[self._has_b]], dtype=int)
        self._jac = np.zeros((len(self._unique), 3, model.nv))

    def set_targets(self, target: np.ndarray, weights: np.ndarray) -> None:
        self.target[:] = target
        self.cost = np.repeat(np.asarray(weights, dtype=np.float64), 3)

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        p = configuration.data.site_xpos
        e = p[self.a] - self.target
        e[self._has_b] -= p[self.b[self._has_b]]
        return e.ravel()

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        m, d = configuration.model, configuration.data
        for i, s in enumerate(self._unique):
            mujoco.mj_jacSite(m, d, self._jac[i], None, int(s))
        jac = self._jac[self._rows_a]
        jac[self._has_b] -= self._jac[self._rows_b]
        return jac.reshape(-1, m.nv)
