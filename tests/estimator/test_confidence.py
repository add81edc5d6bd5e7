"""``estimator.infer.confidence_of``: how well an estimate explains the points the camera saw."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.infer import CONFIDENCE_SCALE, TIP_WEIGHT, confidence_of


def _hand(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-0.05, 0.05, (300, 3))


def test_an_estimate_that_explains_every_point_reads_one():
    points = _hand()
    assert confidence_of(points, points, points[:5]) == pytest.approx(1.0)


def test_fingertips_away_from_every_seen_point_lower_it_by_their_weight():
    points = _hand()
    away = points[:5] + np.array([0.0, 0.0, 1.0])  # 1 m from the cloud, all beyond it in z
    gap = np.linalg.norm(away[:, None] - points[None], axis=2).min(axis=1).mean()
    assert confidence_of(points, points, away) == pytest.approx(
        np.exp(-TIP_WEIGHT * gap / CONFIDENCE_SCALE)
    )


def test_points_no_reconstructed_hand_explains_lower_it():
    hand = _hand()
    seen = np.vstack([hand, hand[:100] + np.array([0.0, 0.08, 0.0])])  # an object beside it
    clean = confidence_of(hand, hand, hand[:5])
    assert confidence_of(seen, hand, hand[:5]) < 0.8 * clean
