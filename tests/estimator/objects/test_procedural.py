import mujoco
import numpy as np
import pytest

from estimator.objects import (
    CATEGORIES,
    TEST_CATEGORIES,
    ObjectLibrary,
    procedural_object,
    procedural_split,
)


@pytest.fixture(scope="module")
def library():
    return ObjectLibrary.procedural()


def test_the_test_split_shares_no_object_or_held_out_category_with_train(library):
    train, test = set(library.names("train")), set(library.names("test"))
    assert train and test and not train & test
    assert len(train) + len(test) == len(library)
    assert not TEST_CATEGORIES & set(library.categories("train"))
    assert TEST_CATEGORIES <= set(library.categories("test"))
    # unseen instances of the training categories are in the test split too
    assert set(library.categories("train")) <= set(library.categories("test"))
    # fixed: the same objects on every call
    a, b = procedural_object("mug", 3), procedural_object("mug", 3)
    assert [p.pos for p in a.parts] == [p.pos for p in b.parts]


@pytest.mark.parametrize("category", CATEGORIES)
def test_every_category_makes_graspable_objects_that_compile(category):
    for instance in (0, 1):
        obj = procedural_object(category, instance)
        assert 0.03 <= obj.extents.max() <= 0.20, obj.extents
        np.testing.assert_allclose(
            0.5
            * (
                np.min([m.bounds[0] for m in obj.meshes], 0)
                + np.max([m.bounds[1] for m in obj.meshes], 0)
            ),
            0,
            atol=1e-9,
        )
        spec = mujoco.MjSpec()
        obj.add_to_spec(spec)
        model = spec.compile()
        assert model.ngeom == len(obj.parts)


def test_one_split_rule_for_the_library_and_its_objects(library):
    def rule(name):
        category, instance = name.rsplit("_", 1)
        return procedural_split(category, int(instance))

    assert library.names("test") == [n for n in library.names() if rule(n) == "test"]
    assert procedural_object("box", 4).split == procedural_object("bowl", 0).split == "test"
    assert procedural_object("box", 3).split == "train"
