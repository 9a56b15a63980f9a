"""Wall time of full SCvx plans and the overhead above Clarabel's reported solve time.

Run: python benchmarks/scvx_speed.py [--repeats 5] [--K 70] [--sections paper ...]
One function per problem, registered in ``SECTIONS`` (name -> callable(K, repeats)); the parafoil
problem's ``parafoil_section`` goes in there as "parafoil".
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

from guidance.paper import PaperParams, PaperProblem
from guidance.scvx import SCvxSettings, SCvxSolver


def _measure(make_solver, repeats: int) -> dict:
    solver = make_solver()
    t0 = time.perf_counter()
    first = solver.solve()
    first_wall = time.perf_counter() - t0
    walls, ratios, iters = [], [], []
    for _ in range(repeats):
        # "parametric" keeps its compiled problem between repeats; "rebuild" recompiles each
        # iteration by design, so its repeats include that.
        res = solver.solve()
        walls.append(res.wall_time_s)
        ratios.append(res.wall_time_s / max(res.solver_time_s, 1e-12))
        iters.append(len(res.iterations))
    return {"first_wall_s": first_wall, "first_ratio": first.wall_time_s / first.solver_time_s,
            "median_wall_s": statistics.median(walls), "median_ratio": statistics.median(ratios),
            "iterations": statistics.median(iters), "status": first.status.value}


def bench_paper(K: int, repeats: int) -> None:
    for build in ("rebuild", "parametric"):
        r = _measure(lambda: SCvxSolver(PaperProblem(PaperParams()),
                                        SCvxSettings(K=K, build=build)), repeats)
        print(f"paper K={K} build={build:<10} status={r['status']:<14} it={r['iterations']:.0f} "
              f"first plan {r['first_wall_s']:.2f} s (wall/solver {r['first_ratio']:.2f}); "
              f"warm median {r['median_wall_s']:.2f} s, wall/solver {r['median_ratio']:.2f}",
              flush=True)


#: Benchmark sections, run in this order; each takes (K, repeats) and prints its own lines.
SECTIONS = {"paper": bench_paper}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--K", type=int, default=70, help="nodes for the paper problem")
    ap.add_argument("--sections", nargs="+", choices=sorted(SECTIONS), default=list(SECTIONS))
    a = ap.parse_args()
    print(f"machine: {platform.platform()} | {platform.processor() or platform.machine()} | "
          f"{os.cpu_count()} cores | python {platform.python_version()}")
    for name in a.sections:
        SECTIONS[name](a.K, a.repeats)


if __name__ == "__main__":
    main()
