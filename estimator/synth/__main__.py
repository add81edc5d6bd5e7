"""Synthetic hand data: ``python -m estimator.synth {generate,preview,bench,export-hand} --help``.

Examples:
    python -m estimator.synth generate --kind clean --count 20000 --out data/clean --workers 2
    python -m estimator.synth preview --out preview.png
    python -m estimator.synth bench --json
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time

from estimator.cli import ArgumentParser, positive_int, run
from estimator.errors import EstimatorError


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog="python -m estimator.synth", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)

    gen = sub.add_parser("generate", help="write npz shards of synthetic samples")
    gen.add_argument(
        "--kind",
        default="clean",
        help="what to make: clean (a hand alone) or interacting (a hand holding an "
        "object it grasped in physics)",
    )
    gen.add_argument(
        "--objects",
        default="procedural",
        help="interacting: 'procedural' (default) or a folder of OBJ/STL/PLY meshes",
    )
    gen.add_argument(
        "--split", default="train", help="interacting: which objects, train (default), test or all"
    )
    gen.add_argument("--count", type=positive_int, required=True, help="number of samples")
    gen.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    gen.add_argument(
        "--out",
        required=True,
        help="output folder (resumes if it holds a partial dataset of the same settings)",
    )
    gen.add_argument(
        "--workers",
        type=positive_int,
        default=min(2, os.cpu_count() or 1),
        help="worker processes (the bytes written do not depend on it)",
    )
    gen.add_argument("--shard-size", type=positive_int, default=250, help="samples per shard")
    gen.add_argument(
        "--points", type=positive_int, default=1024, help="points stored per sample (default 1024)"
    )
    gen.add_argument("--no-noise", action="store_true", help="exact depth, no sensor model")
    gen.add_argument(
        "--egocentric",
        type=float,
        default=0.5,
        help="share of egocentric views, the rest third person (default 0.5)",
    )
    gen.add_argument(
        "--reach-probability",
        type=float,
        default=None,
        help="share of reaching hands in the pose prior (flat or open, part-way "
        "into a grasp; default 0.15, estimator.synth.prior)",
    )
    gen.add_argument("--quiet", action="store_true", help="no progress bar")

    prev = sub.add_parser("preview", help="a PNG grid of rendered depth with the joints drawn")
    prev.add_argument("--out", default="preview.png", help="PNG path (default preview.png)")
    prev.add_argument("--seed", type=int, default=0)
    prev.add_argument("--columns", type=positive_int, default=6)
    prev.add_argument("--no-noise", action="store_true", help="exact depth, no sensor model")
    prev.add_argument(
        "--kind",
        default="clean",
        help="clean: depth frames with skeletons; interacting: grasped objects, "
        "input cloud beside the clean hand",
    )

    export = sub.add_parser(
        "export-hand",
        help="write the mean hand as MJCF, palm as the root body (teleop's 'human' robot hand)",
    )
    export.add_argument("--out", required=True, help="the .xml file to write")

    bench = sub.add_parser("bench", help="measure generation speed")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument(
        "--count",
        type=positive_int,
        default=1000,
        help="samples for the parallel run (default 1000)",
    )
    bench.add_argument(
        "--interacting-count",
        type=positive_int,
        default=1000,
        help="interacting samples for the parallel run (default 1000)",
    )
    bench.add_argument("--workers", type=positive_int, default=min(2, os.cpu_count() or 1))
    bench.add_argument("--seed", type=int, default=0)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "export-hand":
        return _export_hand(args)
    if args.command == "generate":
        return _generate(args)
    if args.command == "preview":
        from estimator.synth.preview import write_interacting_preview, write_preview

        if args.kind == "interacting":
            path = write_interacting_preview(args.out, seed=args.seed)
        elif args.kind == "clean":
            path = write_preview(
                args.out, seed=args.seed, columns=args.columns, noise=not args.no_noise
            )
        else:
            raise EstimatorError(f"unknown kind {args.kind!r}; known kinds: clean, interacting")
        print(f"preview written to {path}")
        return 0
    return _bench(args)


def _export_hand(args) -> int:
    from pathlib import Path

    from estimator.io import atomic_write
    from estimator.synth.hand import build_hand_spec

    xml = build_hand_spec(free_wrist=False).to_xml()
    atomic_write(Path(args.out), lambda f: f.write(xml.encode()))
    print(json.dumps({"written": args.out, "bytes": len(xml)}))
    return 0


def _generate(args) -> int:
    from estimator.synth.generate import generate
    from estimator.synth.prior import PosePrior
    from estimator.synth.sampler import GenerateConfig

    prior = (
        PosePrior()
        if args.reach_probability is None
        else PosePrior(reach_probability=args.reach_probability)
    )
    config = GenerateConfig(
        kind=args.kind,
        count=args.count,
        seed=args.seed,
        shard_size=args.shard_size,
        points=args.points,
        noise=not args.no_noise,
        egocentric_probability=args.egocentric,
        objects=args.objects,
        split=args.split,
        prior=prior,
    )
    result = generate(config, args.out, workers=args.workers, progress=not args.quiet)
    print(
        f"{config.count} {config.kind} samples in {result.out} ({result.shards_written} shards "
        f"written, {result.shards_kept} kept; {result.samples_per_s:.0f} samples/s)"
    )
    return 0


def _bench(args) -> int:
    from estimator.synth.generate import generate
    from estimator.synth.sampler import GenerateConfig, Sampler, sample_rng

    config = GenerateConfig(count=args.count, seed=args.seed)
    with Sampler(config) as sampler:
        sampler.sample(sample_rng(args.seed, 0, 0))  # warm up
        n_single = 200
        start = time.perf_counter()
        for i in range(n_single):
            sampler.sample(sample_rng(args.seed, 1, i))
        single = n_single / (time.perf_counter() - start)
    with tempfile.TemporaryDirectory() as tmp:
        result = generate(config, tmp, workers=args.workers, progress=not args.json)
    inter = GenerateConfig(
        kind="interacting",
        count=args.interacting_count,
        seed=args.seed,
        shard_size=max(1, args.interacting_count // (2 * args.workers)),
    )
    with tempfile.TemporaryDirectory() as tmp:
        inter_result = generate(inter, tmp, workers=args.workers, progress=not args.json)
    report = {
        "clean_samples_per_s": round(result.samples_per_s, 1),
        "interacting_samples_per_s": round(inter_result.samples_per_s, 1),
        "interacting_count": args.interacting_count,
        "clean_samples_per_s_one_process": round(single, 1),
        "workers": args.workers,
        "count": args.count,
        "points_per_sample": config.points,
        "window": config.window,
        "cpu_count": os.cpu_count(),
        "note": "rates are end to end: worker start-up, grasping (interacting), rendering, "
        "noise, cropping and shard writing",
    }
    if args.json:
        print(json.dumps(report))
    else:
        for key, value in report.items():
            print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(run(main))
