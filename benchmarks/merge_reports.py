"""Merge evaluation directories that flew the same grid, wind and seeds with different policies into
one (a paired report), then rebuild its report: ``python -m benchmarks.merge_reports OUT DIR [DIR ...]``.

Every directory must have the same grid, wind, seeds, base seed and time limit (checked); the rows
are concatenated in the order given (a policy may appear in one directory only), the trajectories
merged, and ``config.json`` records the policies, every source's variants and each source's command.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from agents.evaluation import build_report, read_results
from agents.evaluation.results import COLUMNS, format_row, scan_results

SAME = ("grid", "wind", "seeds", "base_seed", "max_time", "dispersions")
DEFAULTS = {"dispersions": "none"}  # a directory written before the option existed


def merge(out: Path, sources: list[Path], order: list[str] | None = None, paired_with: str | None = None) -> None:
    cfgs = [json.loads((s / "config.json").read_text()) for s in sources]
    first = cfgs[0]["config"]
    for s, c in zip(sources[1:], cfgs[1:]):

        def get(cfg, k):
            return cfg.get(k, DEFAULTS.get(k))

        diff = {k: (get(first, k), get(c["config"], k)) for k in SAME if get(first, k) != get(c["config"], k)}
        if diff:
            raise SystemExit(f"error: {s} differs from {sources[0]} in {diff}")
    frames = [read_results(s / "results.csv") for s in sources]
    policies: list[str] = []
    for s, df in zip(sources, frames):
        for p in dict.fromkeys(df["policy"]):
            if p in policies:
                raise SystemExit(f"error: policy {p!r} appears in more than one source ({s})")
            policies.append(p)
    out.mkdir(parents=True, exist_ok=True)
    # rows re-written in today's layout (a legacy header without the dispersion column is read as such)
    with open(out / "results.csv", "w", encoding="utf-8", newline="") as f:
        f.write(",".join(COLUMNS) + "\r\n")
        for s in sources:
            for row in scan_results(s / "results.csv").rows:
                f.write(format_row(row))
    traj: dict[str, np.ndarray] = {}
    for s in sources:
        f = s / "trajectories.npz"
        if f.exists():
            with np.load(f) as z:
                traj.update({k: z[k] for k in z.files})
    np.savez_compressed(out / "trajectories.npz", **traj)
    cfg = json.loads(json.dumps(cfgs[0]))
    if order:
        missing = sorted(set(policies) ^ set(order))
        if missing:
            raise SystemExit(f"error: --order {order} must list the merged policies {policies}")
        policies = list(order)
    cfg["config"]["policies"] = policies
    cfg["result_fields"]["policies"] = policies
    variants = {k: v for c in cfgs for k, v in (c["config"].get("variants") or {}).items()}
    if variants:  # each source's variants (evaluate.py --variant), so that the report names them
        cfg["config"]["variants"] = variants
        cfg["result_fields"]["variants"] = variants
    cfg["config"]["command"] = " ; ".join(c["config"]["command"] for c in cfgs)
    cfg["merged_from"] = [{"dir": str(s), "command": c["config"]["command"]} for s, c in zip(sources, cfgs)]
    (out / "config.json").write_text(json.dumps(cfg, indent=2))
    n = len(pd.concat(frames))
    try:
        build_report(out, paired_with)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(f"merged {n} rows of {policies} into {out}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("sources", type=Path, nargs="+")
    ap.add_argument("--order", default="", help="comma-separated policy order of the report (default: as merged)")
    ap.add_argument(
        "--paired-with",
        default=None,
        help="comma-separated merged policies the report pairs the others against "
        "(default: the first source's, else expert)",
    )
    a = ap.parse_args(argv)
    if a.out.exists() and any(a.out.iterdir()):
        ap.error(f"{a.out} exists and is not empty; allowed: a new or empty directory")
    merge(a.out, a.sources, [p for p in a.order.split(",") if p] or None, a.paired_with)
    return 0


if __name__ == "__main__":
    sys.exit(main())
