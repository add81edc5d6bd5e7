"""A learned hand mask: which points of a crop are the hand's, before the pose network sees them.

    python -m estimator.handmask train --data data/inter-train data/clean-reach --out runs/mask
    python -m estimator.handmask evaluate --data data/inter-test --mask runs/mask/hand-mask.pt

Depth-connected growth (``estimator.separation``) removes an object that stands apart from the
hand, but not one the hand holds: a held object touches the fingers, and its surfaces join
theirs. The network then reads the object's points as the hand's (its place follows the cloud's
centroid). The training data knows which point is which: interacting samples carry
``is_object`` and the object augmentation (``estimator.augment``) says which of its points it
added. ``HandMaskNet`` learns that label per point:

- input: the crop (camera frame) put in the pose network's frame (``estimator.preprocess.
  normalize``: centred, canonically turned, in decimetres), any number of points;
- a PointNet segmentation head: a shared per-point MLP (3 -> w -> 2w), a max-pooled global
  feature (2w -> 4w), and a per-point MLP over [local, global] (6w -> 2w -> w -> 1) giving the
  logit of "object" (w = 32: 26 k weights);
- trained with binary cross-entropy on equal shares of interacting samples and augmented clean
  samples (objects held, near and apart), each cloud read on a random half of its points, Adam,
  a cosine learning rate; a killed training resumes from its last save (``train``).

``HandMask.keep`` drops the points whose object probability is over ``threshold`` and keeps the
crop whole when fewer than ``min_kept`` of it would stay (a mask that sees no hand is wrong); a
crop larger than ``max_points`` is read on that many of its points, which is all the pose
network needs (it samples 384).
The file (``save_mask``) holds the weights, the settings, what it was trained on and its
held-out figures (``evaluate``: per-point accuracy, the object points' recall and precision).
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from estimator.errors import EstimatorError
from estimator.preprocess import normalize_batch

MASK_FORMAT = 1
SHIPPED_MASK = "checkpoints/hand-mask.pt"


@dataclass(frozen=True)
class MaskConfig:
    width: int = 32
    threshold: float = 0.5  # object probability over which a point is dropped
    min_kept: float = 0.3  # keep the whole crop when less than this share would stay
    max_points: int = 1024  # a larger crop is read on this many of its points, drawn at random


def _per_point(widths: list[int], last_activation: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(widths) - 1):
        layers.append(nn.Linear(widths[i], widths[i + 1]))
        if i < len(widths) - 2 or last_activation:
            layers += [nn.LayerNorm(widths[i + 1]), nn.ReLU()]
    return nn.Sequential(*layers)


class HandMaskNet(nn.Module):
    """Per-point object logits (B, N) of clouds (B, N, 3) in the network's frame."""

    def __init__(self, width: int = MaskConfig.width):
        super().__init__()
        w = width
        self.local = _per_point([3, w, 2 * w], last_activation=True)
        self.globe = _per_point([2 * w, 4 * w], last_activation=True)
        # the head's first layer over [local, global], its global half computed once per cloud
        self.from_local = nn.Linear(2 * w, 2 * w)
        self.from_global = nn.Linear(4 * w, 2 * w, bias=False)
        self.head = nn.Sequential(
            nn.LayerNorm(2 * w), nn.ReLU(), *_per_point([2 * w, w, 1], last_activation=False)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.local(x)
        g = self.globe(f).amax(dim=1, keepdim=True)
        return self.head(self.from_local(f) + self.from_global(g))[..., 0]


@dataclass
class HandMask:
    """A trained mask (``load_mask``) and its settings."""

    net: HandMaskNet
    config: MaskConfig
    info: dict

    @torch.no_grad()
    def object_probability(self, points: np.ndarray) -> np.ndarray:
        """(M,) the probability that each crop point (M, 3) camera frame is the object's."""
        x = normalize_batch(torch.from_numpy(np.asarray(points, dtype=np.float32))[None])[0]
        return torch.sigmoid(self.net(x))[0].numpy()

    def keep(self, points: np.ndarray) -> np.ndarray:
        """(M,) bool: the crop's points the mask keeps (module docstring). A crop of more than
        ``max_points`` is read on that many of its points (the same draw for the same crop),
        and only those can be kept: the pose network samples far fewer."""
        m, cfg = len(points), self.config
        if m == 0:
            return np.zeros(0, dtype=bool)
        read = np.arange(m)
        if m > cfg.max_points:
            read = np.sort(np.random.default_rng(m).choice(m, cfg.max_points, replace=False))
        hand = self.object_probability(points[read]) <= cfg.threshold
        keep = np.zeros(m, dtype=bool)
        keep[read] = hand if hand.sum() >= cfg.min_kept * len(read) else True
        return keep


def save_mask(path: str | os.PathLike, net: HandMaskNet, config: MaskConfig, info: dict) -> None:
    from estimator.checkpoint import save_checkpoint

    payload = {
        "format_version": MASK_FORMAT,
        "kind": "hand-mask",
        "config": asdict(config),
        "state": {k: v.detach().clone() for k, v in net.state_dict().items()},
        "info": info,
    }
    save_checkpoint(Path(path), payload)


def load_mask(path: str | os.PathLike | None = None) -> HandMask:
    """A mask file (None: the shipped one), read without unpickling code."""
    from estimator.io import load_weights_only
    from estimator.resources import asset_path

    path = Path(path) if path is not None else asset_path(SHIPPED_MASK)
    payload = load_weights_only(path, "hand mask")
    if not isinstance(payload, dict) or payload.get("format_version") != MASK_FORMAT:
        raise EstimatorError(f"{path}: not a hand mask of format {MASK_FORMAT}")
    try:
        config = MaskConfig(**payload["config"])
        net = HandMaskNet(config.width)
        net.load_state_dict(payload["state"])
    except (KeyError, TypeError, RuntimeError) as e:
        raise EstimatorError(f"{path}: hand mask does not load ({str(e)[:120]})") from None
    return HandMask(net.eval(), config, payload.get("info", {}))


# -- data ----------------------------------------------------------------------------------------


class _Samples:
    """Labelled training clouds: interacting shards' own ``is_object``, and clean shards with
    the object augmentation's objects."""

    def __init__(self, folders: list[str], seed: int):
        from estimator.augment import Augmenter
        from estimator.objects import procedural_point_bank
        from estimator.pools import load_pools

        pools = load_pools(folders)
        inter, clean = pools.get("interacting"), pools.get("clean")
        if inter is not None and inter.is_object is None:
            raise EstimatorError(
                f"--data {' '.join(folders)}: an interacting shard without is_object"
            )
        self.inter = (inter.points, inter.is_object) if inter is not None else None
        self.clean = (clean.points, clean.joints) if clean is not None else None
        self.augmenter = None
        if clean is not None:
            bank, _ = procedural_point_bank("train", 512, seed)
            self.augmenter = Augmenter(bank, clean.fx, clean.fy)
        self.points = int((self.inter or self.clean)[0].shape[1])

    def batch(self, size: int, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        n_inter = size // 2 if self.clean is not None and self.inter is not None else 0
        if self.clean is None:
            n_inter = size
        xs, ys = [], []
        if n_inter:
            idx = torch.randint(len(self.inter[0]), (n_inter,), generator=g)
            xs.append(self.inter[0][idx])
            ys.append(self.inter[1][idx])
        if size - n_inter:
            idx = torch.randint(len(self.clean[0]), (size - n_inter,), generator=g)
            out = self.augmenter(self.clean[0][idx], self.clean[1][idx], self.points, g)
            xs.append(out.points)
            ys.append(out.is_object)
        x, y = torch.cat(xs), torch.cat(ys).float()
        # a random half of each cloud's points: the labels are per point, the global feature
        # of 512 points is as good as of 1024, and a step costs half
        keep = torch.rand(x.shape[:2], generator=g).argsort(dim=1)[:, : self.points // 2]
        x = x.gather(1, keep[..., None].expand(-1, -1, 3))
        return normalize_batch(x)[0], y.gather(1, keep)


def data_lineage(folders: list[str]) -> dict:
    """How each shard folder was made: its manifest's generator settings (``estimator.synth``),
    or None for a folder without a manifest."""
    import json

    from estimator.shards import MANIFEST

    out = {}
    for folder in folders:
        try:
            out[str(folder)] = json.loads((Path(folder) / MANIFEST).read_text()).get("config")
        except (OSError, ValueError, AttributeError):
            out[str(folder)] = None
    return out


RESUME_EVERY = 500  # steps between the saves a killed training resumes from


def train(
    folders: list[str],
    out: str | os.PathLike,
    steps: int = 12000,
    batch: int = 32,
    lr: float = 2e-3,
    seed: int = 0,
    config: MaskConfig = MaskConfig(),
    progress: bool = True,
    save_every: int = RESUME_EVERY,
    command: str | None = None,
) -> Path:
    """Train a mask on the shards of ``folders``; its file ``out/hand-mask.pt``. Every
    ``save_every`` steps the state is saved to ``out/hand-mask.partial.pt``; a training
    started again with the same settings continues from there, bit for bit."""
    from tqdm import tqdm

    from estimator.checkpoint import save_checkpoint
    from estimator.io import load_weights_only

    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    data = _Samples(folders, seed)
    net = HandMaskNet(config.width)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: 0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * s / steps))
    )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    partial = out / "hand-mask.partial.pt"
    settings = {
        "data": [str(f) for f in folders],
        "steps": steps,
        "batch": batch,
        "lr": lr,
        "seed": seed,
        "config": asdict(config),
    }
    start, losses, seconds = 0, [], 0.0
    if partial.is_file():
        state = load_weights_only(partial, "hand-mask training state")
        if not isinstance(state, dict) or state.get("settings") != settings:
            raise EstimatorError(
                f"{partial}: a training with other settings; remove it or use another --out"
            )
        net.load_state_dict(state["net"])
        opt.load_state_dict(state["opt"])
        sched.load_state_dict(state["sched"])
        g.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        start, losses, seconds = state["step"], list(state["losses"]), state["seconds"]
    t0 = time.time()
    bar = tqdm(range(start, steps), desc="hand mask", disable=not progress, dynamic_ncols=True)
    for step in bar:
        x, y = data.batch(batch, g)
        loss = nn.functional.binary_cross_entropy_with_logits(net(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(loss.item())
        if (step + 1) % save_every == 0 and step + 1 < steps:
            state = {
                "settings": settings,
                "net": net.state_dict(),
                "opt": opt.state_dict(),
                "sched": sched.state_dict(),
                "generator": g.get_state(),
                "torch_rng": torch.get_rng_state(),
                "step": step + 1,
                "losses": losses,
                "seconds": seconds + time.time() - t0,
            }
            save_checkpoint(partial, state)
    path = out / "hand-mask.pt"
    info = {
        **({"command": command} if command else {}),
        "data": settings["data"],
        "data_made_with": data_lineage(folders),
        "steps": steps,
        "batch": batch,
        "lr": lr,
        "seed": seed,
        "train_seconds": round(seconds + time.time() - t0, 1),
        "final_loss": round(float(np.mean(losses[-100:])), 4),
    }
    save_mask(path, net.eval(), config, info)
    partial.unlink(missing_ok=True)
    return path


@torch.no_grad()
def evaluate(mask: HandMask, folders: list[str]) -> dict:
    """Per-point figures of ``mask`` on the interacting shards of ``folders``."""
    from estimator.pools import load_pools

    pool = load_pools(folders).get("interacting")
    if pool is None:
        raise EstimatorError(f"--data {' '.join(folders)}: no interacting samples")
    if pool.is_object is None:
        raise EstimatorError(f"--data {' '.join(folders)}: an interacting shard without is_object")
    tp = fp = fn = tn = 0
    for pts, truth in zip(pool.points.numpy(), pool.is_object.numpy(), strict=True):
        dropped = ~mask.keep(pts)
        tp += int((dropped & truth).sum())
        fp += int((dropped & ~truth).sum())
        fn += int((~dropped & truth).sum())
        tn += int((~dropped & ~truth).sum())
    total = tp + fp + fn + tn
    return {
        "points": total,
        "accuracy": round((tp + tn) / total, 4),
        "object_recall": round(tp / max(tp + fn, 1), 4),
        "object_precision": round(tp / max(tp + fp, 1), 4),
        "hand_points_dropped": round(fp / max(fp + tn, 1), 4),
    }


def main(argv: list[str] | None = None) -> int:
    import json

    from estimator.cli import ArgumentParser

    p = ArgumentParser(prog="python -m estimator.handmask", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train a hand mask")
    t.add_argument("--data", nargs="+", required=True, help="shard folders")
    t.add_argument("--out", required=True, help="folder for hand-mask.pt")
    t.add_argument("--steps", type=int, default=12000)
    t.add_argument("--batch", type=int, default=32)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--test", nargs="*", default=[], help="interacting shards to score it on")
    t.add_argument("--quiet", action="store_true")
    e = sub.add_parser("evaluate", help="score a hand mask on interacting shards")
    e.add_argument("--data", nargs="+", required=True)
    e.add_argument("--mask", default=None, help="a hand-mask.pt (default: shipped)")
    args = p.parse_args(argv)
    if args.command == "train":
        if args.steps < 1 or args.batch < 2:
            raise EstimatorError("--steps must be >= 1 and --batch >= 2")
        import shlex

        words = sys.argv[1:] if argv is None else argv
        path = train(
            args.data,
            args.out,
            args.steps,
            args.batch,
            seed=args.seed,
            progress=not args.quiet,
            command="python -m estimator.handmask " + shlex.join(words),
        )
        if args.test:
            mask = load_mask(path)
            info = {**mask.info, "test": {"data": args.test, **evaluate(mask, args.test)}}
            save_mask(path, mask.net, mask.config, info)
        print(json.dumps({"mask": str(path), **load_mask(path).info}))
    else:
        print(json.dumps(evaluate(load_mask(args.mask), args.data)))
    return 0


if __name__ == "__main__":
    from estimator.cli import run as run_cli

    sys.exit(run_cli(main))
