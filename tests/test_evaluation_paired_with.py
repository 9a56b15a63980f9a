"""evaluate.py --paired-with: the report's paired tables against policies other than the expert."""

from __future__ import annotations

import json

import pytest

from agents.evaluation import EvalConfig
from agents.evaluation.config import check_paired_with

ARGV = ["--policies", "homing", "--wind", "none", "--seeds", "1", "--workers", "1", "--no-progress"]
VARIANT = ["--variant", "wide=homing", "energy_margin=0.5"]


def test_config_checks_paired_with():
    assert check_paired_with("homing, h2", ("homing", "h2")) == ("homing", "h2")
    assert EvalConfig(policies=("homing",)).paired_with == ()
    with pytest.raises(ValueError, match=r"unknown \['expert'\]; allowed: distinct labels of the policies"):
        EvalConfig(policies=("homing",), paired_with=("expert",))
    with pytest.raises(ValueError, match="a policy named twice"):
        check_paired_with(["homing", "homing"], ("homing",))


def test_report_pairs_with_the_policies_named(tmp_path, evaluate_cli):
    out = tmp_path / "eval"
    assert evaluate_cli.main([*ARGV, *VARIANT, "--paired-with", "homing", "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    assert "## Paired difference against `homing` (miss minus homing's miss" in report
    summary = json.loads((out / "summary.json").read_text())
    assert summary["paired_vs_homing"]["wide"]["n_pairs"] == 13
    assert json.loads((out / "config.json").read_text())["config"]["paired_with"] == ["homing"]
    # a rebuild pairs with other policies and records them; a later plain rebuild keeps them
    assert evaluate_cli.main(["--report-only", str(out), "--paired-with", "wide,homing"]) == 0
    assert evaluate_cli.main(["--report-only", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["paired_vs_wide"]["homing"]["mean"] == pytest.approx(-summary["paired_vs_homing"]["wide"]["mean"])
    report = (out / "report.md").read_text()
    assert report.index("against `wide`") < report.index("against `homing`")
    with pytest.raises(SystemExit, match=r"unknown \['expert'\]"):
        evaluate_cli.main(["--report-only", str(out), "--paired-with", "expert"])


def test_cli_refuses_paired_with_a_policy_not_flown(tmp_path, evaluate_cli):
    with pytest.raises(SystemExit, match=r"paired_with = \['ppo'\]: unknown"):
        evaluate_cli.main([*ARGV, "--paired-with", "ppo", "--out", str(tmp_path / "eval")])


def test_merged_report_pairs_with_a_policy_of_either_source(tmp_path, tiny_config):
    from agents.evaluation import run_evaluation
    from benchmarks import merge_reports

    for name, policy in (("a", "homing"), ("b", "unguided")):
        run_evaluation(tiny_config(name, policies=(policy,)))
    out = tmp_path / "merged"
    assert merge_reports.main([str(out), str(tmp_path / "a"), str(tmp_path / "b"), "--paired-with", "unguided"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["paired_vs_unguided"]["homing"]["n_pairs"] == 13
    with pytest.raises(SystemExit, match=r"unknown \['ppo'\]"):
        merge_reports.main([str(tmp_path / "m2"), str(tmp_path / "a"), str(tmp_path / "b"), "--paired-with", "ppo"])
