"""Train the Augmented Autoencoder on synthetic shards.

    python -m estimator.train --preset cpu --data data/clean-train --data data/inter-train \\
        --val data/clean-test --val data/inter-test --out runs/aae-cpu
    torchrun --nproc_per_node=2 -m estimator.train --preset cpu --data ... --out runs/ddp
    python -m estimator.train ... --out runs/aae-cpu --resume        # continue, bit-identically

Each step draws a batch from the shards held in memory: ``1 - interacting_ratio`` of it from
clean hands, which are augmented online with objects (``estimator.augment``, the paper's
Fig. 3), and the rest from interacting samples (a hand holding an object, with the clean hand
from the same view as the reconstruction target). Table I's datasets A-D are ratios 0, 0.25,
0.5 and 0.75. ``--no-augment`` is Baseline 1 (no object augmentation), ``--no-reconstruction``
Baseline 2 (no FoldingNet). Clouds are normalised by ``estimator.preprocess``'s transform,
batched in torch.

The learning rate tapers log-linearly (exponentially in the step) from ``lr_start`` to
``lr_end`` over the run, with Adam, as the paper's "tapered down from 0.01 to 0.00001".
A checkpoint (``checkpoint.pt``, ``estimator.checkpoint``'s format, written atomically: a run
killed even while saving keeps the last complete one) is saved every ``checkpoint_minutes``
(0: every step) and at the end; ``--resume`` restores model, optimiser, step and random state,
so the resumed run continues exactly as the uninterrupted one would. A non-finite loss stops
training with one line and leaves the last good checkpoint in place. Only rank 0 logs and saves;
it alone checks the run folder (writable, no checkpoint unless resuming) and tells every other
process its verdict, so under ``torchrun`` a refused run stops every process with the same line.
``--resume`` checks what it restores (``TrainConfig.from_dict``, the weights): a damaged
checkpoint is one line naming the file and key.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from estimator.augment import AugmentConfig, Augmenter
from estimator.checkpoint import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_NAME,
    check_weights,
    load_checkpoint,
    save_checkpoint,
)
from estimator.errors import EstimatorError
from estimator.io import ensure_writable_dir, remove_temporaries
from estimator.losses import KL_WEIGHT, Losses, total_loss
from estimator.model import TEST_POINTS, TRAIN_POINTS, AugmentedAutoencoder, ModelConfig, preset
from estimator.pools import Pool, load_pools
from estimator.preprocess import UNITS_PER_METRE, canonical_frames, normalize_batch
from estimator.skeleton import TIPS


@dataclass(frozen=True)
class TrainConfig:
    """Attributes:
    preset: "cpu" or "paper" (``estimator.model.PRESETS``).
    steps: optimiser steps.
    batch: samples per step (over all ranks).
    train_points / test_points: N of the input cloud in training and at inference.
    interacting_ratio: share of each batch from interacting samples (Table I: 0, .25, .5, .75).
    augment: object augmentation of clean samples (False: Baseline 1).
    reconstruct: the FoldingNet decoder and its losses (False: Baseline 2).
    interacting_reconstruction: interacting samples reconstruct their clean hand (True) or
        contribute pose and KL only (False), as with real data that has no clean cloud.
    lr_start / lr_end: the log-linear taper.
    emd_subset: EMD's exact matching on random subsets of this many points (None: all).
    kl_weight: alpha of eq. 6.
    seed: everything random in training derives from it.
    checkpoint_minutes: how often to save.
    init: warm start: the weights (not the optimiser or step) of this checkpoint, which must
        have the same architecture; the run's own schedule starts from step 0.
    """

    preset: str = "cpu"
    steps: int = 10_000
    batch: int = 32
    train_points: int = TRAIN_POINTS["cpu"]
    test_points: int = TEST_POINTS["cpu"]
    interacting_ratio: float = 0.25
    augment: bool = True
    reconstruct: bool = True
    interacting_reconstruction: bool = True
    lr_start: float = 3e-3
    lr_end: float = 1e-5
    emd_subset: int | None = 64
    kl_weight: float = KL_WEIGHT
    seed: int = 0
    checkpoint_minutes: float = 3.0
    init: str | None = None
    data: tuple[str, ...] = field(default_factory=tuple)
    val: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["data"], d["val"] = list(self.data), list(self.val)
        return d

    @classmethod
    def from_dict(cls, d, source: str = "train_config") -> TrainConfig:
        """The config ``to_dict`` wrote (a checkpoint's ``train_config``); keys it lacks take
        the defaults. An unknown key or a value of the wrong type or range is an
        ``EstimatorError`` naming ``source`` and the key."""
        if not isinstance(d, dict):
            raise EstimatorError(f"{source}: train_config must be a dict, got {type(d).__name__}")
        unknown = sorted(str(k) for k in d if k not in _CONFIG_CHECKS)
        if unknown:
            raise EstimatorError(f"{source}: train_config: unknown key {unknown[0]!r}")
        values = {}
        for key, value in d.items():
            check, wanted = _CONFIG_CHECKS[key]
            if not check(value):
                raise EstimatorError(
                    f"{source}: train_config: {key!r} must be {wanted}, got {repr(value)[:80]}"
                )
            values[key] = tuple(value) if key in ("data", "val") else value
        return cls(**values)

    def architecture(self) -> dict:
        """What must match on resume."""
        return {
            "preset": self.preset,
            "reconstruct": self.reconstruct,
            "train_points": self.train_points,
        }


def _integer(low: int | None = None):
    return lambda v: isinstance(v, int) and not isinstance(v, bool) and (low is None or v >= low)


def _number(low: float, high: float = math.inf, open_low: bool = False):
    def check(v) -> bool:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            return False
        return (v > low if open_low else v >= low) and v <= high

    return check


def _flag(v) -> bool:
    return isinstance(v, bool)


def _strings(v) -> bool:
    return isinstance(v, list | tuple) and all(isinstance(x, str) for x in v)


# What ``TrainConfig.from_dict`` accepts for each key: (check, description).
_CONFIG_CHECKS: dict = {
    "preset": (lambda v: isinstance(v, str), "a preset name"),
    "steps": (_integer(1), "a positive integer"),
    "batch": (_integer(1), "a positive integer"),
    "train_points": (_integer(1), "a positive integer"),
    "test_points": (_integer(1), "a positive integer"),
    "interacting_ratio": (_number(0.0, 1.0), "a number in [0, 1]"),
    "augment": (_flag, "true or false"),
    "reconstruct": (_flag, "true or false"),
    "interacting_reconstruction": (_flag, "true or false"),
    "lr_start": (_number(0.0, open_low=True), "a positive number"),
    "lr_end": (_number(0.0, open_low=True), "a positive number"),
    "emd_subset": (lambda v: v is None or _integer(1)(v), "a positive integer or null"),
    "kl_weight": (_number(0.0), "a number >= 0"),
    "seed": (_integer(), "an integer"),
    "checkpoint_minutes": (_number(0.0), "a number >= 0"),
    "init": (lambda v: v is None or isinstance(v, str), "a checkpoint path or null"),
    "data": (_strings, "a list of folders"),
    "val": (_strings, "a list of folders"),
}


# ---------------------------------------------------------------------------------------------
# Data.


class BatchMaker:
    """Draws, augments and normalises training batches; all randomness from one generator."""

    def __init__(
        self,
        pools: dict[str, Pool],
        config: TrainConfig,
        grid_points: int,
        object_bank: np.ndarray | None,
    ):
        self.config = config
        self.clean = pools.get("clean")
        self.inter = pools.get("interacting")
        if self.clean is None and self.inter is None:
            raise EstimatorError("no training samples")
        if config.interacting_ratio > 0 and self.inter is None:
            raise EstimatorError(
                f"interacting_ratio {config.interacting_ratio} needs interacting shards in --data"
            )
        if config.interacting_ratio < 1 and self.clean is None:
            raise EstimatorError("clean samples are needed unless interacting_ratio is 1")
        self.grid_points = grid_points
        ref = self.clean or self.inter
        aug_cfg = AugmentConfig() if config.augment else AugmentConfig(object_probability=0.0)
        bank = object_bank if object_bank is not None else np.zeros((1, 8, 3), np.float32)
        self.augmenter = Augmenter(bank, ref.fx, ref.fy, aug_cfg)

    def __call__(self, batch: int, g: torch.Generator):
        cfg = self.config
        n_inter = round(batch * cfg.interacting_ratio) if self.inter is not None else 0
        n_clean = batch - n_inter
        inputs, joints, cleans, weights = [], [], [], []
        if n_clean:
            idx = torch.randint(len(self.clean), (n_clean,), generator=g)
            out = self.augmenter(
                self.clean.points[idx],
                self.clean.joints[idx],
                cfg.train_points,
                g,
                clean_points=self.grid_points,
            )
            inputs.append(out.points)
            joints.append(out.joints)
            cleans.append(out.clean)
            weights.append(torch.ones(n_clean))
        if n_inter:
            idx = torch.randint(len(self.inter), (n_inter,), generator=g)
            p, j = self.inter.points[idx], self.inter.joints[idx]
            c = self.inter.clean[idx]
            # The same pre-object jitter as clean samples (translation, scale, z rotation).
            both, j = self.augmenter.jitter(torch.cat([p, c], dim=1), j, g)
            p, c = both[:, : p.shape[1]], both[:, p.shape[1] :]
            start = torch.randint(p.shape[1], (n_inter, 1), generator=g)
            take = (start + torch.arange(cfg.train_points)) % p.shape[1]
            inputs.append(p.gather(1, take[..., None].expand(-1, -1, 3)))
            take_c = (start + torch.arange(self.grid_points)) % c.shape[1]
            cleans.append(c.gather(1, take_c[..., None].expand(-1, -1, 3)))
            joints.append(j)
            weights.append(
                self.inter.clean_weight[idx]
                if cfg.interacting_reconstruction
                else torch.zeros(n_inter)
            )
        x, j, c = normalize_batch(torch.cat(inputs), torch.cat(joints), torch.cat(cleans))
        return x, j, c, torch.cat(weights)


# ---------------------------------------------------------------------------------------------
# Evaluation on held-out shards (mean joint error), used for checkpoint metrics.


@torch.no_grad()
def evaluate_pool(
    model: AugmentedAutoencoder,
    pool: Pool,
    points: int,
    batch: int = 256,
    limit: int | None = None,
    seed: int = 0,
) -> dict[str, float]:
    """Mean joint and fingertip error (mm) of ``model`` on a pool's samples, camera frame."""
    model.eval()
    g = torch.Generator().manual_seed(seed)
    n = len(pool) if limit is None else min(limit, len(pool))
    errors = []
    for start in range(0, n, batch):
        p = pool.points[start : start + batch]
        j = pool.joints[start : start + batch]
        pick = torch.rand(p.shape[:2], generator=g).argsort(dim=1)[:, :points]
        p = p.gather(1, pick[..., None].expand(-1, -1, 3))
        centroid, rot = canonical_frames(p)
        x = UNITS_PER_METRE * (p - centroid[:, None]) @ rot.transpose(1, 2)
        device = next(model.parameters()).device
        pred = model(x.to(device)).joints.cpu() / UNITS_PER_METRE @ rot + centroid[:, None]
        errors.append((pred - j).norm(dim=-1))
    err = torch.cat(errors) * 1000.0  # (n, 21) mm
    return {
        "mean_joint_error_mm": err.mean().item(),
        "fingertip_error_mm": err[:, list(TIPS)].mean().item(),
        "frames": n,
    }


# ---------------------------------------------------------------------------------------------
# Training.


def _learning_rate(cfg: TrainConfig, step: int) -> float:
    t = min(1.0, step / max(1, cfg.steps - 1))
    return cfg.lr_start * (cfg.lr_end / cfg.lr_start) ** t


def _any_rank(world: int, flag: bool, device: str = "cpu") -> bool:
    """True when ``flag`` is true on any process (every process gets the same answer; NCCL
    reduces tensors on the process's GPU)."""
    if world == 1:
        return flag
    import torch.distributed as dist

    t = torch.tensor([1.0 if flag else 0.0], device=device)
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return bool(t.item() > 0)


def _distributed(device: str = "cpu") -> tuple[int, int, str]:
    """(rank, world size, this process's device). Under ``torchrun`` (``RANK`` set) each
    process joins the group: NCCL with one GPU per process (``cuda:LOCAL_RANK``) when
    ``device`` is CUDA, else gloo."""
    if "RANK" not in os.environ:
        return 0, 1, device
    import torch.distributed as dist

    cuda = str(device).startswith("cuda")
    if cuda:
        device = f"cuda:{int(os.environ.get('LOCAL_RANK', 0))}"
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if cuda else "gloo")
    return dist.get_rank(), dist.get_world_size(), device


@dataclass
class _Run:
    """One process's share of a run: what its checkpoint saves and ``--resume`` restores."""

    cfg: TrainConfig
    model_cfg: ModelConfig
    model: AugmentedAutoencoder
    optimizer: torch.optim.Optimizer
    g: torch.Generator  # batches, augmentation and EMD subsets (CPU)
    g_model: torch.Generator  # the latent's noise (on the process's device)
    rank: int
    world: int
    path: Path  # the run's checkpoint
    step: int = 0
    elapsed: float = 0.0  # training seconds of the run so far, resumed processes included
    history: list[dict] = field(default_factory=list)

    @classmethod
    def start(cls, cfg: TrainConfig, path: Path, rank: int, world: int, device: str) -> _Run:
        """A fresh run: the network initialised from ``cfg.seed``, Adam, the generators."""
        model_cfg = preset(cfg.preset)
        torch.manual_seed(cfg.seed)
        model = AugmentedAutoencoder(model_cfg, reconstruct=cfg.reconstruct).to(device)
        optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr_start)
        g = torch.Generator().manual_seed(cfg.seed * 1000 + rank)
        g_model = torch.Generator(device=device).manual_seed(cfg.seed * 1000 + 500 + rank)
        return cls(cfg, model_cfg, model, optimizer, g, g_model, rank, world, path)

    def resume(self) -> None:
        """Restore the state of the run's checkpoint; the run continues with its own settings
        (which must have ``cfg``'s architecture)."""
        payload = load_checkpoint(self.path)
        saved = TrainConfig.from_dict(payload["train_config"], str(self.path))
        if saved.architecture() != self.cfg.architecture():
            raise EstimatorError(
                f"{self.path} was trained with {saved.architecture()}, "
                f"not {self.cfg.architecture()}"
            )
        self.cfg = saved
        check_weights(self.path, self.model_cfg, saved.reconstruct, payload["model_state"])
        gens = payload.get("generator_states")
        if not isinstance(gens, list):
            raise EstimatorError(
                f"{self.path}: generator_states must be a list (one state per "
                f"process), got {type(gens).__name__}"
            )
        if len(gens) != self.world:
            raise EstimatorError(
                f"{self.path} was trained by {len(gens)} processes; resume it "
                f"with as many, not {self.world}"
            )
        try:
            self.model.load_state_dict(payload["model_state"])
            self.optimizer.load_state_dict(payload["optimizer_state"])
            self.step = int(payload["step"])
            self.elapsed = float(payload.get("train_seconds", 0.0))
            self.history = json.loads(payload.get("history", "[]"))
            self.g.set_state(gens[self.rank])
            self.g_model.set_state(payload["model_generator_states"][self.rank])
        except (KeyError, IndexError, TypeError, ValueError, RuntimeError) as e:
            detail = str(e).splitlines()[0][:200] if str(e) else ""
            raise EstimatorError(
                f"{self.path}: cannot resume from it ({type(e).__name__}: {detail})"
            ) from None

    def warm_start(self, source: str) -> None:
        """Load the weights (only) of checkpoint ``source``, of the same architecture."""
        cfg = self.cfg
        start = load_checkpoint(source)
        if (
            start["train_config"].get("reconstruct", True) != cfg.reconstruct
            or start["model_config"] != self.model_cfg.to_dict()
        ):
            raise EstimatorError(
                f"--init {source}: its architecture differs from preset "
                f"{cfg.preset!r} (reconstruct={cfg.reconstruct})"
            )
        check_weights(source, self.model_cfg, cfg.reconstruct, start["model_state"])
        self.model.load_state_dict(start["model_state"])

    def payload(self) -> dict:
        """The checkpoint (``estimator.checkpoint``) of the run as it stands; under DDP every
        process must call it (it gathers their generators' states)."""
        gens = [self.g.get_state()]
        mgens = [self.g_model.get_state()]
        if self.world > 1:
            import torch.distributed as dist

            gathered: list = [None] * self.world
            dist.all_gather_object(gathered, (self.g.get_state(), self.g_model.get_state()))
            gens = [a for a, _ in gathered]
            mgens = [b for _, b in gathered]
        return {
            "format_version": CHECKPOINT_FORMAT,
            "model_state": {k: v.detach().cpu() for k, v in self.model.state_dict().items()},
            "model_config": self.model_cfg.to_dict(),
            "preset": self.cfg.preset,
            "train_config": self.cfg.to_dict(),
            "optimizer_state": self.optimizer.state_dict(),
            "step": self.step,
            "train_seconds": self.elapsed,
            "generator_states": gens,
            "model_generator_states": mgens,
            "history": json.dumps(self.history),
            "metrics": {},
        }


def _prepare_out(out: Path, rank: int, world: int, resume: bool) -> Path:
    """The checkpoint path in run folder ``out``; rank 0 makes the folder, sweeps the
    temporaries of a killed save and refuses to overwrite a run unless resuming. Under DDP
    rank 0's verdict goes to every process (``_from_rank0``), so all of them raise the same
    error and none is left waiting for the others."""
    ckpt_path = out / CHECKPOINT_NAME
    problem = None
    if rank == 0:
        try:
            ensure_writable_dir(out)
            remove_temporaries(ckpt_path)  # of a save that was killed
            if ckpt_path.exists() and not resume:
                raise EstimatorError(
                    f"{ckpt_path} exists: pass --resume to continue it, or use another --out"
                )
        except EstimatorError as e:
            problem = str(e)
    problem = _from_rank0(world, problem)
    if problem is not None:
        raise EstimatorError(problem)
    return ckpt_path


def _from_rank0(world: int, value: str | None) -> str | None:
    """Rank 0's ``value`` on every process (itself when there is one process)."""
    if world == 1:
        return value
    import torch.distributed as dist

    box = [value]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def _parallel(model: AugmentedAutoencoder, world: int, device: str) -> torch.nn.Module:
    """``model`` wrapped for DDP when there are several processes, else itself."""
    if world == 1:
        return model
    from torch.nn.parallel import DistributedDataParallel

    return DistributedDataParallel(
        model, device_ids=[device] if str(device).startswith("cuda") else None
    )


def _data(
    cfg: TrainConfig, model_cfg: ModelConfig, progress: bool = True
) -> tuple[BatchMaker, dict[str, Pool]]:
    """The batch maker over ``cfg.data`` (with the procedural objects' point bank when
    augmenting) and the held-out pools of ``cfg.val``; ``progress``: the progress bar of a real
    dataset's conversion."""
    pools = load_pools(cfg.data, progress=progress)
    bank = None
    if cfg.augment:
        from estimator.objects import procedural_point_bank

        bank, _ = procedural_point_bank("train", 512, cfg.seed)
    maker = BatchMaker(pools, cfg, model_cfg.grid**2, bank)
    val_pools = load_pools(cfg.val, progress=progress) if cfg.val else {}
    return maker, val_pools


def _step(
    run: _Run, net: torch.nn.Module, maker: BatchMaker, batch: int, device: str
) -> tuple[float, Losses]:
    """One optimiser step on a batch of ``batch`` samples: (learning rate, losses). A
    non-finite loss on any process raises before the weights change."""
    cfg = run.cfg
    run.model.train()
    lr = _learning_rate(cfg, run.step)
    for group in run.optimizer.param_groups:
        group["lr"] = lr
    x, j, c, w = maker(batch, run.g)
    outputs = net(x.to(device), generator=run.g_model)
    losses = total_loss(
        outputs, j.to(device), c.to(device), w, cfg.emd_subset, cfg.kl_weight, run.g
    )
    if _any_rank(run.world, not bool(torch.isfinite(losses.total)), device):
        raise EstimatorError(
            f"non-finite loss at step {run.step} (pose {losses.pose.item():.4g}, chamfer "
            f"{losses.chamfer.item():.4g}, emd {losses.emd.item():.4g}); the last good "
            f"checkpoint is kept in {run.path}"
        )
    run.optimizer.zero_grad(set_to_none=True)
    losses.total.backward()
    run.optimizer.step()
    run.step += 1
    return lr, losses


def _log(run: _Run, bar: tqdm, lr: float, losses: Losses) -> None:
    """The step's losses into the history (every 25 steps and the last) and the progress bar."""
    # pose loss is 0.5 sum of squares in dm^2 over 63 coordinates: as mm RMS per joint
    rms_mm = math.sqrt(2 * losses.pose.item() / 21) * 100.0
    if run.step % 25 == 0 or run.step == run.cfg.steps:
        run.history.append(
            {
                "step": run.step,
                "seconds": round(run.elapsed, 1),
                "lr": lr,
                "total": losses.total.item(),
                "pose": losses.pose.item(),
                "chamfer": losses.chamfer.item(),
                "emd": losses.emd.item(),
                "kl": losses.kl.item(),
            }
        )
    bar.set_postfix(
        pose=f"{losses.pose.item():.3f}",
        cd=f"{losses.chamfer.item():.3f}",
        emd=f"{losses.emd.item():.3f}",
        kl=f"{losses.kl.item():.1f}",
        rms=f"{rms_mm:.1f}mm",
        lr=f"{lr:.1e}",
        refresh=False,
    )
    bar.update(1)


def _save(run: _Run, val_pools: dict[str, Pool]) -> None:
    """Checkpoint the run (rank 0 writes), scored on ``val_pools`` after its last step."""
    payload = run.payload()
    if run.rank == 0:
        if run.step == run.cfg.steps and val_pools:
            payload["metrics"] = {
                kind: evaluate_pool(run.model, pool, run.cfg.test_points)
                for kind, pool in val_pools.items()
            }
        save_checkpoint(run.path, payload)


def _loop(
    run: _Run,
    net: torch.nn.Module,
    maker: BatchMaker,
    val_pools: dict[str, Pool],
    device: str,
    progress: bool,
    stop_after_steps: int | None,
    stop_after_minutes: float | None,
) -> None:
    """Step until the run's last step, or until this process is told to stop, saving every
    ``checkpoint_minutes``, at a stop and at the end."""
    cfg = run.cfg
    bar = tqdm(
        total=cfg.steps,
        initial=run.step,
        disable=not progress or run.rank != 0,
        dynamic_ncols=True,
        desc=f"train {cfg.preset}",
    )
    last_save = time.monotonic()
    per_rank = cfg.batch // run.world
    started = time.monotonic() - run.elapsed
    process_start, first_step = time.monotonic(), run.step
    try:
        while run.step < cfg.steps:
            lr, losses = _step(run, net, maker, per_rank, device)
            run.elapsed = time.monotonic() - started
            _log(run, bar, lr, losses)
            # Clocks differ between processes: they save and stop when any of them says so.
            due = _any_rank(
                run.world, time.monotonic() - last_save > cfg.checkpoint_minutes * 60, device
            )
            stopping = _any_rank(
                run.world,
                (
                    (stop_after_steps is not None and run.step - first_step >= stop_after_steps)
                    or (
                        stop_after_minutes is not None
                        and time.monotonic() - process_start > stop_after_minutes * 60
                    )
                ),
                device,
            )
            if due or stopping or run.step == cfg.steps:
                _save(run, val_pools)
                last_save = time.monotonic()
            if stopping:
                break
    finally:
        bar.close()


def train(
    cfg: TrainConfig,
    out: str | os.PathLike,
    resume: bool = False,
    device: str = "cpu",
    progress: bool = True,
    stop_after_steps: int | None = None,
    stop_after_minutes: float | None = None,
) -> dict:
    """Train (or resume) into folder ``out``; returns the final metrics.

    ``stop_after_steps`` / ``stop_after_minutes`` end this process early with a checkpoint, so
    that a run longer than the CPU hours at hand (the shipped ``cpu`` checkpoint is about three
    hours of two cores) is finished later with ``resume=True``.
    """
    rank, world, device = _distributed(device)
    ckpt_path = _prepare_out(Path(out), rank, world, resume)
    if cfg.batch % world or cfg.batch // world < 2:
        raise EstimatorError(
            f"batch {cfg.batch} must split into at least 2 samples for each "
            f"of {world} processes (batch norm needs 2)"
        )
    run = _Run.start(cfg, ckpt_path, rank, world, device)
    if resume:
        run.resume()
    elif cfg.init is not None:
        run.warm_start(cfg.init)
    net = _parallel(run.model, world, device)
    maker, val_pools = _data(run.cfg, run.model_cfg, progress and rank == 0)
    _loop(run, net, maker, val_pools, device, progress, stop_after_steps, stop_after_minutes)
    payload = load_checkpoint(ckpt_path) if rank == 0 else {"metrics": {}}
    if world > 1:
        import torch.distributed as dist

        dist.barrier()
    return payload["metrics"]


def main(argv: list[str] | None = None) -> int:
    from estimator.cli import ArgumentParser, positive_int

    p = ArgumentParser(prog="python -m estimator.train", description=__doc__.split("\n")[0])
    d = TrainConfig()
    p.add_argument("--preset", default=d.preset, help="cpu (default) or paper")
    p.add_argument(
        "--data", action="append", required=True, help="a folder of shards (repeat for several)"
    )
    p.add_argument(
        "--val", action="append", default=[], help="held-out shards scored at the end (repeat)"
    )
    p.add_argument("--out", required=True, help="run folder (checkpoint.pt goes there)")
    p.add_argument("--steps", type=positive_int, default=d.steps)
    p.add_argument("--batch", type=positive_int, default=d.batch)
    p.add_argument(
        "--points",
        type=positive_int,
        default=None,
        help=f"input points in training (default {TRAIN_POINTS['cpu']} for cpu, "
        f"{TRAIN_POINTS['paper']} for paper)",
    )
    p.add_argument(
        "--interacting-ratio",
        type=float,
        default=d.interacting_ratio,
        help="share of interacting samples per batch (Table I B = 0.25)",
    )
    p.add_argument("--no-augment", action="store_true", help="Baseline 1: no objects")
    p.add_argument("--no-reconstruction", action="store_true", help="Baseline 2: no FoldingNet")
    p.add_argument(
        "--no-interacting-reconstruction",
        action="store_true",
        help="interacting samples train pose and KL only",
    )
    p.add_argument("--lr-start", type=float, default=None)
    p.add_argument("--lr-end", type=float, default=d.lr_end)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument(
        "--checkpoint-minutes",
        type=float,
        default=d.checkpoint_minutes,
        help=f"minutes between checkpoints (default {d.checkpoint_minutes:g}; 0: every step)",
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument(
        "--init",
        default=None,
        help="warm start from this checkpoint's weights (new schedule from step 0)",
    )
    p.add_argument(
        "--stop-after-minutes",
        type=float,
        default=None,
        help="save and stop after this long (finish later with --resume)",
    )
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bars (training, a real dataset's conversion)",
    )
    args = p.parse_args(argv)
    if not 0.0 <= args.interacting_ratio <= 1.0:
        raise EstimatorError("--interacting-ratio must lie in [0, 1]")
    preset(args.preset)  # validates the name
    is_paper = args.preset == "paper"
    cfg = TrainConfig(
        preset=args.preset,
        steps=args.steps,
        batch=args.batch,
        train_points=args.points or TRAIN_POINTS[args.preset],
        test_points=TEST_POINTS[args.preset],
        interacting_ratio=args.interacting_ratio,
        augment=not args.no_augment,
        reconstruct=not args.no_reconstruction,
        interacting_reconstruction=not args.no_interacting_reconstruction,
        lr_start=args.lr_start or (1e-2 if is_paper else d.lr_start),
        lr_end=args.lr_end,
        emd_subset=None if is_paper else d.emd_subset,
        seed=args.seed,
        checkpoint_minutes=args.checkpoint_minutes,
        init=args.init,
        data=tuple(args.data),
        val=tuple(args.val),
    )
    metrics = train(
        cfg,
        args.out,
        resume=args.resume,
        device=args.device,
        progress=not args.quiet,
        stop_after_minutes=args.stop_after_minutes,
    )
    if int(os.environ.get("RANK", 0)) == 0:
        print(json.dumps({"checkpoint": str(Path(args.out) / CHECKPOINT_NAME), "metrics": metrics}))
    return 0


if __name__ == "__main__":
    from estimator.cli import run

    sys.exit(run(main))
