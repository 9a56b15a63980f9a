"""evaluate.py and agents.evaluation end to end on tiny settings (the statistics, the results file, the
signals and the reproduction of committed rows have their own tests/test_evaluation_*.py files)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import agents
from agents.evaluation import (
    DETERMINISTIC_COLUMNS,
    EpisodeRunner,
    EvalConfig,
    Task,
    episode_seed,
    read_results,
    run_evaluation,
)

REPORT_FILES = (
    "report.md",
    "summary.json",
    "miss_box.png",
    "miss_cdf.png",
    "heatmap_homing.png",
    "heatmap_unguided.png",
    "trajectories_r0_1_v0_1_seed_0.png",
    "trajectories_r0_0.8_v0_1_seed_0.png",
    "trajectories_r0_1.2_v0_1_seed_0.png",
)


def test_episode_seed_depends_on_cell_and_index_only():
    a = episode_seed(0, 1.0, 1.0, 0)
    assert a == episode_seed(0, 1.0, 1.0, 0)
    assert len({a, episode_seed(0, 1.0, 1.0, 1), episode_seed(0, 0.8, 1.0, 0), episode_seed(1, 1.0, 1.0, 0)}) == 4


# -- validation ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--policies", "homing,nosuch"], ["nosuch", "not registered"]),
        (["--policies", "homing,no/such/dir"], ["no/such/dir", "neither a registered policy nor a directory"]),
        (["--policies", "unguided", "--grid", "huge"], ["huge", "paper"]),
        (["--policies", "unguided", "--wind", "storm"], ["storm", "titan"]),
        (["--policies", "unguided", "--backend", "slurm"], ["slurm", "ray"]),
    ],
)
def test_cli_rejects_bad_values(argv, words, tmp_path, evaluate_cli):
    with pytest.raises(SystemExit) as exc:
        evaluate_cli.main([*argv, "--out", str(tmp_path / "x")])
    message = str(exc.value.code)
    for w in words:
        assert w in message
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("flag, value", [("--seeds", "0"), ("--workers", "-1"), ("--seeds", "two")])
def test_cli_rejects_bad_counts(flag, value, capsys, evaluate_cli):
    with pytest.raises(SystemExit):
        evaluate_cli.main([flag, value])
    err = capsys.readouterr().err
    assert flag in err and value in err and ">= 1" in err


def test_config_validation():
    with pytest.raises(ValueError, match="seeds"):
        EvalConfig(seeds=0)
    with pytest.raises(ValueError, match="twice"):
        EvalConfig(policies=("homing", "homing"))
    with pytest.raises(ValueError, match="not in policies"):
        EvalConfig(policies=("homing",), agent_dirs={"mine": "/tmp"})
    with pytest.raises(ValueError, match="contain one of"):
        EvalConfig(policies=("a|b",))


# -- end to end ------------------------------------------------------------------------------------


def test_end_to_end_cli(cli_run):
    df = read_results(cli_run / "results.csv")
    assert len(df) == 26 and df["failed"].sum() == 0
    for name in REPORT_FILES:
        assert (cli_run / name).exists(), name
    cfg = json.loads((cli_run / "config.json").read_text())
    assert "evaluate.py" in cfg["command"] and cfg["config"]["workers"] == 2
    with np.load(cli_run / "trajectories.npz") as tr:
        assert "homing|1|1|0" in tr.files and tr["homing|1|1|0"].shape[1] == 4
    summary = json.loads((cli_run / "summary.json").read_text())
    h, u = summary["policies"]["homing"], summary["policies"]["unguided"]
    assert h["overall"]["median"] < u["overall"]["median"]
    assert len(h["cells"]) == 13
    # the console's numbers are the summary's
    console = (cli_run / "console.txt").read_text()
    assert console.startswith("26 episodes (26 completed, 0 failed)")
    assert f"median miss {h['overall']['median']:7.2f} m" in console
    assert "CEP50" not in (cli_run / "report.md").read_text()


def test_report_only_rebuilds_everything(cli_run, tmp_path, evaluate_cli):
    out = tmp_path / "copy"
    out.mkdir()
    for name in ("results.csv", "trajectories.npz", "config.json"):
        shutil.copy(cli_run / name, out / name)
    evaluate_cli.main(["--report-only", str(out)])
    for name in REPORT_FILES:
        assert (out / name).exists(), name
    assert json.loads((out / "summary.json").read_text()) == json.loads((cli_run / "summary.json").read_text())


def test_workers_1_equals_workers_2_and_resume(cli_run, tiny_config):
    config = tiny_config("w1")
    df1 = run_evaluation(config, report=False)
    df2 = read_results(cli_run / "results.csv")
    cols = list(DETERMINISTIC_COLUMNS)
    pd.testing.assert_frame_equal(df1[cols], df2[cols])

    # resume: drop some rows, rerun, only those are flown again, results identical
    path = f"{config.out}/results.csv"
    full = pd.read_csv(path, dtype=str, keep_default_na=False)
    keep = full.drop(index=[0, 5, 20])
    keep.to_csv(path, index=False)
    rerun = []
    df3 = run_evaluation(config, progress=lambda e: rerun.append(e) if "policy" in e else None, report=False)
    assert sorted((e["policy"], e["r0_scale"], e["v0_scale"]) for e in rerun) == sorted(
        (r.policy, float(r.r0_scale), float(r.v0_scale)) for r in full.loc[[0, 5, 20]].itertuples()
    )
    pd.testing.assert_frame_equal(df3[cols], df1[cols])

    with pytest.raises(ValueError, match="different configuration"):
        run_evaluation(tiny_config("w1", wind="constant"), report=False)


def test_explicit_unknown_policy_refused_up_front(tiny_config, tmp_path):
    with pytest.raises(ValueError, match="nosuch"):
        run_evaluation(tiny_config("r", policies=("homing", "nosuch")))
    assert not (tmp_path / "r").exists()


class _Faulty:
    """Raises on step 30 of episodes started from r0_scale 0.8; NaN actions from v0_scale 0.8."""

    def __init__(self, env):
        self.env, self.n = env, 0

    def reset(self):
        self.n = 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.n += 1
        r0 = self.env.unwrapped._episode.r0_scale
        v0 = self.env.unwrapped._episode.v0_scale
        if r0 == 0.8 and self.n == 30:
            raise RuntimeError("planted failure")
        if v0 == 0.8 and self.n == 10:
            return np.array([np.nan, 0.0], dtype=np.float32), state
        return np.array([-1.0, -1.0], dtype=np.float32), state


def _register_faulty():
    agents.register_policy("faulty", lambda env, **kw: _Faulty(env))


def test_failures_are_recorded_and_every_count_agrees(tmp_path, capsys, evaluate_cli):
    """Two planted failures: the rows, the console, summary.json and report.md all say 2 failed, 11 completed."""
    _register_faulty()
    out = tmp_path / "f"
    argv = ["--policies", "faulty", "--wind", "none", "--seeds", "1", "--workers", "1", "--out", str(out)]
    assert evaluate_cli.main([*argv, "--no-progress"]) == 0
    df = read_results(out / "results.csv")
    assert len(df) == 13
    bad = df[df["failed"] == 1].set_index(["r0_scale", "v0_scale"])
    assert set(bad.index) == {(0.8, 1.0), (1.0, 0.8)}
    assert "planted failure" in bad.loc[(0.8, 1.0), "error"]
    assert "ValueError" in bad.loc[(1.0, 0.8), "error"] and "NaN" in bad.loc[(1.0, 0.8), "error"]
    assert (df.loc[df["failed"] == 0, "miss_distance"] > 0).all()
    console = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    report = (out / "report.md").read_text()
    assert "13 episodes (11 completed, 2 failed)" in console
    assert (summary["n_episodes"], summary["n_completed"], summary["n_failed"]) == (13, 11, 2)
    assert summary["policies"]["faulty"]["overall"]["n_failed"] == 2
    assert "13 episodes: 11 completed, 2 failed." in report and "Failed episodes (2)" in report
    assert "| faulty | 13 | 2 |" in report


def test_expert_beats_unguided_on_the_nominal_cell():
    """The fast stand-in of test_expert_and_unguided: one still-air episode from the nominal start."""
    if "expert" not in agents.available_policies():
        pytest.skip("policy 'expert' is not registered")
    runner = EpisodeRunner()
    rows = {}
    for policy in ("expert", "unguided"):
        task = Task(policy, 1.0, 1.0, 0, episode_seed(0, 1.0, 1.0, 0), "none", 200.0, False)
        rows[policy], _ = runner.run(task)
    assert rows["expert"]["failed"] == 0, rows["expert"]["error"]
    assert rows["expert"]["miss_distance"] < 2.0 < 100.0 < rows["unguided"]["miss_distance"]
    assert np.isfinite(rows["expert"]["planner_time"]) and json.loads(rows["expert"]["policy_stats"])


@pytest.mark.slow
def test_expert_and_unguided(tiny_config):
    config = tiny_config("e", policies=("expert", "unguided"), workers=2)
    df = run_evaluation(config)
    assert len(df) == 26 and df["failed"].sum() == 0
    for name in ("report.md", "summary.json", "miss_box.png", "miss_cdf.png", "heatmap_expert.png"):
        assert (Path(config.out) / name).exists(), name
    # the bar: the expert beats unguided flight on every cell of the paper grid in still air
    miss = df.pivot_table(index=["r0_scale", "v0_scale"], columns="policy", values="miss_distance")
    assert len(miss) == 13
    assert (miss["expert"] < miss["unguided"]).all(), miss


def test_ray_backend_equals_local(tiny_config, cli_run):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        df = run_evaluation(tiny_config("ray", policies=("unguided",), backend="ray"), report=False)
    finally:
        ray.shutdown()
    local = read_results(cli_run / "results.csv")
    local = local[local["policy"] == "unguided"].reset_index(drop=True)
    cols = list(DETERMINISTIC_COLUMNS)
    pd.testing.assert_frame_equal(df[cols], local[cols])
