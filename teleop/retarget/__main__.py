"""``python -m teleop.retarget {bench,preview}``: the retargeting benchmark and pictures."""

from __future__ import annotations

import sys

import teleop.retarget
from teleop.retarget.bench import bench
from teleop.retarget.preview import preview


def main(argv: list[str] | None = None) -> int:
    import json

    from estimator.cli import ArgumentParser, positive_int

    p = ArgumentParser(
        prog="python -m teleop.retarget", description=teleop.retarget.__doc__.split("\n")[0]
    )
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="speed and accuracy on a natural pose stream")
    b.add_argument("--hand", default="adroit")
    b.add_argument("--frames", type=positive_int, default=600)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument(
        "--baseline",
        default=None,
        help="'scipy': also a plain SciPy least-squares IK on the same stream",
    )
    v = sub.add_parser("preview", help="a PNG of the robot in retargeted pose families")
    v.add_argument("--hand", default="adroit")
    v.add_argument("--out", required=True)
    args = p.parse_args(argv)
    if args.command == "preview":
        print(preview(args.hand, args.out))
        return 0
    result = bench(args.hand, args.frames, args.seed, args.baseline)
    print(json.dumps(result) if args.json else "\n".join(f"{k}: {v}" for k, v in result.items()))
    if not result["mount_ok"]:
        print(
            f"warning: {args.hand}: mount check failed: {result['mount_problem']}", file=sys.stderr
        )
    return 0


if __name__ == "__main__":
    from teleop.cli import run

    sys.exit(run(main))
