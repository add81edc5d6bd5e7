"""Hand pose from a depth frame with a trained Augmented Autoencoder.

    est = HandPoseEstimator.from_checkpoint()          # the shipped assets/checkpoints/aae-cpu.pt
    pred = est.predict(depth_m, intrinsics)            # joints (21, 3) m, camera frame
    preds = est.predict_batch(depths, intrinsics)

``predict`` runs ``estimator.preprocess`` (find the hand, crop, sample, normalise), the network
at the mean of its latent, and maps joints and the reconstructed clean hand back to the camera
frame. ``confidence`` in [0, 1] says how well the estimate explains what the camera saw:
exp(-(d + w t) / d0), with d the mean distance from the input points to the nearest
reconstructed point, t the mean distance from the five estimated fingertips to the nearest input
point, w = ``TIP_WEIGHT`` and d0 = ``CONFIDENCE_SCALE``. Points the hand cannot explain (an
object, clutter, a bad crop) raise d, as does an unusual latent (it moves the reconstruction off
the input); fingertips placed where the camera saw nothing raise t (on the held-out test sets
the frames whose fingertips lie far from every input point are those with the larger errors).

A caller that tracks the hand can cut what is not the hand out of the crop before the network
sees it: ``find_hand`` gives the crop, ``separate`` (``estimator.separation``, with its named
settings ``SEPARATIONS``) keeps the surfaces connected to the last estimate's palm, and
``predict_points`` runs the network on what is left.

From the command line, a recording ``.npz`` or a folder of 16-bit depth PNGs with its
``intrinsics.json`` (``estimator.frames``) in, the joints of every frame out::

    python -m estimator.infer rec.npz --out joints.npz [--checkpoint FILE.pt] [--batch 16]
    python -m estimator.infer frames/ --out joints.json [--quiet]

``--out`` ``.npz``: ``joints`` float32 (T, 21, 3) metres in the camera frame
(``estimator.skeleton``'s joint order), NaN where no hand was found; ``confidence`` float32
(T,), NaN there; ``found`` bool (T,); ``intrinsics`` float64 (4,); ``timestamps`` float64 (T,)
when the recording has them. ``.json``: the same as lists (``null`` where no hand), with
``joint_names``, ``input``, ``frames`` and, for a folder, ``files``. The file is written
atomically; a progress bar counts the frames (``--quiet``: none); the last line of standard
output is a one-line JSON summary. A bad input is one line naming the file and key.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from estimator.camera import Intrinsics
from estimator.checkpoint import build_model, load_checkpoint
from estimator.errors import EstimatorError
from estimator.model import TEST_POINTS, for_inference
from estimator.preprocess import CropConfig, HandPoints, hand_points, normalize
from estimator.resources import asset_path
from estimator.separation import SEPARATIONS, Separation, separate
from estimator.skeleton import TIPS

SHIPPED_CHECKPOINT = "checkpoints/aae-cpu.pt"
CONFIDENCE_SCALE = 0.01  # metres
# The fingertips' part of the confidence (module docstring). Chosen by the weaker Spearman of
# the two held-out test sets' first halves (clean, interacting) over 0-0.12: 0 gave -0.41 /
# -0.50 on the whole sets, 0.05 -0.54 / -0.49, 0.1 -0.59 / -0.48 (RESULTS.md).
TIP_WEIGHT = 0.05


class HandPose(NamedTuple):
    joints: np.ndarray  # (21, 3) float32, camera frame, metres
    reconstruction: np.ndarray  # (M, 3) float32, camera frame (empty without a decoder)
    confidence: float  # in [0, 1]
    points: np.ndarray  # (N, 3) float32, the input cloud, camera frame


def _check_resamples(resamples) -> None:
    if isinstance(resamples, bool) or not isinstance(resamples, int | np.integer) or resamples < 1:
        raise EstimatorError(f"resamples must be a positive integer, got {resamples!r}")


def _nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a),) distance from each point of ``a`` to the nearest of ``b`` (|a|^2 + |b|^2 -
    2 a.b, one matmul)."""
    sq = (a**2).sum(1)[:, None] + (b**2).sum(1)[None] - 2.0 * a @ b.T
    return np.sqrt(np.maximum(sq.min(axis=1), 0.0))


def confidence_of(points: np.ndarray, reconstruction: np.ndarray, tips: np.ndarray) -> float:
    """exp(-(d + TIP_WEIGHT * t) / CONFIDENCE_SCALE): d the mean distance from each input
    point to the nearest reconstructed point, t the mean distance from each estimated
    fingertip (``tips``, (5, 3)) to the nearest input point (module docstring)."""
    d = _nearest(points, reconstruction).mean()
    t = _nearest(tips, points).mean()
    return float(np.exp(-(d + TIP_WEIGHT * t) / CONFIDENCE_SCALE))


@dataclass
class HandPoseEstimator:
    """A trained network and the preprocessing it was trained with."""

    model: torch.nn.Module
    points: int  # N of the input cloud
    crop: CropConfig
    checkpoint: dict
    # Draws of the N input points per cloud, run as one batch; the joints and the confidence
    # are their mean (a cloud's point sampling moves the joints by a few mm per draw).
    resamples: int = 1

    def __post_init__(self) -> None:
        _check_resamples(self.resamples)

    @classmethod
    def from_checkpoint(
        cls, path: str | os.PathLike | None = None, threads: int | None = None, resamples: int = 1
    ) -> HandPoseEstimator:
        """Load a checkpoint (None: the shipped one) with ``torch.load(weights_only=True)``;
        ``resamples`` draws of the input points per cloud are averaged."""
        _check_resamples(resamples)
        path = Path(path) if path is not None else asset_path(SHIPPED_CHECKPOINT)
        payload = load_checkpoint(path)
        model = for_inference(build_model(payload, path))
        points = payload["train_config"].get("test_points", TEST_POINTS["paper"])
        if isinstance(points, bool) or not isinstance(points, int) or points < 1:
            raise EstimatorError(
                f"{path}: train_config: 'test_points' must be a positive integer, got {points!r}"
            )
        if threads:
            torch.set_num_threads(threads)
        return cls(model, points, CropConfig(), payload, resamples)

    @torch.no_grad()
    def predict_points(self, clouds: list[np.ndarray], seed: int = 0) -> list[HandPose]:
        """Hand clouds (camera frame, metres) -> poses (``resamples`` draws averaged; the
        returned input cloud and reconstruction are each cloud's first draw, and for the first
        cloud that is the draw ``resamples=1`` makes with the same ``seed``)."""
        if not clouds:
            return []
        rng = np.random.default_rng(seed)
        k = self.resamples
        normalized = [normalize(c, self.points, rng) for c in clouds for _ in range(k)]
        x = torch.from_numpy(np.stack([n.points for n in normalized]))
        out = self.model(x)
        joints = out.joints.numpy()
        recon = out.reconstruction.numpy() if out.reconstruction is not None else None
        poses, tips = [], list(TIPS)
        for i in range(len(clouds)):
            draws = range(i * k, (i + 1) * k)
            joints_cam = np.mean([normalized[j].to_camera(joints[j]) for j in draws], axis=0)
            if recon is not None:
                rec = [normalized[j].to_camera(recon[j]) for j in draws]
                confidence = float(
                    np.mean(
                        [
                            confidence_of(
                                normalized[j].to_camera(normalized[j].points),
                                r,
                                normalized[j].to_camera(joints[j])[tips],
                            )
                            for j, r in zip(draws, rec, strict=True)
                        ]
                    )
                )
                rec_cam = rec[0]
            else:
                rec_cam, confidence = np.zeros((0, 3), np.float32), float("nan")
            first = normalized[i * k]
            poses.append(
                HandPose(
                    joints_cam.astype(np.float32),
                    rec_cam,
                    confidence,
                    first.to_camera(first.points),
                )
            )
        return poses

    def find_hand(
        self, depth_m: np.ndarray, intrinsics: Intrinsics, center: np.ndarray | None = None
    ) -> HandPoints:
        """The hand's crop of one depth frame (H, W) metres (0 = no reading): the box around
        ``center``, else around the nearest blob (``estimator.preprocess.hand_points``).

        Raises ``EstimatorError`` when no hand is in view.
        """
        return hand_points(np.asarray(depth_m, dtype=np.float32), intrinsics, center, self.crop)

    def predict(
        self, depth_m: np.ndarray, intrinsics: Intrinsics, center: np.ndarray | None = None
    ) -> HandPose:
        """One depth frame (H, W) metres (0 = no reading) -> the hand's pose.

        Raises ``EstimatorError`` when no hand is in view.
        """
        return self.predict_points([self.find_hand(depth_m, intrinsics, center).points])[0]

    def predict_batch(
        self, depths: np.ndarray, intrinsics: Intrinsics, centers: np.ndarray | None = None
    ) -> list[HandPose | None]:
        """Many frames (T, H, W); frames without a hand give None."""
        clouds, where = [], []
        for t, depth in enumerate(depths):
            try:
                c = None if centers is None else centers[t]
                clouds.append(
                    hand_points(np.asarray(depth, np.float32), intrinsics, c, self.crop).points
                )
                where.append(t)
            except EstimatorError:
                continue
        out: list[HandPose | None] = [None] * len(depths)
        for t, pose in zip(where, self.predict_points(clouds) if clouds else [], strict=True):
            out[t] = pose
        return out


def infer_frames(
    estimator: HandPoseEstimator, frames, batch: int = 16, progress: bool = True
) -> dict[str, np.ndarray]:
    """The joints of every frame of ``frames`` (``estimator.frames.Frames``), ``batch`` at a
    time: ``joints`` (T, 21, 3), ``confidence`` (T,) (NaN where no hand) and ``found`` (T,)."""
    from tqdm import tqdm

    n = len(frames)
    joints = np.full((n, 21, 3), np.nan, np.float32)
    confidence = np.full(n, np.nan, np.float32)
    with tqdm(total=n, desc="infer", unit="frame", disable=not progress, dynamic_ncols=True) as bar:
        for start in range(0, n, batch):
            depth = frames.depth[start : start + batch].astype(np.float32) / 1000.0
            for t, pose in enumerate(estimator.predict_batch(depth, frames.intrinsics)):
                if pose is not None:
                    joints[start + t], confidence[start + t] = pose.joints, pose.confidence
            bar.update(len(depth))
    return {"joints": joints, "confidence": confidence, "found": ~np.isnan(joints[:, 0, 0])}


def _write_output(out: Path, source: str, frames, result: dict[str, np.ndarray]) -> None:
    from estimator.io import write_json, write_npz
    from estimator.skeleton import JOINT_NAMES

    intrinsics = np.array(
        [frames.intrinsics.fx, frames.intrinsics.fy, frames.intrinsics.cx, frames.intrinsics.cy]
    )
    if out.suffix == ".npz":
        arrays = {**result, "intrinsics": intrinsics}
        if frames.timestamps is not None:
            arrays["timestamps"] = frames.timestamps
        write_npz(out, arrays, compress=True)
        return
    found = result["found"]
    doc = {
        "input": source,
        "frames": len(frames),
        "joint_names": list(JOINT_NAMES),
        "units": "metres, camera frame",
        "joints": [
            np.round(j, 6).tolist() if f else None
            for j, f in zip(result["joints"], found, strict=True)
        ],
        "confidence": [
            round(float(c), 6) if f else None
            for c, f in zip(result["confidence"], found, strict=True)
        ],
        "intrinsics": intrinsics.tolist(),
        "timestamps": None if frames.timestamps is None else frames.timestamps.tolist(),
    }
    if frames.names is not None:
        doc["files"] = frames.names
    write_json(out, doc)


def main(argv: list[str] | None = None) -> int:
    import json

    from estimator.cli import ArgumentParser, positive_int
    from estimator.frames import read_frames
    from estimator.io import ensure_writable_dir

    p = ArgumentParser(
        prog="python -m estimator.infer",
        description="Hand joints of every depth frame of a recording or a folder "
        "of 16-bit depth PNGs, by the shipped (or a given) checkpoint.",
    )
    p.add_argument(
        "input",
        metavar="INPUT",
        help="a recording .npz or a folder of depth PNGs with intrinsics.json",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE",
        help="joints.npz or joints.json (written atomically)",
    )
    p.add_argument(
        "--checkpoint",
        default=None,
        help=f"estimator checkpoint (default: the shipped {SHIPPED_CHECKPOINT})",
    )
    p.add_argument("--batch", type=positive_int, default=16, help="frames per network call")
    p.add_argument("--threads", type=positive_int, default=None, help="torch CPU threads")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    out = Path(args.out)
    if out.suffix not in (".npz", ".json"):
        raise EstimatorError(f"--out {out}: name a .npz or .json file")
    ensure_writable_dir(out.parent)
    frames = read_frames(args.input)
    estimator = HandPoseEstimator.from_checkpoint(args.checkpoint, threads=args.threads)
    start = time.perf_counter()
    result = infer_frames(estimator, frames, args.batch, not args.quiet)
    seconds = time.perf_counter() - start
    _write_output(out, args.input, frames, result)
    print(
        json.dumps(
            {
                "input": args.input,
                "out": str(out),
                "frames": len(frames),
                "found": int(result["found"].sum()),
                "seconds": round(seconds, 2),
                "frames_per_s": round(len(frames) / max(seconds, 1e-9), 1),
            }
        )
    )
    return 0


__all__ = [
    "CONFIDENCE_SCALE",
    "SEPARATIONS",
    "SHIPPED_CHECKPOINT",
    "HandPose",
    "HandPoseEstimator",
    "Separation",
    "confidence_of",
    "infer_frames",
    "main",
    "separate",
]

if __name__ == "__main__":
    from estimator.cli import run

    sys.exit(run(main))
