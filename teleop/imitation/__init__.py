"""Imitation learning from teleoperation: recordings -> Minari dataset -> behaviour cloning.

    python -m teleop.imitation.make_recordings --out recs --count 12 --split train --seed 0
    python -m teleop.imitation.collect --recordings recs --out teleop/grasp-adroit-truth-v0 \\
        --source truth
    python -m teleop.imitation.bc --dataset teleop/grasp-adroit-truth-v0 --eval-episodes 50 \\
        --seed 0 1 2 --json bc.json --save bc.pt
    python -m teleop.imitation.bc eval --policy bc-seed0.pt --json bc-eval.json

=================== ===========================================================================
make_recordings     synthetic recordings (``teleop.record_synthetic``) of a hand grasping and
                    lifting procedural objects of a split, failures skipped
collect             each recording retargeted (``teleop.run``) to robot joint targets at the
                    env's 30 Hz, replayed as actions in ``teleop/GraspImitation-v0`` reset with
                    the recording's object at its recorded start pose, recorded by
                    ``minari.DataCollector``: one episode per recording
bc                  behaviour cloning (a torch MLP, observation -> action) on a dataset, once
                    per seed, evaluated beside a random policy and the open-loop replay of the
                    dataset (the ceiling); ``bc eval`` evaluates a saved policy
policy              the policy (``Policy``: standardise, MLP, temporal ensemble) and its file
                    (``save_policy``, ``load_policy``: weights-only torch, checked on load)
=================== ===========================================================================

A dataset's ``env_spec`` is read, never made: a spec names its entry point (any callable, code
to run), so ``dataset_env_kwargs`` accepts only ``teleop/GraspImitation-v0``, made by id, with a
shipped hand and the procedural objects (a hand TOML or mesh folder named on the command line
may replace them).

Datasets live where Minari keeps them: ``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``;
``--root DIR`` (``dataset_root``) puts them under DIR instead. Minari is the package's optional
extra ``imitation`` (``minari[create,hdf5]``): ``pip install 'aae-teleop[imitation]'``, or
``pip install -e '.[imitation]'`` in a checkout; without it the commands say so in one line.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from teleop import TeleopError

MINARI_INSTALL = (
    "install the imitation extra: pip install 'aae-teleop[imitation]' "
    "(in a checkout: pip install -e '.[imitation]')"
)


def require_minari():
    """The ``minari`` module, or a TeleopError saying how to install it."""
    try:
        import minari
    except ImportError as e:
        raise TeleopError(f"minari is not installed ({e}): {MINARI_INSTALL}") from None
    return minari


@contextlib.contextmanager
def dataset_root(root: str | os.PathLike | None):
    """Within it, Minari reads and writes datasets under ``root`` (None: as set already)."""
    if root is None:
        yield
        return
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def datasets_path() -> Path:
    """Where Minari keeps datasets now."""
    path = os.environ.get("MINARI_DATASETS_PATH")
    return Path(path) if path else Path.home() / ".minari" / "datasets"


def check_dataset_id(dataset_id: str) -> None:
    """A TeleopError unless ``dataset_id`` is a valid Minari id, ``(namespace/)name-vN``."""
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        parse_dataset_id(dataset_id)
    except ValueError:
        raise TeleopError(
            f"dataset {dataset_id!r}: Minari ids look like (namespace/)name-vN, "
            "e.g. teleop/grasp-adroit-truth-v0"
        ) from None


def dataset_exists(dataset_id: str) -> bool:
    return (datasets_path() / dataset_id / "data").is_dir()


def load_dataset(dataset_id: str):
    """``minari.load_dataset`` with a one-line TeleopError for a missing or malformed id."""
    minari = require_minari()
    check_dataset_id(dataset_id)
    if not dataset_exists(dataset_id):
        raise TeleopError(
            f"no Minari dataset {dataset_id!r} in {datasets_path()} (set --root or "
            "MINARI_DATASETS_PATH; make one with python -m teleop.imitation.collect)"
        )
    return minari.load_dataset(dataset_id)


def dataset_env_kwargs(dataset, dataset_id: str, hand: str | None = None) -> dict:
    """The ``gymnasium.make(GRASP_ID, **kwargs)`` options a dataset was recorded with (module
    docstring); ``hand``, from the command line, replaces the dataset's."""
    from teleop.envs import GRASP_ID
    from teleop.hands import hand_names

    spec = dataset.spec.env_spec
    if spec is None:
        raise TeleopError(f"{dataset_id}: the dataset has no env_spec")
    if spec.id != GRASP_ID:
        raise TeleopError(f"{dataset_id}: recorded in env {spec.id!r}, not {GRASP_ID}")
    kwargs = dict(spec.kwargs)
    if hand is not None:
        kwargs["hand"] = hand
    elif kwargs.get("hand", "adroit") not in hand_names():
        raise TeleopError(
            f"{dataset_id}: env_spec hand {str(kwargs['hand'])[:80]!r} is not a "
            f"shipped hand ({', '.join(hand_names())}); name its TOML with --hand"
        )
    if kwargs.get("objects", "procedural") != "procedural":
        raise TeleopError(
            f"{dataset_id}: env_spec objects {str(kwargs['objects'])[:80]!r}: a "
            "dataset may name only the procedural objects"
        )
    return kwargs


def targets_to_actions(env, targets: np.ndarray) -> np.ndarray:
    """Actions in [-1, 1] (float32) of joint targets: the inverse of ``action_to_targets``,
    clipped."""
    u = env.unwrapped
    m = u.scene.model
    low, high = m.jnt_range[[m.joint(name).id for name in u.joint_names]].T
    a = (np.asarray(targets, dtype=np.float64) - low) / (high - low) * 2.0 - 1.0
    return np.clip(a, -1.0, 1.0).astype(np.float32)


__all__ = [
    "MINARI_INSTALL",
    "check_dataset_id",
    "dataset_env_kwargs",
    "dataset_exists",
    "dataset_root",
    "datasets_path",
    "load_dataset",
    "require_minari",
    "targets_to_actions",
]
