"""The behaviour-cloning policy (``teleop.imitation.bc``) and its file.

    save_policy("bc.pt", policy, env_id=GRASP_ID, env_kwargs={...}, dataset="teleop/x-v0",
                training={...})
    policy, info = load_policy("bc.pt")      # a Policy, and the file's env, dataset, training

A policy file is ``torch.save`` of a dict of tensors and plain values (``POLICY_FORMAT`` 1),
written atomically (``estimator.io.atomic_write``) and read with
``torch.load(weights_only=True)``, which rebuilds nothing but tensors and plain values:

============== ==========================================================================
key            value
============== ==========================================================================
format_version int, 1; any other value is refused
kind           str, ``POLICY_KIND``
config         dict: ``policy`` ("residual" or "absolute"), ``obs_dim``, ``act_dim``,
               ``hidden``, ``layers``, ``chunk`` (positive ints), ``decay`` (float >= 0)
state          dict of name -> tensor: the MLP's weights (``make_net(obs_dim,
               act_dim * chunk, hidden, layers, tanh=<absolute>)``'s state dict)
mean, std      float32 tensors (obs_dim,): the observation standardisation (std > 0)
joint_low,     float32 tensors (act_dim,): the env's joint ranges (residual policies only;
joint_high     high > low)
env            dict: ``id`` (str) and ``kwargs`` (dict): the env it acts in, ``gymnasium.make(id,
               **kwargs)``
dataset        str: the Minari dataset it was trained on
training       dict: the training record (``bc.train``'s: epochs, seed, losses, seconds...)
============== ==========================================================================

``load_policy`` checks every key, the weights against the network ``config`` makes (names,
shapes, finite; made on PyTorch's meta device, so absurd widths cost nothing) and refuses a bad
file with one ``TeleopError`` naming the file and the key.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop import TeleopError

CLIP = 10.0  # standardised observations are clipped to +-CLIP
POLICIES = ("residual", "absolute")
POLICY_FORMAT = 1
POLICY_KIND = "teleop.imitation.bc policy"
CONFIG_INTS = ("obs_dim", "act_dim", "hidden", "layers", "chunk")


class Policy:
    """observation -> the next ``chunk`` actions in [-1, 1] through the standardisation and the
    MLP, and ``act``: the action of a step, their temporal ensemble.

    With ``joints`` (the env's joint ranges) the policy is residual: the net's outputs are added
    to the observed joint positions in action units; without, they are actions, through a tanh.
    ``act(obs, step)`` averages every action predicted for this step by the last ``chunk`` calls,
    the oldest with weight 1 and each newer one ``exp(-decay)`` times the one before (ACT's
    temporal ensembling; Zhao et al. 2023): the actions change smoothly, and one bad prediction
    is outvoted. One observation at a time
    runs in numpy on the net's weights: torch's per-call overhead (and its threads on busy
    cores) would cost more than the env step."""

    def __init__(
        self,
        net,
        mean: np.ndarray,
        std: np.ndarray,
        joints: JointScale | None = None,
        chunk: int = 1,
        decay: float = 0.01,
    ):
        import torch

        self.net, self.mean, self.std = net, mean.astype(np.float32), std.astype(np.float32)
        self.joints, self.chunk_size, self.decay = joints, chunk, decay
        self._layers = [
            (m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy())
            for m in net
            if isinstance(m, torch.nn.Linear)
        ]
        self._pending: dict[int, list[np.ndarray]] = {}

    @property
    def config(self) -> dict:
        """What rebuilds it: ``policy``, ``obs_dim``, ``act_dim``, ``hidden``, ``layers``,
        ``chunk``, ``decay`` (the policy file's ``config``)."""
        first, last = self._layers[0][0], self._layers[-1][0]
        return {
            "policy": "absolute" if self.joints is None else "residual",
            "obs_dim": int(first.shape[0]),
            "act_dim": int(last.shape[1] // self.chunk_size),
            "hidden": int(first.shape[1]),
            "layers": len(self._layers) - 1,
            "chunk": int(self.chunk_size),
            "decay": float(self.decay),
        }

    def chunk(self, obs: np.ndarray) -> np.ndarray:
        """The next ``chunk`` actions from here, (chunk, n)."""
        obs = np.asarray(obs, np.float32)
        h = np.clip((obs - self.mean) / self.std, -CLIP, CLIP)
        for i, (w, b) in enumerate(self._layers):
            h = h @ w + b
            if i < len(self._layers) - 1:
                h = np.maximum(h, 0.0)
        h = h.reshape(self.chunk_size, -1)
        if self.joints is not None:
            return np.clip(h + self.joints(obs), -1.0, 1.0).astype(np.float32)
        return np.tanh(h).astype(np.float32)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The first action of the chunk (no ensemble, no state)."""
        return self.chunk(obs)[0]

    def act(self, obs: np.ndarray, step: int) -> np.ndarray:
        """The ensembled action of ``step`` of an episode (step 0 starts a new one)."""
        if step == 0:
            self._pending = {}
        for k, a in enumerate(self.chunk(obs)):
            self._pending.setdefault(step + k, []).append(a)
        preds = np.stack(self._pending.pop(step))  # oldest first
        w = np.exp(-self.decay * np.arange(len(preds)))
        return np.clip((w / w.sum()) @ preds, -1.0, 1.0).astype(np.float32)


@dataclass
class JointScale:
    """The observation's joint positions (its first n values) in action units: each joint's
    range onto [-1, 1], as the env maps actions onto targets."""

    low: np.ndarray
    high: np.ndarray

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        n = len(self.low)
        return ((obs[..., :n] - self.low) / (self.high - self.low) * 2.0 - 1.0).astype(np.float32)


def make_net(d: int, n: int, hidden: int = 256, layers: int = 2, tanh: bool = True):
    """The MLP: ``layers`` hidden layers of ``hidden`` ReLU units, d -> n (through a tanh)."""
    import torch

    mods, width = [], d
    for _ in range(layers):
        mods += [torch.nn.Linear(width, hidden), torch.nn.ReLU()]
        width = hidden
    mods.append(torch.nn.Linear(width, n))
    if tanh:
        mods.append(torch.nn.Tanh())
    return torch.nn.Sequential(*mods)


def save_policy(
    path: str | os.PathLike,
    policy: Policy,
    *,
    env_id: str,
    env_kwargs: dict,
    dataset: str,
    training: dict,
) -> Path:
    """Atomically write ``policy`` as a policy file (module docstring); returns the path."""
    import torch

    from estimator.io import atomic_write, ensure_writable_dir

    path = Path(path)
    ensure_writable_dir(path.parent)
    payload = {
        "format_version": POLICY_FORMAT,
        "kind": POLICY_KIND,
        "config": policy.config,
        "state": {k: v.detach().cpu().clone() for k, v in policy.net.state_dict().items()},
        "mean": torch.from_numpy(policy.mean.copy()),
        "std": torch.from_numpy(policy.std.copy()),
        "env": {"id": env_id, "kwargs": dict(env_kwargs)},
        "dataset": dataset,
        "training": dict(training),
    }
    if policy.joints is not None:
        payload["joint_low"] = torch.from_numpy(np.asarray(policy.joints.low, np.float32).copy())
        payload["joint_high"] = torch.from_numpy(np.asarray(policy.joints.high, np.float32).copy())
    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write(path, lambda f: f.write(buf.getvalue()))
    return path


def _net_of(cfg: dict):
    """The (untrained) MLP a policy file's checked ``config`` describes."""
    return make_net(
        cfg["obs_dim"],
        cfg["act_dim"] * cfg["chunk"],
        cfg["hidden"],
        cfg["layers"],
        tanh=cfg["policy"] == "absolute",
    )


def load_policy(path: str | os.PathLike) -> tuple[Policy, dict]:
    """The policy of a policy file and its ``env``, ``dataset``, ``training`` and ``config``;
    a one-line ``TeleopError`` naming the file and key for anything else."""
    from estimator.errors import EstimatorError
    from estimator.io import load_weights_only

    path = Path(path)
    try:
        payload = load_weights_only(path, "policy file")
    except EstimatorError as e:
        raise TeleopError(str(e)) from None
    if not isinstance(payload, dict) or payload.get("kind") != POLICY_KIND:
        raise TeleopError(f"{path}: not a {POLICY_KIND} file (no 'kind': {POLICY_KIND!r})")
    if payload.get("format_version") != POLICY_FORMAT:
        raise TeleopError(
            f"{path}: policy format {payload.get('format_version')!r}, this code "
            f"reads {POLICY_FORMAT}"
        )
    cfg = _check_config(path, payload)
    mean = _vector(path, payload, "mean", cfg["obs_dim"])
    std = _vector(path, payload, "std", cfg["obs_dim"])
    if not (std > 0).all():
        raise TeleopError(f"{path}: 'std' must be positive")
    joints = None
    if cfg["policy"] == "residual":
        low = _vector(path, payload, "joint_low", cfg["act_dim"])
        high = _vector(path, payload, "joint_high", cfg["act_dim"])
        if not (high > low).all():
            raise TeleopError(f"{path}: 'joint_high' must exceed 'joint_low' for every joint")
        joints = JointScale(low, high)
    _check_state(path, payload.get("state"), cfg)
    net = _net_of(cfg)
    net.load_state_dict(payload["state"])
    net.eval()
    env = payload.get("env")
    if not (
        isinstance(env, dict)
        and isinstance(env.get("id"), str)
        and isinstance(env.get("kwargs"), dict)
    ):
        raise TeleopError(f"{path}: 'env' must be a dict of 'id' (str) and 'kwargs' (dict)")
    if not isinstance(payload.get("dataset"), str):
        raise TeleopError(f"{path}: 'dataset' must be a string (the Minari id)")
    training = payload.get("training")
    if not isinstance(training, dict):
        raise TeleopError(f"{path}: 'training' must be a dict")
    policy = Policy(net, mean, std, joints, cfg["chunk"], cfg["decay"])
    return policy, {"env": env, "dataset": payload["dataset"], "training": training, "config": cfg}


def _check_config(path: Path, payload: dict) -> dict:
    cfg = payload.get("config")
    if not isinstance(cfg, dict):
        raise TeleopError(f"{path}: 'config' must be a dict")
    if cfg.get("policy") not in POLICIES:
        raise TeleopError(
            f"{path}: config 'policy' must be one of {', '.join(POLICIES)}, not "
            f"{str(cfg.get('policy'))[:40]!r}"
        )
    for key in CONFIG_INTS:
        value = cfg.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise TeleopError(
                f"{path}: config {key!r} must be a positive integer, not {str(value)[:40]!r}"
            )
    decay = cfg.get("decay")
    if (
        isinstance(decay, bool)
        or not isinstance(decay, int | float)
        or not (math.isfinite(decay) and decay >= 0)
    ):
        raise TeleopError(f"{path}: config 'decay' must be a number >= 0, not {str(decay)[:40]!r}")
    return {**{k: cfg[k] for k in (*CONFIG_INTS, "policy")}, "decay": float(decay)}


def _vector(path: Path, payload: dict, key: str, size: int) -> np.ndarray:
    import torch

    value = payload.get(key)
    if not isinstance(value, torch.Tensor) or not value.is_floating_point():
        raise TeleopError(f"{path}: {key!r} must be a floating-point tensor")
    if tuple(value.shape) != (size,):
        raise TeleopError(
            f"{path}: {key!r} has shape {tuple(value.shape)}, the config says ({size},)"
        )
    out = value.detach().to(torch.float32).numpy().copy()
    if not np.isfinite(out).all():
        raise TeleopError(f"{path}: {key!r} is not finite")
    return out


def _check_state(path: Path, state, cfg: dict) -> None:
    """Exactly the tensors of the network ``cfg`` makes (made on the meta device), of their
    shapes, dense, floating point and finite."""
    import torch

    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise TeleopError(f"{path}: 'state' must be a dict of tensors")
    with torch.device("meta"):
        expected = _net_of(cfg).state_dict()
    missing, extra = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    if missing or extra:
        raise TeleopError(
            f"{path}: 'state' is not the network its config makes ("
            + (f"lacks {missing[0]!r}" if missing else f"has {extra[0]!r}")
            + ")"
        )
    for name, tensor in expected.items():
        got = state[name]
        if tuple(got.shape) != tuple(tensor.shape):
            raise TeleopError(
                f"{path}: state {name!r} has shape {tuple(got.shape)}, the config "
                f"makes {tuple(tensor.shape)}"
            )
        if (
            got.layout != torch.strided
            or not got.is_floating_point()
            or not torch.isfinite(got).all()
        ):
            raise TeleopError(f"{path}: state {name!r} must be dense, finite floating point")


__all__ = [
    "CLIP",
    "POLICIES",
    "POLICY_FORMAT",
    "POLICY_KIND",
    "JointScale",
    "Policy",
    "load_policy",
    "make_net",
    "save_policy",
]
