"""Synthetic recordings of a hand grasping and lifting procedural objects of one split.

    python -m teleop.imitation.make_recordings --out recs --count 12 --split train --seed 0

Objects are the split's (``ObjectLibrary.procedural().names(split)``, ``estimator.objects``)
in an order shuffled by ``--seed``, one per recording; attempt ``i`` records object ``i`` of that
order (cycling) with recording seed ``seed + i`` (``teleop.record_synthetic.record``, with the
grasp search's first ``SET_ROUNDS`` rounds, as the sets it has made were). An
object/seed whose grasp cannot be planned (a TeleopError) is skipped and the next attempt made,
up to ``6 * count + 10`` attempts. Files are ``rec_NNN_<object>.npz``; ``index.json`` lists them
with their objects and seeds, the skipped attempts and the command.
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from teleop import TeleopError
from teleop.cli import ERRORS

INDEX = "index.json"


def attempts(split: str, seed: int, count: int) -> list[tuple[str, int]]:
    """The (object name, recording seed) of each attempt that ``make_recordings`` makes for
    ``count`` recordings of ``split`` with ``seed``, in order (module docstring)."""
    from estimator.objects import ObjectLibrary

    names = ObjectLibrary.procedural().names(split)
    order = [names[i] for i in np.random.default_rng(seed).permutation(len(names))]
    return [(order[i % len(order)], seed + i) for i in range(6 * count + 10)]


def make_recordings(
    out: str | Path,
    count: int,
    split: str = "train",
    seed: int = 0,
    time_scale: float = 1.0,
    noise: bool = True,
    overwrite: bool = False,
    progress: bool = True,
    command: str | None = None,
) -> dict:
    from estimator.objects import SPLITS, ObjectLibrary
    from teleop.record_synthetic import SET_ROUNDS, record
    from teleop.recording import save_recording

    if count < 1:
        raise TeleopError(f"--count must be at least 1, not {count}")
    if split not in SPLITS:
        raise TeleopError(f"--split {split!r}: use one of {', '.join(SPLITS)}")
    if not 0.1 <= time_scale <= 10:
        raise TeleopError("--time-scale must lie in [0.1, 10]")
    out = Path(out)
    old = sorted(out.glob("rec_*.npz")) if out.is_dir() else []
    if old and not overwrite:
        raise TeleopError(
            f"{out} holds {len(old)} recordings already: pass --overwrite to replace them"
        )
    if out.exists() and not out.is_dir():
        raise TeleopError(f"--out {out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    for f in old:
        f.unlink()
    library = ObjectLibrary.procedural()
    planned = attempts(split, seed, count)
    written, skipped = [], []
    start = time.perf_counter()
    bar = tqdm(total=count, desc="recordings", disable=not progress, dynamic_ncols=True)
    try:
        for name, rec_seed in planned:
            if len(written) == count:
                break
            try:
                rec = record(
                    library.get(name),
                    rec_seed,
                    noise=noise,
                    time_scale=time_scale,
                    rounds=SET_ROUNDS,
                )
            except ERRORS as e:
                skipped.append({"object": name, "seed": rec_seed, "error": str(e)})
                bar.set_postfix(skipped=len(skipped))
                continue
            path = out / f"rec_{len(written):03d}_{name}.npz"
            save_recording(rec, path)
            written.append(
                {
                    "file": path.name,
                    "object": name,
                    "seed": rec_seed,
                    "frames": int(rec.frames),
                    "bytes": path.stat().st_size,
                    "grasp_family": rec.meta.get("grasp_family"),
                }
            )
            bar.update(1)
    finally:
        bar.close()
    if not written:
        raise TeleopError(
            f"no recording could be made in {len(planned)} attempts "
            f"({skipped[-1]['error'] if skipped else 'no objects'})"
        )
    index = {
        "split": split,
        "seed": seed,
        "time_scale": time_scale,
        "noise": noise,
        "count": count,
        "recordings": written,
        "skipped": skipped,
        "seconds": round(time.perf_counter() - start, 1),
        "bytes": sum(w["bytes"] for w in written),
        "command": command,
    }
    (out / INDEX).write_text(json.dumps(index, indent=1) + "\n")
    if len(written) < count:
        print(
            f"warning: only {len(written)} of {count} recordings in {len(planned)} attempts",
            file=sys.stderr,
        )
    return index


def main(argv: list[str] | None = None) -> int:
    from estimator.cli import ArgumentParser, positive_int

    p = ArgumentParser(
        prog="python -m teleop.imitation.make_recordings", description=__doc__.split("\n")[0]
    )
    p.add_argument("--out", required=True, help="folder the recordings go to")
    p.add_argument("--count", type=positive_int, required=True, help="recordings to make")
    p.add_argument("--split", default="train", help="train (default), test or all")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        help="phase durations times this (0.5: twice as fast, half the frames)",
    )
    p.add_argument("--no-noise", action="store_true", help="perfect depth")
    p.add_argument("--overwrite", action="store_true", help="replace recordings already there")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    command = shlex.join(
        [
            "python",
            "-m",
            "teleop.imitation.make_recordings",
            *(sys.argv[1:] if argv is None else argv),
        ]
    )
    index = make_recordings(
        args.out,
        args.count,
        args.split,
        args.seed,
        args.time_scale,
        not args.no_noise,
        args.overwrite,
        not args.quiet,
        command,
    )
    print(
        json.dumps(
            {
                "out": args.out,
                "recordings": len(index["recordings"]),
                "skipped": len(index["skipped"]),
                "bytes": index["bytes"],
                "seconds": index["seconds"],
            }
        )
    )
    return 0


if __name__ == "__main__":
    from teleop.cli import run

    sys.exit(run(main))
