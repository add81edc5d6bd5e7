"""Hand-object separation on depth scenes with known surfaces: an object beside or behind the
hand goes, a surface sloping away stays whole, too little kept keeps the crop."""

from __future__ import annotations

import numpy as np

from estimator.camera import Intrinsics
from estimator.preprocess import hand_points
from estimator.separation import (
    SEPARATIONS,
    Separation,
    attach_edges,
    near_seeds,
    occluding_edges,
    separate,
)

K = Intrinsics(fx=120.0, fy=120.0, cx=39.5, cy=29.5, width=80, height=60)


def _scene():
    """A 'hand' plate at 0.45 m (columns 20-39) and an 'object' at 0.52 m right beside it in
    the image (columns 40-54): touching pixels, 7 cm apart in depth; nothing else."""
    depth = np.zeros((K.height, K.width), np.float32)
    depth[15:45, 20:40] = 0.45
    depth[20:40, 40:55] = 0.52
    return depth


def _hand_seed(depth):
    return K.backproject(np.where(np.arange(K.width)[None] == 30, depth, 0))[:3]


def test_the_far_side_of_a_depth_jump_is_the_occluding_edge():
    z = np.array([[0.45, 0.45, 0.52, 0.52]], np.float32)
    np.testing.assert_array_equal(occluding_edges(z, K.fx, 4.0, 0.005), [[0, 0, 1, 0]])
    assert not occluding_edges(np.where(z > 0.5, 0, z), K.fx, 4.0, 0.005).any()  # no reading


def test_the_pixels_behind_an_edge_rejoin_their_own_surface():
    from scipy import ndimage

    z = np.array([[0.45, 0.45, 0.40, 0.40, 0.45, 0.45, 0.0, 0.6]], np.float32)  # a finger
    edges = occluding_edges(z, K.fx, 4.0, 0.005)
    np.testing.assert_array_equal(edges, [[0, 1, 0, 0, 1, 0, 0, 0]])  # the palm beside it
    labels, _ = ndimage.label((z > 0) & ~edges)
    np.testing.assert_array_equal(labels, [[1, 0, 2, 2, 0, 3, 0, 4]])
    attached = attach_edges(labels, z, K.fx, 4.0, 0.005)
    np.testing.assert_array_equal(attached, [[1, 1, 2, 2, 3, 3, 0, 4]])


def test_an_object_beside_the_hand_is_cut_off_and_the_hand_kept():
    depth = _scene()
    found = hand_points(depth, K, center=np.array([0.0, 0.0, 0.48]))
    assert (found.points[:, 2] > 0.5).sum() == 20 * 15  # the crop holds the object
    kept = separate(found, _hand_seed(depth), K)
    assert np.allclose(kept.points[:, 2], 0.45)
    assert len(kept.points) == 30 * 20  # all of the hand
    assert (kept.pixels[:, 1] < 40).all() and len(kept.pixels) == len(kept.points)


def test_a_surface_sloping_away_stays_whole():
    # depth grows 2 pixel widths per pixel to the right: a plane about 63 degrees off the view
    depth = np.zeros((K.height, K.width), np.float32)
    cols = np.arange(20, 40)
    depth[10:50, 20:40] = 0.45 * (1 + 2 / K.fx) ** (cols - 20)
    found = hand_points(depth, K, center=np.array([0.0, 0.0, 0.53]))
    kept = separate(found, _hand_seed(depth), K)
    assert len(kept.points) == len(found.points) == 40 * 20
    # at 1.5 pixel widths every step is a jump: all but the nearest column are far sides
    assert occluding_edges(depth[10:50, 20:40], K.fx, 1.5, 0.0).sum() == 40 * 19


def test_a_blob_apart_in_the_image_goes_whatever_its_depth():
    depth = _scene()
    depth[20:40, 40:55] = 0.0
    depth[20:40, 45:55] = 0.45  # as near as the hand, five empty columns away
    found = hand_points(depth, K, center=np.array([0.0, 0.0, 0.45]))
    kept = separate(found, _hand_seed(depth), K)
    assert len(kept.points) == 30 * 20


def test_too_little_kept_keeps_the_crop():
    depth = _scene()
    found = hand_points(depth, K, center=np.array([0.0, 0.0, 0.48]))
    nowhere = np.array([[0.0, 0.0, 2.0]])
    assert separate(found, nowhere, K) is found
    few = Separation(min_kept=0.9)  # the hand is 600 of the crop's 900 points
    assert separate(found, _hand_seed(depth), K, few) is found


def test_near_seeds_is_a_ball_around_each_seed():
    points = np.array([[0, 0, 0], [0.029, 0, 0], [0.031, 0, 0], [1, 1, 1.02]], np.float32)
    seeds = np.array([[0, 0, 0], [1, 1, 1]])
    np.testing.assert_array_equal(near_seeds(points, seeds, 0.03), [0, 1, 3])


def test_named_settings_include_none_and_grow():
    assert SEPARATIONS["none"] is None and SEPARATIONS["grow"] == Separation()
    assert all(isinstance(s, Separation) for k, s in SEPARATIONS.items() if k != "none")
