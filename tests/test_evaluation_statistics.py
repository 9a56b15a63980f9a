"""agents.evaluation.statistics against hand-computed values and known distributions."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from agents.evaluation import bootstrap_ci, miss_statistics, paired_ci, paired_differences, summarize


def test_miss_statistics_by_hand():
    miss = [0.5, 2.0, 4.0, 8.0, 12.0, np.nan]
    failed = [0, 0, 0, 0, 0, 1]
    s = miss_statistics(miss, failed)
    assert s["n"] == 6 and s["n_failed"] == 1
    assert s["median"] == 4.0
    assert "cep50" not in s  # it was the median under another name
    assert s["mean"] == pytest.approx(26.5 / 5)
    assert s["p95"] == pytest.approx(8.0 + 0.8 * 4.0)  # linear interpolation: rank 0.95 * 4 = 3.8
    assert s["worst"] == 12.0
    assert s["success_1m"] == pytest.approx(1 / 6)  # the failed episode counts as a miss
    assert s["success_5m"] == pytest.approx(3 / 6)
    assert s["success_10m"] == pytest.approx(4 / 6)


def test_bootstrap_ci_covers_the_true_mean_of_a_skewed_distribution():
    """95 % intervals of the mean of 40 exponential draws: about 95 % of them hold the true mean 1."""
    rng = np.random.default_rng(7)
    hits = [lo <= 1.0 <= hi for lo, hi in (bootstrap_ci(rng.exponential(1.0, 40), np.mean, 999, s) for s in range(300))]
    coverage = np.mean(hits)
    assert 0.88 <= coverage <= 0.985, coverage


def test_bootstrap_ci_width_matches_the_standard_error():
    """For the mean of n normal draws the 95 % interval is 2 * 1.96 * sigma / sqrt(n) wide."""
    x = np.random.default_rng(1).normal(10.0, 2.0, 400)
    lo, hi = bootstrap_ci(x, np.mean, 2000, seed=3)
    analytic = 2 * 1.959964 * x.std(ddof=1) / math.sqrt(x.size)
    assert 0.88 * analytic <= hi - lo <= 1.12 * analytic, (hi - lo, analytic)
    assert lo < x.mean() < hi
    assert bootstrap_ci(x, np.mean, 2000, seed=3) == (lo, hi)  # reproducible
    assert bootstrap_ci(x, np.mean, 2000, seed=4) != (lo, hi)


def test_bootstrap_ci_degenerate_samples():
    assert all(math.isnan(v) for v in bootstrap_ci([], np.mean))
    assert all(math.isnan(v) for v in bootstrap_ci([2.0], np.median))  # one value: no spread to resample
    assert all(math.isnan(v) for v in bootstrap_ci([2.0, np.nan], np.median))
    assert bootstrap_ci([3.0, 3.0, 3.0], np.median) == (3.0, 3.0)  # every resample is the same
    lo, hi = bootstrap_ci([1.0, 1.0, 1.0, 1.0, 5.0], np.median, 500)  # BCa undefined: percentile fallback
    assert math.isfinite(lo) and math.isfinite(hi) and 1.0 <= lo <= hi <= 5.0


def _pairs(n: int = 200, d: float = 0.5, noise: float = 0.2):
    """Reference misses spread over a wide range, and a policy d worse on every pair (plus noise)."""
    rng = np.random.default_rng(11)
    ref = rng.lognormal(1.0, 1.0, n)
    return ref + d + rng.normal(0.0, noise, n), ref


def test_paired_ci_is_as_narrow_as_the_differences_allow():
    a, b = _pairs()
    lo, hi = paired_ci(a, b, np.mean, 2000, 0)
    se = np.std(a - b, ddof=1) / math.sqrt(a.size)
    assert lo < 0.5 < hi
    assert 0.85 * 3.92 * se <= hi - lo <= 1.15 * 3.92 * se, (hi - lo, 3.92 * se)
    # an unpaired interval (the two samples resampled apart) would be about 30 times wider
    unpaired_se = math.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
    assert hi - lo < 0.2 * 3.92 * unpaired_se
    with pytest.raises(ValueError, match="shapes"):
        paired_ci(a, b[:-1])


def _table(a, b, failed_a=None) -> pd.DataFrame:
    n = len(a)
    rows = [("expert", 1.0, 1.0, i, float(b[i]), 0) for i in range(n)]
    rows += [("homing", 1.0, 1.0, i, float(a[i]), int(failed_a is not None and i in failed_a)) for i in range(n)]
    df = pd.DataFrame(rows, columns=["policy", "r0_scale", "v0_scale", "seed", "miss_distance", "failed"])
    df.loc[df["failed"] == 1, "miss_distance"] = np.nan
    return df.assign(
        touchdown_speed=1.0, control_effort=1.0, flight_time=1.0, upwind_heading_error=0.0, wall_time=0.1
    ).assign(planner_time=np.nan)


def test_summary_pairs_by_cell_and_seed():
    a, b = _pairs()
    s = summarize(_table(a, b), n_samples=2000)
    paired = s["paired_vs_expert"]["homing"]
    assert paired["n_pairs"] == 200
    assert paired["mean"] == pytest.approx(np.mean(a - b))
    lo, hi = paired["mean_ci95"]
    assert (lo, hi) == paired_ci(a, b, np.mean, 2000, 0)
    assert lo < 0.5 < hi and hi - lo < 0.1  # unpaired it would be ~2 m wide
    assert s["bootstrap"]["method"] == "BCa"


def test_paired_differences_leave_failed_pairs_out():
    a, b = np.array([4.0, 3.0, 9.0]), np.array([1.0, 2.0, 3.0])
    df = _table(a, b, failed_a={2})
    d = paired_differences(df, "expert")
    assert sorted(d["difference"]) == [1.0, 3.0]
    s = summarize(df, n_samples=200)
    assert s["paired_vs_expert"]["homing"]["n_pairs"] == 2
    assert (s["n_episodes"], s["n_failed"], s["n_completed"]) == (6, 1, 5)
    assert s["policies"]["homing"]["overall"]["n_failed"] == 1


def test_summary_pairs_against_each_reference():
    a, b = np.array([4.0, 3.0, 9.0]), np.array([1.0, 2.0, 3.0])
    s = summarize(_table(a, b), n_samples=200, reference=["homing", "expert", "absent"])
    assert s["paired_vs_homing"]["expert"]["mean"] == pytest.approx(np.mean(b - a))
    assert s["paired_vs_expert"]["homing"]["mean"] == pytest.approx(np.mean(a - b))
    assert "homing" not in s["paired_vs_homing"] and s["paired_vs_absent"] is None
