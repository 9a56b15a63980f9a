"""agents.evaluation and evaluate.py: statistics by hand, end to end on tiny settings."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import agents
from agents.evaluation import (
    DETERMINISTIC_COLUMNS,
    EvalConfig,
    bootstrap_ci,
    episode_seed,
    miss_statistics,
    paired_differences,
    read_results,
    run_evaluation,
    summarize,
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import evaluate  # noqa: E402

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


# -- statistics ------------------------------------------------------------------------------------


def test_miss_statistics_by_hand():
    miss = [0.5, 2.0, 4.0, 8.0, 12.0, np.nan]
    failed = [0, 0, 0, 0, 0, 1]
    s = miss_statistics(miss, failed)
    assert s["n"] == 6 and s["n_failed"] == 1
    assert s["median"] == 4.0 and s["cep50"] == 4.0
    assert s["mean"] == pytest.approx(26.5 / 5)
    assert s["p95"] == pytest.approx(8.0 + 0.8 * 4.0)  # linear interpolation: rank 0.95 * 4 = 3.8
    assert s["worst"] == 12.0
    assert s["success_1m"] == pytest.approx(1 / 6)  # the failed episode counts as a miss
    assert s["success_5m"] == pytest.approx(3 / 6)
    assert s["success_10m"] == pytest.approx(4 / 6)


def test_bootstrap_ci_contains_mean_and_is_reproducible():
    x = np.random.default_rng(1).normal(10.0, 1.0, 200)
    lo, hi = bootstrap_ci(x, np.mean, 1000, seed=3)
    assert lo < 10.0 < hi and hi - lo < 0.5
    assert bootstrap_ci(x, np.mean, 1000, seed=3) == (lo, hi)
    assert bootstrap_ci(x, np.mean, 1000, seed=4) != (lo, hi)
    assert bootstrap_ci([2.0], np.median) == (2.0, 2.0)


def test_paired_differences_on_a_tiny_table():
    rows = [
        ("expert", 1.0, 1.0, 0, 1.0, 0),
        ("expert", 1.0, 1.0, 1, 2.0, 0),
        ("expert", 0.8, 1.0, 0, 3.0, 0),
        ("homing", 1.0, 1.0, 0, 4.0, 0),
        ("homing", 1.0, 1.0, 1, 3.0, 0),
        ("homing", 0.8, 1.0, 0, np.nan, 1),
    ]
    df = pd.DataFrame(rows, columns=["policy", "r0_scale", "v0_scale", "seed", "miss_distance", "failed"])
    d = paired_differences(df, "expert")
    assert sorted(d["difference"]) == [1.0, 3.0]  # the failed pair is left out
    s = summarize(
        df.assign(
            touchdown_speed=1.0,
            control_effort=1.0,
            flight_time=1.0,
            upwind_heading_error=0.0,
            wall_time=0.1,
            planner_time=np.nan,
        ),
        n_samples=200,
    )
    paired = s["paired_vs_expert"]["homing"]
    assert paired["n_pairs"] == 2 and paired["mean"] == 2.0 and paired["median"] == 2.0
    assert paired["mean_ci95"][0] >= 1.0 and paired["mean_ci95"][1] <= 3.0


def test_episode_seed_depends_on_cell_and_index_only():
    a = episode_seed(0, 1.0, 1.0, 0)
    assert a == episode_seed(0, 1.0, 1.0, 0)
    assert len({a, episode_seed(0, 1.0, 1.0, 1), episode_seed(0, 0.8, 1.0, 0), episode_seed(1, 1.0, 1.0, 0)}) == 4


# -- validation ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--policies", "homing,nosuch"], ["nosuch", "not registered"]),
        (["--policies", "unguided", "--grid", "huge"], ["huge", "paper"]),
        (["--policies", "unguided", "--wind", "storm"], ["storm", "titan"]),
        (["--policies", "unguided", "--backend", "slurm"], ["slurm", "ray"]),
    ],
)
def test_cli_rejects_bad_values(argv, words, tmp_path):
    with pytest.raises(SystemExit) as exc:
        evaluate.main([*argv, "--out", str(tmp_path / "x")])
    message = str(exc.value.code)
    for w in words:
        assert w in message
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("flag, value", [("--seeds", "0"), ("--workers", "-1"), ("--seeds", "two")])
def test_cli_rejects_bad_counts(flag, value, capsys):
    with pytest.raises(SystemExit):
        evaluate.main([flag, value])
    err = capsys.readouterr().err
    assert flag in err and value in err and ">= 1" in err


def test_config_validation():
    with pytest.raises(ValueError, match="seeds"):
        EvalConfig(seeds=0)
    with pytest.raises(ValueError, match="twice"):
        EvalConfig(policies=("homing", "homing"))


# -- end to end ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "run"
    cmd = [
        sys.executable,
        str(ROOT / "evaluate.py"),
        "--policies",
        "homing,unguided",
        "--grid",
        "paper",
        "--wind",
        "none",
        "--seeds",
        "1",
        "--workers",
        "2",
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return out


def _tiny(out, **kw) -> EvalConfig:
    return EvalConfig(
        **{
            "policies": ("homing", "unguided"),
            "grid": "paper",
            "wind": "none",
            "seeds": 1,
            "workers": 1,
            "out": str(out),
            **kw,
        }
    )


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


def test_report_only_rebuilds_everything(cli_run, tmp_path):
    out = tmp_path / "copy"
    out.mkdir()
    for name in ("results.csv", "trajectories.npz", "config.json"):
        shutil.copy(cli_run / name, out / name)
    evaluate.main(["--report-only", str(out)])
    for name in REPORT_FILES:
        assert (out / name).exists(), name
    assert json.loads((out / "summary.json").read_text()) == json.loads((cli_run / "summary.json").read_text())


def test_workers_1_equals_workers_2_and_resume(cli_run, tmp_path):
    out = tmp_path / "w1"
    df1 = run_evaluation(_tiny(out), report=False)
    df2 = read_results(cli_run / "results.csv")
    cols = list(DETERMINISTIC_COLUMNS)
    pd.testing.assert_frame_equal(df1[cols], df2[cols])

    # resume: drop some rows, rerun, only those are flown again, results identical
    full = pd.read_csv(out / "results.csv", dtype=str, keep_default_na=False)
    keep = full.drop(index=[0, 5, 20])
    keep.to_csv(out / "results.csv", index=False)
    rerun = []
    df3 = run_evaluation(_tiny(out), progress=lambda e: rerun.append(e) if "policy" in e else None, report=False)
    assert sorted((e["policy"], e["r0_scale"], e["v0_scale"]) for e in rerun) == sorted(
        (r.policy, float(r.r0_scale), float(r.v0_scale)) for r in full.loc[[0, 5, 20]].itertuples()
    )
    pd.testing.assert_frame_equal(df3[cols], df1[cols])

    with pytest.raises(ValueError, match="different configuration"):
        run_evaluation(_tiny(out, wind="constant"), report=False)


def test_explicit_unknown_policy_refused_up_front(tmp_path):
    with pytest.raises(ValueError, match="nosuch"):
        run_evaluation(_tiny(tmp_path / "r", policies=("homing", "nosuch")))
    assert not (tmp_path / "r").exists()


class _Faulty:
    """Raises on step 30 of episodes started from r0_scale 0.8; NaN actions from v0_scale 0.8."""

    def __init__(self, env):
        self.env, self.n, self.mode = env, 0, None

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


def test_failures_are_recorded_and_the_run_carries_on(tmp_path):
    _register_faulty()
    df = run_evaluation(_tiny(tmp_path / "f", policies=("faulty",)), worker_setup=_register_faulty)
    assert len(df) == 13
    bad = df[df["failed"] == 1].set_index(["r0_scale", "v0_scale"])
    assert set(bad.index) == {(0.8, 1.0), (1.0, 0.8)}
    assert "planted failure" in bad.loc[(0.8, 1.0), "error"]
    assert "ValueError" in bad.loc[(1.0, 0.8), "error"] and "NaN" in bad.loc[(1.0, 0.8), "error"]
    assert (df.loc[df["failed"] == 0, "miss_distance"] > 0).all()
    assert "Failed episodes (2)" in (tmp_path / "f" / "report.md").read_text()


def test_expert_and_unguided(tmp_path):
    if "expert" not in agents.available_policies():
        pytest.skip("policy 'expert' is not registered yet (agents/expert.py is being built)")
    df = run_evaluation(_tiny(tmp_path / "e", policies=("expert", "unguided"), workers=2))
    assert len(df) == 26 and df["failed"].sum() == 0
    for name in ("report.md", "summary.json", "miss_box.png", "miss_cdf.png", "heatmap_expert.png"):
        assert (tmp_path / "e" / name).exists(), name
    # the bar: the expert beats unguided flight on every cell of the paper grid in still air
    miss = df.pivot_table(index=["r0_scale", "v0_scale"], columns="policy", values="miss_distance")
    assert len(miss) == 13
    assert (miss["expert"] < miss["unguided"]).all(), miss


def test_ray_backend_equals_local(tmp_path, cli_run):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        df = run_evaluation(_tiny(tmp_path / "ray", policies=("unguided",), backend="ray"), report=False)
    finally:
        ray.shutdown()
    local = read_results(cli_run / "results.csv")
    local = local[local["policy"] == "unguided"].reset_index(drop=True)
    cols = list(DETERMINISTIC_COLUMNS)
    pd.testing.assert_frame_equal(df[cols], local[cols])
