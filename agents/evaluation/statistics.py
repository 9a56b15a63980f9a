"""Statistics of an evaluation: pure functions of arrays and result tables.

Miss-distance statistics use the episodes that did not fail; success rates count a failed episode
as a miss. Confidence intervals come from ``scipy.stats.bootstrap`` (BCa by default: the miss
distances are skewed); a paired comparison bootstraps the per-episode differences (one sample),
so the shared start and wind of a pair cancel.
"""

from __future__ import annotations

import inspect
import math
import warnings
from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd
from scipy import stats

from .config import REFERENCE_POLICY, SUCCESS_RADII

BOOTSTRAP_METHOD = "BCa"
_CELL = ["r0_scale", "v0_scale", "seed"]
_MEAN_COLUMNS = (
    "touchdown_speed",
    "control_effort",
    "flight_time",
    "upwind_heading_error",
    "wall_time",
    "planner_time",
)
# scipy >= 1.15 takes rng=, older versions random_state=
_RNG_ARG = "rng" if "rng" in inspect.signature(stats.bootstrap).parameters else "random_state"


def failed_mask(df: pd.DataFrame) -> pd.Series:
    """The episodes that count as failed everywhere (console, summary.json, report.md): flagged
    failed, or without a finite miss distance."""
    return (df["failed"] != 0) | ~np.isfinite(df["miss_distance"].to_numpy(float))


def miss_statistics(miss, failed=None, radii: Sequence[float] = SUCCESS_RADII) -> dict:
    """n, n_failed, median, mean, 95th percentile and worst of the miss distances [m] of the
    episodes that did not fail, and the success rates within each radius over all episodes (a
    failed episode counts as a miss)."""
    miss = np.asarray(miss, dtype=float)
    failed = np.zeros(miss.shape, bool) if failed is None else np.asarray(failed).astype(bool)
    ok = miss[~failed & np.isfinite(miss)]
    n = int(miss.size)
    out = {"n": n, "n_failed": int(n - ok.size)}
    if ok.size:
        out.update(
            median=float(np.median(ok)),
            mean=float(np.mean(ok)),
            p95=float(np.percentile(ok, 95)),
            worst=float(ok.max()),
        )
    else:
        out.update(median=math.nan, mean=math.nan, p95=math.nan, worst=math.nan)
    for r in radii:
        out[f"success_{r:g}m"] = float(np.sum(ok <= r) / n) if n else math.nan
    return out


def bootstrap_ci(
    values,
    statistic: Callable = np.mean,
    n_samples: int = 2000,
    seed: int = 0,
    level: float = 0.95,
    method: str = BOOTSTRAP_METHOD,
) -> tuple[float, float]:
    """Bootstrap confidence interval of ``statistic`` (a numpy reduction taking ``axis``) by
    ``scipy.stats.bootstrap``, reproducible with ``seed``. NaNs are dropped.

    Degenerate samples, explicitly: fewer than 2 values give (nan, nan) (no spread to resample);
    all values equal give (s, s), s the statistic (every resample is the same). Where BCa is
    undefined (a bootstrap distribution with no spread, e.g. the median of a few tied values),
    the percentile interval is returned.
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return math.nan, math.nan
    if np.all(x == x[0]):
        s = float(statistic(x[None, :], axis=-1)[0])
        return s, s
    for m in dict.fromkeys((method, "percentile")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", stats.DegenerateDataWarning)
            warnings.simplefilter("ignore", RuntimeWarning)
            res = stats.bootstrap(
                (x,),
                statistic,
                n_resamples=n_samples,
                confidence_level=level,
                method=m,
                vectorized=True,
                **{_RNG_ARG: np.random.default_rng(seed)},
            )
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(lo) and math.isfinite(hi):
            return lo, hi
    return math.nan, math.nan


def paired_ci(a, b, statistic: Callable = np.mean, n_samples: int = 2000, seed: int = 0, level: float = 0.95):
    """CI of ``statistic`` of the paired differences ``a - b`` (a one-sample bootstrap of the
    differences: each pair is resampled whole)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired samples of shapes {a.shape} and {b.shape}; allowed: equal shapes")
    return bootstrap_ci(a - b, statistic, n_samples, seed, level)


def paired_differences(df: pd.DataFrame, reference: str = REFERENCE_POLICY) -> pd.DataFrame:
    """Per-episode miss difference (policy minus reference) on matching (cell, seed), for every
    other policy; episodes where either failed are left out."""
    ok = df[~failed_mask(df)]
    ref = ok[ok["policy"] == reference][_CELL + ["miss_distance"]].rename(columns={"miss_distance": "reference_miss"})
    others = ok[ok["policy"] != reference][["policy"] + _CELL + ["miss_distance"]]
    merged = others.merge(ref, on=_CELL, how="inner")
    merged["difference"] = merged["miss_distance"] - merged["reference_miss"]
    return merged.reset_index(drop=True)


def cell_name(r0: float, v0: float) -> str:
    return f"r0={r0:g},v0={v0:g}"


def _block(sub: pd.DataFrame, n_samples: int, seed: int) -> dict:
    bad = failed_mask(sub)
    s = miss_statistics(sub["miss_distance"], bad)
    ok = sub.loc[~bad, "miss_distance"].to_numpy(float)
    s["median_ci95"] = list(bootstrap_ci(ok, np.median, n_samples, seed))
    s["mean_ci95"] = list(bootstrap_ci(ok, np.mean, n_samples, seed))
    for col in _MEAN_COLUMNS:
        vals = sub.loc[~bad, col].to_numpy(float)
        vals = vals[np.isfinite(vals)]
        s[f"mean_{col}"] = float(vals.mean()) if vals.size else math.nan
    return s


def _paired(df: pd.DataFrame, policies: list[str], reference: str, n_samples: int, seed: int) -> dict:
    diffs = paired_differences(df, reference)
    paired = {}
    for p in policies:
        if p == reference:
            continue
        d = diffs.loc[diffs["policy"] == p, "difference"].to_numpy(float)
        paired[p] = {
            "n_pairs": int(d.size),
            "mean": float(d.mean()) if d.size else math.nan,
            "median": float(np.median(d)) if d.size else math.nan,
            "mean_ci95": list(bootstrap_ci(d, np.mean, n_samples, seed)),
            "median_ci95": list(bootstrap_ci(d, np.median, n_samples, seed)),
        }
    return paired


def summarize(
    df: pd.DataFrame, n_samples: int = 2000, seed: int = 0, reference: str | Sequence[str] = REFERENCE_POLICY
) -> dict:
    """The summary.json content: per policy overall and per cell statistics with bootstrap CIs of
    the median and the mean, the episode counts, and for each ``reference`` (a policy label, or
    several) that is present, ``paired_vs_<reference>``: every other policy's paired differences
    against it (``None`` where it is absent)."""
    policies = list(dict.fromkeys(df["policy"]))
    references = [reference] if isinstance(reference, str) else list(reference)
    bad = failed_mask(df)
    summary: dict = {
        "policies": {},
        **{"paired_vs_" + r: None for r in references},
        "n_episodes": int(len(df)),
        "n_failed": int(bad.sum()),
        "n_completed": int((~bad).sum()),
        "bootstrap": {"samples": n_samples, "seed": seed, "method": BOOTSTRAP_METHOD, "level": 0.95},
    }
    for p in policies:
        sub = df[df["policy"] == p]
        cells = {}
        for (r0, v0), cell in sub.groupby(["r0_scale", "v0_scale"], sort=True):
            cells[cell_name(r0, v0)] = {"r0_scale": float(r0), "v0_scale": float(v0), **_block(cell, n_samples, seed)}
        summary["policies"][p] = {"overall": _block(sub, n_samples, seed), "cells": cells}
    for r in references:
        if r in policies and len(policies) > 1:
            summary["paired_vs_" + r] = _paired(df, policies, r, n_samples, seed)
    return summary
