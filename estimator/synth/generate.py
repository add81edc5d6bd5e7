"""Synthetic datasets: shards of samples written by worker processes, resumable.

    generate(GenerateConfig(kind="clean", count=20000, seed=0), "data/clean", workers=2)

``make_sampler`` picks the sampler of the config's kind: ``estimator.synth.sampler.Sampler``
(a hand alone) or ``estimator.synth.interacting.InteractingSampler`` (a hand holding an object).

Reproducibility: sample ``i`` of shard ``k`` draws everything from its own generator, seeded
by ``(seed, k, i)`` (``estimator.synth.sampler.sample_rng``), and a shard's bytes depend only
on the config and ``k``; so the same seed gives the same files whatever the number of workers,
and an interrupted run resumes by making only the shards that are missing. Shards are written
atomically (``estimator.io``).

Shards follow ``estimator.shards``' format (its docstring has the table of keys); the manifest
holds the config, and ``generate`` refuses to resume a folder made with another.
"""

from __future__ import annotations

import atexit
import json
import multiprocessing as mp
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from estimator.errors import EstimatorError
from estimator.io import ensure_writable_dir, read_npz, write_json, write_npz
from estimator.shards import MANIFEST, SHARD_FORMAT_VERSION, shard_name
from estimator.synth.sampler import GenerateConfig, Sampler, ShardMaker


def make_sampler(config: GenerateConfig) -> ShardMaker:
    """The sampler of ``config.kind``."""
    if config.kind == "interacting":
        from estimator.synth.interacting import InteractingSampler

        return InteractingSampler(config)
    return Sampler(config)


# ---------------------------------------------------------------------------------------------
# Worker processes.

PARENT_POLL = 0.5  # s: how often a worker checks that the run that started it still runs
_WORKER: ShardMaker | None = None
_WORKER_OUT: Path | None = None
_WORKER_ERROR: EstimatorError | None = None


def _init_worker(config: GenerateConfig, out: Path, parent: int) -> None:
    global _WORKER, _WORKER_OUT, _WORKER_ERROR
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()
    # One software-rasteriser thread per worker: the workers already fill the cores.
    os.environ.setdefault("LP_NUM_THREADS", "1")
    _WORKER_OUT = out
    try:
        _WORKER = make_sampler(config)
        atexit.register(_WORKER.close)  # its renderer, before the interpreter tears down GL
    except Exception as e:  # reported by the first task instead of a pool respawning forever
        _WORKER_ERROR = (
            e
            if isinstance(e, EstimatorError)
            else EstimatorError(f"worker start-up failed: {type(e).__name__}: {e}")
        )


def _exit_with_parent(parent: int) -> None:
    """End this worker once the process that started it is gone (killed, say): an orphaned
    worker would wait for work forever. A shard it was writing stays a hidden temporary."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL)
    os._exit(1)


def _work(shard: int) -> tuple[int, int]:
    if _WORKER_ERROR is not None:
        raise _WORKER_ERROR
    assert _WORKER is not None and _WORKER_OUT is not None
    arrays = _WORKER.make_shard(shard)
    write_npz(_WORKER_OUT / shard_name(_WORKER.config.kind, shard), arrays)
    return shard, len(arrays["points"])


def _generate_in_workers(
    config: GenerateConfig, out: Path, pending: list[int], workers: int, bar
) -> int:
    """Shards ``pending`` made by ``workers`` processes; the samples made. A worker that dies
    (killed, out of memory, a crash in the renderer) fails the run with one line instead of
    leaving it waiting for the shard; the shards written so far are kept for a rerun."""
    made = shards = 0
    ctx = mp.get_context("spawn")  # a fresh GL context per worker
    pool = ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_init_worker, initargs=(config, out, os.getpid())
    )
    try:
        for done in as_completed([pool.submit(_work, k) for k in pending]):
            _, n = done.result()
            made, shards = made + n, shards + 1
            bar.update(n)
    except BrokenProcessPool:
        pool.shutdown(wait=False, cancel_futures=True)
        raise EstimatorError(
            f"{out}: a worker process died before finishing its shard; the shards written are "
            f"kept ({shards} by this run): rerun to resume"
        ) from None
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)  # workers finish the shard they are on
        raise
    pool.shutdown()
    return made


def _remove_temporaries(out: Path) -> None:
    for tmp in out.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def _shard_is_complete(path: Path, config: GenerateConfig, shard: int) -> bool:
    try:
        z = read_npz(path)
    except EstimatorError:
        return False
    return (
        int(z.get("format_version", -1)) == SHARD_FORMAT_VERSION
        and int(z.get("seed", -1)) == config.seed
        and len(z.get("points", ())) == config.shard_count(shard)
    )


@dataclass
class GenerateResult:
    out: Path
    shards_written: int
    shards_kept: int
    samples: int
    seconds: float

    @property
    def samples_per_s(self) -> float:
        return self.samples / self.seconds if self.seconds > 0 else float("nan")


def generate(
    config: GenerateConfig, out: str | os.PathLike, workers: int = 1, progress: bool = True
) -> GenerateResult:
    """Make (or finish) the dataset of ``config`` in folder ``out``.

    An existing manifest must describe the same config: then the shards already complete are
    kept and only the missing ones are made.
    """
    if workers <= 0:
        raise EstimatorError(f"workers must be a positive integer, got {workers}")
    out = ensure_writable_dir(out)
    _remove_temporaries(out)
    manifest_path = out / MANIFEST
    # Compared as JSON reads it back (tuples become lists).
    wanted = json.loads(
        json.dumps({"format_version": SHARD_FORMAT_VERSION, "config": config.to_json()})
    )
    if manifest_path.exists():
        try:
            existing = json.loads(manifest_path.read_text())
        except (OSError, ValueError) as e:
            raise EstimatorError(f"{manifest_path}: unreadable manifest ({e})") from None
        if not isinstance(existing, dict):
            raise EstimatorError(f"{manifest_path}: a manifest is a JSON object")
        if {k: existing.get(k) for k in wanted} != wanted:
            raise EstimatorError(
                f"{out} holds a dataset made with other settings (see {manifest_path}); "
                "use another --out or the same settings to resume"
            )
    write_json(manifest_path, {**wanted, "complete": False})

    pending = [
        k
        for k in range(config.num_shards)
        if not _shard_is_complete(out / shard_name(config.kind, k), config, k)
    ]
    kept = config.num_shards - len(pending)
    done_samples = sum(
        config.shard_count(k) for k in range(config.num_shards) if k not in set(pending)
    )
    start = time.perf_counter()
    bar = tqdm(
        total=config.count,
        initial=done_samples,
        unit="sample",
        disable=not progress,
        desc=f"{config.kind} -> {out}",
        dynamic_ncols=True,
    )
    made = 0
    try:
        if workers == 1 or len(pending) <= 1:
            with make_sampler(config) as sampler:
                for k in pending:
                    arrays = sampler.make_shard(k)
                    write_npz(out / shard_name(config.kind, k), arrays)
                    made += len(arrays["points"])
                    bar.update(len(arrays["points"]))
        else:
            made = _generate_in_workers(config, out, pending, min(workers, len(pending)), bar)
    finally:
        bar.close()
        _remove_temporaries(out)
    seconds = time.perf_counter() - start
    write_json(
        manifest_path,
        {
            **wanted,
            "complete": True,
            "shards": [shard_name(config.kind, k) for k in range(config.num_shards)],
            "samples": config.count,
        },
    )
    return GenerateResult(out, len(pending), kept, made, seconds)


__all__ = ["GenerateResult", "generate", "make_sampler"]
