"""Every benchmark of the project in one run, into one report (``make bench`` runs it).

    python -m teleop.bench [--json assets/results/bench.json] [--results RESULTS.md] [--quick]

Each benchmark command (``BENCHES``) runs in its own subprocess, one after the other, so that
none competes with another for the cores; its JSON stdout is parsed and its figures are read
from it (``Spec``): each beside its target, with whether it is met. Ratios
where a comparison is the point come from the same run: the ``paper`` preset against ``cpu``,
and mink against a plain SciPy least-squares IK on the same keypoints.

Written:

============== ===========================================================================
``--json``     (default ``assets/results/bench.json``, atomically) ``machine`` (cores, CPU
               model, platform, load average before and after, package versions, thread
               variables), ``date`` (UTC), ``commit``, ``command``, ``seconds``, ``benches``
               (per bench: its ``command``, ``ok``, ``seconds``, and its full JSON,
               ``result``, or its one-line ``error``; a repeated bench's first figure in
               each run, ``runs``; the bench's temporary folder written
               ``$TMP``), ``figures`` and ``ratios`` (flat
               lists: ``name``, ``label``, ``value``, ``unit``, ``target``, ``comparison``
               ``>=``/``<=``, ``met``, ``source`` command, and ``error`` when it failed)
``--results``  (default ``RESULTS.md``; ``''``: none) its section between
               ``<!-- bench:start -->`` and ``<!-- bench:end -->``, replaced or appended: the
               table figure | measured | target | met, the ratios, machine, date, commands
============== ===========================================================================

A bench that fails (non-zero exit, a timeout, stdout that is not JSON, a figure's key missing)
is reported as failed with its one-line error, the others still run, the report is still
written, and the command exits 1. Unmet targets are reported, not failures: exit 0.

The settings are the benches' own defaults where README's figures were measured with them
(synth: 1000 clean and 1000 interacting samples, end to end; the 600-frame retargeting stream),
shorter timing windows elsewhere. The teleop loop's rate is the median of three runs of the
demo (``Bench.repeats``): one run of its 96 frames is under 2 s. Most of the time goes to the
``paper`` preset's two training steps and the interacting samples: 5 minutes on the project's
2-core machine with a training run on one core, less idle. Measure on an idle machine: the
report's load average before and after shows whether it was.
``--quick`` runs every bench with tiny sample counts (and the teleop run without video, on the
recording's true joints): a check that the pipeline works, not figures to compare.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from estimator.io import write_json, write_section
from estimator.resources import asset_path

START, END = "<!-- bench:start -->", "<!-- bench:end -->"
# placeholders in a bench's arguments: a fresh temporary folder, the shipped demo recording
OUT_DIR, DEMO = "{tmp}", "{demo}"
PACKAGES = ("numpy", "scipy", "torch", "mujoco", "mink", "gymnasium")


@dataclass(frozen=True)
class Spec:
    """One figure a bench's JSON holds: where (``key``, dotted), what, and its target."""

    key: str  # dotted path into the bench's JSON, e.g. "cpu.infer_ms_p50"
    label: str  # what the figure is, for the table
    unit: str
    target: float | None = None  # None: reported, no target
    comparison: str | None = None  # ">=" or "<=" when there is a target

    def __post_init__(self):
        if (self.target is None) != (self.comparison is None):
            raise ValueError(f"{self.key}: a target needs a comparison and the reverse")
        if self.comparison not in (None, ">=", "<="):
            raise ValueError(f"{self.key}: comparison must be '>=' or '<='")


@dataclass(frozen=True)
class Bench:
    """A benchmark: its command (``python -m`` + ``args``, ``quick`` under ``--quick``; shell
    words), the figures its JSON holds and its ratios (figures with no target). A bench of
    ``repeats`` > 1 (a timing over one short run) runs its command that many times, and its
    JSON is the run with the median first figure (``median_run``); ``--quick`` runs it once."""

    name: str
    args: str
    quick: str
    figures: tuple[Spec, ...]
    ratios: tuple[Spec, ...] = ()
    repeats: int = 1

    def argv(self, quick: bool = False) -> list[str]:
        return shlex.split(self.quick if quick else self.args)


MINK, SCIPY, PER_S = "Adroit, mink", "Adroit, SciPy least squares", "samples/s"
BENCHES = (
    Bench(
        "synth",
        "estimator.synth bench --json --count 1000 --interacting-count 1000",
        "estimator.synth bench --json --count 20 --interacting-count 4 --workers 1",
        (
            Spec("clean_samples_per_s", "clean samples/s (synth)", PER_S, 200, ">="),
            Spec("interacting_samples_per_s", "interacting samples/s (synth)", PER_S, 20, ">="),
        ),
    ),
    Bench(
        "augment",
        "estimator.augment bench --json --seconds 2",
        "estimator.augment bench --json --batch 16 --seconds 0.1",
        (Spec("augment_samples_per_s", "augmented samples/s (N = 625)", PER_S, 5000, ">="),),
    ),
    Bench(
        "estimator",
        "estimator.bench --json --repeats 100 --seconds 3",
        "estimator.bench --json --repeats 2 --seconds 0.05 --batch 2",
        (
            Spec("cpu.infer_ms_p50", "`cpu` inference p50 (batch 1, N = 900)", "ms", 10, "<="),
            Spec("cpu.infer_ms_p95", "`cpu` inference p95", "ms"),
            Spec("paper.infer_ms_p50", "`paper` inference p50", "ms"),
            Spec("paper.infer_ms_p95", "`paper` inference p95", "ms"),
            Spec("cpu.train_samples_per_s", "`cpu` training samples/s", PER_S),
            Spec("paper.train_samples_per_s", "`paper` training samples/s", PER_S),
        ),
        (
            Spec("paper_over_cpu_infer", "inference time, `paper` / `cpu` (p50)", "x"),
            Spec("cpu_over_paper_train", "training throughput, `cpu` / `paper`", "x"),
        ),
    ),
    Bench(
        "retarget",
        "teleop.retarget bench --hand adroit --json --baseline scipy",
        "teleop.retarget bench --hand adroit --json --baseline scipy --frames 30",
        (
            Spec("retarget_ms_p50", f"retargeting per frame p50, {MINK}", "ms", 1, "<="),
            Spec("retarget_ms_p95", f"retargeting per frame p95, {MINK}", "ms"),
            Spec("fingertip_error_mm", f"fingertip error streamed, {MINK}", "mm", 10, "<="),
            Spec("fingertip_error_mm_converged", f"fingertip error converged, {MINK}", "mm"),
            Spec("joint_limit_violations", f"joint-limit violations, {MINK}", "count", 0, "<="),
            Spec("self_collisions", f"finger/table collisions, {MINK}", "count", 0, "<="),
            Spec(
                "coupling_broken_frames",
                f"frames breaking a joint coupling, {MINK}",
                "count",
                0,
                "<=",
            ),
            Spec(
                "scipy_baseline.coupling_broken_frames",
                f"frames breaking a joint coupling, {SCIPY}",
                "count",
            ),
            Spec("scipy_baseline.retarget_ms_p50", f"retargeting p50, {SCIPY}", "ms"),
            Spec("scipy_baseline.retarget_ms_p95", f"retargeting p95, {SCIPY}", "ms"),
            Spec("scipy_baseline.fingertip_error_mm", f"fingertip error streamed, {SCIPY}", "mm"),
        ),
        (Spec("scipy_over_mink_p50", "retargeting time, SciPy least squares / mink (p50)", "x"),),
    ),
    Bench(
        "envs",
        "teleop.envs bench --json",
        "teleop.envs bench --json --steps 10",
        (
            Spec("single.env_steps_per_s", "env steps/s, one env", "steps/s", 1000, ">="),
            Spec("vector.env_steps_per_s", "env steps/s, vector of two (all envs)", "steps/s"),
            Spec("single.sim_seconds_per_s", "simulated s per wall s, one env (30 Hz)", "x"),
            Spec("anchor.env_steps_per_s", "AdroitHandRelocate-v1 steps/s (100 Hz)", "steps/s"),
        ),
        (
            Spec(
                "sim_speed_over_anchor", "simulated time per wall time, ours / Adroit relocate", "x"
            ),
        ),
    ),
    # the loop's target holds without video: rendering beside it takes the cores it runs on
    Bench(  # 96 frames, under 2 s: one run is at the mercy of the host's busiest second
        "teleop_loop",
        f"teleop.run --input {DEMO} --out {OUT_DIR} --overwrite --quiet --no-video",
        f"teleop.run --input {DEMO} --out {OUT_DIR} --overwrite --quiet --no-video --source truth",
        (
            Spec(
                "loop_fps",
                "teleop loop (estimate, retarget, physics), no video",
                "frames/s",
                60,
                ">=",
            ),
        ),
        repeats=3,
    ),
    Bench(
        "teleop_video",
        f"teleop.run --input {DEMO} --out {OUT_DIR} --overwrite --quiet",
        f"teleop.run --input {DEMO} --out {OUT_DIR} --overwrite --quiet --source truth",
        (
            Spec("loop_fps", "teleop loop beside the video's rendering", "frames/s"),
            Spec("render_fps", "teleop video rendering + encoding", "frames/s"),
        ),
    ),
    Bench(
        "transfer",
        "teleop.transfer bench --hand adroit --quick --json --quiet",
        f"teleop.transfer bench --hand adroit --recordings {DEMO} --json --quiet",
        (
            Spec(
                "sources.truth.success_rate", "grasp transfer, truth-driven, 8 recordings", "share"
            ),
            Spec(
                "sources.estimate.success_rate",
                "grasp transfer, estimate-driven, 8 recordings",
                "share",
            ),
            Spec(
                "sources.truth.pushed_before_grasp",
                "objects pushed before the grasp, truth",
                "share",
            ),
        ),
    ),
)


class BenchFailed(Exception):
    """A bench that did not give its JSON; the message is one line."""


def _last_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else ""


def run_bench(argv: list[str], timeout: float) -> dict:
    """Run ``python -m`` ``argv`` in a subprocess; its JSON (the last line of stdout). Raises
    ``BenchFailed`` with a one-line reason."""
    try:
        done = subprocess.run(
            [sys.executable, "-m", *argv],
            capture_output=True,
            text=True,
            timeout=timeout,
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired:
        raise BenchFailed(f"timed out after {timeout:g} s") from None
    if done.returncode != 0:
        raise BenchFailed(_last_line(done.stderr)[:300] or f"exit status {done.returncode}")
    last = _last_line(done.stdout)
    try:
        result = json.loads(last or "null")
    except json.JSONDecodeError:
        result = None
    if not isinstance(result, dict):
        raise BenchFailed(f"its last line of stdout is not a JSON object: {last[:80]!r}")
    return result


def _lookup(result: dict, key: str):
    value = result
    for part in key.split("."):
        if not isinstance(value, dict) or part not in value:
            raise KeyError(key)
        value = value[part]
    return value


def _lookup_or_none(result: dict, key: str):
    try:
        return _lookup(result, key)
    except KeyError:
        return None


def median_run(runs: list[dict], key: str) -> dict:
    """Of the JSON of repeated runs, the one whose figure at ``key`` is the median (the lower
    median of an even count); the first run when any lacks a number there."""
    values = [_lookup_or_none(r, key) for r in runs]
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return runs[0]
    order = sorted(range(len(runs)), key=lambda i: values[i])
    return runs[order[(len(runs) - 1) // 2]]


def met(value: float | None, target: float | None, comparison: str | None) -> bool | None:
    """Whether ``value`` meets ``target``; None when there is no target, False when there is
    no value."""
    if target is None:
        return None
    if value is None:
        return False
    return value >= target if comparison == ">=" else value <= target


def figures(
    bench: str, spec: tuple[Spec, ...], result: dict | None, source: str, error: str | None
) -> list[dict]:
    """The figure records of ``bench``'s ``result`` (None when it failed with ``error``)."""
    out = []
    for s in spec:
        value, why = None, error
        if result is not None:
            try:
                value = _lookup(result, s.key)
            except KeyError:
                why = f"no {s.key!r} in its JSON"
            else:
                if value is not None and not isinstance(value, int | float):
                    value, why = None, f"{s.key!r} is not a number: {value!r}"
        record = {
            "name": f"{bench}.{s.key}",
            "label": s.label,
            "value": value,
            "unit": s.unit,
            "target": s.target,
            "comparison": s.comparison,
            "met": False if why and s.target is not None else met(value, s.target, s.comparison),
            "source": source,
        }
        if why:
            record["error"] = why
        out.append(record)
    return out


def _shown(path: Path) -> str:
    """``path`` relative to the working folder when it lies inside it, else absolute."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _placeholder(value, tmp: str):
    """``value`` (a bench's JSON or error) with the temporary folder ``tmp`` written as
    ``$TMP`` in every string, so that the report names no path outside the project."""
    if isinstance(value, str):
        return value.replace(tmp, "$TMP")
    if isinstance(value, dict):
        return {k: _placeholder(v, tmp) for k, v in value.items()}
    if isinstance(value, list):
        return [_placeholder(v, tmp) for v in value]
    return value


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def _load() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def machine() -> dict:
    """What the figures were measured on."""
    return {
        "cpu_count": os.cpu_count(),
        "cpu_model": _cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": {p: _version(p) for p in PACKAGES},
        "threads_env": {
            k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "MUJOCO_GL")
        },
        "load_average_before": _load(),
    }


def git_commit(root: Path) -> dict:
    """The checked-out commit of ``root`` and whether the tree has local changes."""

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=30
            )
        except (OSError, subprocess.TimeoutExpired):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    status = git("status", "--porcelain", "--untracked-files=no")
    return {
        "hash": git("rev-parse", "HEAD"),
        "local_changes": None if status is None else bool(status),
    }


def run_all(
    benches: tuple[Bench, ...] = BENCHES,
    quick: bool = False,
    timeout: float = 600,
    progress: bool = True,
) -> dict:
    """Run ``benches`` one after the other; the report (module docstring) without
    ``command``."""
    start = time.perf_counter()
    demo = _shown(asset_path("recordings", "demo.npz"))
    report = {
        "machine": machine(),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "commit": git_commit(Path.cwd()),
        "quick": quick,
        "benches": {},
        "figures": [],
        "ratios": [],
    }
    for bench in benches:
        with tempfile.TemporaryDirectory(prefix="bench-") as tmp:
            argv = [
                a.replace(OUT_DIR, str(Path(tmp) / "out")).replace(DEMO, demo)
                for a in bench.argv(quick)
            ]
            source = shlex.join(["python", "-m", *argv]).replace(tmp, "$TMP")
            if progress:
                print(f"bench {bench.name}: {source}", file=sys.stderr, flush=True)
            entry: dict = {"command": source}
            result, error = None, None
            t0 = time.perf_counter()
            try:
                runs = [run_bench(argv, timeout) for _ in range(1 if quick else bench.repeats)]
                result = _placeholder(median_run(runs, bench.figures[0].key), tmp)
                entry.update(ok=True, result=result)
                if len(runs) > 1:
                    entry["runs"] = [_lookup_or_none(r, bench.figures[0].key) for r in runs]
            except BenchFailed as e:
                error = _placeholder(str(e), tmp)
                entry.update(ok=False, error=error)
            entry["seconds"] = round(time.perf_counter() - t0, 1)
        if progress:
            print(
                f"bench {bench.name}: {entry['seconds']} s"
                + ("" if error is None else f", FAILED: {error}"),
                file=sys.stderr,
                flush=True,
            )
        report["benches"][bench.name] = entry
        report["figures"] += figures(bench.name, bench.figures, result, source, error)
        report["ratios"] += figures(bench.name, bench.ratios, result, source, error)
    report["machine"]["load_average_after"] = _load()
    report["seconds"] = round(time.perf_counter() - start, 1)
    return report


def _number(value: float | None, unit: str = "") -> str:
    """A figure for the table: thousands grouped, three significant digits below 100."""
    if value is None:
        return "—"
    text = f"{value:,.0f}" if isinstance(value, int) or abs(value) >= 100 else f"{value:.3g}"
    return text + ("" if unit in ("", "count") else "×" if unit == "x" else f" {unit}")


def _measured(f: dict, shown: set[str]) -> str:
    """The measured cell: the number, or ``failed:`` and the error (once per error)."""
    if "error" not in f:
        return _number(f["value"], f["unit"])
    if f["error"] in shown:
        return "failed (above)"
    shown.add(f["error"])
    return "failed: " + f["error"].replace("|", "\\|")


def _target(f: dict) -> str:
    if f["target"] is None:
        return "—"
    return ("≥ " if f["comparison"] == ">=" else "≤ ") + _number(f["target"], f["unit"])


def problems(report: dict) -> list[str]:
    """What failed: benches that gave no JSON, and figures their JSON lacked."""
    failed = [name for name, b in report["benches"].items() if not b["ok"]]
    return failed + [
        f["name"]
        for f in report["figures"] + report["ratios"]
        if "error" in f and f["name"].split(".")[0] not in failed
    ]


def results_section(report: dict) -> str:
    """The RESULTS.md section of a report, between the ``START`` and ``END`` markers."""
    m, commit, failed = report["machine"], report["commit"], problems(report)
    versions = ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v)
    about = [
        f"Date: {report['date']}.",
        f"Machine: {m['cpu_count']} cores, {m['cpu_model']}; {m['platform']}; Python "
        f"{m['python']}, {versions}.",
        f"Load average (1, 5, 15 min): {m['load_average_before']} before, "
        f"{m['load_average_after']} after.",
        f"Commit {(commit['hash'] or 'unknown')[:12]}"
        + (" with local changes." if commit["local_changes"] else "."),
        f"{len(report['benches'])} benches in {report['seconds']} s"
        + (f"; failed: {', '.join(failed)}." if failed else "."),
    ]
    if report["quick"]:
        about.append("**Quick mode: tiny sample counts, not figures to compare.**")
    met, shown = {True: "yes", False: "**no**", None: "—"}, set()
    return "\n".join(
        [
            START,
            "## Benchmarks",
            "",
            " ".join(about),
            "",
            "```",
            report["command"],
            "```",
            "",
            "| figure | measured | target | met |",
            "|---|---|---|---|",
            *(
                f"| {f['label']} | {_measured(f, shown)} | {_target(f)} | {met[f['met']]} |"
                for f in report["figures"]
            ),
            "",
            "Ratios, from the same run:",
            "",
            *(f"- {f['label']}: {_measured(f, shown)}" for f in report["ratios"]),
            "",
            "Each bench, run alone in its own process, one after the other:",
            "",
            "```",
            *(b["command"] for b in report["benches"].values()),
            "```",
            END,
            "",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    from estimator.cli import ArgumentParser

    p = ArgumentParser(prog="python -m teleop.bench", description=__doc__.split("\n")[0])
    p.add_argument("--json", default="assets/results/bench.json", help="the report's JSON")
    p.add_argument(
        "--results",
        default="RESULTS.md",
        help="markdown file whose bench section is written ('' for none)",
    )
    p.add_argument("--quick", action="store_true", help="tiny sample counts: a pipeline check")
    p.add_argument("--timeout", type=float, default=600, help="seconds per bench (default 600)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    args = p.parse_args(argv)
    report = run_all(BENCHES, args.quick, args.timeout, not args.quiet)
    report["command"] = shlex.join(
        ["python", "-m", "teleop.bench", *(sys.argv[1:] if argv is None else argv)]
    )
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    write_json(args.json, report)
    if args.results:
        write_section(args.results, results_section(report), START, END)
    failed = problems(report)
    unmet = [f["name"] for f in report["figures"] if f["met"] is False and "error" not in f]
    print(
        json.dumps(
            {
                "json": args.json,
                "results": args.results or None,
                "seconds": report["seconds"],
                "failed": failed,
                "unmet": unmet,
            }
        )
    )
    return 1 if failed else 0


if __name__ == "__main__":
    from teleop.cli import run

    sys.exit(run(main))
