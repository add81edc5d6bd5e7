import math

import numpy as np
import pytest
import torch

from estimator.augment import AugmentConfig, Augmenter, random_rotations, sample_rows
from estimator.errors import EstimatorError
from estimator.objects import ObjectLibrary
from estimator.synth.sampler import GenerateConfig, Sampler, sample_rng

FX = FY = 475.62


def _cdist(a, b):
    return torch.cdist(a, b, compute_mode="donot_use_mm_for_euclid_dist")  # exact, not fast


@pytest.fixture(scope="module")
def batch():
    with Sampler(GenerateConfig(count=8)) as s:
        samples = [s.sample(sample_rng(0, 0, i)) for i in range(8)]
    pts = torch.from_numpy(np.stack([x["points"] for x in samples]))
    joints = torch.from_numpy(np.stack([x["joints"] for x in samples]))
    return pts, joints


@pytest.fixture(scope="module")
def bank():
    lib = ObjectLibrary.procedural()
    names = lib.names("train")[::12]
    rng = np.random.default_rng(0)
    return np.stack([lib.get(n).surface_points(512, rng) for n in names])


def _always(bank):
    return Augmenter(bank, FX, FY, AugmentConfig(object_probability=1.0))


def test_points_come_from_the_hand_or_the_object_and_labels_say_which(batch, bank):
    pts, joints = batch
    aug = _always(bank)
    g = torch.Generator().manual_seed(0)
    hand, _ = aug.jitter(pts, joints, torch.Generator().manual_seed(0))
    out = aug(pts, joints, 625, g)
    assert out.points.shape == (8, 625, 3) and out.clean.shape == (8, 625, 3)
    g2 = torch.Generator().manual_seed(0)
    hand2, _ = aug.jitter(pts, joints, g2)
    torch.testing.assert_close(hand, hand2)  # jitter is deterministic per generator
    # replay the augmenter's draws: jitter, who gets an object, which object where
    g3 = torch.Generator().manual_seed(0)
    h3, j3 = aug.jitter(pts, joints, g3)
    torch.rand(8, generator=g3)
    placed = aug.place_objects(j3, g3, h3)
    for i in range(8):
        if not out.has_object[i]:
            continue
        # hand points of the input are points of the jittered hand, object points are points
        # of the placed object (its surface samples)
        d_hand = _cdist(out.points[i], hand[i]).min(dim=1).values
        d_obj = _cdist(out.points[i], placed[i]).min(dim=1).values
        assert (d_hand[~out.is_object[i]] < 1e-6).all()
        assert (d_obj[out.is_object[i]] < 1e-6).all()
        assert (d_hand[out.is_object[i]] > 1e-6).all()
        assert out.is_object[i].any()


def test_no_surviving_hand_point_is_behind_an_object_point_in_its_pixel(batch, bank):
    pts, joints = batch
    aug = _always(bank)
    g = torch.Generator().manual_seed(3)
    hand, jj = aug.jitter(pts, joints, g)
    obj = aug.place_objects(jj, g)  # near a joint: objects overlap the hands
    keep, _ = aug.occlude(hand, obj, jj.mean(dim=1))
    cfg = aug.config
    p = hand.shape[1]
    for i in range(len(hand)):
        ref = jj[i].mean(dim=0)

        def pixel(x, ref=ref):
            u = (FX * x[:, 0] / x[:, 2] - FX * ref[0] / ref[2]) / (FX * cfg.pixel_size / ref[2])
            v = (FY * x[:, 1] / x[:, 2] - FY * ref[1] / ref[2]) / (FY * cfg.pixel_size / ref[2])
            return torch.floor(u).long() * 10_000 + torch.floor(v).long()

        hand_kept = hand[i][keep[i, :p]]
        hp, op = pixel(hand_kept), pixel(obj[i])
        for k in range(len(hand_kept)):
            same = op == hp[k]
            if same.any():
                assert hand_kept[k, 2] < obj[i][same, 2].min()
        # and object points hidden behind the hand were removed
        obj_kept = obj[i][keep[i, p:]]
        hp_all = pixel(hand[i])
        for k in range(0, len(obj_kept), 7):
            same = hp_all == pixel(obj_kept[k : k + 1])[0]
            if same.any():
                assert obj_kept[k, 2] < hand[i][same, 2].min()
    assert keep[:, :p].sum() < keep[:, :p].numel() * 0.97  # objects hid part of the hands


def test_objects_apart_leave_a_gap_and_objects_near_do_not(batch, bank):
    pts, joints = batch
    gaps = {}
    for share in (0.0, 1.0):
        aug = Augmenter(
            bank, FX, FY, AugmentConfig(object_probability=1.0, apart_probability=share)
        )
        g = torch.Generator().manual_seed(4)
        hand, jj = aug.jitter(pts, joints, g)
        obj = aug.place_objects(jj, g, hand)
        gaps[share] = _cdist(obj, hand).amin(dim=(1, 2))
    lo, hi = AugmentConfig().apart_gap
    # The clearance is checked on point subsets, so the full clouds may come a little closer.
    # Steps of 2 cm: the first that clears the gap leaves at most one step more.
    assert (gaps[1.0] > 0.5 * lo).all() and (gaps[1.0] < hi + 0.025).all()
    assert gaps[0.0].median() < 0.005 < gaps[1.0].median()


def test_joints_move_with_the_points(batch, bank):
    pts, joints = batch
    aug = Augmenter(bank, FX, FY, AugmentConfig(object_probability=0.0))
    out = aug(pts, joints, 1024, torch.Generator().manual_seed(1))
    for i in range(len(pts)):
        # a similarity transform: recover it from the joints, apply it to the input points
        a, b = joints[i].double(), out.joints[i].double()
        ca, cb = a.mean(0), b.mean(0)
        u, s, vt = torch.linalg.svd((b - cb).T @ (a - ca))
        r = u @ vt
        scale = s.sum() / ((a - ca) ** 2).sum()
        mapped = (pts[i].double() - ca) @ r.T * scale + cb
        d = _cdist(out.clean[i].double(), mapped).min(dim=1).values
        assert d.max() < 1e-5
        assert 0.75 - 1e-6 <= scale <= 1.25 + 1e-6
        # rotation only about the camera z axis
        assert abs(r[2, 2] - 1) < 1e-6
        # no object: the input is the clean hand
        assert _cdist(out.points[i], out.clean[i]).min(dim=1).values.max() < 1e-6
        assert not out.is_object[i].any()


def test_same_seed_same_result_other_seed_other_result(batch, bank):
    pts, joints = batch
    aug = _always(bank)
    a = aug(pts, joints, 625, torch.Generator().manual_seed(5))
    b = aug(pts, joints, 625, torch.Generator().manual_seed(5))
    c = aug(pts, joints, 625, torch.Generator().manual_seed(6))
    for x, y in zip(a, b, strict=True):
        assert torch.equal(x, y)
    assert not torch.equal(a.points, c.points)


def test_object_share_follows_the_config(bank):
    pts = torch.randn(400, 256, 3) * 0.03 + torch.tensor([0, 0, 0.5])
    joints = torch.randn(400, 21, 3) * 0.03 + torch.tensor([0, 0, 0.5])
    out = Augmenter(bank, FX, FY)(pts, joints, 128, torch.Generator().manual_seed(0))
    assert abs(out.has_object.float().mean().item() - 0.7) < 0.08


def test_helpers():
    g = torch.Generator().manual_seed(0)
    r = random_rotations(50, g)
    torch.testing.assert_close(
        r @ r.transpose(1, 2), torch.eye(3).expand(50, 3, 3), atol=1e-5, rtol=0
    )
    assert torch.allclose(torch.linalg.det(r), torch.ones(50), atol=1e-5)
    mask = torch.rand(6, 40, generator=g) < 0.3
    mask[0] = False
    mask[0, 3] = True  # one true entry: cycled
    idx = sample_rows(mask, 25, g)
    assert all(mask[i, idx[i]].all() for i in range(6))
    assert (idx[0] == 3).all()
    full = sample_rows(torch.ones(2, 40, dtype=torch.bool), 30, g)
    assert all(len(set(row.tolist())) == 30 for row in full)
    with pytest.raises(EstimatorError):
        Augmenter(np.zeros((0, 3)), FX, FY)
    with pytest.raises(EstimatorError):
        AugmentConfig(object_probability=2.0)
    with pytest.raises(EstimatorError, match="apart_probability"):
        AugmentConfig(apart_probability=-0.1)
    with pytest.raises(EstimatorError, match="apart_gap"):
        AugmentConfig(apart_gap=(0.05, 0.01))
    assert math.isclose(AugmentConfig().translation, 0.015)
