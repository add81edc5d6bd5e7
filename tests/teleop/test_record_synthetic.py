"""The synthetic recordings' world: objects set down only where they rest."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.geometry import quat_from_matrix
from estimator.objects import load_object
from teleop.record_synthetic import REST_POSES, _rests


def _set_down(obj, rest: np.ndarray):
    verts = np.concatenate([m.vertices for m in obj.meshes]) @ rest.T
    return np.array([0.0, 0.0, 0.001 - verts[:, 2].min()]), quat_from_matrix(rest)


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("ellipsoid_004", [False, False, True]),  # on its tip or edge it falls; flat it rests
        ("ring_021", [True, False, False]),  # flat it rests; on its rim it falls
        ("sphere_031", [True, True, True]),  # a ball rolls at a push but does not fall
    ],
)
def test_an_object_rests_only_where_a_nudge_does_not_make_it_fall(name, expected):
    obj = load_object(name, None)
    assert [_rests(obj, *_set_down(obj, rest), seconds=3.7) for rest in REST_POSES] == expected
