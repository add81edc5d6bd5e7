import mujoco
import numpy as np
import pytest

from estimator.objects import ObjectLibrary, procedural_object
from estimator.shards import list_shards
from estimator.synth.generate import generate, make_sampler
from estimator.synth.grasp import GraspConfig, GraspSimulator
from estimator.synth.hand import HandModel, HandShape
from estimator.synth.sampler import GenerateConfig, sample_rng

from .test_generate import _surface_distance


@pytest.fixture(scope="module")
def samples():
    config = GenerateConfig(kind="interacting", count=3, noise=False)
    with make_sampler(config) as sampler:
        names = sampler.names
        return [sampler.sample(sample_rng(0, 0, i)) for i in range(3)], names


def _object_distance(points, obj, pose):
    """Distance of camera-frame points to the surface of the object at ``pose``."""
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, pose[3:].astype(np.float64))
    local = (points - pose[:3]) @ rot.reshape(3, 3)  # into the object frame
    per_part = np.stack([(local @ pl[:, :3].T + pl[:, 3]).max(axis=1) for pl in obj.planes])
    return np.abs(per_part.min(axis=0))


def test_samples_hold_their_object_without_penetration(samples):
    rows, _ = samples
    for s in rows:
        assert s["penetration"] < 0.002
        assert s["contacts"] >= 2
        assert s["points"].shape == s["clean_points"].shape == (1024, 3)


def test_points_lie_on_the_hand_or_the_object_as_labelled(samples):
    rows, names = samples
    lib = ObjectLibrary.procedural()
    hand = HandModel()
    for s in rows:
        hand.set_shape(HandShape.from_array(s["shape"]))
        hand.set_pose(s["angles"], s["wrist_pose"][:3], s["wrist_pose"][3:])
        np.testing.assert_allclose(hand.keypoints(), s["joints"], atol=1e-5)
        assert np.abs(_surface_distance(s["clean_points"], hand)).max() < 1.5e-3
        obj = lib.get(names[s["object_id"]])
        on_hand = np.abs(_surface_distance(s["points"], hand))
        on_obj = _object_distance(s["points"], obj, s["object_pose"])
        labelled_obj = s["is_object"]
        assert np.all(np.minimum(on_hand, on_obj) < 1.5e-3)
        assert np.all(on_obj[labelled_obj] < 1.5e-3)
        assert np.mean(on_hand[~labelled_obj] < 1.5e-3) > 0.99
        # the object touches the hand
        surface = obj.surface_points(600, np.random.default_rng(0))
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, s["object_pose"][3:].astype(np.float64))
        world = surface @ rot.reshape(3, 3).T + s["object_pose"][:3]
        assert _surface_distance(world, hand).min() < 2e-3


def test_grasp_simulator_holds_a_ball_and_drops_it_under_too_much_gravity():
    ball = procedural_object("sphere", 0)
    held = [
        GraspSimulator().grasp(ball, HandShape(), np.random.default_rng(k), family="spherical")[0]
        for k in range(4)
    ]
    assert any(r.held for r in held)
    good = next(r for r in held if r.held)
    assert good.slip < 0.02 and good.penetration < 0.002 and good.contacts >= 2
    heavy = GraspSimulator(GraspConfig(gravity=2000.0))
    dropped = [
        heavy.grasp(ball, HandShape(), np.random.default_rng(k), family="spherical")[0]
        for k in range(4)
    ]
    assert not any(r.held for r in dropped)
    assert all("slipped" in r.reason for r in dropped if r.reason.startswith("object"))


def test_interacting_shards_do_not_depend_on_workers(tmp_path):
    config = GenerateConfig(kind="interacting", count=4, shard_size=2, seed=3)
    generate(config, tmp_path / "one", workers=1, progress=False)
    generate(config, tmp_path / "two", workers=2, progress=False)
    one = {p.name: p.read_bytes() for p in list_shards(tmp_path / "one")}
    two = {p.name: p.read_bytes() for p in list_shards(tmp_path / "two")}
    assert len(one) == 2 and one == two


def test_test_split_objects_only(tmp_path):
    config = GenerateConfig(kind="interacting", count=2, split="test", seed=1)
    with make_sampler(config) as sampler:
        s = sampler.sample(sample_rng(1, 0, 0))
        assert sampler.library.get(sampler.names[s["object_id"]]).split == "test"


def test_a_table_under_the_object_stops_the_fingers_that_would_close_under_it(tmp_path):
    import trimesh

    from estimator.objects import load_object

    trimesh.creation.box((0.06, 0.08, 0.025)).export(tmp_path / "slab.stl")
    slab = load_object(None, tmp_path / "slab.stl")
    up = np.array([0.0, 0.0, -1.0])  # the palm faces down onto the slab lying flat
    hand, sim = HandModel(), GraspSimulator()

    def below_the_slab(table) -> float:
        """How far (m) the lowest finger capsule reaches past the slab's underside."""
        result, scene = sim.grasp(
            slab,
            HandShape(),
            np.random.default_rng(0),
            "spherical",
            rotation=np.eye(3),
            table=table,
        )
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, result.object_pose[3:])
        underside = (scene.object_vertices @ rot.reshape(3, 3).T + result.object_pose[:3]) @ up
        hand.set_pose(result.angles)
        start, end, radius = hand.capsules_world()
        return float(underside.min() - (np.minimum(start @ up, end @ up) - radius).min())

    assert below_the_slab(None) > 0.02  # the fingers wrap under a slab in the air
    assert below_the_slab(up) < 0.002  # on a table they stop on it
