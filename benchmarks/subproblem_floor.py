"""The solve-time floor of one SCvx subproblem: Clarabel on the warm re-plan's cone program as the
planner solves it, and the same data with every second-order cone replaced by its polyhedral
outer box (|x_i| <= t: an LP/QP of the same variables), solved by Clarabel and, where installed,
by PIQP (a proximal interior-point QP solver, ``pip install -e ".[solvers]"``).

    python -m benchmarks.subproblem_floor [--repeats 7]

The subproblems are those of the expert's first warm re-plan of ``benchmarks.scvx_speed`` (the
nominal start, 3 s into the first plan, still air), captured from the direct Clarabel interface
(``DirectClarabel.program``). Each solve is timed from setup to solution (CPU time, medians over
the repeats and the subproblems). The polyhedral programs are not the planner's problem (their
optimum differs): they bound what a QP formulation of the same size could gain from a QP solver.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import clarabel
import numpy as np
import scipy.sparse as sp


def capture() -> list[tuple]:
    """The cone programs of one warm re-plan's subproblems."""
    from guidance import scvx_direct
    from guidance.parafoil import propagate
    from guidance.planner import ParafoilPlanner, PlanOptions
    from titan_physics.dynamics import Model
    from titan_physics.frames import quat_from_euler

    programs: list[tuple] = []
    solve = scvx_direct.DirectClarabel.solve

    def recording(direct, *args, **kwargs):
        programs.append(direct.program())
        return solve(direct, *args, **kwargs)

    model = Model.build()
    x0 = np.zeros(15)
    x0[0:3], x0[3:6] = [-7.0, 9.0, -183.0], [0.0, 9.0, 8.0]
    x0[6:10] = quat_from_euler(0.0, 0.0, math.pi / 2)
    planner = ParafoilPlanner(model)
    plan = planner.plan(x0, np.zeros(3), options=PlanOptions(first_replan=3.0))
    T, X = propagate(model, x0, plan, np.zeros(3))
    scvx_direct.DirectClarabel.solve = recording
    try:
        planner.plan(X[30], np.zeros(3), warm=plan, elapsed=float(T[30]), options=PlanOptions(max_iterations=5))
    finally:
        scvx_direct.DirectClarabel.solve = solve
    return programs


def polyhedral(P, q, A, b, cones) -> tuple:
    """(P, q, A_eq, b_eq, G, h): the program with each second-order cone (t, x) replaced by
    -t <= x_i <= t, as G z <= h."""
    A = A.tocsr()
    rows, eq, G, h = 0, None, [], []
    for cone in cones:
        d = int(cone.dim)
        block, rhs = A[rows : rows + d], b[rows : rows + d]
        name = type(cone).__name__
        if name == "ZeroConeT":
            eq = (block, rhs)
        elif name == "NonnegativeConeT":
            G.append(block)
            h.append(rhs)
        else:
            for i in range(1, d):
                for sign in (1.0, -1.0):
                    G.append(block[0] + sign * block[i])
                    h.append(np.array([rhs[0] + sign * rhs[i]]))
        rows += d
    return P, q, eq[0].tocsc(), eq[1], sp.vstack(G).tocsc(), np.concatenate(h)


def _settings():
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.presolve_enable = False
    st.iterative_refinement_enable = False  # the planner's first try
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = 1e-8
    return st


def time_clarabel(P, q, A, b, cones) -> tuple[float, int]:
    t0 = time.process_time()
    sol = clarabel.DefaultSolver(P, q, A, b, cones, _settings()).solve()
    return time.process_time() - t0, int(sol.iterations)


def time_clarabel_qp(P, q, Aeq, beq, G, h) -> tuple[float, int]:
    A = sp.vstack([Aeq, G]).tocsc()
    cones = [clarabel.ZeroConeT(Aeq.shape[0]), clarabel.NonnegativeConeT(G.shape[0])]
    return time_clarabel(P, q, A, np.concatenate([beq, h]), cones)


def time_piqp(P, q, Aeq, beq, G, h) -> tuple[float, int] | None:
    try:
        import piqp
    except ImportError:
        return None
    full = (P + sp.triu(P, 1).T).tocsc()
    t0 = time.process_time()
    solver = piqp.SparseSolver()
    solver.settings.verbose = False
    solver.setup(full, q, Aeq, beq, G, np.full(h.size, -np.inf), h)
    solver.solve()
    return time.process_time() - t0, int(solver.result.info.iter)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    print(
        f"machine: {platform.platform()} | {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} | "
        "CPU time per solve, setup included"
    )
    programs = capture()
    qps = [polyhedral(*p) for p in programs]
    P, q, A, b, cones = programs[0]
    socs = sum(type(c).__name__ == "SecondOrderConeT" for c in cones)
    _, _, Aeq, _, G, _ = qps[0]
    print(
        f"{len(programs)} subproblems of a warm re-plan: {q.size} variables, {A.shape[0]} rows, {socs} second-order "
        f"cones; polyhedral: {Aeq.shape[0]} equalities, {G.shape[0]} inequalities"
    )
    rows = {"Clarabel, the planner's SOCP": [], "Clarabel, polyhedral": [], "PIQP, polyhedral": []}
    for _ in range(a.repeats):
        for prog, qp in zip(programs, qps):
            rows["Clarabel, the planner's SOCP"].append(time_clarabel(*prog))
            rows["Clarabel, polyhedral"].append(time_clarabel_qp(*qp))
            piqp_time = time_piqp(*qp)
            if piqp_time is not None:
                rows["PIQP, polyhedral"].append(piqp_time)
    for name, r in rows.items():
        if not r:
            print(f"{name:30s} not installed")
            continue
        t, it = zip(*r)
        print(f"{name:30s} median {1e3 * np.median(t):6.2f} ms, {np.median(it):.0f} iterations")


if __name__ == "__main__":
    main()
