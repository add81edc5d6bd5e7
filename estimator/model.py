"""The Augmented Autoencoder: a ResPEL encoder, a VAE latent, a FoldingNet and a pose decoder.

    cloud (B, N, 3) -> ResPEL encoder -> per-point features (B, N, C)
                    -> weighted fusion (eq. 1) -> f (B, F)
                    -> FC head -> mu, sigma (B, K);  z = mu + sigma * eps (training), mu (eval)
    z -> FoldingNet (two folds of a 2-D grid) -> clean hand (B, M, 3)
    z -> pose decoder (5 FC layers) -> joints (B, 21, 3)

Everything is in the normalised frame of ``estimator.preprocess.normalize`` (decimetres,
centred on the input's centroid, its viewing ray on the camera axis).

A permutation-equivariant layer (PEL) is ``x <- lambda * x - gamma * max_n(x)`` per channel,
then a shared point-wise linear layer, batch norm and ReLU; a residual module is four PELs with one
identity shortcut around them (facts from the authors' code, see docs/paper.md). Batch norm runs on
the flattened (B * N, C) tensor, which on these CPUs is twice as fast as through a transpose.

``for_inference`` folds every batch norm into the linear layer before it (eval mode: a fixed
scale and shift per channel), the same function to float rounding (1e-6) in fewer operations:
the shipped checkpoint's network at batch 1 on 384 points, one thread, 5.5-6.4 ms p50 before
and 3.8-4.0 ms after on these CPUs.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import asdict, dataclass
from typing import Final, NamedTuple

import torch
from torch import nn

from estimator.errors import EstimatorError


@dataclass(frozen=True)
class ModelConfig:
    """Architecture. Attributes:
    stages: per encoder stage (width, residual modules); each stage starts with one PEL from
        the previous width.
    fusion: widths of the score and value heads of the weighted fusion; the last is F.
    head: widths of the FC layers from F to the 2K outputs (mu, sigma).
    latent: K.
    fold: hidden widths of each of the two folding MLPs.
    pose: hidden widths of the pose decoder (5 FC layers in all with the output layer).
    grid: the FoldingNet grid is grid x grid points (M = grid^2 reconstructed points).
    """

    stages: tuple[tuple[int, int], ...] = ((64, 2), (256, 2), (1024, 2))
    fusion: tuple[int, ...] = (512, 256)
    head: tuple[int, ...] = (1024, 512, 256)
    latent: int = 64
    fold: tuple[int, ...] = (1024, 512, 256)
    pose: tuple[int, ...] = (1024, 512, 256, 128)
    grid: int = 25

    def to_dict(self) -> dict:
        return {
            k: [list(x) if isinstance(x, tuple) else x for x in v] if isinstance(v, tuple) else v
            for k, v in asdict(self).items()
        }

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        try:
            cfg = cls(
                stages=tuple(tuple(int(a) for a in s) for s in d["stages"]),
                fusion=tuple(int(a) for a in d["fusion"]),
                head=tuple(int(a) for a in d["head"]),
                latent=int(d["latent"]),
                fold=tuple(int(a) for a in d["fold"]),
                pose=tuple(int(a) for a in d["pose"]),
                grid=int(d["grid"]),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise EstimatorError(f"malformed model config ({type(e).__name__}: {e})") from None
        stages_ok = bool(cfg.stages) and all(
            len(s) == 2 and s[0] >= 1 and s[1] >= 0 for s in cfg.stages
        )
        widths = [*cfg.fusion, *cfg.head, *cfg.fold, *cfg.pose]
        if not (
            stages_ok and cfg.fusion and min(widths) >= 1 and cfg.latent >= 1 and cfg.grid >= 2
        ):
            raise EstimatorError(
                f"malformed model config (stages are (width >= 1, modules >= "
                f"0), widths and latent >= 1, grid >= 2): {cfg}"
            )
        return cfg


PRESETS: dict[str, ModelConfig] = {
    # The paper's widths (docs/paper.md), for a GPU.
    "paper": ModelConfig(),
    # Same structure, narrower, for a CPU: about 10x fewer multiply-adds per point than
    # "paper": two cores train it at 2-4 steps of batch 32 a second
    # (`python -m estimator.bench`), so the shipped checkpoint's 51,099 steps are four to seven
    # hours of two CPU cores.
    "cpu": ModelConfig(
        stages=((32, 1), (64, 1), (128, 1)),
        fusion=(128, 128),
        head=(256, 128),
        latent=64,
        fold=(128, 128, 64),
        pose=(256, 256, 128, 128),
        grid=16,
    ),
}

# N, the points of the input cloud each preset is trained and scored with: "paper" has the
# paper's 625 in training and 900 at test time. The network itself takes any N.
TRAIN_POINTS: Final = {"paper": 625, "cpu": 256}
TEST_POINTS: Final = {"paper": 900, "cpu": 384}


def preset(name: str) -> ModelConfig:
    if name not in PRESETS:
        raise EstimatorError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name]


class PointBatchNorm(nn.BatchNorm1d):
    """Batch norm over the points of (B, N, C) features, as a (B * N, C) batch."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, c = x.shape
        return super().forward(x.reshape(b * n, c)).reshape(b, n, c)


class PEL(nn.Module):
    """Permutation-equivariant layer: lambda * x - gamma * max_n x, linear, batch norm, ReLU."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.lam = nn.Parameter(torch.ones(c_in))
        self.gamma = nn.Parameter(torch.ones(c_in))
        self.linear = nn.Linear(c_in, c_out, bias=False)
        self.norm = PointBatchNorm(c_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, N, C_in) -> (B, N, C_out)
        # W (lam * x - gamma * max x) = (W diag lam) x - (W diag gamma) max x: the same layer
        # without two (B, N, C) temporaries, which dominate its cost on a CPU.
        w = self.linear.weight  # (C_out, C_in)
        y = x @ (w * self.lam).T - (x.amax(dim=1) @ (w * self.gamma).T)[:, None, :]
        return torch.relu(self.norm(y))


class ResidualModule(nn.Module):
    """Four PELs at one width with an identity shortcut around them."""

    def __init__(self, width: int):
        super().__init__()
        self.layers = nn.Sequential(*(PEL(width, width) for _ in range(4)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.layers(x)


def mlp(widths: list[int], last_activation: bool = False, norm: bool = True) -> nn.Sequential:
    """Linear layers between consecutive ``widths`` with batch norm and ReLU between them."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(widths)):
        last = i == len(widths) - 2
        layers.append(nn.Linear(a, b))
        if not last or last_activation:
            if norm:
                layers.append(nn.BatchNorm1d(b))
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class Encoder(nn.Module):
    """ResPEL encoder with weighted fusion and the VAE head: cloud -> (mu, sigma)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        blocks: list[nn.Module] = []
        width = 3
        for out, modules in cfg.stages:
            blocks.append(PEL(width, out))
            blocks.extend(ResidualModule(out) for _ in range(modules))
            width = out
        self.features = nn.Sequential(*blocks)
        self.score = nn.Sequential(mlp([width, *cfg.fusion]), nn.Sigmoid())
        self.value = mlp([width, *cfg.fusion])
        self.head = mlp([cfg.fusion[-1], *cfg.head, 2 * cfg.latent])
        self.latent = cfg.latent
        # Start with a small sigma (softplus(-5) = 0.007): sampled noise then does not drown
        # the latent before the decoders have learned anything from it.
        with torch.no_grad():
            self.head[-1].bias[cfg.latent :] = -5.0

    def forward(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b, n, _ = points.shape
        feats = self.features(points)  # (B, N, C)
        flat = feats.reshape(b * n, -1)
        g = self.score(flat).reshape(b, n, -1)  # importance (B, N, F), in (0, 1)
        v = self.value(flat).reshape(b, n, -1)
        fused = (g * v).sum(dim=1) / g.sum(dim=1).clamp(min=1e-6)  # eq. 1, (B, F)
        out = self.head(fused)
        mu, raw = out[:, : self.latent], out[:, self.latent :]
        sigma = nn.functional.softplus(raw) + 1e-7
        return mu, sigma


def folding_grid(side: int) -> torch.Tensor:
    """A side x side grid on [-1, 1]^2, (side^2, 2)."""
    t = torch.linspace(-1.0, 1.0, side)
    u, v = torch.meshgrid(t, t, indexing="ij")
    return torch.stack([u.reshape(-1), v.reshape(-1)], dim=1)


class FoldingDecoder(nn.Module):
    """FoldingNet: z joined to a fixed 2-D grid, folded twice into 3-D points."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.register_buffer("grid", folding_grid(cfg.grid), persistent=False)
        self.fold1 = mlp([cfg.latent + 2, *cfg.fold, 3])
        self.fold2 = mlp([cfg.latent + 3, *cfg.fold, 3])

    def forward(self, z: torch.Tensor, side: int | None = None) -> torch.Tensor:
        grid = self.grid if side is None else folding_grid(side).to(z)
        b, m = z.shape[0], grid.shape[0]
        zz = z[:, None, :].expand(b, m, z.shape[1])
        x = torch.cat([zz, grid[None].expand(b, m, 2)], dim=-1).reshape(b * m, -1)
        p1 = self.fold1(x)
        p2 = self.fold2(torch.cat([zz.reshape(b * m, -1), p1], dim=-1))
        return p2.reshape(b, m, 3)


class Outputs(NamedTuple):
    joints: torch.Tensor  # (B, 21, 3) network frame
    reconstruction: torch.Tensor | None  # (B, M, 3) or None without the decoder
    mu: torch.Tensor  # (B, K)
    sigma: torch.Tensor  # (B, K)


class AugmentedAutoencoder(nn.Module):
    """The paper's network. ``reconstruct=False`` drops the FoldingNet (Baseline 2)."""

    def __init__(self, cfg: ModelConfig = PRESETS["cpu"], reconstruct: bool = True):
        super().__init__()
        self.config = cfg
        self.encoder = Encoder(cfg)
        self.decoder = FoldingDecoder(cfg) if reconstruct else None
        self.pose = mlp([cfg.latent, *cfg.pose, 63])

    def forward(self, points: torch.Tensor, generator: torch.Generator | None = None) -> Outputs:
        mu, sigma = self.encoder(points)
        if self.training:  # reparameterisation; at inference the mean
            eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
            z = mu + sigma * eps
        else:
            z = mu
        joints = self.pose(z).reshape(-1, 21, 3)
        recon = self.decoder(z) if self.decoder is not None else None
        return Outputs(joints, recon, mu, sigma)


class FoldedPEL(nn.Module):
    """A ``PEL`` in eval mode with its batch norm folded in: relu(x A + t - max_n(x) B)."""

    def __init__(self, pel: PEL):
        super().__init__()
        norm = pel.norm
        scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)  # (C_out,)
        w = pel.linear.weight * scale[:, None]
        self.a = nn.Parameter((w * pel.lam).T.contiguous().detach(), requires_grad=False)
        self.b = nn.Parameter((w * pel.gamma).T.contiguous().detach(), requires_grad=False)
        self.t = nn.Parameter((norm.bias - norm.running_mean * scale).detach(), requires_grad=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, c = x.shape
        y = torch.addmm(self.t, x.reshape(b * n, c), self.a).reshape(b, n, -1)
        return torch.relu(y - (x.amax(dim=1) @ self.b)[:, None, :])


def for_inference(model: nn.Module) -> nn.Module:
    """An eval-mode copy of ``model`` with each batch norm folded into the layer before it
    (module docstring); for inference only: it has nothing left to train."""
    from torch.nn.utils.fusion import fuse_linear_bn_eval

    model = copy.deepcopy(model).eval()
    for seq in [m for m in model.modules() if isinstance(m, nn.Sequential)]:
        layers, folded = list(seq), []
        while layers:
            layer = layers.pop(0)
            if isinstance(layer, PEL):
                folded.append(FoldedPEL(layer))
            elif isinstance(layer, nn.Linear) and layers and isinstance(layers[0], nn.BatchNorm1d):
                folded.append(fuse_linear_bn_eval(layer, layers.pop(0)))
            else:
                folded.append(layer)
        seq._modules.clear()
        for i, layer in enumerate(folded):
            seq.add_module(str(i), layer)
    for p in model.parameters():
        p.requires_grad_(False)
    return model


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


__all__ = [
    "PEL",
    "PRESETS",
    "TEST_POINTS",
    "TRAIN_POINTS",
    "AugmentedAutoencoder",
    "Encoder",
    "FoldingDecoder",
    "ModelConfig",
    "Outputs",
    "ResidualModule",
    "count_parameters",
    "folding_grid",
    "for_inference",
    "preset",
]
