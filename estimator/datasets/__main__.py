"""Real datasets -> shards of the synthetic contract: ``python -m estimator.datasets convert``.

Examples:
    python -m estimator.datasets convert --dataset synthhands --root /data/SynthHands \\
        --subsets male_noobject,female_noobject --out data/synthhands-clean
    python -m estimator.datasets convert --dataset hands2017 --root /data/Hands2017 \\
        --out data/hands2017 --limit 100000
    python -m estimator.datasets convert --dataset egodexter --root /data/EgoDexter \\
        --out data/egodexter

``estimator.evaluate`` wants one kind per folder: convert SynthHands' clean and object subsets
into separate folders. Train on interacting real shards only with
``--no-interacting-reconstruction`` (their ``clean_points`` are a placeholder).
"""

from __future__ import annotations

import json
import sys

from estimator.cli import ArgumentParser, positive_int, run
from estimator.errors import EstimatorError

_ONLY = {
    "subsets": "synthhands",
    "split": "hands2017",
    "sequences": "egodexter",
    "no_mirror": "egodexter",
}


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog="python -m estimator.datasets", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)
    conv = sub.add_parser("convert", help="write a real dataset as npz shards")
    conv.add_argument("--dataset", required=True, choices=("synthhands", "hands2017", "egodexter"))
    conv.add_argument("--root", required=True, help="the dataset's folder")
    conv.add_argument("--out", required=True, help="output folder (must hold no shards)")
    conv.add_argument(
        "--points", type=positive_int, default=1024, help="points stored per frame (default 1024)"
    )
    conv.add_argument(
        "--limit", type=positive_int, default=None, help="read only the first N frames"
    )
    conv.add_argument("--seed", type=int, default=0, help="point sampling seed (default 0)")
    conv.add_argument(
        "--shard-size", type=positive_int, default=250, help="frames per shard (default 250)"
    )
    conv.add_argument(
        "--center",
        default="auto",
        choices=("auto", "joints", "detect"),
        help="crop centre: the true joints' mean (joints), the nearest blob "
        "(detect), or joints when all 21 are annotated (auto, default)",
    )
    conv.add_argument(
        "--no-clean-placeholder",
        action="store_true",
        help="leave clean_points out of interacting shards (load_pools then refuses them)",
    )
    conv.add_argument(
        "--depth-scale",
        type=float,
        default=1e-3,
        help="metres per stored depth unit (default 0.001: millimetres)",
    )
    conv.add_argument(
        "--subsets", default=None, help="synthhands: comma-separated subsets (default all)"
    )
    conv.add_argument("--split", default=None, help="hands2017: split (default training)")
    conv.add_argument(
        "--sequences",
        default=None,
        help="egodexter: comma-separated sequences, each of which must exist "
        "(default those of Desk,Fruits,Rotunda the folder holds)",
    )
    conv.add_argument(
        "--no-mirror", action="store_true", help="egodexter: keep the left hands as they are"
    )
    conv.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar (notes of frames left out are still printed)",
    )
    return parser


def _reader(args):
    from estimator.datasets import EgoDexter, Hands2017, SynthHands

    for key, dataset in _ONLY.items():
        if getattr(args, key) not in (None, False) and args.dataset != dataset:
            raise EstimatorError(f"--{key.replace('_', '-')} is for --dataset {dataset} only")
    if not args.depth_scale > 0:
        raise EstimatorError(f"--depth-scale must be positive, got {args.depth_scale}")

    def names(text):
        return tuple(s.strip() for s in text.split(",") if s.strip())

    if args.dataset == "synthhands":
        return SynthHands(
            args.root, names(args.subsets) if args.subsets else None, depth_scale=args.depth_scale
        )
    if args.dataset == "hands2017":
        return Hands2017(args.root, args.split or "training", depth_scale=args.depth_scale)
    extra = {"sequences": names(args.sequences)} if args.sequences else {}
    # unannotated frames are yielded so that convert counts them
    return EgoDexter(
        args.root,
        mirror=not args.no_mirror,
        unannotated="nan",
        depth_scale=args.depth_scale,
        **extra,
    )


def main(argv: list[str] | None = None) -> int:
    from estimator.datasets import convert

    args = _parser().parse_args(argv)
    result = convert(
        _reader(args),
        args.out,
        points=args.points,
        limit=args.limit,
        seed=args.seed,
        shard_size=args.shard_size,
        center=args.center,
        clean_placeholder=not args.no_clean_placeholder,
        progress=not args.quiet,
    )
    print(
        json.dumps(
            {
                "out": str(result.out),
                "frames": result.frames,
                "samples": result.written,
                "skipped": result.skipped,
                "shards": len(result.shards),
                "notes": list(result.notes),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(run(main))
