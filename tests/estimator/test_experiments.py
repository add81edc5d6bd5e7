"""Experiment tables: rows and their RESULTS.md section (training itself is tested elsewhere)."""

import pytest

from estimator.errors import EstimatorError
from estimator.experiments import rows, write_results


def test_rows_are_the_papers():
    assert {k: v["interacting_ratio"] for k, v in rows("table1").items()} == {
        "A": 0.0,
        "B": 0.25,
        "C": 0.5,
        "D": 0.75,
    }
    t2 = rows("table2")
    assert t2["baseline 1 (no augmentation)"] == {"augment": False}
    assert t2["baseline 2 (no reconstruction)"] == {"reconstruct": False}
    with pytest.raises(EstimatorError, match="known: table1"):
        rows("table3")


def test_results_section_is_replaced_and_others_kept(tmp_path):
    path = tmp_path / "RESULTS.md"
    path.write_text("# Results\n\n## Grasp imitation\n\nkeep me\n")
    res = {
        "A": {"clean": 30.0, "inter": 35.0},
        "B": {"clean": 29.0, "inter": 33.0},
        "C": {"clean": 31.0, "inter": 34.0},
        "D": {"clean": 33.0, "inter": 34.5},
    }
    write_results(path, "table1", res, "cmd one", "10 steps", {"d": 5})
    write_results(
        path,
        "table1",
        {k: {"clean": 1.0, "inter": 2.0} for k in res},
        "cmd two",
        "10 steps",
        {"d": 5},
    )
    text = path.read_text()
    assert text.count("## Table I") == 1 and "cmd two" in text and "cmd one" not in text
    assert "keep me" in text and "| A | 1.00 | 2.00 | 9.67 / 19.13 |" in text


def test_an_experiment_trains_each_row_and_draws_them_on_one_plot(tmp_path):
    from estimator.experiments import main
    from estimator.synth.generate import generate
    from estimator.synth.sampler import GenerateConfig

    generate(GenerateConfig(count=8, shard_size=8, seed=3), tmp_path / "clean", progress=False)
    generate(
        GenerateConfig(kind="interacting", count=2, shard_size=2, seed=4),
        tmp_path / "inter",
        progress=False,
    )
    results = tmp_path / "RESULTS.md"
    assert (
        main(
            [
                "recon",
                "--data",
                str(tmp_path / "clean"),
                "--data",
                str(tmp_path / "inter"),
                "--test",
                str(tmp_path / "clean"),
                "--out",
                str(tmp_path / "runs"),
                "--budget-steps",
                "2",
                "--batch",
                "4",
                "--results",
                str(results),
                "--quiet",
            ]
        )
        == 0
    )
    plots = tmp_path / "assets" / "results" / "recon"
    assert sorted(p.name for p in plots.iterdir()) == ["correct_frames.png", "per_joint_error.png"]
    text = results.read_text()
    assert "](assets/results/recon/correct_frames.png)" in text
    assert "| with clean target (ours) |" in text and "| without (pose and KL only) |" in text
    for row in ("with-clean-target-ours", "without-pose-and-kl-only"):
        assert (tmp_path / "runs" / "recon" / row / "checkpoint.pt").exists()
