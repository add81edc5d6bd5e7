import numpy as np
import pytest
import torch

from estimator.camera import SYNTHHANDS
from estimator.errors import EstimatorError
from estimator.preprocess import (
    UNITS_PER_METRE,
    CropConfig,
    canonical_frame,
    canonical_frames,
    crop_box,
    find_hand_center,
    hand_points,
    normalize,
)


def _scene_depth():
    """A 'hand' blob (a 6 cm ball at 0.5 m) in front of a wall at 1.2 m."""
    K = SYNTHHANDS
    v, u = np.mgrid[0 : K.height, 0 : K.width]
    rays = K.pixel_rays(u, v)
    depth = np.full((K.height, K.width), 1.2, dtype=np.float32)
    centre = np.array([0.08, 0.05, 0.5])
    # ray-sphere intersection
    d = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    b = d @ centre
    disc = b**2 - (centre @ centre - 0.06**2)
    hit = disc > 0
    t = b - np.sqrt(np.where(hit, disc, 0))
    depth[hit] = (t * d[..., 2])[hit]
    return depth, centre


def test_nearest_blob_is_found_and_cropped():
    depth, centre = _scene_depth()
    found = hand_points(depth, SYNTHHANDS)
    everything = SYNTHHANDS.backproject(depth)
    blob = everything[everything[:, 2] < 1.0]
    # the centroid of what the camera sees of the blob (its near side)
    assert np.linalg.norm(found.center - blob.mean(axis=0)) < 0.003
    assert np.linalg.norm(found.center - centre) < 0.06
    assert np.all(found.points[:, 2] < 0.6)  # the wall is cut away
    assert len(found.points) > 1000


def test_given_centre_is_used_as_is():
    depth, centre = _scene_depth()
    given = hand_points(depth, SYNTHHANDS, center=centre)
    np.testing.assert_allclose(given.center, centre)
    inside = crop_box(SYNTHHANDS.backproject(depth), centre, CropConfig().half_extent)
    assert len(given.points) == len(inside)


def test_no_hand_is_a_clear_error():
    with pytest.raises(EstimatorError, match="no hand in view"):
        hand_points(np.zeros((SYNTHHANDS.height, SYNTHHANDS.width), np.float32), SYNTHHANDS)
    depth, _ = _scene_depth()
    with pytest.raises(EstimatorError, match="no hand in view"):
        hand_points(depth, SYNTHHANDS, center=[5.0, 5.0, 5.0])
    with pytest.raises(EstimatorError, match="depth image"):
        hand_points(depth[:10], SYNTHHANDS)
    assert find_hand_center(np.zeros((3, 3), np.float32)) is None


def test_normalize_round_trips_and_canonicalises():
    rng = np.random.default_rng(0)
    points = rng.normal([0.2, -0.1, 0.6], 0.03, (2000, 3)).astype(np.float32)
    cloud = normalize(points, 900, rng)
    assert cloud.points.shape == (900, 3) and cloud.points.dtype == np.float32
    np.testing.assert_allclose(cloud.points.mean(axis=0), 0, atol=1e-4)
    # decimetres: a 3 cm spread becomes 0.3
    assert 0.2 < cloud.points.std() < 0.4
    back = cloud.to_camera(cloud.points)
    network = UNITS_PER_METRE * (back - cloud.centroid) @ cloud.rotation.T  # the docstring's map
    np.testing.assert_allclose(network, cloud.points, atol=1e-5)
    # the centroid's viewing ray becomes the camera axis
    r = cloud.rotation
    ray = cloud.centroid / np.linalg.norm(cloud.centroid)
    np.testing.assert_allclose(r @ ray, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert UNITS_PER_METRE == 10.0


def test_normalize_is_the_same_for_any_roll_about_the_viewing_ray():
    rng = np.random.default_rng(2)
    pts = rng.normal(size=(600, 3)) * [0.05, 0.02, 0.01] + [0.1, 0.05, 0.5]
    pts[:60, 0] += 0.06  # asymmetric, so the sign of the principal direction is defined
    a = normalize(pts.astype(np.float32))
    c = pts.mean(axis=0)
    d = c / np.linalg.norm(c)
    k = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
    for angle in (0.4, 2.0, -2.9):
        r = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
        b = normalize(((pts - c) @ r.T + c).astype(np.float32))
        np.testing.assert_allclose(a.points, b.points, atol=1e-5)


def test_one_cloud_has_the_batched_frame():
    """A single cloud's frame (numpy) is the batch's (torch), and the network's input is the
    same to the last float32 bit."""
    rng = np.random.default_rng(3)
    clouds = rng.normal(size=(6, 500, 3)) * [0.05, 0.03, 0.02] + [0.15, -0.1, 0.55]
    clouds[:3, :50, 1] -= 0.05  # some clouds lopsided the other way along their principal axis
    clouds = clouds.astype(np.float32)
    centroids, rotations = canonical_frames(torch.from_numpy(clouds).double())
    for cloud, c, r in zip(clouds, centroids.numpy(), rotations.numpy(), strict=True):
        one_c, one_r = canonical_frame(cloud)
        np.testing.assert_allclose(one_c, c, rtol=0, atol=1e-14)
        np.testing.assert_allclose(one_r, r, rtol=0, atol=1e-13)
        batch = (UNITS_PER_METRE * (cloud - c) @ r.T).astype(np.float32)
        assert np.array_equal(normalize(cloud).points, batch)
        single = canonical_frames(torch.from_numpy(cloud[None]))  # its own path: the same
        np.testing.assert_allclose(single[1][0].numpy(), r, atol=1e-6)


def test_normalize_samples_with_replacement_only_when_short():
    rng = np.random.default_rng(1)
    few = rng.normal(size=(100, 3)).astype(np.float32) + [0, 0, 1]
    assert normalize(few, 625, rng).points.shape == (625, 3)
    many = rng.normal(size=(700, 3)).astype(np.float32) + [0, 0, 1]
    cloud = normalize(many, 625, rng, canonical=False)
    assert len(np.unique(cloud.points, axis=0)) == 625
    with pytest.raises(EstimatorError):
        normalize(np.zeros((0, 3)), 10, rng)
