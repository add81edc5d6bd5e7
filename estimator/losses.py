"""The paper's losses (eqs. 2-6), in the network's units (decimetres).

- Chamfer (eq. 2): mean nearest-neighbour distance both ways (distances, not squared).
- EMD (eq. 3): the mean distance under the optimal bijection between two equal-size clouds.
  It is exact: the bijection comes from SciPy's ``linear_sum_assignment`` on the CPU and the
  gradient flows through the matched pairs. Exact assignment costs O(M^3) (about 37 ms for 625
  points on these cores), so ``emd`` can match random subsets of ``subset`` points of both clouds
  instead: the optimal bijection between the subsets, exact for them. ``emd_subset_error``
  measures what that costs against the full exact EMD (``python -m estimator.bench``): on 256-point
  clouds that nearly coincide, 64-point subsets read 0.36 where the exact EMD is 0.15 dm (mean
  relative error 147%, correlation 0.39 across clouds). The subset value is an upper estimate
  dominated by sampling distance between two independent subsets, so for the ``cpu`` preset it is a
  coarse distribution term beside the Chamfer distance, not the paper's EMD.
- Pose (eq. 4): half the sum of squared joint coordinate errors, averaged over the batch.
- KL (eq. 5): KL(N(mu, sigma^2) || N(0, I)), summed over K, averaged over the batch.
- Total (eq. 6): CD + EMD + pose + alpha KL, alpha = 0.001.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

KL_WEIGHT = 1e-3


def chamfer(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 2 per cloud: (B, M, 3), (B, N, 3) -> (B,)."""
    d = torch.cdist(pred, target)  # (B, M, N)
    return d.min(dim=2).values.mean(dim=1) + d.min(dim=1).values.mean(dim=1)


def assignment(pred: torch.Tensor, target: torch.Tensor) -> np.ndarray:
    """The optimal bijection per cloud: for (B, M, 3) and (B, M, 3), column indices (B, M) such
    that pred[b, i] is matched to target[b, idx[b, i]]."""
    cost = torch.cdist(pred.detach().float(), target.detach().float()).cpu().numpy()
    return np.stack([linear_sum_assignment(c)[1] for c in cost])


def emd(
    pred: torch.Tensor,
    target: torch.Tensor,
    subset: int | None = None,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Eq. 3 per cloud, (B,): exact on all points, or exact on random subsets of ``subset``."""
    if pred.shape != target.shape:
        raise ValueError(
            f"EMD needs clouds of one size, got {tuple(pred.shape)} and {tuple(target.shape)}"
        )
    b, m, _ = pred.shape
    if subset is not None and subset < m:
        pi = torch.rand(b, m, generator=generator).argsort(dim=1)[:, :subset].to(pred.device)
        ti = torch.rand(b, m, generator=generator).argsort(dim=1)[:, :subset].to(pred.device)
        pred = pred.gather(1, pi[..., None].expand(-1, -1, 3))
        target = target.gather(1, ti[..., None].expand(-1, -1, 3))
    idx = torch.from_numpy(assignment(pred, target)).to(pred.device)
    matched = target.gather(1, idx[..., None].expand(-1, -1, 3))
    return (pred - matched).norm(dim=-1).mean(dim=1)


def emd_subset_error(
    pred: torch.Tensor, target: torch.Tensor, subset: int, repeats: int = 4, seed: int = 0
) -> dict[str, float]:
    """How far subset EMD is from the exact full EMD on these clouds: mean relative error and
    the correlation across clouds."""
    g = torch.Generator().manual_seed(seed)
    exact = emd(pred, target).double()
    approx = torch.stack([emd(pred, target, subset, g) for _ in range(repeats)]).double().mean(0)
    rel = ((approx - exact) / exact.clamp(min=1e-9)).abs().mean().item()
    corr = float(np.corrcoef(exact.numpy(), approx.numpy())[0, 1]) if len(exact) > 1 else 1.0
    return {
        "relative_error": rel,
        "correlation": corr,
        "exact_mean": exact.mean().item(),
        "subset_mean": approx.mean().item(),
    }


def pose_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 4 per sample: (B, 21, 3) -> (B,)."""
    return 0.5 * ((pred - target) ** 2).sum(dim=(1, 2))


def kl_loss(mu: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """Eq. 5 per sample: (B, K) -> (B,)."""
    return 0.5 * (mu**2 + sigma**2 - torch.log(sigma**2) - 1.0).sum(dim=1)


class Losses(NamedTuple):
    total: torch.Tensor
    chamfer: torch.Tensor
    emd: torch.Tensor
    pose: torch.Tensor
    kl: torch.Tensor


def total_loss(
    outputs,
    joints: torch.Tensor,
    clean: torch.Tensor | None,
    recon_weight: torch.Tensor | None = None,
    emd_subset: int | None = None,
    kl_weight: float = KL_WEIGHT,
    generator: torch.Generator | None = None,
) -> Losses:
    """Eq. 6 averaged over the batch. ``recon_weight`` (B,) switches the reconstruction terms
    off for samples without a clean target (0) and on for the rest (1)."""
    pose = pose_loss(outputs.joints, joints).mean()
    kl = kl_loss(outputs.mu, outputs.sigma).mean()
    zero = pose.new_zeros(())
    if outputs.reconstruction is None or clean is None:
        return Losses(pose + kl_weight * kl, zero, zero, pose, kl)
    if not torch.isfinite(outputs.reconstruction).all():  # no assignment for NaN: report it
        nan = pose.new_full((), float("nan"))
        return Losses(nan, nan, nan, pose, kl)
    w = (
        torch.ones(len(joints), device=joints.device)
        if recon_weight is None
        else recon_weight.to(joints.device)
    )
    denom = w.sum().clamp(min=1.0)
    cd = (chamfer(outputs.reconstruction, clean) * w).sum() / denom
    em = (emd(outputs.reconstruction, clean, emd_subset, generator) * w).sum() / denom
    return Losses(cd + em + pose + kl_weight * kl, cd, em, pose, kl)


__all__ = [
    "KL_WEIGHT",
    "Losses",
    "assignment",
    "chamfer",
    "emd",
    "emd_subset_error",
    "kl_loss",
    "pose_loss",
    "total_loss",
]
