"""evaluate.py --policies with trained-agent directories (a run directory, its best/, models/<name>/)."""

from __future__ import annotations

import json
import shutil

import pytest

import agents
from agents.evaluation import EpisodeRunner, Task, agent_label, episode_seed, read_results, resolve_policies

AGENT_FILES = ("agent.json", "model.zip", "vecnormalize.pkl")


@pytest.fixture
def run_dir(root, tmp_path):
    """A train.py-like run directory holding the shipped PPO agent, and the same in its best/."""
    run = tmp_path / "ppo_run"
    for d in (run, run / "best"):
        d.mkdir(parents=True)
        for name in AGENT_FILES:
            shutil.copy(root / "models" / "ppo" / name, d / name)
    return run


def test_labels(run_dir, root):
    assert agent_label(run_dir) == "ppo_run"
    assert agent_label(run_dir / "best") == "ppo_run/best"
    assert agent_label(root / "models" / "ppo") == "ppo"
    labels, dirs = resolve_policies(["homing", str(run_dir / "best")], agents.available_policies())
    assert labels == ("homing", "ppo_run/best")
    assert dirs == {"ppo_run/best": str((run_dir / "best").resolve())}


def test_a_directory_without_an_agent_is_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="agent.json not found"):
        resolve_policies([str(tmp_path / "empty")], agents.available_policies())
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "agent.json").write_text(json.dumps({"agent": "sac"}))
    with pytest.raises(ValueError, match="'agent' = 'sac'"):
        resolve_policies([str(tmp_path / "bad")], agents.available_policies())


def test_cli_evaluates_a_best_directory(run_dir, tmp_path, evaluate_cli, capsys):
    out = tmp_path / "eval"
    argv = ["--policies", f"{run_dir / 'best'},homing", "--wind", "none", "--seeds", "1", "--workers", "1"]
    assert evaluate_cli.main([*argv, "--out", str(out), "--no-progress"]) == 0
    df = read_results(out / "results.csv")
    assert sorted(set(df["policy"])) == ["homing", "ppo_run/best"] and len(df) == 26
    assert (out / "heatmap_ppo_run_best.png").exists()
    assert "ppo_run/best: median miss" in capsys.readouterr().out
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["result_fields"]["agent_dirs"] == {"ppo_run/best": str((run_dir / "best").resolve())}
    # the directory's agent flies as the registered "ppo" (the same files) does
    task = Task("ppo", 1.0, 1.0, 0, episode_seed(0, 1.0, 1.0, 0), "none", 200.0, False)
    row, _ = EpisodeRunner().run(task)
    mine = df[(df["policy"] == "ppo_run/best") & (df["r0_scale"] == 1.0) & (df["v0_scale"] == 1.0)].iloc[0]
    assert mine["miss_distance"] == row["miss_distance"] and mine["flight_time"] == row["flight_time"]
    # resuming with the same command flies nothing and keeps the rows
    assert evaluate_cli.main([*argv, "--out", str(out), "--no-progress"]) == 0
    assert len(read_results(out / "results.csv")) == 26


def test_a_directory_inside_the_repository_is_recorded_relative_to_it(root, tmp_path):
    """config.json names no machine's paths for the repository's own agents; others stay absolute."""
    from agents.evaluation.config import REPO_ROOT, EvalConfig, recorded_dir
    from agents.evaluation.runner import prepare_output

    assert REPO_ROOT == root.resolve()
    inside, outside = str(root / "models" / "ppo"), str(tmp_path)
    assert recorded_dir(inside) == "models/ppo"
    assert recorded_dir(outside) == str(tmp_path.resolve())
    assert recorded_dir(str(tmp_path / "a" / "b"), root=tmp_path) == "a/b"
    cfg = EvalConfig(
        policies=("mine", "theirs"), agent_dirs={"mine": inside, "theirs": outside}, out=str(tmp_path / "o")
    )
    assert cfg.result_fields()["agent_dirs"] == {"mine": "models/ppo", "theirs": str(tmp_path.resolve())}
    # a folder that recorded the absolute path resumes; one that recorded another directory does not
    prepare_output(cfg)
    record = json.loads((tmp_path / "o" / "config.json").read_text())
    record["result_fields"]["agent_dirs"]["mine"] = str((root / "models" / "ppo").resolve())
    (tmp_path / "o" / "config.json").write_text(json.dumps(record))
    prepare_output(cfg)
    record["result_fields"]["agent_dirs"]["mine"] = str((root / "models" / "residual").resolve())
    (tmp_path / "o" / "config.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match="agent_dirs"):
        prepare_output(cfg)
