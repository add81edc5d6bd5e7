"""Behaviour cloning on a teleoperation dataset, evaluated in the grasp env.

    python -m teleop.imitation.bc --dataset teleop/grasp-adroit-truth-v0 --eval-episodes 50 \\
        --json bc.json [--save bc.pt] [--seed 0 1 2] [--root DIR] [--episodes successful|all] \\
        [--policy residual|absolute] [--epochs N] [--results RESULTS.md]
    python -m teleop.imitation.bc eval --policy bc.pt [--dataset ID] [--root DIR] \\
        [--eval-episodes 50] [--seed N ...] [--json OUT]

**Training**: every step of the Minari dataset's episodes (``--dataset``, under ``--root`` or
Minari's root) is a pair (observation, action); ``--episodes successful`` (default) keeps those
of the demonstrations that succeeded (and of their perturbed copies, ``collect --noise``),
``all`` every episode. Observations are standardised (the data's mean and standard deviation,
floored at ``STD_FLOOR``; standardised values clipped to +-``CLIP``); a torch MLP (``--layers``
hidden layers of ``--hidden`` ReLU units) regresses, mean-squared error, Adam (``--lr``),
minibatches of ``--batch-size``, for ``--epochs`` passes (default: about 300,000 samples'
worth, at least 20), seeded by ``--seed``, on one CPU thread:

- ``--policy residual`` (default): the action minus the current joint positions in action
  units (the observation's first n values mapped onto [-1, 1] as actions are): the net learns
  where to move from here, and a net that outputs zero holds still; the policy's action is
  the joint positions plus the net's output, clipped to [-1, 1];
- ``--policy absolute``: the action itself, through a tanh.

Each observation predicts the next ``--chunk`` actions (default 10; its episode's last one
repeated past its end), and a step's action is the temporal ensemble of the predictions made
for it (``Policy.act``, ``--decay``): a policy of single actions shakes the arm, and white noise
of 0.01 on the arm's targets alone drops 16 of 18 successful demonstrations.

**Evaluation**: success (``info["success"]`` at any step, the 150-step episode run to its end)
in fresh resets of the dataset's env (its ``env_spec``: hand, reward) on these sets:

======================== =========================================================================
dataset_starts           the dataset's own demonstrations (not their perturbed copies): their
                         reset seeds and options (object and recorded start pose); policies
                         ``replay`` (the episode's actions open-loop, then its last action
                         held) and ``bc``
seen_objects_new_poses   the objects of the dataset's demonstrations in turn (whether or not
                         BC trained on them), each at a pose the env draws (its own reset:
                         upright, random yaw and arm offset) from seeds never in the data
train_split_new_poses    the env's train split (objects drawn uniformly, most never in the data),
                         seeds never in the data
test_split               the env's test split, objects no dataset of train recordings holds
======================== =========================================================================

The last three take ``--eval-episodes`` episodes each, policies ``bc`` and ``random`` (uniform
actions, seeded). The ``replay`` of ``dataset_starts`` is the ceiling: the demonstrations' own
actions from their own starts, what imitating them perfectly would reach.

**Seeds**: ``--seed`` takes one or more; each trains a policy and evaluates it (a seed sets the
training's randomness and the eval episodes: reset seeds ``EVAL_SEED[set] + seed`` onwards),
the replay once (it is deterministic). ``--save FILE`` writes each trained policy
(``teleop.imitation.policy``'s policy file: the weights, standardisation, joint ranges, config,
env and dataset; FILE itself for one seed, ``FILE-seedN.pt`` for several); ``bc eval --policy
FILE`` evaluates one again, by default on the dataset and seed it was trained with (the same
episodes and figures as the training run's evaluation).

**Output**: ``--json`` gets everything (``runs``: per seed ``training``, ``evaluation`` and
``policy_file``; ``replay``; ``summary``: per eval set and policy every seed's episodes pooled,
with ``per_seed`` successes), written atomically. ``--results FILE`` (none unless given) writes
or replaces FILE's ``## Grasp imitation`` section: the table of successes per seed (train-split
and test-split objects among the sets, the replay ceiling above), the pooled table, the
commands (the recordings' and the dataset's, from its metadata, and this one), the data sizes,
timings, the date and the hand. The last line of standard output is a one-line JSON summary.
"""

from __future__ import annotations

import argparse
import datetime
import json
import shlex
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from estimator.io import write_json, write_section
from teleop import TeleopError
from teleop.imitation import dataset_env_kwargs, dataset_root, datasets_path, load_dataset
from teleop.imitation.policy import (
    CLIP,
    POLICIES,
    JointScale,
    Policy,
    load_policy,
    make_net,
    save_policy,
)

STD_FLOOR = 1e-3
EVAL_SEED = {
    "seen_objects_new_poses": 1_000_000,
    "train_split_new_poses": 2_000_000,
    "test_split": 3_000_000,
}
SECTION = "## Grasp imitation"


EPISODES = ("successful", "all")
DEFAULT_SAMPLES = 300_000  # default epochs: about this many samples seen, at least MIN_EPOCHS
MIN_EPOCHS = 20


@dataclass
class Data:
    obs: np.ndarray  # (N, d) float32
    act: np.ndarray  # (N, n) float32
    episodes: list[dict]  # per episode: id, seed, options, actions (T, n), noise, demo_success
    episode_of: np.ndarray  # (N,) the index into episodes of each pair

    def select(self, which: str) -> Data:
        """The pairs of ``which`` episodes (``EPISODES``)."""
        if which not in EPISODES:
            raise TeleopError(f"--episodes must be one of {', '.join(EPISODES)}, not {which!r}")
        if which == "all":
            return self
        keep = np.array([bool(e["demo_success"]) for e in self.episodes])
        if not keep.any():
            raise TeleopError(
                "no demonstration in the dataset succeeded: pass --episodes all "
                "to clone them anyway"
            )
        rows = keep[self.episode_of]
        return Data(self.obs[rows], self.act[rows], self.episodes, self.episode_of[rows])

    @property
    def demonstrations(self) -> list[dict]:
        """The episodes that are demonstrations, not perturbed copies."""
        return [e for e in self.episodes if not e["noise"]]


def read_dataset(dataset) -> Data:
    """The (observation, action) pairs of a Minari dataset and its episodes' resets; where
    ``teleop.imitation.collect`` made it, which episodes are perturbed copies."""
    obs, act, episodes, owner = [], [], [], []
    metadata = list(dataset.storage.get_episode_metadata(dataset.episode_indices))
    collected = (dataset.storage.metadata.get("teleop_collect") or {}).get("episodes") or []
    if len(collected) != len(metadata):
        collected = [{}] * len(metadata)  # not ours, or edited: every episode a demonstration
    for ep, meta, info in zip(dataset.iterate_episodes(), metadata, collected, strict=True):
        o, a = np.asarray(ep.observations, np.float32), np.asarray(ep.actions, np.float32)
        if o.ndim != 2 or a.ndim != 2 or len(o) != len(a) + 1:
            raise TeleopError(
                f"{dataset.spec.dataset_id}: episode {ep.id} has observations "
                f"{o.shape} and actions {a.shape}; expected (T+1, d) and (T, n)"
            )
        success = np.asarray((ep.infos or {}).get("success", [False]), dtype=bool).any()
        obs.append(o[:-1])
        act.append(a)
        owner.append(np.full(len(a), len(episodes)))
        options = meta.get("options") or {}
        episodes.append(
            {
                "id": int(ep.id),
                "seed": meta.get("seed"),
                "actions": a,
                "options": {
                    k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in options.items()
                },
                "noise": float(info.get("noise") or 0.0),
                "demo_success": bool(info.get("demo_success", success)),
            }
        )
    if not episodes:
        raise TeleopError(f"{dataset.spec.dataset_id}: the dataset has no episodes")
    return Data(np.concatenate(obs), np.concatenate(act), episodes, np.concatenate(owner))


def train(
    data: Data,
    epochs: int | None = None,
    batch_size: int = 256,
    lr: float = 1e-3,
    hidden: int = 256,
    layers: int = 2,
    seed: int = 0,
    progress: bool = True,
    policy: str = "residual",
    joints: JointScale | None = None,
    chunk: int = 1,
    decay: float = 0.01,
) -> tuple[Policy, dict]:
    """The BC policy and its training record (loss per epoch, seconds). ``epochs`` None: enough
    to see ``DEFAULT_SAMPLES`` samples, at least ``MIN_EPOCHS``; ``joints``: the env's joint
    ranges, which a residual policy needs; ``chunk``: actions predicted per observation (the
    episode's next ones, its last repeated past its end), ``decay`` their ensemble's."""
    import torch

    if epochs is None:
        epochs = max(MIN_EPOCHS, -(-DEFAULT_SAMPLES // max(1, len(data.obs))))
    if epochs < 1 or batch_size < 1 or not lr > 0:
        raise TeleopError("--epochs and --batch-size must be at least 1, --lr positive")
    if policy not in POLICIES:
        raise TeleopError(f"--policy must be one of {', '.join(POLICIES)}, not {policy!r}")
    if policy == "residual" and joints is None:
        raise TeleopError("a residual policy needs the env's joint ranges")
    if chunk < 1:
        raise TeleopError(f"--chunk must be at least 1, not {chunk}")
    if not (np.isfinite(decay) and decay >= 0):
        raise TeleopError(f"--decay must be a number >= 0, not {decay}")
    with _one_thread(torch):
        start = time.perf_counter()
        torch.manual_seed(seed)
        residual = policy == "residual"
        mean = data.obs.mean(axis=0)
        std = np.maximum(data.obs.std(axis=0), STD_FLOOR)
        x = torch.from_numpy(np.clip((data.obs - mean) / std, -CLIP, CLIP).astype(np.float32))
        target = chunk_targets(data, chunk)
        if residual:
            target -= joints(data.obs)[:, None, :]
        y = torch.from_numpy(target.reshape(len(target), -1))
        net = make_net(x.shape[1], y.shape[1], hidden, layers, tanh=not residual)
        opt = torch.optim.Adam(net.parameters(), lr=lr)
        g = torch.Generator().manual_seed(seed)
        losses = []
        for _ in tqdm(range(epochs), desc="bc", disable=not progress, dynamic_ncols=True):
            order = torch.randperm(len(x), generator=g)
            total = 0.0
            for i in range(0, len(x), batch_size):
                idx = order[i : i + batch_size]
                loss = torch.nn.functional.mse_loss(net(x[idx]), y[idx])
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(idx)
            losses.append(total / len(x))
        net.eval()
        record = {
            "policy": policy,
            "chunk": chunk,
            "decay": decay,
            "epochs": epochs,
            "batch_size": batch_size,
            "lr": lr,
            "hidden": hidden,
            "layers": layers,
            "seed": seed,
            "samples": len(x),
            "parameters": sum(p.numel() for p in net.parameters()),
            "loss_first": round(losses[0], 6),
            "loss_last": round(losses[-1], 6),
            "seconds": round(time.perf_counter() - start, 1),
        }
        return Policy(net, mean, std, joints if residual else None, chunk, decay), record


@contextmanager
def _one_thread(torch):
    """torch on one thread for the block: so small a net gains nothing from more, and on busy
    cores they wait (10x)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def chunk_targets(data: Data, chunk: int) -> np.ndarray:
    """Per pair, the actions of its episode from its step on, ``chunk`` of them (the episode's
    last repeated past its end): (N, chunk, n). An episode's pairs are consecutive, in order."""
    out = np.empty((len(data.act), chunk, data.act.shape[1]), np.float32)
    bounds = np.flatnonzero(np.diff(data.episode_of)) + 1
    for rows in np.split(np.arange(len(data.act)), bounds):
        t = np.minimum(np.arange(len(rows))[:, None] + np.arange(chunk)[None], len(rows) - 1)
        out[rows] = data.act[rows][t]
    return out


def rollout(env, act, seed: int, options: dict | None = None) -> dict:
    """One episode to its end; ``act(obs, step)`` gives the action."""
    obs, _ = env.reset(seed=seed, options=options)
    success, ret, lift, steps = False, 0.0, 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(act(obs, steps))
        steps += 1
        ret += float(reward)
        success |= bool(info["success"])
        lift = max(lift, float(info["lift_m"]))
        if terminated or truncated:
            return {
                "success": success,
                "return": ret,
                "max_lift_m": lift,
                "steps": steps,
                "object": info["object"],
            }


def _summary(results: list[dict]) -> dict:
    return {
        "success_rate": round(float(np.mean([r["success"] for r in results])), 4),
        "successes": int(sum(r["success"] for r in results)),
        "episodes": len(results),
        "mean_return": round(float(np.mean([r["return"] for r in results])), 3),
        "mean_max_lift_m": round(float(np.mean([r["max_lift_m"] for r in results])), 4),
    }


def _check_seeds(data: Data, episodes: int, seed: int) -> None:
    """A TeleopError where ``evaluate`` could not keep its eval episodes apart from the data's."""
    if episodes < 1:
        raise TeleopError(f"--eval-episodes must be at least 1, not {episodes}")
    used = {e["seed"] for e in data.episodes}
    for name, base in EVAL_SEED.items():
        if used & set(range(base + seed, base + seed + episodes)):
            raise TeleopError(
                f"the dataset's reset seeds overlap the {name} eval seeds "
                f"{base + seed}..: pass another --seed"
            )


def evaluate(
    policy: Policy,
    data: Data,
    env_id: str,
    env_kwargs: dict,
    episodes: int = 50,
    seed: int = 0,
    progress: bool = True,
    replay: bool = True,
) -> dict:
    """Success rates per eval set and policy (see the module docstring) in
    ``gymnasium.make(env_id, **env_kwargs)`` (its split replaced per set); each a dict of
    ``success_rate`` in [0, 1], ``successes``, ``episodes``, ``mean_return``,
    ``mean_max_lift_m``; plus ``seconds``. ``replay`` False: no open-loop replay of the
    demonstrations (it is the same for every seed)."""
    import gymnasium

    import teleop.envs  # noqa: F401  (registers the env)

    _check_seeds(data, episodes, seed)
    start = time.perf_counter()
    kwargs = dict(env_kwargs)
    demos = data.demonstrations
    objects = [e["options"].get("object") for e in demos]
    bar = tqdm(
        total=len(demos) * (1 + replay) + episodes * 6,
        desc="eval",
        disable=not progress,
        dynamic_ncols=True,
    )

    bc = policy.act

    def run_set(env, policies: dict, resets: list[tuple[int, dict | None, int]]) -> dict:
        out = {}
        for pname, make in policies.items():
            results = []
            for seed_i, options, index in resets:
                results.append(rollout(env, make(index, seed_i), seed_i, options))
                bar.update(1)
            out[pname] = _summary(results) | {
                "objects": sorted({r["object"] for r in results}) if len(results) <= 64 else None
            }
        return out

    def random_policy(_, seed_i):
        space = env.action_space
        space.seed(seed_i)
        return lambda obs, step: space.sample()

    sets, env = {}, None
    try:
        env = gymnasium.make(env_id, **(kwargs | {"split": "train"}))

        def open_loop(index, _):
            actions = demos[index]["actions"]
            return lambda obs, step: actions[min(step, len(actions) - 1)]

        sets["dataset_starts"] = run_set(
            env,
            ({"replay": open_loop} if replay else {}) | {"bc": lambda i, s: bc},
            [(e["seed"], e["options"] or None, i) for i, e in enumerate(demos)],
        )
        known = [o for o in objects if o]
        base = EVAL_SEED["seen_objects_new_poses"] + seed
        sets["seen_objects_new_poses"] = run_set(
            env,
            {"bc": lambda i, s: bc, "random": random_policy},
            [
                (base + i, {"object": known[i % len(known)]} if known else None, i)
                for i in range(episodes)
            ],
        )
        base = EVAL_SEED["train_split_new_poses"] + seed
        sets["train_split_new_poses"] = run_set(
            env,
            {"bc": lambda i, s: bc, "random": random_policy},
            [(base + i, None, i) for i in range(episodes)],
        )
        env.close()
        env = gymnasium.make(env_id, **(kwargs | {"split": "test"}))
        base = EVAL_SEED["test_split"] + seed
        sets["test_split"] = run_set(
            env,
            {"bc": lambda i, s: bc, "random": random_policy},
            [(base + i, None, i) for i in range(episodes)],
        )
    finally:
        if env is not None:
            env.close()
        bar.close()
    return {
        "sets": sets,
        "seconds": round(time.perf_counter() - start, 1),
        "eval_seeds": {k: v + seed for k, v in EVAL_SEED.items()},
    }


def seed_list(seeds) -> list[int]:
    """``seeds`` (an int or several) as a list of distinct ints, or a TeleopError."""
    seeds = [seeds] if isinstance(seeds, int | np.integer) else list(seeds)
    if not seeds or any(isinstance(s, bool) or not isinstance(s, int | np.integer) for s in seeds):
        raise TeleopError(f"--seed must be one or more integers, not {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise TeleopError(f"--seed {' '.join(map(str, seeds))}: a seed is repeated")
    return [int(s) for s in seeds]


def policy_paths(save: str | Path, seeds: list[int]) -> list[Path]:
    """Where ``--save FILE`` puts each seed's policy: FILE itself for one seed, else FILE with
    ``-seedN`` before its suffix (``bc.pt`` -> ``bc-seed0.pt``, ``bc-seed1.pt``...)."""
    save = Path(save)
    if save.is_dir():
        raise TeleopError(f"--save {save}: a folder; name the policy file (e.g. bc.pt)")
    if len(seeds) == 1:
        return [save]
    return [save.with_name(f"{save.stem}-seed{s}{save.suffix}") for s in seeds]


def run_bc(
    dataset_id: str,
    eval_episodes: int = 50,
    root: str | None = None,
    epochs: int | None = None,
    batch_size: int = 256,
    lr: float = 1e-3,
    hidden: int = 256,
    layers: int = 2,
    seeds: int | list[int] = 0,
    progress: bool = True,
    episodes: str = "successful",
    policy: str = "residual",
    chunk: int = 10,
    decay: float = 0.01,
    save: str | Path | None = None,
) -> dict:
    """Load, then train and evaluate once per seed of ``seeds``; the result (what ``--json``
    gets). ``save``: write each seed's policy file (``policy_paths``)."""
    start = time.perf_counter()
    seeds = seed_list(seeds)
    paths = policy_paths(save, seeds) if save else [None] * len(seeds)
    with dataset_root(root):
        dataset = load_dataset(dataset_id)
        where = datasets_path()
        data = read_dataset(dataset)
        meta = dict(dataset.storage.metadata)
    kwargs = dataset_env_kwargs(dataset, dataset_id)  # our env, a shipped hand: nothing else
    env_id = dataset.spec.env_spec.id
    chosen = data.select(episodes)
    joints, _ = _env_facts(env_id, kwargs)
    runs = []
    for i, (seed, path) in enumerate(zip(seeds, paths, strict=True)):
        bc, training = train(
            chosen,
            epochs=epochs,
            batch_size=batch_size,
            lr=lr,
            hidden=hidden,
            layers=layers,
            seed=seed,
            progress=progress,
            policy=policy,
            joints=joints,
            chunk=chunk,
            decay=decay,
        )
        training["episodes"] = episodes
        training["trained_episodes"] = len(np.unique(chosen.episode_of))
        if path is not None:
            save_policy(
                path, bc, env_id=env_id, env_kwargs=kwargs, dataset=dataset_id, training=training
            )
        evaluation = evaluate(
            bc, chosen, env_id, kwargs, eval_episodes, seed, progress, replay=i == 0
        )
        runs.append(
            {
                "seed": seed,
                "training": training,
                "evaluation": evaluation,
                "policy_file": None if path is None else str(path),
            }
        )
    collect_info = meta.get("teleop_collect") or {}
    return {
        "dataset": dataset_id,
        "root": str(where),
        "hand": kwargs.get("hand", "adroit"),
        "source": collect_info.get("source"),
        "date": _now(),
        "data": _data_record(data, collect_info, where / dataset_id),
        **_pooled(runs),
        "commands": {
            "recordings": collect_info.get("recordings_command"),
            "collect": collect_info.get("command"),
        },
        "seconds": round(time.perf_counter() - start, 1),
    }


def run_eval(
    policy_file: str | Path,
    dataset_id: str | None = None,
    root: str | None = None,
    eval_episodes: int = 50,
    seeds: int | list[int] | None = None,
    progress: bool = True,
) -> dict:
    """Evaluate a saved policy (``bc eval``) on the eval sets of ``dataset_id`` (None: the one
    it was trained on), once per seed of ``seeds`` (None: its training seed, which repeats its
    training run's evaluation); the result (what ``--json`` gets)."""
    start = time.perf_counter()
    policy, info = load_policy(policy_file)
    dataset_id = dataset_id or info["dataset"]
    seeds = seed_list(info["training"].get("seed", 0) if seeds is None else seeds)
    with dataset_root(root):
        dataset = load_dataset(dataset_id)
        where = datasets_path()
        data = read_dataset(dataset)
    kwargs = dataset_env_kwargs(dataset, dataset_id)
    env_id = dataset.spec.env_spec.id
    _, dims = _env_facts(env_id, kwargs)
    cfg = info["config"]
    if info["env"]["id"] != env_id or dims != (cfg["obs_dim"], cfg["act_dim"]):
        raise TeleopError(
            f"{policy_file}: a policy of {info['env']['id']} (observation "
            f"{cfg['obs_dim']}, action {cfg['act_dim']}) cannot act in "
            f"{dataset_id}'s env {env_id} (observation {dims[0]}, action "
            f"{dims[1]})"
        )
    runs = [
        {
            "seed": seed,
            "evaluation": evaluate(
                policy, data, env_id, kwargs, eval_episodes, seed, progress, replay=i == 0
            ),
        }
        for i, seed in enumerate(seeds)
    ]
    return {
        "policy_file": str(policy_file),
        "dataset": dataset_id,
        "root": str(where),
        "hand": kwargs.get("hand", "adroit"),
        "date": _now(),
        "policy": cfg,
        "training": info["training"],
        **_pooled(runs),
        "seconds": round(time.perf_counter() - start, 1),
    }


def _now() -> str:
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


def _data_record(data: Data, collect_info: dict, folder: Path) -> dict:
    """The ``data`` entry of a result: the dataset's sizes and what ``collect`` recorded."""
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    demos = [e for e in collect_info.get("episodes") or [] if not e.get("noise")]
    return {
        "episodes": len(data.episodes),
        "demonstrations": len(data.demonstrations),
        "perturbed_episodes": len(data.episodes) - len(data.demonstrations),
        "noise": collect_info.get("noise", 0.0),
        "steps": len(data.obs),
        "obs_dim": int(data.obs.shape[1]),
        "act_dim": int(data.act.shape[1]),
        "dataset_bytes": size,
        "recordings_bytes": sum(e.get("recording_bytes", 0) for e in demos),
        "recording_frames": sum(e.get("frames", 0) for e in demos),
        "objects": sorted(
            {e["options"].get("object") for e in data.episodes if e["options"].get("object")}
        ),
        "collect_replay_successes": sum(bool(e.get("success")) for e in demos),
        "run_grasp_successes": sum(bool(e.get("run_grasp_success")) for e in demos),
    }


def _pooled(runs: list[dict]) -> dict:
    """``seeds``, ``runs``, ``replay`` (the open-loop replay of the demonstrations from their
    own starts: the ceiling, the same for every seed) and ``summary``: per eval set and policy,
    every run's episodes pooled (``success_rate``, ``successes``, ``episodes``, ``mean_return``,
    ``mean_max_lift_m``) and ``per_seed``, the successes of each run in order."""
    by_set: dict[str, dict[str, list[dict]]] = {}
    for run in runs:
        for set_name, policies in run["evaluation"]["sets"].items():
            for pname, s in policies.items():
                by_set.setdefault(set_name, {}).setdefault(pname, []).append(s)
    summary = {}
    for set_name, policies in by_set.items():
        summary[set_name] = {}
        for pname, ss in policies.items():
            n, k = sum(s["episodes"] for s in ss), sum(s["successes"] for s in ss)
            summary[set_name][pname] = {
                "success_rate": round(k / n, 4),
                "successes": k,
                "episodes": n,
                "mean_return": round(sum(s["mean_return"] * s["episodes"] for s in ss) / n, 3),
                "mean_max_lift_m": round(
                    sum(s["mean_max_lift_m"] * s["episodes"] for s in ss) / n, 4
                ),
                "per_seed": [s["successes"] for s in ss],
            }
    replay = runs[0]["evaluation"]["sets"]["dataset_starts"].get("replay")
    return {"seeds": [r["seed"] for r in runs], "runs": runs, "replay": replay, "summary": summary}


def _env_facts(env_id: str, kwargs: dict) -> tuple[JointScale, tuple[int, int]]:
    """The env's joint ranges and its (observation, action) sizes."""
    import gymnasium

    import teleop.envs  # noqa: F401  (registers the env)

    env = gymnasium.make(env_id, **kwargs)
    try:
        low, high = env.unwrapped.joint_range
        dims = (int(env.observation_space.shape[0]), int(env.action_space.shape[0]))
        return JointScale(low.astype(np.float32), high.astype(np.float32)), dims
    finally:
        env.close()


SET_LABELS = {
    "dataset_starts": "dataset starts",
    "seen_objects_new_poses": "seen objects, new poses",
    "train_split_new_poses": "train-split objects",
    "test_split": "test-split objects",
}


def _seed_table(result: dict) -> list[str]:
    """The table of successes: the replay (the ceiling), BC per seed and pooled, random."""
    sets, summary, seeds = list(SET_LABELS), result["summary"], result["seeds"]
    every = f"all {len(seeds)}" if len(seeds) > 1 else str(seeds[0])

    def cell(s: dict | None, rate: bool) -> str:
        if s is None:
            return "–"
        return f"{s['successes']}/{s['episodes']}" + (f" ({s['success_rate']:.3f})" if rate else "")

    rows = [
        "| policy | `--seed` | " + " | ".join(SET_LABELS[s] for s in sets) + " |",
        "| --- " * (2 + len(sets)) + "|",
    ]
    rows.append(
        "| replay (the ceiling: the demonstrations' own actions) | – | "
        + " | ".join(cell((summary.get(s) or {}).get("replay"), True) for s in sets)
        + " |"
    )
    for i, run in enumerate(result["runs"]):
        ev = run["evaluation"]["sets"]
        rows.append(
            f"| bc | {run['seed']} | "
            + " | ".join(cell((ev.get(s) or {}).get("bc"), len(seeds) == 1) for s in sets)
            + " |"
        )
        if i == 0 and len(seeds) == 1:
            break
    if len(seeds) > 1:
        rows.append(
            f"| bc | {every} | "
            + " | ".join(cell((summary.get(s) or {}).get("bc"), True) for s in sets)
            + " |"
        )
    rows.append(
        f"| random | {every} | "
        + " | ".join(cell((summary.get(s) or {}).get("random"), True) for s in sets)
        + " |"
    )
    return rows


def results_section(result: dict) -> str:
    """The RESULTS.md section of a result."""
    d, runs = result["data"], result["runs"]
    t = runs[0]["training"]
    rows = []
    for set_name, policies in result["summary"].items():
        for pname, s in policies.items():
            rows.append(
                f"| {pname} | {set_name} | {s['success_rate']:.3f} "
                f"({s['successes']}/{s['episodes']}) | {s['episodes']} | "
                f"{s['mean_return']:.1f} | {s['mean_max_lift_m']:.3f} |"
            )
    commands = [
        c
        for c in (
            result["commands"].get("recordings"),
            result["commands"].get("collect"),
            result["commands"].get("bc"),
        )
        if c
    ]
    demos = d.get("demonstrations", d["episodes"])
    perturbed = (
        f" and {d['perturbed_episodes']} perturbed copies of them (actions executed "
        f"with Gaussian noise of {d['noise']} in action units, the demonstration's "
        "recorded: `collect --noise`)"
        if d.get("perturbed_episodes")
        else ""
    )
    head = (
        "its outputs added to the joint positions (residual)"
        if t.get("policy") == "residual"
        else "tanh out"
    )
    if t.get("chunk", 1) > 1:
        head += (
            f", the next {t['chunk']} actions per step, temporally ensembled (decay {t['decay']})"
        )
    per_seed = "; ".join(
        f"seed {r['seed']}: MSE {r['training']['loss_first']} -> {r['training']['loss_last']}, "
        f"training {r['training']['seconds']} s, evaluation {r['evaluation']['seconds']} s"
        for r in runs
    )
    lines = [
        SECTION,
        "",
        f"Date: {result['date']}. Hand: {result['hand']}. Dataset `{result['dataset']}` "
        f"(Minari, joints source: {result.get('source')}): {demos} demonstrations{perturbed}, "
        f"{d['episodes']} episodes, {d['steps']} steps, observation {d['obs_dim']}, action "
        f"{d['act_dim']}; {d['dataset_bytes'] / 1e6:.2f} MB on disk, from {demos} recordings "
        f"({d['recording_frames']} frames at 30 Hz, "
        f"{d['recordings_bytes'] / 1e6:.1f} MB). "
        f"Objects: {', '.join(d['objects'])}. Demonstrations that succeed: "
        f"{d['collect_replay_successes']}/{demos} replayed in the env when collected, "
        f"{d['run_grasp_successes']}/{demos} by `teleop.run`'s own `grasp_success` "
        "(lift >= 5 cm, touching at the end).",
        "",
        f"BC: MLP {t['layers']} x {t['hidden']} ReLU, {head} ({t['parameters']} parameters), "
        f"trained on {_which(t.get('episodes', 'all'))} episodes ({t.get('trained_episodes')} "
        f"episodes, {t['samples']} pairs), {t['epochs']} epochs, batch {t['batch_size']}, Adam lr "
        f"{t['lr']}, once per seed ({per_seed}); all {result['seconds']} s.",
        "",
        *_seed_table(result),
        "",
        "Over all seeds:",
        "",
        "| policy | eval set | success rate | episodes | mean return | mean max lift (m) |",
        "| --- | --- | --- | --- | --- | --- |",
        *rows,
        "",
        "Eval sets: `dataset_starts` the dataset's demonstrations (seeds, objects, recorded "
        "start poses; `replay` = their actions open-loop, the ceiling of imitating them); "
        "`seen_objects_new_poses` the demonstrations' objects, at poses the env draws; "
        "`train_split_new_poses` env split train (objects drawn from the whole split, most never "
        "in the data); `test_split` env split test. A seed sets the training and the eval "
        "episodes. Success: held >= 10 cm up with >= 2 fingers for 0.5 s, at any step of the "
        "150-step episode.",
        "",
        "Commands:",
        "",
        "```",
        *commands,
        "```",
        "",
    ]
    return "\n".join(lines)


def _which(episodes: str) -> str:
    return "all" if episodes == "all" else f"the {episodes}"


def write_results(path: str | Path, result: dict) -> None:
    """Atomically write or replace the section in ``path`` (created when absent)."""
    write_section(path, results_section(result), SECTION)


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def build_parser():
    """The training command's parser (``bc eval`` has ``build_eval_parser``)."""
    from estimator.cli import ArgumentParser, positive_int

    p = ArgumentParser(
        prog="python -m teleop.imitation.bc",
        description=__doc__.split("\n")[0],
        epilog="python -m teleop.imitation.bc eval --policy FILE evaluates a "
        "saved policy (eval --help)",
    )
    p.add_argument("--dataset", required=True, help="a Minari dataset id")
    p.add_argument(
        "--eval-episodes",
        type=positive_int,
        default=50,
        help="episodes per eval set (the dataset's own starts: all of them)",
    )
    p.add_argument("--json", default=None, help="write the result here")
    p.add_argument(
        "--save",
        default=None,
        metavar="FILE",
        help="write the trained policy here (with several seeds, FILE-seedN.pt each)",
    )
    p.add_argument(
        "--root",
        default=None,
        help="datasets folder (default: MINARI_DATASETS_PATH or ~/.minari/datasets)",
    )
    p.add_argument(
        "--epochs",
        type=positive_int,
        default=None,
        help=f"default: enough to see {DEFAULT_SAMPLES:,} samples, at least {MIN_EPOCHS}",
    )
    p.add_argument(
        "--episodes",
        default="successful",
        choices=EPISODES,
        help="train on the successful demonstrations (and their perturbed copies; "
        "default) or on all episodes",
    )
    p.add_argument(
        "--policy",
        default="residual",
        choices=POLICIES,
        help="residual (default: joint positions + the net) or absolute",
    )
    p.add_argument(
        "--chunk",
        type=positive_int,
        default=10,
        help="actions predicted per step, temporally ensembled (default 10; 1: none)",
    )
    p.add_argument(
        "--decay",
        type=_non_negative_float,
        default=0.01,
        help="ensemble weight decay per newer prediction (default 0.01)",
    )
    p.add_argument("--batch-size", type=positive_int, default=256)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--hidden", type=positive_int, default=256)
    p.add_argument("--layers", type=positive_int, default=2)
    p.add_argument(
        "--seed",
        type=int,
        nargs="+",
        default=[0],
        help="one or more seeds (e.g. 0 1 2): train and evaluate once per seed",
    )
    p.add_argument(
        "--results",
        default=None,
        metavar="FILE",
        help="markdown file (e.g. RESULTS.md) whose imitation section is written (default: none)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def build_eval_parser():
    from estimator.cli import ArgumentParser, positive_int

    p = ArgumentParser(
        prog="python -m teleop.imitation.bc eval",
        description="Evaluate a saved behaviour-cloning policy in the grasp env.",
    )
    p.add_argument("--policy", required=True, metavar="FILE", help="a policy file (bc --save)")
    p.add_argument(
        "--dataset",
        default=None,
        help="the Minari dataset of the eval sets (default: the one it was trained on)",
    )
    p.add_argument(
        "--root",
        default=None,
        help="datasets folder (default: MINARI_DATASETS_PATH or ~/.minari/datasets)",
    )
    p.add_argument(
        "--eval-episodes",
        type=positive_int,
        default=50,
        help="episodes per eval set (the dataset's own starts: all of them)",
    )
    p.add_argument(
        "--seed",
        type=int,
        nargs="+",
        default=None,
        help="eval seeds (default: the policy's training seed)",
    )
    p.add_argument("--json", default=None, help="write the result here")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def _print_summary(result: dict) -> None:
    print(
        json.dumps(
            {
                "dataset": result["dataset"],
                "seeds": result["seeds"],
                "success_rate": {
                    f"{s}/{pname}": v["success_rate"]
                    for s, ps in result["summary"].items()
                    for pname, v in ps.items()
                },
                "seconds": result["seconds"],
            }
        )
    )


def main(argv: list[str] | None = None) -> int:
    from estimator.io import ensure_writable_dir

    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["eval"]:
        args = build_eval_parser().parse_args(argv[1:])
        outputs = [args.json]
    else:
        args = build_parser().parse_args(argv)
        outputs = [args.json, args.save, args.results]
    for out in filter(None, outputs):  # before hours of work, not after
        ensure_writable_dir(Path(out).parent)
    if argv[:1] == ["eval"]:
        result = run_eval(
            args.policy, args.dataset, args.root, args.eval_episodes, args.seed, not args.quiet
        )
    else:
        result = run_bc(
            args.dataset,
            args.eval_episodes,
            args.root,
            args.epochs,
            args.batch_size,
            args.lr,
            args.hidden,
            args.layers,
            args.seed,
            not args.quiet,
            args.episodes,
            args.policy,
            args.chunk,
            args.decay,
            args.save,
        )
        result["commands"]["bc"] = shlex.join(["python", "-m", "teleop.imitation.bc", *argv])
    if args.json:
        write_json(args.json, result)
    if getattr(args, "results", None):
        write_results(args.results, result)
    _print_summary(result)
    return 0


if __name__ == "__main__":
    from teleop.cli import run as run_cli

    sys.exit(run_cli(main))
