"""The kept results (docs/results.csv, written by ``bench learning --report-only`` from the kept
summaries) name no machine: runs relative to their log root, a mean over seeds by its run."""

from __future__ import annotations

import csv
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_the_kept_results_name_runs_relative_to_their_log_root():
    rows = list(csv.DictReader((REPO / "docs" / "results.csv").open()))
    assert rows
    models = [row for row in rows if row["agent"] not in ("random", "oracle")]
    assert models and not [row["agent"] for row in models if "/" in row["agent"] or "\\" in row["agent"]]
    for row in models:
        if row["seed"] == "mean":  # the run, all its seeds: not its first seed's model
            assert "-seed" not in row["agent"], row["agent"]
        elif row["seed"]:
            assert row["agent"].endswith(f"-seed{row['seed']}"), (row["seed"], row["agent"])


def test_a_report_names_each_seed_s_run_and_the_mean_by_the_run(tmp_path):
    from sb3_davnav.benchmarks.learning.report import _results_csv
    from sb3_davnav.envs.kinds import Condition, env_config_for
    from sb3_davnav.evaluation.evaluate import EvaluationResult

    record = {"success": 1.0, "spl": 0.5, "sna": 0.5, "dspl": 0.5, "dsna": 0.5, "num_actions": 3, "decisions": 3,
              "path_length": 1.0, "reward": 1.0, "collisions": 0}
    merged = EvaluationResult("DAV-Nav", "davnav-dynamic", env_config_for("davnav"), Condition(), [record] * 2,
                              {0: [record], 1: [record]})
    rows = list(csv.DictReader(_results_csv([merged]).splitlines()))
    assert [(row["seed"], row["agent"]) for row in rows] == [
        ("0", "davnav-dynamic-seed0"), ("1", "davnav-dynamic-seed1"), ("mean", "davnav-dynamic")]


def test_no_kept_summary_names_a_machine_s_folder():
    # Every kept run's episodes and table name its model relative to the log root.
    kept = sorted((REPO / "docs" / "results" / "runs").glob("*/*/evaluation"))
    assert kept
    for folder in kept:
        for name in ("episodes.json", "results.csv"):
            if (folder / name).is_file():
                text = (folder / name).read_text()
                assert "/work/" not in text and "/home/" not in text and "/tmp/" not in text, folder / name


def test_keeping_a_summary_names_its_model_relative_to_the_log_root(tmp_path):
    import json

    from sb3_davnav.benchmarks.learning.summaries import keep_summary

    run = tmp_path / "logs" / "davnav-dynamic-seed1"
    (run / "evaluation").mkdir(parents=True)
    model = str(run / "final.zip")
    (run / "evaluation" / "episodes.json").write_text(json.dumps([{"agent": model, "spl": 0.5}, {"agent": "random"}]))
    (run / "evaluation" / "results.csv").write_text(f"model,agent,spl\nDAV-Nav (small),{model},0.5\n")
    (run / "bench.json").write_text(json.dumps({"timesteps": 0}))
    kept = keep_summary(run, tmp_path / "kept")
    rows = json.loads((kept / "evaluation" / "episodes.json").read_text())
    assert [r["agent"] for r in rows] == ["davnav-dynamic-seed1/final.zip", "random"] and rows[0]["spl"] == 0.5
    table = list(csv.DictReader((kept / "evaluation" / "results.csv").open()))
    assert table == [{"model": "DAV-Nav (small)", "agent": "davnav-dynamic-seed1/final.zip", "spl": "0.5"}]
