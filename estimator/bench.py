"""Speed of the estimator: ``python -m estimator.bench --json``.

For the ``cpu`` and ``paper`` presets in the same run: inference latency at batch 1 with
N = 900 input points (``infer_ms_p50``, ``infer_ms_p95``: the network on a normalised cloud, as
``HandPoseEstimator.predict_points`` runs it, its batch norms folded: ``estimator.model.
for_inference``), and training throughput
(``train_samples_per_s``: forward, all four losses, backward and the Adam step on a batch of 32
at the preset's training N). Also the EMD approximation's error: the cpu preset's exact matching
on random subsets of 64 points against the exact EMD on all 256 points, for pairs of random clouds
a little apart (one a noisy copy of the other, as a reconstruction near its target).
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np
import torch

from estimator.cli import ArgumentParser, positive_int, run
from estimator.losses import emd_subset_error, total_loss
from estimator.model import (
    TEST_POINTS,
    TRAIN_POINTS,
    AugmentedAutoencoder,
    count_parameters,
    for_inference,
    preset,
)

EMD_SUBSET = {"cpu": 64, "paper": None}


def _infer(name: str, points: int, repeats: int) -> dict:
    model = AugmentedAutoencoder(preset(name)).eval()
    folded = for_inference(model)  # as HandPoseEstimator runs it
    x = torch.randn(1, points, 3) * 0.5
    times = []
    with torch.no_grad():
        for _ in range(5):
            folded(x)
        for _ in range(repeats):
            t = time.perf_counter()
            folded(x)
            times.append((time.perf_counter() - t) * 1000)
    return {
        "infer_ms_p50": round(float(np.percentile(times, 50)), 2),
        "infer_ms_p95": round(float(np.percentile(times, 95)), 2),
        "parameters": count_parameters(model),
    }


def _train(name: str, batch: int, seconds: float) -> dict:
    cfg = preset(name)
    model = AugmentedAutoencoder(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    g = torch.Generator().manual_seed(0)
    x = torch.randn(batch, TRAIN_POINTS[name], 3) * 0.5
    joints = torch.randn(batch, 21, 3) * 0.5
    clean = torch.randn(batch, cfg.grid**2, 3) * 0.5

    def step() -> None:
        losses = total_loss(
            model(x, generator=g), joints, clean, emd_subset=EMD_SUBSET[name], generator=g
        )
        opt.zero_grad()
        losses.total.backward()
        opt.step()

    step()
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or n == 0:
        step()
        n += batch
    return {
        "train_samples_per_s": round(n / (time.perf_counter() - start), 1),
        "train_points": TRAIN_POINTS[name],
        "batch": batch,
    }


def _emd_error() -> dict:
    g = torch.Generator().manual_seed(0)
    pred = torch.randn(16, 256, 3, generator=g) * 0.5
    target = pred + 0.1 * torch.randn(16, 256, 3, generator=g)
    stats = emd_subset_error(pred, target, 64)
    return {k: round(v, 4) for k, v in stats.items()}


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m estimator.bench", description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--points", type=positive_int, default=TEST_POINTS["paper"], help="inference N"
    )
    parser.add_argument("--repeats", type=positive_int, default=100)
    parser.add_argument("--seconds", type=float, default=5.0, help="per training measurement")
    parser.add_argument("--batch", type=positive_int, default=32)
    args = parser.parse_args(argv)
    torch.manual_seed(0)
    report: dict = {"torch_threads": torch.get_num_threads(), "cpu_count": os.cpu_count()}
    for name in ("cpu", "paper"):
        report[name] = {
            **_infer(name, args.points, args.repeats),
            **_train(name, args.batch, args.seconds),
        }
    report["paper_over_cpu_infer"] = round(
        report["paper"]["infer_ms_p50"] / report["cpu"]["infer_ms_p50"], 2
    )
    report["cpu_over_paper_train"] = round(
        report["cpu"]["train_samples_per_s"] / report["paper"]["train_samples_per_s"], 2
    )
    report["emd_subset64_vs_exact_256"] = _emd_error()
    print(json.dumps(report) if args.json else json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(run(main))
