"""The report of an evaluation directory: ``summary.json``, ``report.md`` and the figures, rebuilt
from the saved ``results.csv`` (and ``trajectories.npz``, ``config.json``) alone."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from ..files import write_text
from . import corrections, dispersion, events, plan_times, plots
from .config import DISPERSION_PRESETS, REFERENCE_POLICY, TRUTH_PRESETS, check_paired_with
from .results import RESULTS_FILE, TRAJECTORIES_FILE, load_trajectories, read_record, read_results, sort_results
from .statistics import cell_name, failed_mask, summarize


def _json_clean(obj):
    if isinstance(obj, dict):
        return {k: _json_clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def build_report(out_dir: str | Path, paired_with: str | Sequence[str] | None = None) -> dict:
    """Rebuild summary.json, report.md and every plot in ``out_dir`` from results.csv (and
    trajectories.npz, config.json if present). Returns the summary.

    paired_with: the policies every other one is paired against (labels of the results; one
    comma-separated string or a sequence), recorded in config.json for later rebuilds; None: those
    recorded there, else ``REFERENCE_POLICY``."""
    out = Path(out_dir)
    csv_path = out / RESULTS_FILE
    if not csv_path.exists() and (out / "exact" / RESULTS_FILE).exists():  # the top of a mismatch study
        from .mismatch import build_comparison

        return build_comparison(out)
    if not csv_path.exists():
        raise ValueError(f"{csv_path} does not exist; allowed: a directory written by evaluate.py")
    cfg = _read_config(out)
    base_seed = cfg.get("base_seed")
    df = sort_results(read_results(csv_path, base_seed), cfg.get("policies"))
    if paired_with is not None:
        cfg["paired_with"] = list(check_paired_with(paired_with, tuple(dict.fromkeys(df["policy"]))))
        _record_paired_with(out, cfg["paired_with"])
    references = list(cfg.get("paired_with") or [REFERENCE_POLICY])
    n_samples = int(cfg.get("bootstrap_samples", 2000))
    seed = int(cfg.get("bootstrap_seed", 0))
    summary = summarize(df, n_samples, seed, references)
    summary["guidance_events"] = events.count_events(df)
    times = plan_times.collect(df)
    summary["plan_times"] = plan_times.summarize(times)
    summary["corrections"] = corrections.summarize(df)
    if cfg.get("dispersions", "none") != "none":
        exact = dispersion.load_exact(out, base_seed)
        summary["dispersion_study"] = dispersion.study_summary(df, exact, n_samples, seed)
        summary["dispersion_study"]["exact_model_dir"] = dispersion.exact_model_dir(out)
    write_text(out / "summary.json", json.dumps(_json_clean(summary), indent=2))
    trajectories = load_trajectories(out / TRAJECTORIES_FILE)
    figures = plots.make_all(df, trajectories, out)
    if plan_times.figure(times, out / plan_times.FIGURE):
        figures.append(plan_times.FIGURE)
    if "dispersion_study" in summary:
        figures += dispersion.figures(df, summary["dispersion_study"], out)
    write_text(out / "report.md", render_markdown(df, summary, cfg, figures, references))
    return summary


def _record_paired_with(out: Path, paired_with: list[str]) -> None:
    path = out / "config.json"
    record = read_record(path) if path.exists() else {}
    record.setdefault("config", {})["paired_with"] = paired_with
    write_text(path, json.dumps(record, indent=2) + "\n")


def _fmt(x, digits: int = 2) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def _ci(pair) -> str:
    return f"[{_fmt(pair[0])}, {_fmt(pair[1])}]"


def _is_int(v, lo: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= lo


# the fields of config.json's "config" that the report reads: (check, what is allowed)
_CONFIG_CHECKS = {
    "base_seed": (lambda v: _is_int(v, 0), "an integer >= 0"),
    "bootstrap_samples": (lambda v: _is_int(v, 1), "an integer >= 1"),
    "bootstrap_seed": (lambda v: _is_int(v, 0), "an integer >= 0"),
    "policies": (lambda v: isinstance(v, list) and all(isinstance(p, str) and p for p in v), "a list of labels"),
    "paired_with": (lambda v: isinstance(v, list) and all(isinstance(p, str) for p in v), "a list of labels"),
    "dispersions": (lambda v: v in DISPERSION_PRESETS, f"one of {list(DISPERSION_PRESETS)}"),
    "truth": (lambda v: v in TRUTH_PRESETS, f"one of {list(TRUTH_PRESETS)}"),
}


def _read_config(out: Path) -> dict:
    """The "config" of ``out/config.json`` ({} without the file), its fields that the report reads
    checked; ValueError naming the file and the field otherwise."""
    path = out / "config.json"
    if not (path.exists() or path.is_symlink()):
        return {}
    cfg = read_record(path).get("config", {})
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: 'config' is a {type(cfg).__name__}; restore or delete the file")
    for name, (check, allowed) in _CONFIG_CHECKS.items():
        if name in cfg and not check(cfg[name]):
            raise ValueError(f"{path}: {name!r} = {cfg[name]!r}; allowed: {allowed} (restore the file or delete it)")
    return cfg


def _header(summary: dict, cfg: dict) -> list[str]:
    lines = ["# Landing evaluation", ""]
    if cfg:
        world = f", dispersions `{cfg['dispersions']}`" if cfg.get("dispersions", "none") != "none" else ""
        world += f", truth `{cfg['truth']}`" if cfg.get("truth", "rigid") != "rigid" else ""
        lines += [
            f"Grid `{cfg.get('grid')}`, wind `{cfg.get('wind')}`{world}, {cfg.get('seeds')} seed(s) per cell, "
            f"base seed {cfg.get('base_seed')}.",
            "",
        ]
        if cfg.get("command"):
            lines += [f"Command: `{cfg['command']}`", ""]
        for label, spec in (cfg.get("variants") or {}).items():
            opts = ", ".join(f"{k}={v!r}" for k, v in spec.get("options", {}).items())
            lines += [f"Variant `{label}`: `{spec.get('policy')}` with options ({opts or 'none'}).", ""]
    lines += [
        f"{summary['n_episodes']} episodes: {summary['n_completed']} completed, {summary['n_failed']} failed.",
        "",
    ]
    return lines


def _overall_table(summary: dict) -> list[str]:
    b = summary.get("bootstrap", {})
    lines = [
        f"Miss distance [m] over all cells (failed episodes excluded from the miss statistics, counted "
        f"as misses in the success rates; 95 % {b.get('method', 'BCa')} bootstrap CIs, {b.get('samples')} resamples).",
        "",
        "| policy | n | failed | median [CI] | mean [CI] | p95 | worst | <=1 m | <=5 m | <=10 m "
        "| touchdown speed [m/s] | effort [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p, s in summary["policies"].items():
        o = s["overall"]
        lines.append(
            f"| {p} | {o['n']} | {o['n_failed']} | {_fmt(o['median'])} {_ci(o['median_ci95'])} | "
            f"{_fmt(o['mean'])} {_ci(o['mean_ci95'])} | {_fmt(o['p95'])} | {_fmt(o['worst'])} | "
            f"{_fmt(o['success_1m'] * 100, 0)} % | {_fmt(o['success_5m'] * 100, 0)} % | "
            f"{_fmt(o['success_10m'] * 100, 0)} % | {_fmt(o['mean_touchdown_speed'])} | "
            f"{_fmt(o['mean_control_effort'])} |"
        )
    return lines


def _paired_table(summary: dict, references: Sequence[str] = (REFERENCE_POLICY,)) -> list[str]:
    lines: list[str] = []
    for ref in references:
        paired = summary.get("paired_vs_" + ref)
        if not paired:
            continue
        lines += [
            "",
            f"## Paired difference against `{ref}` (miss minus {ref}'s miss, same cell and seed) [m]",
            "",
            "| policy | pairs | mean [CI] | median [CI] |",
            "|---|---|---|---|",
        ]
        for p, d in paired.items():
            lines.append(
                f"| {p} | {d['n_pairs']} | {_fmt(d['mean'])} {_ci(d['mean_ci95'])} | "
                f"{_fmt(d['median'])} {_ci(d['median_ci95'])} |"
            )
    return lines


def _cell_table(df: pd.DataFrame, summary: dict) -> list[str]:
    policies = list(summary["policies"])
    cells = sorted({(float(r), float(v)) for r, v in zip(df["r0_scale"], df["v0_scale"])})
    lines = [
        "",
        "## Median miss per cell [m] (mean, worst in brackets)",
        "",
        "| r0_scale | v0_scale | " + " | ".join(policies) + " |",
        "|---|---|" + "---|" * len(policies),
    ]
    for r0, v0 in cells:
        vals = []
        for p in policies:
            c = summary["policies"][p]["cells"].get(cell_name(r0, v0))
            vals.append("-" if c is None else f"{_fmt(c['median'])} ({_fmt(c['mean'])}, {_fmt(c['worst'])})")
        lines.append(f"| {r0:g} | {v0:g} | " + " | ".join(vals) + " |")
    return lines


def _failure_table(df: pd.DataFrame) -> list[str]:
    failed = df[failed_mask(df)]
    lines: list[str] = []
    if len(failed):
        lines += [
            "",
            f"## Failed episodes ({len(failed)})",
            "",
            "| policy | r0_scale | v0_scale | seed | error |",
            "|---|---|---|---|---|",
        ]
        for r in failed.head(50).itertuples():
            err = str(r.error).replace("|", "/").replace("\n", " ")[:200]
            lines.append(f"| {r.policy} | {r.r0_scale:g} | {r.v0_scale:g} | {r.seed} | {err} |")
        if len(failed) > 50:
            lines.append(f"| ... | | | | {len(failed) - 50} more in results.csv |")
    return lines


def render_markdown(
    df: pd.DataFrame,
    summary: dict,
    cfg: dict,
    figures: list[str],
    references: Sequence[str] = (REFERENCE_POLICY,),
) -> str:
    """report.md from the results table and its summary (pure); a paired table for each of
    ``references`` in the summary."""
    lines = _header(summary, cfg) + _overall_table(summary)
    if "dispersion_study" in summary:
        lines += dispersion.markdown(summary["dispersion_study"], cfg.get("dispersions", "?"))
    lines += _paired_table(summary, references)
    lines += events.markdown(summary.get("guidance_events", {}))
    lines += plan_times.markdown(summary.get("plan_times", {}))
    lines += corrections.markdown(summary.get("corrections", {}))
    lines += _cell_table(df, summary) + _failure_table(df)
    if figures:
        lines += ["", "## Figures", ""] + [f"![{Path(f).stem}]({f})" for f in figures]
    return "\n".join(lines) + "\n"
