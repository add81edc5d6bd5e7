"""Teleoperation recordings replayed in the grasp env and saved as a Minari dataset.

    python -m teleop.imitation.collect --recordings recs --out teleop/grasp-adroit-truth-v0 \\
        --source truth [--noise 0.01 --repeats 5] [--hand adroit] [--root DIR] \\
        [--checkpoint aae.pt] [--author NAME] [--author-email ADDR] [--code-permalink URL] \\
        [--robot-start env|run] [--overwrite]

Per recording (``*.npz`` of the folder, in name order), one episode:

1. **retarget**: ``teleop.run.run`` (no video, into a temporary folder) turns the recording's
   hand (``--source estimate``: the estimator's joints, the shipped checkpoint or
   ``--checkpoint``; ``truth``: the recorded true joints) into the commanded robot joint targets
   ``robot_target`` of its ``trajectory.npz``;
2. **resample**: those targets, linearly interpolated onto the env's control rate (30 Hz) over
   the recording's timestamps;
3. **replay**: ``teleop/GraspImitation-v0`` (``--hand``, train split, dense reward) under
   ``minari.DataCollector`` (infos recorded) is reset with seed ``--seed + i`` (i: the
   recordings replayed before it) and
   ``options={"object": <the recording's object>, "object_pose": <its first recorded pose>}``
   (the robot where the env's reset draws it, so that the demonstrations start as the env's own
   episodes do; with ``--robot-start run`` also ``"robot_qpos": <the run's start>``: the robot
   where the run brought it at its first frame with a hand); the targets are taken from the
   run's first frame with a hand on (``teleop.run``'s ``robot_start_frame``: before it the
   run's robot waited); each target becomes an action (the inverse of ``action_to_targets``,
   clipped to [-1, 1]); after the last one the last action is held until the 150-step time
   limit truncates the episode (a longer recording is cut there). The episode is replayed once
   unrecorded first (the env is deterministic given the seed and options): one whose simulation
   diverges (the env truncates it with ``info["diverged"]``) is skipped, not saved as data;
4. **perturb** (``--noise SIGMA``, DART-style; Laskey et al. 2017): ``--repeats`` more episodes
   of the recording from the same reset, each executing the actions plus Gaussian noise of
   standard deviation SIGMA (action units, every joint, every step, clipped to [-1, 1]; seeded
   by the episode) while the dataset records the demonstration's own actions. The states drift
   off the demonstration and the labels lead back to it: what behaviour cloning lacks when its
   own small errors compound. Their metadata says ``noise`` and ``demo_episode`` (the clean
   one's id); a perturbed episode that diverges is dropped, counted in ``perturbed_diverged``.

A recording without a procedural object, one ``teleop.run`` refuses, or one whose replay
diverges is skipped with a line on stderr (the summary counts the ``diverged`` ones). The
dataset (``--out``, a Minari id ``(namespace/)name-vN``) goes to Minari's root
(``MINARI_DATASETS_PATH`` or ``~/.minari/datasets``; ``--root DIR`` instead). Its metadata,
what a user of the dataset needs:

- ``env_spec`` (and ``eval_env_spec``, the same): ``teleop/GraspImitation-v0`` with every
  keyword but ``render_mode`` spelled out (``env_kwargs``: hand, objects, split, reward,
  control_hz, max_timestep), so ``dataset.recover_environment()`` makes the env the data came
  from even if a default changes;
- ``requirements``: ``aae-teleop==<this version>`` (installing it registers the env) and
  ``mujoco~=<this version>`` (the physics); Minari warns on recovering the env where they are
  not met;
- ``algorithm_name`` "teleop-replay", ``description``; ``author``, ``author_email`` and
  ``code_permalink`` as given (``--author``, ``--author-email``, ``--code-permalink URL``: the
  code at the commit that made it), none unless given;
- ``teleop_collect``: the source, hand, per-episode recording files / objects / replay success,
  the skipped recordings and why, the command, and ``run_settings``: how ``teleop.run``
  perceived the hand (for the estimate its ``separation``, ``shape_confidence`` and
  ``contact_snap``) and its ``palm_clearance``.
"""

from __future__ import annotations

import json
import shlex
import shutil
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import gymnasium
import numpy as np
from tqdm import tqdm

from teleop import TeleopError
from teleop.cli import ERRORS
from teleop.imitation import (
    check_dataset_id,
    dataset_exists,
    dataset_root,
    datasets_path,
    require_minari,
    targets_to_actions,
)

ALGORITHM = "teleop-replay"
SOURCES = ("estimate", "truth")
ROBOT_STARTS = ("env", "run")  # --robot-start
PACKAGE = "aae-teleop"  # the distribution that registers the env (its gymnasium.envs entry point)


# what teleop.run recorded of its settings (how it perceived the hand: the estimate's
# separation, shape hold, contact snap and carry smoothing; and its palm clearance), kept in the
# dataset's metadata
RUN_SETTINGS = (
    "separation",
    "shape_confidence",
    "contact_snap",
    "carry_smoothing",
    "palm_clearance",
)


def env_kwargs(hand: str) -> dict:
    """Every keyword of ``teleop/GraspImitation-v0`` but ``render_mode``, its defaults with
    ``hand``: the dataset's env spec then says the whole env, not only what differs from
    today's defaults."""
    import inspect

    from teleop.envs.grasp import GraspImitationEnv

    params = inspect.signature(GraspImitationEnv).parameters
    return {name: p.default for name, p in params.items() if name != "render_mode"} | {"hand": hand}


def requirements() -> list[str]:
    """The pip requirements that recover the dataset's env (Minari's ``requirements``): this
    package at its version (it registers the env) and MuJoCo at this minor version (its physics
    changes between minor releases)."""
    import importlib.metadata

    import mujoco

    try:
        ours = f"{PACKAGE}=={importlib.metadata.version(PACKAGE)}"
    except importlib.metadata.PackageNotFoundError:  # a checkout on sys.path, not installed
        ours = PACKAGE
    return [ours, f"mujoco~={mujoco.__version__}"]


def retarget(
    recording: str | Path, hand: str, source: str, checkpoint: str | None, control_hz: float = 30.0
) -> dict:
    """The recording's robot targets at ``control_hz``, from the frame at which the run
    brought the robot to the hand (``robot_start_frame``; the frames before it the robot
    waited): ``targets`` (T, n), ``joint_names``, ``object`` (name), ``object_pose`` (7,) its
    first recorded pose, ``robot_qpos`` (n,) the run's start (the first target; None where the
    run started from the reference pose, and its targets from its first frame), ``run`` (the
    metrics)."""
    from teleop.recording import first_object_pose, load_recording
    from teleop.run import run

    rec = load_recording(recording)
    obj = rec.meta.get("object") if isinstance(rec.meta.get("object"), dict) else {}
    name, pose = obj.get("name"), first_object_pose(rec.meta, str(recording))
    if not name or pose is None:
        raise TeleopError(f"{recording}: the recording's meta names no object and start pose")
    tmp = Path(tempfile.mkdtemp(prefix="teleop-collect-"))
    try:
        metrics = run(
            str(recording),
            hand,
            str(tmp / "run"),
            video=False,
            source=source,
            overwrite=True,
            checkpoint=checkpoint,
            progress=False,
        )
        with np.load(tmp / "run" / "trajectory.npz", allow_pickle=False) as z:
            targets = z["robot_target"].astype(np.float64)
            names = [str(n) for n in z["robot_joint_names"]]
            stamps = z["timestamps"].astype(np.float64)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if metrics.get("object") != name:
        raise TeleopError(f"{recording}: object {name!r} is not in the procedural library")
    start = metrics.get("robot_start_frame")
    targets, stamps = targets[start or 0 :], stamps[start or 0 :]
    grid = (
        stamps[0]
        + np.arange(int(np.floor((stamps[-1] - stamps[0]) * control_hz + 1e-6)) + 1) / control_hz
    )
    resampled = np.stack(
        [np.interp(grid, stamps, targets[:, j]) for j in range(targets.shape[1])], axis=1
    )
    return {
        "targets": resampled,
        "joint_names": names,
        "object": name,
        "object_pose": np.asarray(pose, dtype=np.float64),
        "robot_qpos": None if start is None else targets[0].copy(),
        "run": metrics,
    }


class ActionNoise(gymnasium.Wrapper):
    """Adds Gaussian noise to the actions the env executes (``sigma`` in action units, clipped
    to [-1, 1]); whoever records above it (``minari.DataCollector``) sees the clean ones. Its
    ``spec`` is the env's: the noise is how the data was collected, not part of the task."""

    def __init__(self, env, sigma: float = 0.0):
        super().__init__(env)
        self.sigma = sigma
        self.rng = np.random.default_rng(0)

    @property
    def spec(self):
        return self.env.spec

    def step(self, action):
        if self.sigma > 0:
            noise = self.sigma * self.rng.standard_normal(np.shape(action))
            action = np.clip(action + noise, -1.0, 1.0).astype(np.float32)
        return self.env.step(action)


def _replay(env, actions: np.ndarray, seed: int, options: dict) -> dict:
    """One episode of ``actions`` from ``env.reset(seed, options)``, the last action held until
    it ends: ``steps``, ``success``, ``terminated``, ``max_lift_m`` and ``diverged`` (why its
    simulation diverged, or None)."""
    env.reset(seed=seed, options=options)
    success, lift, steps = False, 0.0, 0
    while True:
        _, _, terminated, truncated, info = env.step(actions[min(steps, len(actions) - 1)])
        steps += 1
        success |= bool(info["success"])
        lift = max(lift, float(info["lift_m"]))
        if terminated or truncated:
            break
    diverged = env.unwrapped.scene.divergence if info["diverged"] else None
    return {
        "steps": steps,
        "success": success,
        "terminated": bool(terminated),
        "max_lift_m": lift,
        "diverged": diverged,
    }


def _entry(about: dict, result: dict, **more) -> dict:
    """A saved episode's metadata: the recording's (``about``), its replay's and ``more``."""
    return {
        **about,
        "steps": result["steps"],
        "success": result["success"],
        "terminated": result["terminated"],
        "max_lift_m": round(result["max_lift_m"], 4),
        **more,
    }


def collect(
    recordings: str | Path,
    dataset_id: str,
    hand: str = "adroit",
    source: str = "estimate",
    root: str | Path | None = None,
    checkpoint: str | None = None,
    seed: int = 0,
    overwrite: bool = False,
    progress: bool = True,
    command: str | None = None,
    noise: float = 0.0,
    repeats: int = 5,
    author: str | None = None,
    author_email: str | None = None,
    code_permalink: str | None = None,
    robot_start: str = "env",
) -> dict:
    """Make the dataset; returns a summary (what ``main`` prints). ``author``,
    ``author_email`` and ``code_permalink`` (a URL of the code at the commit that made it) go
    into Minari's metadata as they are; None: not recorded. ``robot_start``: ``--robot-start``."""
    if source not in SOURCES:
        raise TeleopError(f"--source must be estimate or truth, not {source!r}")
    if robot_start not in ROBOT_STARTS:
        raise TeleopError(f"--robot-start must be env or run, not {robot_start!r}")
    if not (np.isfinite(noise) and 0.0 <= noise <= 1.0):
        raise TeleopError(f"--noise must be in [0, 1] (action units), not {noise}")
    if repeats < 1:
        raise TeleopError(f"--repeats must be at least 1, not {repeats}")
    if seed < 0:
        raise TeleopError(f"--seed must be >= 0 (reset seeds are), not {seed}")
    if code_permalink is not None and not code_permalink.startswith(("https://", "http://")):
        raise TeleopError(
            f"--code-permalink {code_permalink[:80]!r}: give a URL of the code at "
            "its commit (https://...), or leave it out"
        )
    folder = Path(recordings)
    if not folder.is_dir():
        raise TeleopError(f"--recordings {folder}: no such folder")
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise TeleopError(f"--recordings {folder}: no recordings (*.npz) in it")
    minari = require_minari()
    check_dataset_id(dataset_id)
    with dataset_root(root):
        where = datasets_path()
        if dataset_exists(dataset_id):
            if not overwrite:
                raise TeleopError(
                    f"dataset {dataset_id!r} exists in {where}: pass --overwrite to replace it"
                )
        index_file = folder / "index.json"
        made_by = None
        if index_file.is_file():
            try:
                made_by = json.loads(index_file.read_text()).get("command")
            except (ValueError, AttributeError, RecursionError):
                made_by = None
        job = _Job(
            dataset_id=dataset_id,
            hand=hand,
            source=source,
            checkpoint=checkpoint,
            seed=seed,
            overwrite=overwrite,
            progress=progress,
            command=command,
            noise=noise,
            repeats=repeats if noise > 0 else 0,
            robot_start=robot_start,
            credit={
                "author": author,
                "author_email": author_email,
                "code_permalink": code_permalink,
            },
        )
        return _collect(minari, files, job, where, made_by)


@dataclass(frozen=True)
class _Job:
    """What ``collect`` was asked for, checked (``repeats`` 0 without noise; ``credit``:
    Minari's author fields)."""

    dataset_id: str
    hand: str
    source: str
    checkpoint: str | None
    seed: int
    overwrite: bool
    progress: bool
    command: str | None
    noise: float
    repeats: int
    robot_start: str
    credit: dict


def _collect(minari, files: list[Path], job: _Job, where: Path, made_by: str | None) -> dict:
    from teleop.envs import GRASP_ID

    start = time.perf_counter()
    env = gymnasium.make(GRASP_ID, **env_kwargs(job.hand))  # TeleopError for an unknown hand
    noisy = ActionNoise(env)
    collector = minari.DataCollector(noisy, record_infos=True)
    episodes, skipped, perturbed_diverged, demos, settings = [], [], 0, 0, {}
    retarget_s = replay_s = 0.0
    try:
        names = list(env.unwrapped.joint_names)
        for f in tqdm(files, desc="collect", disable=not job.progress, dynamic_ncols=True):
            t0 = time.perf_counter()
            try:
                r = retarget(f, job.hand, job.source, job.checkpoint, env.unwrapped.control_hz)
            except ERRORS as e:
                skipped.append({"file": f.name, "error": str(e)})
                print(f"skipped {f.name}: {e}", file=sys.stderr)
                continue
            t1 = time.perf_counter()
            retarget_s += t1 - t0
            settings = {k: r["run"][k] for k in RUN_SETTINGS if k in r["run"]}
            actions = _actions(env, names, r, f.name)
            ep_seed = job.seed + demos
            options = {"object": r["object"], "object_pose": r["object_pose"].tolist()}
            if job.robot_start == "run" and r["robot_qpos"] is not None:
                order = [r["joint_names"].index(n) for n in names]
                options["robot_qpos"] = r["robot_qpos"][order].tolist()
            trial = _replay(env, actions, ep_seed, options)  # not recorded
            if trial["diverged"]:
                replay_s += time.perf_counter() - t1
                error = (
                    f"the replay's simulation diverged at step {trial['steps']} "
                    f"({trial['diverged']}): not saved as data"
                )
                skipped.append({"file": f.name, "error": error, "diverged": True})
                print(f"skipped {f.name}: {error}", file=sys.stderr)
                continue
            result = _replay(collector, actions, ep_seed, options)
            demo, demos = len(episodes), demos + 1
            about = {
                "file": f.name,
                "object": r["object"],
                "seed": ep_seed,
                "frames": len(actions),
                "demo_episode": demo,
            }
            episodes.append(
                _entry(
                    about,
                    result,
                    noise=0.0,
                    demo_success=result["success"],
                    run_grasp_success=r["run"].get("grasp_success"),
                    recording_bytes=f.stat().st_size,
                )
            )
            perturbed_diverged += _perturbed(
                noisy, collector, episodes, about, actions, options, job
            )
            replay_s += time.perf_counter() - t1
        if not episodes:
            raise TeleopError(f"no recording could be replayed ({skipped[-1]['error']})")
        if dataset_exists(job.dataset_id) and job.overwrite:
            shutil.rmtree(where / job.dataset_id)
        dataset = _create(collector, env, job)
    finally:
        collector.close()
    info = {
        "source": job.source,
        "hand": job.hand,
        "checkpoint": job.checkpoint,
        "seed": job.seed,
        "noise": job.noise,
        "repeats": job.repeats,
        "robot_start": job.robot_start,
        "episodes": episodes,
        "skipped": skipped,
        "perturbed_diverged": perturbed_diverged,
        "command": job.command,
        "recordings_command": made_by,
        "run_settings": settings,
    }
    dataset.storage.update_metadata({"teleop_collect": info})
    return _report(dataset, job.dataset_id, where, info) | {
        "retarget_s": round(retarget_s, 1),
        "replay_s": round(replay_s, 1),
        "seconds": round(time.perf_counter() - start, 1),
    }


def _actions(env, names: list[str], r: dict, name: str) -> np.ndarray:
    """The env's actions for the retargeted run ``r`` of recording ``name``."""
    missing = sorted(set(names) - set(r["joint_names"]))
    if missing:
        raise TeleopError(f"{name}: the retargeted joints lack {missing[:3]}")
    targets = r["targets"][:, [r["joint_names"].index(n) for n in names]]
    return targets_to_actions(env, targets)


def _create(collector, env, job: _Job):
    """The Minari dataset of what ``collector`` recorded, described."""
    from teleop.envs import GRASP_ID

    description = (
        f"{job.hand} hand grasping and lifting procedural objects in "
        f"{GRASP_ID}: teleoperation recordings ({job.source} joints) "
        "retargeted and replayed open-loop, one episode per recording"
        + (
            f", each followed by {job.repeats} copies executed with Gaussian "
            f"action noise of {job.noise} and labelled with its actions"
            if job.repeats
            else ""
        )
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Minari's for each field left None
        return collector.create_dataset(
            dataset_id=job.dataset_id,
            eval_env=env.spec,
            algorithm_name=ALGORITHM,
            requirements=requirements(),
            description=description,
            **job.credit,
        )


def _perturbed(noisy, collector, episodes, about, actions, options, job: _Job) -> int:
    """The ``job.repeats`` noisy copies of demonstration ``about["demo_episode"]`` appended to
    ``episodes`` (each replayed once unrecorded first: one that diverges is left out); how
    many diverged."""
    demo, ep_seed, diverged = about["demo_episode"], about["seed"], 0
    seed, noise = job.seed, job.noise
    for k in range(job.repeats):
        noisy.sigma, noisy.rng = noise, np.random.default_rng([seed, demo, k])
        trial = _replay(noisy, actions, ep_seed, options)  # not recorded
        if trial["diverged"]:
            diverged += 1
            continue
        noisy.rng = np.random.default_rng([seed, demo, k])  # the same noise, recorded
        episodes.append(
            _entry(
                about,
                _replay(collector, actions, ep_seed, options),
                noise=noise,
                noise_seed=[seed, demo, k],
                demo_success=episodes[demo]["success"],
            )
        )
    noisy.sigma = 0.0
    return diverged


def _report(dataset, dataset_id: str, where: Path, info: dict) -> dict:
    """What ``collect`` prints: the dataset's counts and success rates."""
    episodes, skipped = info["episodes"], info["skipped"]
    clean = [e for e in episodes if e["noise"] == 0]
    perturbed = [e for e in episodes if e["noise"] > 0]
    return {
        "dataset": dataset_id,
        "root": str(where),
        "episodes": len(episodes),
        "demonstrations": len(clean),
        "perturbed": len(perturbed),
        "steps": int(dataset.total_steps),
        "skipped": len(skipped),
        "diverged": sum(bool(s.get("diverged")) for s in skipped),
        "perturbed_diverged": info["perturbed_diverged"],
        "replay_success_rate": round(float(np.mean([e["success"] for e in clean])), 3),
        "perturbed_success_rate": (
            round(float(np.mean([e["success"] for e in perturbed])), 3) if perturbed else None
        ),
        "bytes": sum(p.stat().st_size for p in (where / dataset_id).rglob("*") if p.is_file()),
    }


def main(argv: list[str] | None = None) -> int:
    from estimator.cli import ArgumentParser, positive_int

    p = ArgumentParser(
        prog="python -m teleop.imitation.collect", description=__doc__.split("\n")[0]
    )
    p.add_argument("--recordings", required=True, help="a folder of recording .npz files")
    p.add_argument(
        "--out", required=True, help="the dataset's Minari id, e.g. teleop/grasp-adroit-truth-v0"
    )
    p.add_argument("--hand", default="adroit", help="a robot hand of assets/hands or a TOML file")
    p.add_argument(
        "--source",
        default="estimate",
        help="estimate (default: the estimator's joints) or truth (the recorded ones)",
    )
    p.add_argument("--checkpoint", default=None, help="estimator checkpoint (default: shipped)")
    p.add_argument(
        "--root",
        default=None,
        help="datasets folder (default: MINARI_DATASETS_PATH or ~/.minari/datasets)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="the i-th recording replayed (0-based) resets with seed + i",
    )
    p.add_argument(
        "--noise",
        type=float,
        default=0.0,
        help="DART-style: also record --repeats episodes per recording executing "
        "the actions plus Gaussian noise of this standard deviation (0: none)",
    )
    p.add_argument(
        "--repeats",
        type=positive_int,
        default=5,
        help="perturbed episodes per recording with --noise (default 5)",
    )
    p.add_argument("--author", default=None, help="Minari metadata: who made the dataset")
    p.add_argument("--author-email", default=None, help="Minari metadata: how to reach them")
    p.add_argument(
        "--code-permalink",
        default=None,
        metavar="URL",
        help="Minari metadata: the code that made it, at its commit (default: none)",
    )
    p.add_argument(
        "--robot-start",
        default="env",
        help="where an episode's robot starts: env (default: the env's reset draws it, the "
        "distribution the env's own episodes start from) or run (where the teleop run brought "
        "it, the hand's first pose)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    command = shlex.join(
        ["python", "-m", "teleop.imitation.collect", *(sys.argv[1:] if argv is None else argv)]
    )
    summary = collect(
        args.recordings,
        args.out,
        args.hand,
        args.source,
        args.root,
        args.checkpoint,
        args.seed,
        args.overwrite,
        not args.quiet,
        command,
        args.noise,
        args.repeats,
        args.author,
        args.author_email,
        args.code_permalink,
        args.robot_start,
    )
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    from teleop.cli import run as run_cli

    sys.exit(run_cli(main))
