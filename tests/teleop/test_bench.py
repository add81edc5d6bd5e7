"""The benchmark report: targets met or not, the JSON's schema, the RESULTS.md section replaced
in place, failed benches reported (with their subprocesses faked), and a few real subprocesses
in quick mode."""

from __future__ import annotations

import datetime
import json

import pytest

from estimator.errors import EstimatorError
from estimator.io import write_section
from teleop import bench as tb


def _fake_result(b: tb.Bench) -> dict:
    """A bench's JSON holding, at every key its figures read, the figure's target (just met)
    or 1.0."""
    out: dict = {"extra": "kept"}
    for spec in b.figures + b.ratios:
        node = out
        *parents, leaf = spec.key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = 1.0 if spec.target is None else spec.target
    return out


@pytest.fixture
def fake_runs(monkeypatch):
    """Replace the subprocesses: each bench's JSON from ``results`` by module name, or a
    ``BenchFailed`` where the entry is an exception."""
    results: dict = {}
    calls: list[list[str]] = []

    def run_bench(argv, timeout):
        calls.append(argv)
        outcome = results[argv[0]]
        if isinstance(outcome, Exception):
            raise outcome
        return outcome

    monkeypatch.setattr(tb, "run_bench", run_bench)
    for b in tb.BENCHES:  # benches of one module share its JSON (the first one's figures)
        results[b.argv()[0]] = {**_fake_result(b), **results.get(b.argv()[0], {})}
    return results, calls


def test_met_compares_with_the_target():
    assert tb.met(200.0, 200, ">=") and not tb.met(199.9, 200, ">=")
    assert tb.met(0, 0, "<=") and not tb.met(1, 0, "<=")
    assert tb.met(3.0, None, None) is None  # reported, no target
    assert tb.met(None, 10, "<=") is False  # no value: not met


def test_a_spec_needs_a_comparison_with_its_target():
    with pytest.raises(ValueError, match="comparison"):
        tb.Spec("x", "x", "ms", 1.0)
    with pytest.raises(ValueError, match="'>=' or '<='"):
        tb.Spec("x", "x", "ms", 1.0, "<")


def test_figures_read_nested_keys_and_flag_missing_ones():
    specs = (
        tb.Spec("cpu.infer_ms_p50", "p50", "ms", 10, "<="),
        tb.Spec("gone", "gone", "ms", 1, ">="),
        tb.Spec("free", "free", "ms"),
    )
    got = tb.figures("estimator", specs, {"cpu": {"infer_ms_p50": 12.5}, "free": 3}, "cmd", None)
    assert [f["name"] for f in got] == [
        "estimator.cpu.infer_ms_p50",
        "estimator.gone",
        "estimator.free",
    ]
    assert got[0]["value"] == 12.5 and got[0]["met"] is False and "error" not in got[0]
    assert got[1]["met"] is False and "gone" in got[1]["error"]
    assert got[2]["met"] is None and got[2]["source"] == "cmd"


def test_report_schema_targets_and_one_section_after_two_runs(tmp_path, fake_runs, capsys):
    results, calls = fake_runs
    results["estimator.synth"]["clean_samples_per_s"] = 250.0  # >= 200: met
    results["estimator.synth"]["interacting_samples_per_s"] = 5.0  # >= 20: not met
    md = tmp_path / "RESULTS.md"
    md.write_text("# Results\n\n## Kept before\n\nkeep me\n")
    out = tmp_path / "results" / "bench.json"
    argv = ["--json", str(out), "--results", str(md), "--quiet"]
    assert tb.main(argv) == 0  # unmet targets are reported, not failures
    first = md.read_text()
    md.write_text(first + "\n## Kept after\n\nme too\n")
    assert tb.main(argv) == 0
    assert len(calls) == 2 * sum(b.repeats for b in tb.BENCHES)

    report = json.loads(out.read_text())
    m = report["machine"]
    assert m["cpu_count"] >= 1 and m["cpu_model"] and m["platform"] and m["python"]
    assert {"torch", "mujoco", "mink"} <= set(m["versions"])
    assert datetime.datetime.fromisoformat(report["date"]).utcoffset() == datetime.timedelta(0)
    assert "hash" in report["commit"] and report["command"].startswith("python -m teleop.bench")
    assert set(report["benches"]) == {b.name for b in tb.BENCHES}
    synth = report["benches"]["synth"]
    assert synth["ok"] and synth["result"]["extra"] == "kept"  # the bench's full JSON
    assert synth["command"].startswith("python -m estimator.synth bench --json")
    figures = {f["name"]: f for f in report["figures"]}
    for f in report["figures"] + report["ratios"]:
        assert set(f) >= {"name", "label", "value", "unit", "target", "comparison", "met", "source"}
        assert f["comparison"] in (None, ">=", "<=")
    assert figures["synth.clean_samples_per_s"]["met"] is True
    assert figures["synth.interacting_samples_per_s"]["met"] is False
    assert figures["estimator.cpu.infer_ms_p50"]["target"] == 10
    assert figures["teleop_video.render_fps"]["met"] is None
    assert figures["teleop_loop.loop_fps"]["target"] == 60
    assert "--no-video" in report["benches"]["teleop_loop"]["command"]
    assert "$TMP" in report["benches"]["teleop_video"]["command"]
    assert {r["name"] for r in report["ratios"]} == {
        "estimator.paper_over_cpu_infer",
        "estimator.cpu_over_paper_train",
        "retarget.scipy_over_mink_p50",
        "envs.sim_speed_over_anchor",
    }
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["unmet"] == [
        "synth.interacting_samples_per_s"
    ]

    text = md.read_text()
    assert text.count(tb.START) == 1 and text.count(tb.END) == 1
    assert text.count("## Benchmarks") == 1
    assert "keep me" in text and "me too" in text
    assert text.index("## Kept before") < text.index(tb.START) < text.index("## Kept after")
    assert "| clean samples/s (synth) | 250 samples/s | ≥ 200 samples/s | yes |" in text
    assert "| interacting samples/s (synth) | 5 samples/s | ≥ 20 samples/s | **no** |" in text


def test_a_failed_bench_is_reported_and_the_command_fails(tmp_path, fake_runs):
    results, _ = fake_runs
    out, md = tmp_path / "bench.json", tmp_path / "RESULTS.md"
    argv = ["--json", str(out), "--results", str(md), "--quiet"]
    results["teleop.retarget"].pop("self_collisions")  # a key its JSON lost: a failure too
    assert tb.main(argv) == 1
    results["teleop.envs"] = tb.BenchFailed("error: no such hand 'x'")
    assert tb.main(argv) == 1
    report = json.loads(out.read_text())
    envs = report["benches"]["envs"]
    assert not envs["ok"] and envs["error"] == "error: no such hand 'x'"
    assert report["benches"]["teleop_video"]["ok"]  # the benches after it still ran
    figures = {f["name"]: f for f in report["figures"]}
    steps = figures["envs.single.env_steps_per_s"]
    assert steps["value"] is None and steps["met"] is False and "no such hand" in steps["error"]
    assert figures["retarget.self_collisions"]["met"] is False
    assert "self_collisions" in figures["retarget.self_collisions"]["error"]
    text = md.read_text()
    assert "failed: envs, retarget.self_collisions." in text
    assert text.count("failed: error: no such hand 'x'") == 1  # the next row: "failed (above)"
    assert "| env steps/s, vector of two (all envs) | failed (above) | — | — |" in text


def test_the_report_names_the_temporary_folder_only_as_tmp(fake_runs, monkeypatch):
    results, _ = fake_runs

    def run_bench(argv, timeout):  # the run's JSON names its --out folder, as teleop.run's does
        if argv[0] == "teleop.run":
            out = argv[argv.index("--out") + 1]
            return {"loop_fps": 60.0, "render_fps": 10.0, "out": out, "files": [f"{out}/x"]}
        return results[argv[0]]

    monkeypatch.setattr(tb, "run_bench", run_bench)
    report = tb.run_all(quick=True, progress=False)
    run = report["benches"]["teleop_video"]["result"]
    assert run["out"] == "$TMP/out" and run["files"] == ["$TMP/out/x"]
    assert "$TMP" in report["benches"]["teleop_video"]["command"]


def test_a_repeated_bench_reports_its_median_run(monkeypatch):
    loop = next(b for b in tb.BENCHES if b.name == "teleop_loop")
    assert loop.repeats == 3 and loop.figures[0].key == "loop_fps"
    rates = iter([71.0, 48.0, 66.0])

    def run_bench(argv, timeout):
        rate = next(rates, None)
        if rate is None:
            raise tb.BenchFailed("exit status 1")
        return {"loop_fps": rate, "frames": 96}

    monkeypatch.setattr(tb, "run_bench", run_bench)
    report = tb.run_all((loop,), progress=False)
    entry = report["benches"]["teleop_loop"]
    assert entry["runs"] == [71.0, 48.0, 66.0] and entry["result"]["loop_fps"] == 66.0
    assert report["figures"][0]["value"] == 66.0 and report["figures"][0]["met"] is True
    # one failed run fails the bench; quick mode runs it once
    rates = iter([70.0])
    failed = tb.run_all((loop,), progress=False)["benches"]["teleop_loop"]
    assert not failed["ok"] and failed["error"] == "exit status 1"
    rates = iter([70.0])
    quick = tb.run_all((loop,), quick=True, progress=False)["benches"]["teleop_loop"]
    assert quick["ok"] and "runs" not in quick


def test_median_run_of_even_counts_and_missing_figures():
    runs = [{"a": {"b": v}} for v in (3.0, 1.0, 4.0, 2.0)]
    assert tb.median_run(runs, "a.b") == {"a": {"b": 2.0}}  # the lower median
    assert tb.median_run([{"a": 1.0}, {}], "a") == {"a": 1.0}  # no number: the first run


def test_real_subprocesses_in_quick_mode(tmp_path):
    broken = tb.Bench(
        "broken",
        "teleop.retarget bench --hand no-such-hand",
        "teleop.retarget bench --hand no-such-hand",
        (tb.Spec("retarget_ms_p50", "p50", "ms", 1, "<="),),
    )
    not_json = tb.Bench(
        "help",
        "estimator.synth --help",
        "estimator.synth --help",
        (tb.Spec("x", "x", "ms"),),
    )
    envs = next(b for b in tb.BENCHES if b.name == "envs")
    report = tb.run_all((envs, broken, not_json), quick=True, timeout=120, progress=False)
    assert report["benches"]["envs"]["ok"], report["benches"]["envs"]
    steps = next(f for f in report["figures"] if f["name"] == "envs.single.env_steps_per_s")
    assert steps["value"] > 0 and isinstance(steps["met"], bool)
    assert "--steps 10" in report["benches"]["envs"]["command"]
    failed = report["benches"]["broken"]
    assert not failed["ok"] and "no-such-hand" in failed["error"] and "\n" not in failed["error"]
    assert "not a JSON object" in report["benches"]["help"]["error"]
    long = {f"figure_{i}": {"value": i * 0.5} for i in range(100)}  # several kB on one line
    (tmp_path / "long.json").write_text(json.dumps(long, indent=1))
    assert tb.run_bench(["json.tool", "--compact", str(tmp_path / "long.json")], 60) == long
    with pytest.raises(tb.BenchFailed, match=r"timed out after 0\.01 s"):
        tb.run_bench(["estimator.synth", "--help"], timeout=0.01)


def test_write_section_between_markers(tmp_path):
    path = tmp_path / "R.md"
    write_section(path, f"{tb.START}\none\n{tb.END}\n", tb.START, tb.END)
    assert path.read_text() == f"# Results\n\n{tb.START}\none\n{tb.END}\n"
    path.write_text(path.read_text() + "\n## Next\n")
    write_section(path, f"{tb.START}\ntwo\n{tb.END}\n", tb.START, tb.END)
    assert path.read_text() == f"# Results\n\n{tb.START}\ntwo\n{tb.END}\n\n## Next\n"
    path.write_text(f"{tb.START}\nno end marker\n## Next\n")
    with pytest.raises(EstimatorError, match="without '<!-- bench:end -->'"):
        write_section(path, f"{tb.START}\nthree\n{tb.END}\n", tb.START, tb.END)
