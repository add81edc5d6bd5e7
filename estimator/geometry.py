"""Small geometry on NumPy arrays that both packages share.

- ``quat_from_matrix``: a rotation matrix as MuJoCo's unit quaternion (w, x, y, z).
- ``perpendicular_basis``: two unit vectors that make a right-handed orthonormal frame
  (t1, t2, n) with a unit vector n; the helper axis is world x unless n lies within about
  25 degrees of it (|n_x| >= 0.9), then world y, so that the cross product never degenerates.
- ``sample_indices``: which points of a cloud to keep, for clouds of a fixed size.
"""

from __future__ import annotations

import numpy as np

from estimator.errors import EstimatorError


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (3, 3) (Shepperd's method, MuJoCo's
    ``mju_mat2Quat``)."""
    import mujoco  # here: inference and preprocessing, which use this module, need no MuJoCo

    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(m, dtype=np.float64).reshape(9))
    return quat


def perpendicular_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (t1, t2), each (3,), perpendicular to unit ``n`` and to each other:
    t1 = n x h / |n x h| for a helper axis h (module docstring), t2 = n x t1."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def sample_indices(count: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` indices into ``count`` points: without replacement when there are enough."""
    if count <= 0:
        raise EstimatorError("cannot sample from an empty point cloud")
    return rng.choice(count, size=n, replace=count < n)


__all__ = ["perpendicular_basis", "quat_from_matrix", "sample_indices"]
