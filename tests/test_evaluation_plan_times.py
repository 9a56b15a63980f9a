"""The report's in-flight plan times: collected from the expert's per-episode ``plan_times_s``,
summarised (percentiles, count over the deadline), tabulated and drawn."""

import json

import numpy as np
import pandas as pd

from agents.evaluation import plan_times


def _row(policy, stats):
    return {"policy": policy, "policy_stats": json.dumps(stats) if stats is not None else ""}


def test_plan_times_are_collected_per_policy_that_records_them():
    df = pd.DataFrame(
        [
            _row("expert", {"plan_times_s": [0.01, 0.02, 0.5]}),
            _row("expert", {"plan_times_s": [0.03, float("nan")]}),  # a non-finite entry is left out
            _row("expert-rti", {"plan_times_s": []}),  # an episode without plans adds none
            _row("homing", None),
            _row("ppo", {"something_else": 1}),
        ]
    )
    times = plan_times.collect(df)
    assert set(times) == {"expert"}
    np.testing.assert_array_equal(times["expert"], [0.01, 0.02, 0.5, 0.03])
    s = plan_times.summarize(times)["expert"]
    assert s["plans"] == 4 and s["over_deadline"] == 1
    assert s["max_ms"] == 500.0
    assert s["p50_ms"] == np.percentile([10.0, 20.0, 500.0, 30.0], 50)
    md = "\n".join(plan_times.markdown(plan_times.summarize(times)))
    assert "| expert | 4 | 25.0 |" in md
    assert plan_times.markdown({}) == []


def test_the_plan_time_figure_is_drawn_only_with_plan_times(tmp_path):
    assert not plan_times.figure({}, tmp_path / "none.png")
    assert not (tmp_path / "none.png").exists()
    assert plan_times.figure({"expert": np.array([0.01, 0.2, 0.4])}, tmp_path / "cdf.png")
    assert (tmp_path / "cdf.png").stat().st_size > 0


def test_the_report_shows_the_plan_times_of_the_policies_that_plan(cli_run, tmp_path):
    import shutil

    from agents.evaluation.report import build_report
    from agents.evaluation.results import RESULTS_FILE

    out = tmp_path / "run"
    shutil.copytree(cli_run, out)
    df = pd.read_csv(out / RESULTS_FILE)
    homing = df["policy"] == "homing"
    df["policy_stats"] = df["policy_stats"].astype(object)
    df.loc[homing, "policy_stats"] = [json.dumps({"plan_times_s": [0.01 * (i + 1)]}) for i in range(homing.sum())]
    df.to_csv(out / RESULTS_FILE, index=False)
    summary = build_report(out)
    assert set(summary["plan_times"]) == {"homing"} and summary["plan_times"]["homing"]["plans"] == homing.sum()
    report = (out / "report.md").read_text()
    assert "## In-flight plan times" in report and f"]({plan_times.FIGURE})" in report
    assert (out / plan_times.FIGURE).exists()
