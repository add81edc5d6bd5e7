"""The paper's metrics for a trained estimator on shard folders.

    python -m estimator.evaluate --data data/clean-test --data data/inter-test \\
        --json runs/eval.json --plots runs/eval
    python -m estimator.evaluate --checkpoint a.pt --checkpoint b.pt --data data/inter-test ...

Per model and test set (each ``--data`` folder; its shards' ``kind`` names it clean or
interacting), over the frames' annotated joints (real sets may lack some: NaN joints). A set is
named by its folder, a real dataset (``--data synthhands:ROOT``) by its dataset; ``--data`` that
would share a name are told apart by the folder above (``test-a/clean`` -> ``test-a-clean``)
or the root's name (``synthhands-ROOTNAME``), and the same ``--data`` twice is refused:

=============================  ================================================================
``mean_joint_error_mm``        mean Euclidean joint error
``per_joint_error_mm``         21 values in the project's joint order
``fingertip_error_mm``         mean over the five tips
``correct_frame_proportion``   thresholds 0-80 mm and the fraction of frames whose worst joint
                               is within each (the paper's Fig. 4, left)
``confidence_spearman``        rank correlation of the confidence with the frame's error (it
                               should be negative), and the error of the least and most
                               confident quarters
``frames``                     frames scored
=============================  ================================================================

Plots (``--plots DIR``): the correct-frame curves and per-joint error bars of every model and
set on one figure each, and a gallery of the best and worst frames per set (the input cloud with
the true skeleton in green and the estimate in red).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from estimator.errors import EstimatorError
from estimator.skeleton import BONES, JOINT_NAMES, TIPS

THRESHOLDS_MM = np.arange(0, 81, 5)


def score(pred: np.ndarray, true: np.ndarray, confidence: np.ndarray | None = None) -> dict:
    """The metrics (module docstring) of predictions (F, 21, 3) against truth (F, 21, 3), m."""
    err = np.linalg.norm(pred - true, axis=-1) * 1000.0  # (F, 21), NaN where not annotated
    annotated = np.isfinite(err)
    frames = annotated.any(axis=1)
    err, annotated = err[frames], annotated[frames]
    worst = np.nanmax(err, axis=1)
    out = {
        "frames": len(err),
        "mean_joint_error_mm": round(float(np.nanmean(err)), 3),
        "per_joint_error_mm": [
            None if not annotated[:, j].any() else round(float(np.nanmean(err[:, j])), 3)
            for j in range(21)
        ],
        "fingertip_error_mm": round(float(np.nanmean(err[:, list(TIPS)])), 3),
        "correct_frame_proportion": {
            "thresholds_mm": THRESHOLDS_MM.tolist(),
            "proportion": [round(float((worst <= t).mean()), 4) for t in THRESHOLDS_MM],
        },
    }
    if confidence is not None:
        from scipy.stats import spearmanr

        c = np.asarray(confidence)[frames]
        per_frame = np.nanmean(err, axis=1)
        ok = np.isfinite(c)
        if ok.sum() > 3:
            q = np.quantile(c[ok], [0.25, 0.75])
            out["confidence_spearman"] = round(float(spearmanr(c[ok], per_frame[ok])[0]), 3)
            out["error_mm_least_confident_quarter"] = round(
                float(per_frame[ok][c[ok] <= q[0]].mean()), 2
            )
            out["error_mm_most_confident_quarter"] = round(
                float(per_frame[ok][c[ok] >= q[1]].mean()), 2
            )
    return out


def predict_pool(
    estimator, points: np.ndarray, batch: int = 256, progress: bool = True, desc: str = "evaluate"
):
    """Joints (F, 21, 3), confidences (F,) and the first cloud each for ``points`` (F, P, 3)."""
    joints, conf = [], []
    bar = tqdm(total=len(points), desc=desc, disable=not progress, dynamic_ncols=True)
    for start in range(0, len(points), batch):
        poses = estimator.predict_points(list(points[start : start + batch]))
        joints += [p.joints for p in poses]
        conf += [p.confidence for p in poses]
        bar.update(len(poses))
    bar.close()
    return np.stack(joints), np.array(conf)


def _set_names(data: list[str]) -> list[str]:
    """The name of each ``--data``'s test sets: the folder's name, or ``synthhands`` etc. for
    a real dataset (``NAME:ROOT``); where several ``--data`` would share a name, each gets its
    folder's parent (of a real dataset: its root's name) joined with a dash. The same ``--data``
    twice, or names that still clash, are an ``EstimatorError``."""
    from estimator.datasets import READERS

    for i, folder in enumerate(data):
        if folder in data[:i]:
            raise EstimatorError(f"--data {folder} is given twice")

    def base(folder: str) -> str:
        prefix, sep, _ = folder.partition(":")
        return prefix if sep and prefix in READERS else Path(folder).name

    def longer(folder: str) -> str:
        prefix, sep, root = folder.partition(":")
        if sep and prefix in READERS:
            return f"{prefix}-{Path(root).name}"
        path = Path(folder)
        return f"{path.parent.name}-{path.name}"

    names = [base(f) for f in data]
    names = [longer(f) if names.count(n) > 1 else n for f, n in zip(data, names, strict=True)]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise EstimatorError(
                f"--data {data[names.index(name)]} and --data {data[i]} would "
                f"both be named {name!r} in the results: evaluate them "
                "separately"
            )
    return names


def _load(folder: str, name: str, limit: int | None, progress: bool = True) -> list[tuple]:
    """The test sets of one ``--data``: (name, kind, points, joints, focal) per kind of shard
    in it, named ``name`` (``_set_names``), with ``-clean`` / ``-interacting`` added when it
    holds both kinds."""
    from estimator.pools import load_pools

    pools = load_pools([folder], progress=progress)
    sets = []
    for kind, pool in sorted(pools.items()):
        n = len(pool) if limit is None else min(limit, len(pool))
        sets.append(
            (
                name if len(pools) == 1 else f"{name}-{kind}",
                kind,
                pool.points[:n].numpy(),
                pool.joints[:n].numpy(),
                (pool.fx, pool.fy),
            )
        )
    return sets


def evaluate(
    checkpoints: list[str | None], data: list[str], limit: int | None = None, progress: bool = True
) -> tuple[dict, dict]:
    """Results by model, then set (``_set_names``); and what the plots need. ``progress``:
    the progress bars, of prediction and of a real dataset's conversion."""
    from estimator.infer import HandPoseEstimator

    results, raw = {}, {}
    sets = [
        entry
        for folder, name in zip(data, _set_names(list(data)), strict=True)
        for entry in _load(folder, name, limit, progress)
    ]
    for ckpt in checkpoints:
        est = HandPoseEstimator.from_checkpoint(ckpt)
        label = (
            "shipped"
            if ckpt is None
            else (Path(ckpt).parent.name if Path(ckpt).stem == "checkpoint" else Path(ckpt).stem)
        )
        results[label], raw[label] = {}, {}
        for name, kind, points, joints, focal in sets:
            pred, conf = predict_pool(est, points, progress=progress, desc=f"{label}:{name}")
            results[label][name] = {"kind": kind, **score(pred, joints, conf)}
            raw[label][name] = (points, joints, pred, focal)
    return results, raw


def plot(results: dict, raw: dict, folder: str | Path, gallery: bool = True) -> list[str]:
    """Correct-frame curves and per-joint errors of every model and set, and (``gallery``) each
    one's best and worst frames; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for model, sets in results.items():
        for name, r in sets.items():
            c = r["correct_frame_proportion"]
            ax.plot(c["thresholds_mm"], c["proportion"], label=f"{model} / {name}")
    ax.set_xlabel("max joint error threshold (mm)")
    ax.set_ylabel("proportion of frames")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    written.append(str(folder / "correct_frames.png"))
    fig.savefig(written[-1], dpi=130)
    plt.close(fig)

    entries = [(m, n, r) for m, sets in results.items() for n, r in sets.items()]
    fig, ax = plt.subplots(figsize=(10, 3.4))
    width = 0.8 / len(entries)
    x = np.arange(22)
    for k, (m, n, r) in enumerate(entries):
        values = [np.nan if v is None else v for v in r["per_joint_error_mm"]]
        ax.bar(x + k * width, values + [r["mean_joint_error_mm"]], width, label=f"{m} / {n}")
    ax.set_xticks(x + 0.4 - width / 2, [*JOINT_NAMES, "mean"], rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("mean error (mm)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    written.append(str(folder / "per_joint_error.png"))
    fig.savefig(written[-1], dpi=130)
    plt.close(fig)

    for model, sets in raw.items() if gallery else ():
        for name, (points, joints, pred, _) in sets.items():
            err = np.nanmean(np.linalg.norm(pred - joints, axis=-1), axis=1)
            order = np.argsort(err)
            picks = [("best", i) for i in order[:4]] + [("worst", i) for i in order[::-1][:4]]
            fig, axes = plt.subplots(2, 4, figsize=(10, 5))
            for a, (tag, i) in zip(axes.ravel(), picks, strict=True):
                _draw(a, points[i], joints[i], pred[i])
                a.set_title(f"{tag} {1000 * err[i]:.0f} mm", fontsize=8)
            fig.suptitle(f"{model} / {name}: green truth, red estimate", fontsize=9)
            fig.tight_layout()
            written.append(str(folder / f"gallery_{model}_{name}.png"))
            fig.savefig(written[-1], dpi=110)
            plt.close(fig)
    return written


def _draw(ax, points: np.ndarray, true: np.ndarray, pred: np.ndarray) -> None:
    """Points and skeletons seen by the camera: x right, y down (image axes)."""

    def uv(p):
        return p[..., 0] / p[..., 2], p[..., 1] / p[..., 2]

    u, v = uv(points)
    ax.scatter(u, v, s=1, c="0.6")
    for skel, colour in ((true, "tab:green"), (pred, "tab:red")):
        su, sv = uv(skel)
        for a, b in BONES:
            if np.isfinite(su[a]) and np.isfinite(su[b]):
                ax.plot([su[a], su[b]], [sv[a], sv[b]], c=colour, lw=1.2)
    ax.invert_yaxis()
    ax.set_aspect("equal")
    ax.axis("off")


def main(argv: list[str] | None = None) -> int:
    from estimator.cli import ArgumentParser, positive_int
    from estimator.io import write_json

    p = ArgumentParser(prog="python -m estimator.evaluate", description=__doc__.split("\n")[0])
    p.add_argument(
        "--checkpoint",
        action="append",
        default=None,
        help="a checkpoint (repeat to compare; default the shipped one)",
    )
    p.add_argument(
        "--data",
        action="append",
        required=True,
        help="a shard folder, or a real dataset as NAME:ROOT (repeat)",
    )
    p.add_argument("--json", default=None, help="write the results here")
    p.add_argument("--plots", default=None, help="folder for the figures")
    p.add_argument("--limit", type=positive_int, default=None, help="frames per set at most")
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bars (prediction, a real dataset's conversion)",
    )
    args = p.parse_args(argv)
    results, raw = evaluate(args.checkpoint or [None], args.data, args.limit, not args.quiet)
    out = {
        "results": results,
        "command": " ".join(
            ["python -m estimator.evaluate", *(argv if argv is not None else sys.argv[1:])]
        ),
    }
    if args.plots:
        out["plots"] = plot(results, raw, args.plots)
    if args.json:
        write_json(args.json, out)
    summary = {
        m: {
            n: {
                k: r[k]
                for k in (
                    "frames",
                    "mean_joint_error_mm",
                    "fingertip_error_mm",
                    "confidence_spearman",
                )
                if k in r
            }
            for n, r in sets.items()
        }
        for m, sets in results.items()
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    from estimator.cli import run

    sys.exit(run(main))
