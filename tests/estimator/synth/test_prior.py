import numpy as np
import pytest

from estimator.errors import EstimatorError
from estimator.synth.hand import HAND_JOINT_NAMES, JOINT_LIMITS, HandModel, HandShape
from estimator.synth.prior import (
    FAMILY_NAMES,
    GRASP_FAMILIES,
    REACH_STARTS,
    PosePrior,
    family_angles,
)


@pytest.fixture(scope="module")
def samples():
    hand = HandModel()
    prior = PosePrior()
    rng = np.random.default_rng(0)
    out = []
    for _ in range(300):
        hand.set_shape(HandShape.sample(rng))
        out.append((prior.sample(rng, hand), hand.self_penetration()))
    return out


def test_samples_stay_inside_the_joint_limits(samples):
    angles = np.array([s.angles for s, _ in samples])
    assert np.all(angles >= JOINT_LIMITS[:, 0] - 1e-12)
    assert np.all(angles <= JOINT_LIMITS[:, 1] + 1e-12)


def test_accepted_samples_do_not_self_penetrate(samples):
    assert max(p for _, p in samples) <= PosePrior().max_penetration


def test_every_family_is_drawn_and_blends_happen(samples):
    families = {s.family for s, _ in samples}
    assert families == set(range(len(FAMILY_NAMES)))
    blended = [s for s, _ in samples if s.blend_family >= 0]
    assert 0.15 < len(blended) / len(samples) < 0.45


def test_reaches_close_from_a_flat_or_open_hand_into_a_grasp():
    prior = PosePrior(reach_probability=1.0)
    rng = np.random.default_rng(1)
    flex = [HAND_JOINT_NAMES.index(f"{f}_pip_flex") for f in ("index", "middle", "ring")]
    for _ in range(100):
        s = prior.draw(rng)
        assert FAMILY_NAMES[s.family] in REACH_STARTS
        assert FAMILY_NAMES[s.blend_family] in GRASP_FAMILIES
        assert prior.reach_closure[0] <= s.blend <= prior.reach_closure[1]
        # Between its start and its grasp: the fingers flex by about the closure's share of
        # the grasp's flexion (noise 7 deg per joint).
        goal = family_angles(FAMILY_NAMES[s.blend_family])[flex].mean()
        assert abs(s.angles[flex].mean() - s.blend * goal) < 0.2 + 0.15 * goal


def test_the_flat_hand_holds_its_fingers_together():
    hand = HandModel()
    hand.set_pose(np.r_[family_angles("flat"), 0.0, 0.0])
    flat = hand.keypoints()
    hand.set_pose(np.r_[family_angles("open"), 0.0, 0.0])
    spread = hand.keypoints()
    gap = lambda k: np.linalg.norm(k[8] - k[20])  # noqa: E731  index tip to little tip
    assert gap(flat) < 0.8 * gap(spread)
    # The thumb lies alongside the index, nearer its base than the open hand's thumb.
    thumb = lambda k: np.linalg.norm(k[4] - k[6])  # noqa: E731  thumb tip to index PIP
    assert thumb(flat) < 0.85 * thumb(spread)


def test_dip_follows_pip(samples):
    angles = np.array([s.angles for s, _ in samples])
    for finger in ("index", "middle", "ring", "little"):
        pip = angles[:, HAND_JOINT_NAMES.index(f"{finger}_pip_flex")]
        dip = angles[:, HAND_JOINT_NAMES.index(f"{finger}_dip_flex")]
        assert np.corrcoef(pip, dip)[0, 1] > 0.85
        assert np.all(dip <= pip + np.deg2rad(15))


def test_poses_are_not_uniform_noise_over_the_limits(samples):
    # A fist closes every finger together: per-hand finger flexions are strongly correlated,
    # which uniform sampling over the limits would not give.
    angles = np.array([s.angles for s, _ in samples])
    mcp = [HAND_JOINT_NAMES.index(f"{f}_mcp_flex") for f in ("middle", "ring")]
    assert np.corrcoef(angles[:, mcp[0]], angles[:, mcp[1]])[0, 1] > 0.7


def test_family_poses_are_valid_and_distinct():
    hand = HandModel()
    tips = {}
    for name in FAMILY_NAMES:
        hand.set_pose(np.r_[family_angles(name), 0.0, 0.0])
        assert hand.self_penetration() <= PosePrior().max_penetration, name
        tips[name] = hand.keypoints()[[4, 8, 12, 16, 20]]
    pinch_gap = np.linalg.norm(tips["pinch"][0] - tips["pinch"][1])
    open_gap = np.linalg.norm(tips["open"][0] - tips["open"][1])
    assert pinch_gap < 0.025 < open_gap  # the pinch brings thumb and index tips together


def test_self_penetration_is_detected_and_rejected():
    hand = HandModel()
    crossed = np.zeros(22)
    crossed[HAND_JOINT_NAMES.index("index_mcp_abd")] = JOINT_LIMITS[
        HAND_JOINT_NAMES.index("index_mcp_abd"), 0
    ]  # index swung into the middle finger
    crossed[HAND_JOINT_NAMES.index("middle_mcp_abd")] = JOINT_LIMITS[
        HAND_JOINT_NAMES.index("middle_mcp_abd"), 1
    ]
    hand.set_pose(crossed)
    assert hand.self_penetration() > 0.005
    # A prior whose only family is made to penetrate can never return.
    strict = PosePrior(max_penetration=-1.0, max_tries=5)
    with pytest.raises(EstimatorError, match="self-penetration"):
        strict.sample(np.random.default_rng(0), hand)


def test_bad_prior_arguments():
    with pytest.raises(EstimatorError, match="unknown pose famil"):
        PosePrior(weights=(("jazz_hands", 1.0),))
    with pytest.raises(EstimatorError, match="reach_probability"):
        PosePrior(reach_probability=1.5)
    with pytest.raises(EstimatorError, match="reach_closure"):
        PosePrior(reach_closure=(0.8, 0.2))
    with pytest.raises(EstimatorError):
        family_angles("jazz_hands")
