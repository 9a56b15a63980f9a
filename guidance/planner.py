"""Plans and re-plans of the parafoil with SCvx, and what they do when the target is out of reach.

``ParafoilPlanner.plan`` solves :class:`guidance.parafoil.ParafoilProblem` for the current state
and wind estimate. Each solve's settings (tightening, substeps, iteration cap, trust region, aim
point) are built as frozen values (``SolveSpec``, ``SCvxSettings``) and handed to the problem and
the solver; nothing is mutated in place.

Never giving up (docs/guidance.md, "Out of reach"): when a cold plan fails, or converges with its
touchdown farther than ``reach_tolerance`` from the target, the planner solves the minimum-
landing-error problem (the terminal position as the cost, the landing constraint dropped; Blackmore,
Acikmese & Scharf 2010) from a turn-then-glide guess, and then the full problem aimed at that best
reachable point (the effort, heading and glide-slope terms of the full cost, now about a point it
can reach). The plan reports ``reachable`` and ``fallback``; if even that plan is not usable it is
returned unusable and the caller flies its own fallback law (the expert flies the homing law).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

import numpy as np

from titan_physics.dynamics import Model

from .parafoil import ParafoilGuidanceSettings, ParafoilProblem, Plan, SolveSpec, propagate
from .scvx import TRUST_REGIONS, SCvxResult, SCvxSettings, SCvxSolver, SolveStatus

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlanOptions:
    """Per-call options of :meth:`ParafoilPlanner.plan`.

    max_iterations: SCvx iteration cap of this plan (None: the planner's SCvx settings').
    first_replan: for a cold plan, when [s] the first re-plan will come. The cold plan is then
        tightened as that re-plan will be (the ramp starting at ``first_replan``), so the first
        re-plan starts from a reference already inside its brake range. None: untightened.
    fallback: solve the minimum-landing-error problem when a cold plan cannot reach the target
        (or a plan is not usable); False returns the first solve as it is.
    iteration_budget: the SCvx iterations this call may spend over all its solves (the first
        solve, the polish of a cold plan, the out-of-reach chain), which bounds its time as flight
        software needs a bounded plan time: each solve is capped at what is left, and once it is
        spent no further solve starts and the usable plan whose commands land nearest the target
        is returned (``Plan.budget_spent``). An iteration count rather than a clock, so that a
        flight is the same on any machine. None: unbounded.
    """

    max_iterations: int | None = None
    first_replan: float | None = None
    fallback: bool = True
    iteration_budget: int | None = None

    def __post_init__(self) -> None:
        if self.first_replan is not None and not (math.isfinite(self.first_replan) and self.first_replan >= 0.0):
            raise ValueError(f"PlanOptions.first_replan = {self.first_replan!r}; allowed: a time >= 0 [s] or None")
        if self.max_iterations is not None and not (
            isinstance(self.max_iterations, int) and 1 <= self.max_iterations <= 1000
        ):
            raise ValueError(
                f"PlanOptions.max_iterations = {self.max_iterations!r}; allowed: None or an int in [1, 1000]"
            )
        if self.iteration_budget is not None and not (
            isinstance(self.iteration_budget, int) and 1 <= self.iteration_budget <= 10000
        ):
            raise ValueError(
                f"PlanOptions.iteration_budget = {self.iteration_budget!r}; allowed: None or an int in [1, 10000]"
            )


class _BudgetSpent(Exception):
    """A plan call's iteration budget is spent (``PlanOptions.iteration_budget``): no solve starts."""


class ParafoilPlanner:
    """Plans (and re-plans) with SCvx on :class:`ParafoilProblem`. The cvxpy problem is compiled on
    the first plan and reused for every re-plan (one build per trust region and landing variant).

    A cold plan (no ``warm``) runs the SCvx settings as given (Table 3's penalised trust region by
    default), which moves far from the constant-brake guess in few iterations. A warm re-plan uses
    ``replan_trust_region`` (default "adaptive": a hard radius with the ratio test) and the
    tightened brake range: the penalised variant with Table 3's small w_Delta lets late re-plans
    chatter between bang-bang brake profiles whose iterates are not dynamically feasible, so that
    the flown plan's own touchdown drifted metres from the target (docs/guidance.md).
    """

    #: RK4 steps of the discretization satisfy h * rho(df/dx) <= stability_margin along the
    #: guess (RK4's real stability limit is 2.785); the fastest body mode, roll subsidence, has
    #: |lambda| ~ 20 1/s at the paper's fast start and ~ 9 1/s in the trim glide.
    stability_margin = 2.0
    max_substep = 0.5
    #: iterations a cold plan gets after its SCvx cap (0: none), and their trust-region weight
    #: (``_polish``)
    polish_iterations = 10
    polish_w_delta = 0.1
    #: iterations of the adaptive-trust-region polish that follows an unconverged penalised one
    polish_adaptive_iterations = 20
    #: cold plans stop by feasibility and stationarity (``SCvxSettings.stopping``): defects within
    #: ``ParafoilProblem.defect_tolerance()`` and the cost settled to ``cold_cost_rtol`` relative
    #: (the cost is in metres of miss, w_miss = 1 /m, and ~0.05-1 on a reachable plan: <= 1 mm)
    cold_stopping = "feasibility_cost"
    #: [m] a usable warm re-plan whose touchdown lies farther than this from its aim point gets the
    #: out-of-reach treatment (``_replan_out_of_reach``); nearer, it is flown as it is
    replan_fallback_miss = 10.0
    cold_cost_rtol = 1e-3

    def __init__(
        self,
        model: Model,
        settings: ParafoilGuidanceSettings | None = None,
        scvx: SCvxSettings | None = None,
        replan_trust_region: str | None = "adaptive",
    ) -> None:
        if replan_trust_region is not None and replan_trust_region not in TRUST_REGIONS:
            raise ValueError(
                f"replan_trust_region = {replan_trust_region!r}; allowed: {list(TRUST_REGIONS)} "
                "or None (the SCvx settings' own)"
            )
        self.replan_trust_region = replan_trust_region
        self.problem = ParafoilProblem(model, None, None, settings)
        self.scvx = scvx or SCvxSettings(
            K=20, max_iterations=10, build="parametric", solver_refinement="retry", interface="clarabel"
        )
        self.solver = SCvxSolver(self.problem, self.scvx)
        self._results: list = []  # the SCvx results of the current plan() call
        self._plans: list[Plan] = []  # its solves' plans
        self._budget: int | None = None  # its iteration budget

    def plan(
        self,
        x0: np.ndarray,
        wind_N: np.ndarray,
        warm: Plan | None = None,
        elapsed: float = 0.0,
        options: PlanOptions | None = None,
    ) -> Plan:
        """A plan from state x0 (15,) in wind wind_N (3,) NED; warm-started from ``warm`` shifted by
        ``elapsed`` seconds when given (aiming where ``warm`` aimed), else cold from the
        constant-brake search. See the module docstring for the out-of-reach fallback; the result
        may be unusable (``Plan.usable``) when every solve failed."""
        opt = options if options is not None else PlanOptions()
        self._results: list = []
        self._plans: list[Plan] = []
        self._budget = opt.iteration_budget
        try:
            plan = self._plan(x0, wind_N, warm, elapsed, opt)
        except _BudgetSpent:
            plan = self._best_so_far()
        total = sum(r.solver_time_s for r in self._results)
        return dataclasses.replace(plan, solves=len(self._results), solver_time_total_s=total)

    def prepare(self, x0: np.ndarray, wind_N: np.ndarray | None = None) -> int:
        """Build now every parametric formulation a plan call can use (the cold plan's, the polish's
        and the re-plans' trust regions, for both landings), one SCvx iteration each from the
        constant-brake guess at x0 (15,), so that no plan in flight pays for a build (cvxpy's
        compilation of a formulation takes seconds, the solves milliseconds). Returns how many
        solves it made. Flight software builds its problems before release; an evaluation worker
        calls this before its first episode."""
        wind = np.zeros(3) if wind_N is None else np.asarray(wind_N, dtype=float)
        K = self.scvx.K
        variants = {(self.scvx.trust_region, self.scvx.w_delta), ("penalized", self.polish_w_delta)}
        if self.replan_trust_region is not None or self.polish_adaptive_iterations:
            variants.add((self.replan_trust_region or "adaptive", self.scvx.w_delta))
        solves = 0
        for landing in ("target", "min_error"):
            spec = SolveSpec(x0=np.asarray(x0, dtype=float), wind_N=wind, target_N=np.zeros(2), landing=landing)
            self.problem.spec = spec
            X, U, sigma = self.problem.initial_guess(K)
            per = self._interval_substeps(X, U, sigma, K)
            self.problem.spec = dataclasses.replace(spec, interval_substeps=per)
            for trust_region, w_delta in sorted(variants):
                settings = dataclasses.replace(
                    self.scvx,
                    rk4_substeps=int(per.max()),
                    max_iterations=1,
                    trust_region=trust_region,
                    w_delta=w_delta,
                )
                self.solver.solve((X, U, sigma), settings=settings)
                solves += 1
        return solves

    @property
    def last_iterations(self) -> int:
        """The SCvx iterations the latest plan call spent over all its solves."""
        return sum(len(r.iterations) for r in self._results)

    def _iterations_left(self) -> int | None:
        """What is left of this call's iteration budget (None: unbounded)."""
        if self._budget is None:
            return None
        return self._budget - self.last_iterations

    def _best_so_far(self) -> Plan:
        """The plan of a call whose budget ran out: of its solves' plans, the usable one whose
        commands land nearest the target (reachable when within ``reach_tolerance``), else the
        first one, unusable."""
        tol = self.problem.settings.reach_tolerance
        usable = [p for p in self._plans if p.usable]
        logger.info("planner: iteration budget of %s spent after %d solves", self._budget, len(self._results))
        if not usable:
            return dataclasses.replace(self._plans[0], reachable=False, budget_spent=True)
        misses = [self.flown_miss(p) for p in usable]
        best, miss = min(zip(usable, misses), key=lambda pm: pm[1])
        near = miss <= tol
        fallback = "none" if near or best.spec.landing == "target" else "min_landing_error"
        return dataclasses.replace(best, reachable=near, fallback=fallback, budget_spent=True)

    def _plan(self, x0, wind_N, warm: Plan | None, elapsed: float, opt: PlanOptions) -> Plan:
        tol = self.problem.settings.reach_tolerance
        if warm is not None and warm.fallback == "min_landing_error":
            return self._replan_fallback(x0, wind_N, warm, elapsed, opt)
        aim = np.zeros(2) if warm is None or warm.spec is None else warm.spec.target_N
        plan = self._solve(x0, wind_N, warm, elapsed, opt, aim, "target")
        # a cold plan counts as reaching the target only when its commands, flown, land there too
        # (an iterate stopped by its cap can end on the target with commands that do not)
        if plan.usable and plan.planned_miss <= tol and (warm is not None or self.flown_miss(plan) <= tol):
            return dataclasses.replace(plan, reachable=True, fallback="none")
        if not opt.fallback:
            return dataclasses.replace(plan, reachable=False)
        if warm is None:
            return self._best_reachable(x0, wind_N, opt, plan)
        if plan.usable and plan.planned_miss <= self.replan_fallback_miss:
            # a usable re-plan a few metres out is the wind's doing, and later re-plans correct it
            # (the titan preset's gusts); the extra solves are for plans clearly out of reach
            return dataclasses.replace(plan, reachable=warm.reachable, fallback="none")
        return self._replan_out_of_reach(x0, wind_N, warm, elapsed, opt, aim, plan)

    def _replan_fallback(self, x0, wind_N, warm: Plan, elapsed, opt: PlanOptions) -> Plan:
        """A re-plan of a flight that is flying to its best reachable point: the full problem aimed
        at the target again (the wind may have made it reachable) and the warm minimum-landing-error
        problem; the usable plan with the touchdown nearest the target is flown."""
        tol = self.problem.settings.reach_tolerance
        full = self._solve(x0, wind_N, warm, elapsed, opt, np.zeros(2), "target")
        if full.usable and self.flown_miss(full) <= tol:
            return dataclasses.replace(full, reachable=True, fallback="none")
        least = self._solve(x0, wind_N, warm, elapsed, opt, np.zeros(2), "min_error")
        usable = [p for p in (least, full) if p.usable]
        if not usable:
            return dataclasses.replace(least, reachable=False)
        best = min(usable, key=self.flown_miss)
        near = self.flown_miss(best) <= tol
        return dataclasses.replace(best, reachable=near, fallback="none" if near else "min_landing_error")

    def _replan_out_of_reach(self, x0, wind_N, warm: Plan, elapsed, opt: PlanOptions, aim, plan: Plan) -> Plan:
        """A warm re-plan that cannot reach its aim point: the warm start is a local optimum of a
        flight planned in another wind, so a fresh plan from the constant-brake search (tightened as
        a re-plan) may reach it, or the cold fallback chain (``_best_reachable``) from there; failing
        those, the warm minimum-landing-error plan. The usable plan
        with the touchdown nearest the target is flown."""
        tol = self.problem.settings.reach_tolerance
        fresh_opt = PlanOptions(first_replan=0.0)
        fresh = self._solve(x0, wind_N, None, 0.0, fresh_opt, aim, "target")
        if fresh.usable and self.flown_miss(fresh) <= tol:
            return dataclasses.replace(fresh, reachable=True, fallback="none")
        chain = self._best_reachable(x0, wind_N, fresh_opt, fresh)  # as a cold plan would
        if chain.usable and chain.reachable:
            return chain
        least = self._solve(x0, wind_N, warm, elapsed, opt, np.zeros(2), "min_error")
        tagged = [(plan, "none"), (fresh, "none"), (chain, chain.fallback), (least, "min_landing_error")]
        usable = [(p, f) for p, f in tagged if p.usable]
        if not usable:
            return dataclasses.replace(plan, reachable=False)
        best, fallback = min(usable, key=lambda pf: self.flown_miss(pf[0]))
        near = self.flown_miss(best) <= tol
        return dataclasses.replace(best, reachable=near, fallback="none" if near else fallback)

    def min_landing_error(self, x0: np.ndarray, wind_N: np.ndarray) -> Plan:
        """The least miss the planner finds from state x0 (15,) in the steady wind wind_N (3,) NED:
        the cold out-of-reach chain (``_best_reachable``) with the full brake range (no reserve for
        re-plans), whatever the first solve found. An analysis figure: ``flown_miss`` of the result
        is the best touchdown the planner can reach (e.g. the "least possible" column of
        ``benchmarks/steady_wind.py``)."""
        self._results, self._plans, self._budget = [], [], None
        opt = PlanOptions()
        first = self._solve(x0, wind_N, None, 0.0, opt, np.zeros(2), "target")
        return self._best_reachable(x0, wind_N, opt, first)

    def _best_reachable(self, x0, wind_N, opt: PlanOptions, first: Plan) -> Plan:
        """The minimum-landing-error plan (from the turn-then-glide and the constant-brake guesses),
        then the full problem aimed at its touchdown point; the usable plan of these and ``first``
        whose commands land nearest the target is returned. When ``first`` lands more than
        ``replan_fallback_miss`` out, these solves use the full brake range: a brake reserve for
        the re-plans is worth less than the metres it costs."""
        tol = self.problem.settings.reach_tolerance
        cold = dataclasses.replace(opt, max_iterations=None)
        first_miss = self.flown_miss(first) if first.usable else math.inf
        if first_miss > self.replan_fallback_miss:
            cold = dataclasses.replace(cold, first_replan=None)
        tries = [self._solve(x0, wind_N, None, 0.0, cold, np.zeros(2), "min_error", guess=g) for g in ("homing", None)]
        misses = [self.flown_miss(p) if p.usable else math.inf for p in tries]
        best, best_miss = min(zip(tries, misses), key=lambda pm: pm[1])
        logger.info(
            "planner: target out of reach (first solve %s, planned miss %.1f m); minimum landing error %s, %.1f m",
            first.result.status.value,
            first.planned_miss,
            best.result.status.value,
            best.planned_miss,
        )
        if not best.usable:
            return dataclasses.replace(first if first.usable else best, reachable=False)
        # reachable after all (the constant-brake guess was the trouble): aim at the target
        aim = np.zeros(2) if best_miss <= tol else best.X[-1, 0:2].copy()
        warm = (best.X, best.U, best.result.sigma)
        plan = self._solve(x0, wind_N, None, 0.0, cold, aim, "target", guess=warm)
        miss = self.flown_miss(plan) if plan.usable else math.inf
        if miss > best_miss:
            aimed = dataclasses.replace(best.spec, target_N=best.X[-1, 0:2].copy())
            plan, miss = dataclasses.replace(best, spec=aimed), best_miss
        if first_miss < miss:
            plan, miss = first, first_miss
        near = miss <= tol
        return dataclasses.replace(plan, reachable=near, fallback="none" if near else "min_landing_error")

    def _polish(self, result: SCvxResult, settings: SCvxSettings) -> SCvxResult:
        """A cold plan that used up its iterations continues from its last iterate: first for
        ``polish_iterations`` more with the penalised trust region's weight raised to
        ``polish_w_delta`` (Table 3's w_Delta = 1e-3 lets the steps chatter between brake profiles,
        docs/guidance.md, "Cold plans"; the heavier weight is a smaller trust region); if that does
        not converge, for ``polish_adaptive_iterations`` with the adaptive trust region (the ratio
        test makes each accepted step decrease the nonlinear merit, so it settles where the
        penalised steps kept chattering: the energy-limited starts' minimum-landing-error plans).
        The first converged polish is kept; else the polished result when it is usable and the
        first was not; else the first."""
        stages = [
            dataclasses.replace(
                settings, trust_region="penalized", w_delta=self.polish_w_delta, max_iterations=self.polish_iterations
            )
        ]
        if self.polish_adaptive_iterations:
            stages.append(
                dataclasses.replace(settings, trust_region="adaptive", max_iterations=self.polish_adaptive_iterations)
            )
        kept = result
        for st in stages:
            left = self._iterations_left()
            if left is not None and left <= 0:
                break
            if left is not None:
                st = dataclasses.replace(st, max_iterations=min(st.max_iterations, left))
            polished = self.solver.solve((result.X, result.U, result.sigma), settings=st)
            self._results.append(polished)
            merged = dataclasses.replace(
                polished,
                iterations=result.iterations + polished.iterations,
                wall_time_s=result.wall_time_s + polished.wall_time_s,
                solver_time_s=result.solver_time_s + polished.solver_time_s,
            )
            if polished.converged:
                return merged
            if _feasible(polished) and not _feasible(kept):
                kept = merged
        return kept

    def flown_miss(self, plan: Plan) -> float:
        """Where the plan's commands land flown open loop from its start in its wind [m from the
        target]: what the fallback choices compare, since an unconverged plan's own last node may
        lie metres from where its commands lead."""
        _, X = propagate(self.problem.model, plan.spec.x0, plan, plan.spec.wind_N)
        return float(np.hypot(*X[-1, 0:2]))

    def _interval_substeps(self, X: np.ndarray, U: np.ndarray, sigma: float, K: int) -> np.ndarray:
        """RK4 substeps of each interval from the guess's fastest mode at its two nodes and the node
        spacing (the fast start's transient needs short steps, the trim glide does not)."""
        A, _ = self.problem.jacobians(X, U)
        rho = np.max(np.abs(np.linalg.eigvals(A)), axis=1)
        h = np.minimum(self.max_substep, self.stability_margin / np.maximum(np.maximum(rho[:-1], rho[1:]), 1e-6))
        return np.maximum(2, np.ceil(1.2 * sigma / (K - 1) / h)).astype(np.int64)

    def _solve(self, x0, wind_N, warm, elapsed, opt: PlanOptions, aim, landing, guess=None, trust=None) -> Plan:
        """One SCvx solve; ``guess``: None (warm shift or constant-brake search), "homing" (the
        turn-then-glide guess) or an (X, U, sigma) triple."""
        K = self.scvx.K
        tightened = warm is not None or opt.first_replan is not None
        spec = SolveSpec(
            x0=x0,
            wind_N=wind_N,
            tightened=tightened,
            tighten_from=0.0 if warm is not None or opt.first_replan is None else float(opt.first_replan),
            target_N=aim,
            landing=landing,
        )
        self.problem.spec = spec
        if warm is not None:
            X, U, sigma = warm.shifted(elapsed, K)
            X[0] = spec.x0
            # a reference inside the tightened brake range: the adaptive trust region's hard radius
            # could otherwise leave no feasible step once it has shrunk (the first re-plan starts
            # from the untightened first plan)
            m = self.problem.brake_margins(K, sigma)
            U = np.clip(U, m, 1.0 - m)
        elif guess == "homing":
            X, U, sigma = self.problem.homing_guess(K)
        elif guess is not None:
            X, U, sigma = (np.array(guess[0]), np.array(guess[1]), float(guess[2]))
            X[0] = spec.x0
        else:
            X, U, sigma = self.problem.initial_guess(K)
        per = self._interval_substeps(X, U, sigma, K)
        spec = dataclasses.replace(spec, interval_substeps=per)
        self.problem.spec = spec
        tr = self.scvx.trust_region if warm is None or self.replan_trust_region is None else self.replan_trust_region
        tr = trust or tr
        settings = dataclasses.replace(
            self.scvx,
            rk4_substeps=int(per.max()),
            max_iterations=opt.max_iterations or self.scvx.max_iterations,
            trust_region=tr,
        )
        if warm is None:
            settings = dataclasses.replace(settings, stopping=self.cold_stopping, cost_rtol=self.cold_cost_rtol)
        left = self._iterations_left()
        if left is not None:
            if left <= 0:
                raise _BudgetSpent
            settings = dataclasses.replace(settings, max_iterations=min(settings.max_iterations, left))
        result = self.solver.solve((X, U, sigma), settings=settings)
        self._results.append(result)
        if warm is None and self.polish_iterations and result.status is SolveStatus.MAX_ITERATIONS:
            result = self._polish(result, settings)
        t = np.linspace(0.0, result.sigma, K)
        plan = Plan(t=t, X=result.X, U=np.clip(result.U, 0.0, 1.0), result=result, spec=spec, substeps=int(per.max()))
        self._plans.append(plan)
        return plan


def _feasible(result: SCvxResult) -> bool:
    """Whether the result's last iterate has negligible virtual control (||nu||_1 < 1e-6)."""
    return bool(result.iterations) and result.iterations[-1].virtual_control_norm < 1e-6
