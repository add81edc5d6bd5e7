"""The project's seeded recording set: synthetic recordings of the hand grasping procedural
objects, made on first use into the cache and shared by the commands that measure on recordings
(``teleop.perception_eval``, ``teleop.transfer``).

Per object split (``train``, ``test``), the set is the sequence of recordings that ``python -m
teleop.imitation.make_recordings --split SPLIT --seed SEED`` makes (the same files, the same
bytes; 96 frames each); a command takes its first N of each split, so a smaller set is a prefix
of a larger one and both share the files. They are made into
``estimator.resources.cache_path("recordings", set_name(seed))`` (one folder per split), a
recording at a time, each written atomically, so that an interrupted making resumes where it
stopped; an attempt whose grasp cannot be planned is noted in the split's ``skipped.json`` and
not tried again.

A third kind, ``reach``, holds recordings whose hand reaches for the object and withdraws
without closing (``teleop.record_synthetic --no-grasp``), of objects of both splits (the
attempts of ``make_recordings --split all``): the robot must leave those objects on the table.
A fourth, ``end``, holds grasps of one end of a long object (``teleop.record_synthetic
--grasp-at end``; the objects of those attempts that have a long axis): the robot must hold the
object on the half that the human's fingertips held.
"""

from __future__ import annotations

import json
import sys
import zipfile
from pathlib import Path

from tqdm import tqdm

from teleop import TeleopError

SEED = 100
SET_VERSION = 3  # raised whenever the recordings of the same seed change
REACH = "reach"  # the kind of no-grasp recordings
END = "end"  # the kind of grasps of one end of a long object


def set_name(seed: int = SEED) -> str:
    """The cache folder's name of the set of ``seed``: its version and seed."""
    return f"seeded-v{SET_VERSION}-seed{seed}"


def seeded_set(counts: dict[str, int], seed: int = SEED, progress: bool = True) -> list[Path]:
    """The first ``counts[split]`` recordings of each split (module docstring), made where
    they are missing."""
    from estimator.resources import cache_path

    root = cache_path("recordings", set_name(seed))
    have = sum(min(count, len(list((root / s).glob("rec_*.npz")))) for s, count in counts.items())
    total = sum(counts.values())
    bar = tqdm(
        total=total,
        initial=have,
        desc="recordings (made once)",
        disable=not progress or have >= total,
        dynamic_ncols=True,
    )
    try:
        return [
            f
            for split, count in counts.items()
            for f in _made(root / split, split, count, seed, bar)
        ]
    finally:
        bar.close()


def recording_files(paths: list[str]) -> list[Path]:
    """The recordings ``paths`` name (files, and the ``*.npz`` under folders), each checked to
    hold the true joints and the camera's pose; a one-line ``TeleopError`` otherwise."""
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.rglob("*.npz"))
            if not found:
                raise TeleopError(f"--recordings {p}: no recordings (*.npz) in it")
            files += found
        elif p.is_file():
            files.append(p)
        else:
            raise TeleopError(f"--recordings {p}: no such file or folder")
    for f in files:
        _check_scorable(f)
    return files


def _check_scorable(path: Path) -> None:
    """``path`` has the keys a score needs, read from the archive's member names alone."""
    from teleop.recording import load_recording

    try:
        with zipfile.ZipFile(path) as z:
            keys = {Path(n).stem for n in z.namelist()}
    except (OSError, zipfile.BadZipFile):
        load_recording(path)  # its one-line RecordingError says what the file is not
        raise TeleopError(f"{path}: not a recording archive") from None
    if "joints" not in keys:
        raise TeleopError(f"{path}: the recording has no true joints ('joints') to score against")
    if "camera_to_world" not in keys:
        raise TeleopError(
            f"{path}: camera_to_world is missing: perception cuts the table with the camera's pose"
        )


def _made(folder: Path, split: str, count: int, seed: int, bar) -> list[Path]:
    """The first ``count`` recordings of ``make_recordings`` for ``split`` (``REACH``: the
    attempts of split ``all``, recorded ``--no-grasp``; ``END``: ``_end_attempts``) and ``seed``
    in ``folder``: those there are reused, the others made (failed attempts noted in
    ``skipped.json``)."""
    from estimator.io import write_json
    from estimator.objects import ObjectLibrary
    from teleop.cli import ERRORS
    from teleop.imitation.make_recordings import attempts
    from teleop.record_synthetic import SET_ROUNDS, record
    from teleop.recording import save_recording

    folder.mkdir(parents=True, exist_ok=True)
    noted = folder / "skipped.json"
    skipped = json.loads(noted.read_text()) if noted.is_file() else []
    tried = {(s["object"], s["seed"]) for s in skipped}
    library, written = ObjectLibrary.procedural(), []
    reach, end = split == REACH, split == END
    planned = (
        _end_attempts(library, seed, count)
        if end
        else attempts("all" if reach else split, seed, count)
    )
    for name, attempt_seed in planned:
        if len(written) == count:
            break
        path = folder / f"rec_{len(written):03d}_{name}.npz"
        if path.is_file():
            written.append(path)
            continue
        if (name, attempt_seed) in tried:
            continue
        try:
            rec = record(
                library.get(name),
                attempt_seed,
                grasp=not reach,
                at="end" if end else "middle",
                rounds=SET_ROUNDS,
            )
        except ERRORS as e:
            skipped.append({"object": name, "seed": attempt_seed, "error": str(e)})
            write_json(noted, skipped)
            continue
        save_recording(rec, path)
        written.append(path)
        bar.update(1)
    if len(written) < count:
        print(f"warning: {folder}: only {len(written)} of {count} recordings", file=sys.stderr)
    return written


def _end_attempts(library, seed: int, count: int) -> list[tuple[str, int]]:
    """The (object, seed) attempts of the ``END`` kind: ``make_recordings``' attempts of split
    ``all`` for ``6 * count + 10`` recordings, in order, with the objects that have no ends
    left out (``record_synthetic.long_axis``)."""
    from teleop.imitation.make_recordings import attempts
    from teleop.record_synthetic import long_axis

    def has_ends(name: str) -> bool:
        try:
            long_axis(library.get(name))
        except TeleopError:
            return False
        return True

    planned = attempts("all", seed, 6 * count + 10)
    ends = {n: has_ends(n) for n in dict.fromkeys(n for n, _ in planned)}
    return [(n, s) for n, s in planned if ends[n]]


__all__ = ["END", "REACH", "SEED", "SET_VERSION", "recording_files", "seeded_set", "set_name"]
