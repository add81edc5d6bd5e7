"""How well ``teleop.run`` sees the hand: its perception scored on recordings with true joints.

    python -m teleop.perception_eval --json eval.json          # the default set, made on first use
    python -m teleop.perception_eval --recordings recs rec.npz --separation none --json eval.json
    python -m teleop.perception_eval --source truth            # the scoring itself: 0 mm

Each recording is seen frame by frame by ``teleop.perception.Perception`` as ``teleop.run``
sees it (the table cut, the estimator of ``--checkpoint`` with its crop tracking, the
``--separation``, ``--resamples`` draws of the input points averaged, as
``teleop.perception.DEFAULT_RESAMPLES`` in ``teleop.run``; a new ``Perception`` per recording,
one estimator for all), and every estimate is scored against the recording's true joints
(camera frame, metres; ``--source truth`` scores the true joints themselves, the check that
the scoring is right). A frame
without an estimate counts in ``frames_without_estimate`` and in no error.

The figures (mm), over the frames with an estimate:

=========================  ========================================================================
``mean_mm``                mean Euclidean error over the 21 joints
``wrist_mm`` ...           the same per joint group, a finger's joints by their place from the palm
``tip_mm``                 outwards (``estimator.skeleton.FINGER_CHAINS``): ``wrist``; ``mcp``:
                           thumb_cmc and the four finger MCPs; ``pip``: thumb_mcp and the PIPs;
                           ``dip``: thumb_ip and the DIPs; ``tip``: the five tips
``pinch_error_mm``         \\|‖thumb_tip − index_tip‖ estimated − the same true\\|
``spread_error_mm``        the mean over the five tips of \\|‖tip − palm‖ estimated − true\\|, the
                           palm the mean of ``estimator.skeleton.PALM`` (the wrist and the four
                           finger MCPs): how open the hand is seen
``spread_true_mm``,        the mean ‖tip − palm‖ of the true and of the estimated joints
``spread_est_mm``
``offset_mm``              the mean over frames of ‖the frame's common offset‖, the mean error
                           vector over its 21 joints: how far the hand's place is off
``shape_mm``               ``mean_mm`` with each frame's common offset taken out first: what is
                           left of the error is the hand's shape and orientation
``confidence_spearman``    rank correlation of the estimator's confidence with the frame's
                           mean error (negative: confidence ranks errors)
=========================  ========================================================================

The JSON (``--json``) holds those over all frames of all recordings pooled, ``frames`` and
``frames_without_estimate``; ``phases`` the same per phase where a recording's meta names the
phase of each frame (``phases``, written by ``teleop.record_synthetic``: approach, descend,
close, lift, hold); ``splits`` the same per object split (meta ``object.split``);
``per_recording`` one row each (its file, object, split, grasp family and figures);
``perception_ms`` p50 and p95 of one frame's perception; ``separation_ms`` the separation
step's, when one runs; and the settings. Standard output gets the per-phase table and, as its
last line, a one-line JSON summary.

The default input (no ``--recordings``) is the first ``DEFAULT_SET`` recordings of each object
split of the project's seeded recording set (``teleop.recording_sets``), made on first use.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from estimator.skeleton import FINGER_CHAINS, JOINT_INDEX, WRIST, tip_to_palm
from teleop import TeleopError
from teleop.perception import DEFAULT_RESAMPLES, DEFAULT_SEPARATION, SEPARATION_HELP
from teleop.recording_sets import recording_files, seeded_set, set_name

DEFAULT_SET = {"train": 24, "test": 24}  # recordings per object split (``seeded_set``)
GROUPS: dict[str, list[int]] = {
    "wrist": [WRIST],
    **{
        g: [chain[k] for chain in FINGER_CHAINS.values()]
        for k, g in enumerate(("mcp", "pip", "dip", "tip"))
    },
}
PINCH = (JOINT_INDEX["thumb_tip"], JOINT_INDEX["index_tip"])


# -- the figures -------------------------------------------------------------------------------


def joint_errors_mm(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Per-joint Euclidean errors (F, 21), mm, of joints (F, 21, 3) metres."""
    return np.linalg.norm(np.asarray(est, np.float64) - true, axis=-1) * 1000.0


def group_errors_mm(errors: np.ndarray) -> dict[str, float]:
    """The mean of per-joint errors (F, 21) over each joint group (``GROUPS``) and over all."""
    out = {f"{g}_mm": float(errors[:, idx].mean()) for g, idx in GROUPS.items()}
    out["mean_mm"] = float(errors.mean())
    return out


def pinch_distances(joints: np.ndarray) -> np.ndarray:
    """‖thumb_tip − index_tip‖ (F,) of joints (F, 21, 3)."""
    return np.linalg.norm(joints[:, PINCH[0]] - joints[:, PINCH[1]], axis=-1)


def figures(est: np.ndarray, true: np.ndarray, confidence: np.ndarray | None = None) -> dict:
    """The figures of the module docstring for estimates (F, 21, 3) against the truth (F, 21,
    3), metres; a frame whose estimate is not finite has none."""
    est, true = np.asarray(est, np.float64), np.asarray(true, np.float64)
    seen = np.isfinite(est).all(axis=(1, 2))
    out: dict = {"frames": len(est), "frames_without_estimate": int((~seen).sum())}
    if not seen.any():
        return out
    e, t = est[seen], true[seen]
    errors = joint_errors_mm(e, t)
    out.update(group_errors_mm(errors))
    out["pinch_error_mm"] = float(np.abs(pinch_distances(e) - pinch_distances(t)).mean() * 1000)
    spread_e, spread_t = tip_to_palm(e), tip_to_palm(t)
    out["spread_error_mm"] = float(np.abs(spread_e - spread_t).mean() * 1000)
    out["spread_true_mm"] = float(spread_t.mean() * 1000)
    out["spread_est_mm"] = float(spread_e.mean() * 1000)
    offset = (e - t).mean(axis=1, keepdims=True)  # (F, 1, 3): the frame's common offset
    out["offset_mm"] = float(np.linalg.norm(offset, axis=-1).mean() * 1000)
    out["shape_mm"] = float(joint_errors_mm(e - offset, t).mean())
    if confidence is not None:
        c = np.asarray(confidence, np.float64)[seen]
        ok = np.isfinite(c)
        if ok.sum() > 3 and np.ptp(c[ok]) > 0:
            from scipy.stats import spearmanr

            out["confidence_spearman"] = float(spearmanr(c[ok], errors.mean(axis=1)[ok])[0])
    return {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}


def score(
    est: np.ndarray,
    true: np.ndarray,
    confidence: np.ndarray | None = None,
    phases: np.ndarray | None = None,
) -> dict:
    """``figures`` over all frames and, with ``phases`` (F,) (a name per frame, "" for none),
    per phase under ``phases`` in the order they first appear."""
    out = figures(est, true, confidence)
    if phases is not None:
        phases = np.asarray(phases)
        names = [p for p in dict.fromkeys(phases.tolist()) if p]
        out["phases"] = {
            p: figures(
                est[phases == p],
                true[phases == p],
                None if confidence is None else np.asarray(confidence)[phases == p],
            )
            for p in names
        }
    return out


def _timing_ms(seconds: list[float]) -> dict:
    ms = np.asarray(seconds) * 1000.0
    return {
        "p50": round(float(np.percentile(ms, 50)), 3),
        "p95": round(float(np.percentile(ms, 95)), 3),
        "frames": len(ms),
    }


# -- the evaluation ----------------------------------------------------------------------------


def _see(rec, perception, source: str) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """Joints (T, 21, 3) camera frame (NaN where none), confidences (T,) and seconds per frame
    of ``perception`` over ``rec``."""
    joints = np.full((rec.frames, 21, 3), np.nan)
    confidence = np.full(rec.frames, np.nan)
    seconds = []
    for t in range(rec.frames):
        t0 = time.perf_counter()
        seen = (
            perception.given(rec.joints[t]) if source == "truth" else perception.see(rec.depth[t])
        )
        seconds.append(time.perf_counter() - t0)
        if seen.joints_cam is not None:
            joints[t] = seen.joints_cam
            confidence[t] = np.nan if seen.confidence is None else seen.confidence
    return joints, confidence, seconds


def _phases(rec, path: Path) -> np.ndarray:
    """The phase of each frame (T,) from meta ``phases``, "" where the meta names none."""
    phases = rec.meta.get("phases")
    if phases is None:
        return np.full(rec.frames, "")
    if (
        not isinstance(phases, list)
        or len(phases) != rec.frames
        or not all(isinstance(p, str) for p in phases)
    ):
        raise TeleopError(f"{path}: meta 'phases' must be a list of {rec.frames} phase names")
    return np.array(phases)


def evaluate(
    files: list[Path],
    checkpoint: str | None = None,
    source: str = "estimate",
    separation: str = DEFAULT_SEPARATION,
    progress: bool = True,
    resamples: int = DEFAULT_RESAMPLES,
) -> dict:
    """The JSON of the module docstring for recordings ``files`` (``resamples``: the
    estimator's draws of the input points per frame, averaged)."""
    from teleop.perception import Perception, separation_named
    from teleop.recording import load_recording

    if source not in ("estimate", "truth"):
        raise TeleopError(f"--source must be estimate or truth, not {source!r}")
    if not files:
        raise TeleopError("no recordings to evaluate")
    settings = separation_named(separation)
    estimator = None
    if source == "estimate":
        from estimator.infer import HandPoseEstimator

        estimator = HandPoseEstimator.from_checkpoint(
            checkpoint,
            threads=1,  # as teleop.run
            resamples=resamples,
        )
    rows, pooled, seconds, separation_s = [], [], [], []
    for path in tqdm(files, desc="perception_eval", disable=not progress, dynamic_ncols=True):
        rec = load_recording(path)
        perception = Perception(rec.intrinsics_obj(), rec.camera_to_world, estimator, settings)
        joints, confidence, took = _see(rec, perception, source)
        phases = _phases(rec, path)
        obj = rec.meta.get("object") if isinstance(rec.meta.get("object"), dict) else {}
        split = str(obj.get("split", ""))
        rows.append(
            {
                "file": str(path),
                "object": obj.get("name"),
                "split": split or None,
                "grasp_family": rec.meta.get("grasp_family"),
                **score(joints, rec.joints, confidence, phases),
            }
        )
        pooled.append((joints, rec.joints, confidence, phases, np.full(rec.frames, split)))
        seconds += took
        separation_s += perception.separation_s
    est, true, conf, phases, splits = (np.concatenate(a) for a in zip(*pooled, strict=True))
    out = score(est, true, conf, phases)
    out["splits"] = {
        s: score(est[splits == s], true[splits == s], conf[splits == s], phases[splits == s])
        for s in dict.fromkeys(splits.tolist())
        if s
    }
    out["perception_ms"] = _timing_ms(seconds)
    if separation_s:
        out["separation_ms"] = _timing_ms(separation_s)
    out.update(
        recordings=len(files),
        source=source,
        separation=separation,
        resamples=resamples,
        checkpoint=checkpoint,
        per_recording=rows,
    )
    return out


def phase_table(result: dict) -> str:
    """The per-phase table (markdown) of an ``evaluate`` result: rows the phases and all."""
    head = (
        "| phase | wrist | MCP | PIP | DIP | tip | all | pinch | spread | spread true / est "
        "| frames |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = [*result.get("phases", {}).items(), ("all", result)]

    def cell(r: dict, key: str) -> str:
        return f"{r[key]:.1f}" if key in r else "—"

    lines = []
    for name, r in rows:
        spread = (
            f"{r['spread_true_mm']:.0f} / {r['spread_est_mm']:.0f}"
            if "spread_true_mm" in r
            else "—"
        )
        cells = [
            cell(r, k)
            for k in (
                "wrist_mm",
                "mcp_mm",
                "pip_mm",
                "dip_mm",
                "tip_mm",
                "mean_mm",
                "pinch_error_mm",
                "spread_error_mm",
            )
        ]
        lines.append(f"| {name} | {' | '.join(cells)} | {spread} | {r['frames']} |")
    return head + "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from estimator.cli import ArgumentParser, positive_int
    from estimator.io import atomic_write

    p = ArgumentParser(prog="python -m teleop.perception_eval", description=__doc__.split("\n")[0])
    p.add_argument(
        "--recordings",
        nargs="+",
        default=None,
        metavar="PATH",
        help="recording .npz files or folders of them (default: the seeded set, "
        "made on first use into the cache)",
    )
    p.add_argument("--json", default=None, help="write the full result here")
    p.add_argument("--checkpoint", default=None, help="estimator checkpoint (default: shipped)")
    p.add_argument(
        "--source",
        default="estimate",
        help="estimate (default) or truth (scores the true joints: 0 mm)",
    )
    p.add_argument(
        "--separation",
        default=DEFAULT_SEPARATION,
        help=SEPARATION_HELP,
    )
    p.add_argument(
        "--resamples",
        type=positive_int,
        default=DEFAULT_RESAMPLES,
        help=f"draws of the input points per frame, averaged (default {DEFAULT_RESAMPLES}, "
        "as teleop.run)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    args = p.parse_args(argv)
    files = (
        recording_files(args.recordings)
        if args.recordings is not None
        else seeded_set(DEFAULT_SET, progress=not args.quiet)
    )
    result = evaluate(
        files, args.checkpoint, args.source, args.separation, not args.quiet, args.resamples
    )
    result["input"] = (
        [str(f) for f in args.recordings]
        if args.recordings is not None
        else f"seeded set {set_name()}: {DEFAULT_SET}"
    )
    if args.json:  # keys in their order (phases as they come), not sorted
        data = (json.dumps(result, indent=1) + "\n").encode()
        atomic_write(Path(args.json), lambda f: f.write(data))
    print(phase_table(result))
    keys = (
        "mean_mm",
        "tip_mm",
        "pinch_error_mm",
        "spread_error_mm",
        "confidence_spearman",
        "frames",
        "frames_without_estimate",
        "recordings",
        "source",
        "separation",
        "resamples",
    )
    summary = {k: result[k] for k in keys if k in result}
    summary["perception_ms_p50"] = result["perception_ms"]["p50"]
    if "separation_ms" in result:
        summary["separation_ms_p50"] = result["separation_ms"]["p50"]
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    from teleop.cli import run

    sys.exit(run(main))
