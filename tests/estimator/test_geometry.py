import mujoco
import numpy as np
import pytest

from estimator.errors import EstimatorError
from estimator.geometry import perpendicular_basis, quat_from_matrix, sample_indices


def _matrix(quat: np.ndarray) -> np.ndarray:
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


def test_quat_from_matrix_inverts_mujocos_quat2mat_up_to_sign():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        got = quat_from_matrix(_matrix(q))
        assert got.shape == (4,) and abs(np.linalg.norm(got) - 1) < 1e-12
        np.testing.assert_allclose(got * np.sign(got @ q), q, atol=1e-12)
        np.testing.assert_allclose(_matrix(got), _matrix(q), atol=1e-12)
    np.testing.assert_array_equal(quat_from_matrix(np.eye(3)), [1.0, 0.0, 0.0, 0.0])
    # a half turn about x, as (w, x, y, z); integer and non-contiguous inputs are accepted
    half_turn = np.diag([1, -1, -1])
    np.testing.assert_allclose(quat_from_matrix(half_turn), [0.0, 1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_array_equal(quat_from_matrix(np.eye(6)[::2, ::2]), [1.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize(
    "n",
    [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, -1.0],
        [0.9, np.sqrt(1 - 0.81), 0.0],
        [-0.95, 0.0, np.sqrt(1 - 0.9025)],
    ],
)
def test_perpendicular_basis_is_a_right_handed_frame_with_n(n):
    n = np.asarray(n)
    t1, t2 = perpendicular_basis(n)
    frame = np.column_stack([t1, t2, n])
    np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
    assert np.linalg.det(frame) == pytest.approx(1.0)


def test_perpendicular_basis_of_random_directions():
    rng = np.random.default_rng(1)
    for n in rng.normal(size=(100, 3)):
        n /= np.linalg.norm(n)
        t1, t2 = perpendicular_basis(n)
        np.testing.assert_allclose([t1 @ n, t2 @ n, t1 @ t2], 0, atol=1e-12)
        np.testing.assert_allclose(np.cross(t1, t2), n, atol=1e-12)


def test_sample_indices_repeat_points_only_when_too_few():
    rng = np.random.default_rng(0)
    picked = sample_indices(10, 6, rng)
    assert picked.shape == (6,) and len(set(picked.tolist())) == 6 and picked.max() < 10
    picked = sample_indices(3, 8, rng)
    assert picked.shape == (8,) and set(picked.tolist()) <= {0, 1, 2}
    with pytest.raises(EstimatorError, match="empty point cloud"):
        sample_indices(0, 4, rng)
