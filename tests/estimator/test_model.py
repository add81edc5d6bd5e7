import itertools

import numpy as np
import pytest
import torch
from scipy.optimize import linear_sum_assignment

from estimator.errors import EstimatorError
from estimator.losses import chamfer, emd, emd_subset_error, kl_loss, pose_loss, total_loss
from estimator.model import (
    PEL,
    PRESETS,
    AugmentedAutoencoder,
    FoldingDecoder,
    count_parameters,
    for_inference,
    preset,
)


def test_pel_is_permutation_equivariant():
    torch.manual_seed(0)
    layer = PEL(3, 16).eval()
    x = torch.randn(4, 50, 3)
    perm = torch.randperm(50)
    torch.testing.assert_close(layer(x[:, perm]), layer(x)[:, perm])


def test_latent_is_permutation_invariant():
    torch.manual_seed(0)
    model = AugmentedAutoencoder(preset("cpu")).eval()
    # warm the batch-norm statistics away from their defaults
    model.train()
    model(torch.randn(8, 256, 3))
    model.eval()
    x = torch.randn(3, 300, 3)
    out = model(x)
    shuffled = model(x[:, torch.randperm(300)])
    torch.testing.assert_close(shuffled.mu, out.mu, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(shuffled.joints, out.joints, atol=1e-5, rtol=1e-5)
    # at inference the latent is the mean: deterministic
    torch.testing.assert_close(model(x).joints, out.joints)


def test_the_folded_network_is_the_same_function_without_batch_norm():
    torch.manual_seed(0)
    model = AugmentedAutoencoder(preset("cpu"))
    model(torch.randn(8, 256, 3))  # training mode: batch-norm statistics away from 0 and 1
    with torch.no_grad():  # and scales and shifts that are not the identity
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.3, 0.3)
    model.eval()
    folded = for_inference(model)
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in folded.modules())
    assert any(isinstance(m, torch.nn.BatchNorm1d) for m in model.modules())  # a copy
    x = torch.randn(2, 300, 3)
    with torch.no_grad():
        a, b = model(x), folded(x)
    torch.testing.assert_close(b.joints, a.joints, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(b.reconstruction, a.reconstruction, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(b.mu, a.mu, atol=1e-5, rtol=1e-5)


def test_shapes_grid_and_presets():
    for name, cfg in PRESETS.items():
        model = AugmentedAutoencoder(cfg).eval()
        out = model(torch.randn(2, 100, 3))
        assert out.joints.shape == (2, 21, 3)
        assert out.reconstruction.shape == (2, cfg.grid**2, 3)
        assert out.mu.shape == out.sigma.shape == (2, cfg.latent) and (out.sigma > 0).all()
        assert name in ("cpu", "paper")
    assert PRESETS["paper"].grid == 25 and PRESETS["paper"].latent == 64
    assert (
        count_parameters(AugmentedAutoencoder(PRESETS["cpu"]))
        < count_parameters(AugmentedAutoencoder(PRESETS["paper"])) / 10
    )
    dec = FoldingDecoder(PRESETS["paper"]).eval()
    assert dec(torch.randn(2, 64), side=30).shape == (2, 900, 3)  # any N: 30 x 30 for 900
    assert (
        AugmentedAutoencoder(PRESETS["cpu"], reconstruct=False)(
            torch.randn(2, 50, 3)
        ).reconstruction
        is None
    )
    with pytest.raises(EstimatorError):
        preset("huge")


def test_chamfer_against_brute_force():
    torch.manual_seed(1)
    a, b = torch.randn(2, 30, 3), torch.randn(2, 40, 3)
    expected = []
    for i in range(2):
        d = np.linalg.norm(a[i].numpy()[:, None] - b[i].numpy()[None], axis=-1)
        expected.append(d.min(axis=1).mean() + d.min(axis=0).mean())
    np.testing.assert_allclose(chamfer(a, b).numpy(), expected, rtol=1e-5)


def test_emd_is_the_exact_bijection():
    torch.manual_seed(2)
    a, b = torch.randn(3, 6, 3), torch.randn(3, 6, 3)
    brute = []
    for i in range(3):
        d = np.linalg.norm(a[i].numpy()[:, None] - b[i].numpy()[None], axis=-1)
        brute.append(min(d[range(6), list(p)].mean() for p in itertools.permutations(range(6))))
    np.testing.assert_allclose(emd(a, b).numpy(), brute, rtol=1e-5)
    # and on larger clouds it equals SciPy's assignment, with a gradient through the pairs
    a = torch.randn(2, 64, 3, requires_grad=True)
    b = torch.randn(2, 64, 3)
    value = emd(a, b)
    d = np.linalg.norm(a.detach().numpy()[0][:, None] - b.numpy()[0][None], axis=-1)
    r, c = linear_sum_assignment(d)
    np.testing.assert_allclose(value[0].item(), d[r, c].mean(), rtol=1e-5)
    value.sum().backward()
    assert a.grad is not None and torch.isfinite(a.grad).all()
    stats = emd_subset_error(torch.randn(8, 256, 3), torch.randn(8, 256, 3) * 1.5, 64)
    assert 0 <= stats["relative_error"] < 1.0


def test_pose_and_kl_losses():
    pred, gt = torch.zeros(2, 21, 3), torch.ones(2, 21, 3)
    np.testing.assert_allclose(pose_loss(pred, gt).numpy(), [31.5, 31.5])  # 0.5 * 63
    mu, sigma = torch.zeros(2, 64), torch.ones(2, 64)
    np.testing.assert_allclose(kl_loss(mu, sigma).numpy(), [0.0, 0.0], atol=1e-7)
    assert (kl_loss(mu + 1, sigma) > 0).all()


def test_a_tiny_batch_overfits():
    torch.manual_seed(3)
    model = AugmentedAutoencoder(preset("cpu"))
    x = torch.randn(4, 128, 3)
    joints = torch.randn(4, 21, 3) * 0.5
    clean = torch.randn(4, 256, 3) * 0.5
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = None
    for _ in range(150):
        losses = total_loss(model(x), joints, clean, emd_subset=32)
        opt.zero_grad()
        losses.total.backward()
        opt.step()
        first = first if first is not None else losses.pose.item()
    with torch.no_grad():  # training mode: batch statistics of this very batch
        final = pose_loss(model(x).joints, joints).mean().item()
    assert final < first / 100, (first, final)
