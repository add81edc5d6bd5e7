"""The paper's experiments, at a budget that fits the machine at hand.

    python -m estimator.experiments table1 --data data/clean-train --data data/inter-train \\
        --test data/clean-test --test data/inter-test --budget-steps 1500
    python -m estimator.experiments table2 ...   # ours, Baseline 1, Baseline 2 on Dataset B
    python -m estimator.experiments recon ...    # with vs without a clean target

Every row trains a fresh model (``estimator.train``, one preset, the same seed, data and budget)
and scores it on the test folders (``estimator.evaluate``); the table goes into ``RESULTS.md``
(its section replaced) beside the paper's numbers, with the command, budget, data sizes and date,
and its figures (correct-frame curves and per-joint errors, all rows on one plot) go to
``assets/results/EXPERIMENT/`` beside it (``--plots``).
The same command with the paper's budget (``--preset paper --device cuda --budget-steps ...``)
is the paper-scale run.

=======  ==============================================================================
table1   Datasets A-D: interacting ratio 0, 0.25, 0.5, 0.75 (Table I)
table2   Dataset B; ours, Baseline 1 (no object augmentation), Baseline 2 (no
         reconstruction decoder) (Table II)
recon    Dataset B; interacting samples reconstruct their clean hand (ours) or train pose
         and KL only, as with real data that has no clean cloud (the paper could not run it)
=======  ==============================================================================
"""

from __future__ import annotations

import datetime
import json
import os
import re
import sys
from dataclasses import replace
from pathlib import Path

from estimator.errors import EstimatorError

PAPER = {  # mean joint error (mm) on SynthHands clean / interacting
    "table1": {"A": (9.67, 19.13), "B": (9.63, 14.16), "C": (10.69, 14.35), "D": (12.52, 15.99)},
    "table2": {
        "ours": (9.63, 14.16),
        "baseline 1 (no augmentation)": (15.44, 20.78),
        "baseline 2 (no reconstruction)": (19.60, 23.46),
    },
    "recon": {},
}
TITLES = {
    "table1": "Table I: training datasets A-D",
    "table2": "Table II: ablation on Dataset B",
    "recon": "Extra ablation: a clean reconstruction target for interacting samples",
}


def rows(experiment: str) -> dict[str, dict]:
    """TrainConfig overrides per row."""
    if experiment == "table1":
        return {
            k: {"interacting_ratio": r} for k, r in zip("ABCD", (0.0, 0.25, 0.5, 0.75), strict=True)
        }
    if experiment == "table2":
        return {
            "ours": {},
            "baseline 1 (no augmentation)": {"augment": False},
            "baseline 2 (no reconstruction)": {"reconstruct": False},
        }
    if experiment == "recon":
        return {
            "with clean target (ours)": {},
            "without (pose and KL only)": {"interacting_reconstruction": False},
        }
    raise EstimatorError(f"unknown experiment {experiment!r}; known: table1, table2, recon")


def run_experiment(
    experiment: str,
    data: list[str],
    tests: list[str],
    out: str | Path,
    preset: str = "cpu",
    budget_steps: int = 1500,
    batch: int = 32,
    seed: int = 0,
    device: str = "cpu",
    limit: int | None = None,
    progress: bool = True,
    plots: str | Path | None = None,
) -> dict:
    """Mean joint error (mm) by row, then test set. With ``plots``, the rows' correct-frame
    curves and per-joint errors (``estimator.evaluate.plot``) are drawn there, all rows on one
    figure each."""
    from estimator import model
    from estimator.checkpoint import CHECKPOINT_NAME
    from estimator.evaluate import evaluate, plot
    from estimator.train import TrainConfig, train

    table = rows(experiment)
    model.preset(preset)  # validates the name
    out = Path(out)
    is_paper = preset == "paper"
    base = TrainConfig(
        preset=preset,
        steps=budget_steps,
        batch=batch,
        seed=seed,
        train_points=model.TRAIN_POINTS[preset],
        test_points=model.TEST_POINTS[preset],
        lr_start=1e-2 if is_paper else 3e-3,
        emd_subset=None if is_paper else 64,
        data=tuple(data),
        val=(),
    )
    results, scores, raw = {}, {}, {}
    for label, overrides in table.items():
        folder = out / experiment / re.sub(r"[^a-z0-9]+", "-", label.lower()).strip("-")
        cfg = replace(base, **overrides)
        resume = (folder / CHECKPOINT_NAME).exists()
        train(cfg, folder, resume=resume, device=device, progress=progress)
        row_scores, row_raw = evaluate([str(folder / CHECKPOINT_NAME)], tests, limit, progress)
        row_scores, row_raw = next(iter(row_scores.values())), next(iter(row_raw.values()))
        results[label] = {name: r["mean_joint_error_mm"] for name, r in row_scores.items()}
        scores[label], raw[label] = row_scores, row_raw
    if plots is not None:
        plot(scores, raw, plots, gallery=False)
    return results


def _sizes(folders: list[str]) -> dict[str, int]:
    from estimator.pools import load_pools

    return {f: sum(len(p) for p in load_pools([f]).values()) for f in folders}


def write_results(
    path: Path,
    experiment: str,
    results: dict,
    command: str,
    budget: str,
    sizes: dict[str, int],
    plots: Path | None = None,
) -> None:
    """Replace (or add) the experiment's section of ``RESULTS.md`` (linking the plots in
    ``plots``, if given, relative to it)."""
    tests = list(next(iter(results.values())))
    head = f"## {TITLES[experiment]}"
    lines = [
        head,
        "",
        f"Date {datetime.datetime.now(datetime.UTC).isoformat(timespec='minutes')}; "
        f"budget {budget}; data "
        f"{', '.join(f'`{k}` ({v} samples)' for k, v in sizes.items())}.",
        "",
        "```",
        command,
        "```",
        "",
        "| row | " + " | ".join(f"{t} (mm)" for t in tests) + " | paper clean / interacting |",
        "|---|" + "---|" * len(tests) + "---|",
    ]
    for label, r in results.items():
        paper = PAPER[experiment].get(label)
        lines.append(
            f"| {label} | "
            + " | ".join(f"{r[t]:.2f}" for t in tests)
            + " | "
            + (f"{paper[0]:.2f} / {paper[1]:.2f}" if paper else "—")
            + " |"
        )
    if plots is not None:
        rel = Path(os.path.relpath(plots, path.resolve().parent))
        lines += [
            "",
            f"![{TITLES[experiment]}: correct-frame proportion]"
            f"({(rel / 'correct_frames.png').as_posix()})",
            f"![{TITLES[experiment]}: per-joint error]({(rel / 'per_joint_error.png').as_posix()})",
        ]
    from estimator.io import write_section

    write_section(path, "\n".join(lines) + "\n", head)


def main(argv: list[str] | None = None) -> int:
    from estimator.cli import ArgumentParser, positive_int

    p = ArgumentParser(prog="python -m estimator.experiments", description=__doc__.split("\n")[0])
    p.add_argument("experiment", help="table1, table2 or recon")
    p.add_argument("--data", action="append", required=True, help="training shards (repeat)")
    p.add_argument("--test", action="append", required=True, help="test shards (repeat)")
    p.add_argument("--out", default="runs/experiments")
    p.add_argument("--preset", default="cpu")
    p.add_argument("--budget-steps", type=positive_int, default=1500)
    p.add_argument("--batch", type=positive_int, default=32)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--limit", type=positive_int, default=None, help="test frames per set")
    p.add_argument("--results", default="RESULTS.md")
    p.add_argument(
        "--plots",
        default=None,
        help="folder for the figures (default assets/results/EXPERIMENT beside "
        "--results; '' for none)",
    )
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    rows(args.experiment)  # validates the name
    plots = (
        Path(args.results).resolve().parent / "assets" / "results" / args.experiment
        if args.plots is None
        else Path(args.plots)
        if args.plots
        else None
    )
    results = run_experiment(
        args.experiment,
        args.data,
        args.test,
        args.out,
        args.preset,
        args.budget_steps,
        args.batch,
        args.seed,
        args.device,
        args.limit,
        not args.quiet,
        plots,
    )
    command = " ".join(
        ["python -m estimator.experiments", *(argv if argv is not None else sys.argv[1:])]
    )
    budget = (
        f"{args.budget_steps} steps of batch {args.batch}, preset {args.preset}, "
        f"{os.cpu_count()} CPU cores"
        if args.device == "cpu"
        else f"{args.budget_steps} steps of batch {args.batch}, preset {args.preset}, {args.device}"
    )
    write_results(
        Path(args.results),
        args.experiment,
        results,
        command,
        budget,
        _sizes(args.data + args.test),
        plots,
    )
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    from estimator.cli import run

    sys.exit(run(main))
