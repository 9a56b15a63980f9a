"""Evaluate landing policies over the paper's sensitivity grid (a paired comparison).

    python evaluate.py --policies expert,residual,ppo,homing,unguided --grid paper --wind titan \
        --seeds 3 --workers 2 --out runs/eval
    python evaluate.py --report-only runs/eval

Without --policies, the registered policies that load are evaluated and the others skipped with a
warning; an explicit --policies list refuses to start if any of them is missing. See
agents/evaluation.py for the outputs.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys

from agents.evaluation import (
    BACKENDS,
    DEFAULT_POLICIES,
    GRIDS,
    WINDS,
    EvalConfig,
    build_report,
    check_policies,
    run_evaluation,
)


def _positive_int(name: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--{name} = {text!r}; allowed: an integer >= 1") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"--{name} = {value}; allowed: an integer >= 1")
        return value

    return parse


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--policies",
        help=f"comma-separated policy names (default: those of {','.join(DEFAULT_POLICIES)} that are available)",
    )
    p.add_argument("--grid", default="paper", help=f"one of {', '.join(GRIDS)} (default: paper)")
    p.add_argument("--wind", default="titan", help=f"one of {', '.join(WINDS)} (default: titan)")
    p.add_argument("--seeds", type=_positive_int("seeds"), default=3, help="seeds per cell (default: 3)")
    p.add_argument("--workers", type=_positive_int("workers"), default=None, help="processes (default: all cores)")
    p.add_argument("--backend", default="local", help=f"one of {', '.join(BACKENDS)} (default: local)")
    p.add_argument("--base-seed", type=int, default=0, help="root of the episode seeds (default: 0)")
    p.add_argument("--out", default="runs/eval", help="output directory (default: runs/eval)")
    p.add_argument("--report-only", metavar="DIR", help="rebuild report, summary and plots of DIR from its results")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("-v", "--verbose", action="store_true")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    if args.report_only:
        try:
            build_report(args.report_only)
        except ValueError as exc:
            sys.exit(f"error: {exc}")
        print(f"rebuilt the report in {args.report_only}")
        return 0

    command = "python " + " ".join(shlex.quote(a) for a in (sys.argv if argv is None else ["evaluate.py", *argv]))
    if args.policies is None:
        problems = check_policies(DEFAULT_POLICIES)
        for name, why in problems.items():
            print(f"warning: skipping policy {name!r}: {why}", file=sys.stderr)
        policies = tuple(p for p in DEFAULT_POLICIES if p not in problems)
        if not policies:
            sys.exit("error: none of the default policies is available")
    else:
        policies = tuple(p.strip() for p in args.policies.split(",") if p.strip())
    extra = {} if args.workers is None else {"workers": args.workers}
    try:
        config = EvalConfig(
            policies=policies,
            grid=args.grid,
            wind=args.wind,
            seeds=args.seeds,
            backend=args.backend,
            base_seed=args.base_seed,
            out=args.out,
            command=command,
            **extra,
        )
    except ValueError as exc:
        sys.exit(f"error: {exc}")

    from tqdm import tqdm

    bar = None

    def progress(event: dict) -> None:
        nonlocal bar
        if "total" in event:
            bar = tqdm(total=event["total"], initial=event["done"], unit="episode", disable=args.no_progress)
            return
        bar.update(1)
        bar.set_postfix_str(f"{event['policy']} r0x{event['r0_scale']:g} v0x{event['v0_scale']:g}", refresh=False)

    try:
        df = run_evaluation(config, progress=progress)
    except ValueError as exc:
        sys.exit(f"error: {exc}")
    finally:
        if bar is not None:
            bar.close()
    failed = int(df["failed"].sum())
    print(f"{len(df)} episodes ({failed} failed) in {config.out}: results.csv, summary.json, report.md, plots")
    for policy in config.policies:
        sub = df[(df["policy"] == policy) & (df["failed"] == 0)]["miss_distance"]
        if len(sub):
            print(
                f"  {policy:>10s}: median miss {sub.median():7.2f} m, mean {sub.mean():7.2f} m, "
                f"worst {sub.max():7.2f} m"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
