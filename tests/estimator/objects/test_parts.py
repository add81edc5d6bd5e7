import numpy as np
import pytest

from estimator.objects import procedural_object


@pytest.mark.parametrize("category", ["mug", "box", "composite", "ring"])
def test_surface_points_lie_on_the_union_surface(category):
    obj = procedural_object(category, 2)
    points = obj.surface_points(400, np.random.default_rng(0))
    # convex parts: max over a part's face planes is the signed distance outside it and a
    # lower bound on depth inside; on the union surface: inside no part, on some part.
    per_part = np.stack([(points @ pl[:, :3].T + pl[:, 3]).max(axis=1) for pl in obj.planes])
    assert np.all(per_part > -1e-3)  # not buried inside any part
    assert np.abs(per_part).min(axis=0).max() < 1e-3
