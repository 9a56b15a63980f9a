"""The SCvx subproblem solved through Clarabel's own API (``SCvxSettings.interface = "clarabel"``).

cvxpy compiles the parametric subproblem once (``guidance.scvx``'s parametric build) into a cone
program whose matrices have a sparsity structure fixed by the formulation; each refill gives only
new numbers. ``DirectClarabel`` takes those numbers from cvxpy's cached parameter-to-data map
(``Problem.get_problem_data``, which skips the reductions once compiled), hands them to one
persistent ``clarabel.DefaultSolver`` (``update``: the structure, its symbolic factorisation and
allocations are kept) and reads the variables straight out of Clarabel's primal vector at the
offsets cvxpy assigned them. What it leaves out of cvxpy's ``problem.solve``: the solver's setup
per solve, the inversion of the reduction chain and the writing of every variable's value.

The data Clarabel receives are cvxpy's own for the same parameter values (the cone order, the
upper triangle of P), so the two interfaces solve the same program. They can differ by the
solver's tolerance: an updated solver keeps the equilibration (Ruiz scaling) it computed for the
first data of its plan (``fresh``), where cvxpy's path equilibrates every subproblem afresh.
"""

from __future__ import annotations

from collections.abc import Mapping

import clarabel
import cvxpy as cp
import numpy as np
import scipy.sparse as sp

#: Clarabel's status -> cvxpy's (the mapping cvxpy's Clarabel interface applies), so that both
#: interfaces report a subproblem alike
STATUSES = {
    "Solved": cp.OPTIMAL,
    "AlmostSolved": cp.OPTIMAL_INACCURATE,
    "PrimalInfeasible": cp.INFEASIBLE,
    "DualInfeasible": cp.UNBOUNDED,
    "AlmostPrimalInfeasible": cp.INFEASIBLE_INACCURATE,
    "AlmostDualInfeasible": cp.UNBOUNDED_INACCURATE,
    "MaxIterations": cp.USER_LIMIT,
    "MaxTime": cp.USER_LIMIT,
}
_SOLVED = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def _cones(dims) -> list:
    """Clarabel cones of cvxpy's cone dimensions (zero, nonnegative, second-order: what the SCvx
    subproblems use); any other cone is an error, not a silent omission."""
    if dims.exp or dims.psd or dims.p3d:
        raise ValueError(
            "the direct Clarabel interface handles zero, nonnegative and second-order cones; the "
            f"subproblem has exponential {dims.exp}, PSD {list(dims.psd)}, power {list(dims.p3d)}"
        )
    cones = []
    if dims.zero:
        cones.append(clarabel.ZeroConeT(dims.zero))
    if dims.nonneg:
        cones.append(clarabel.NonnegativeConeT(dims.nonneg))
    cones += [clarabel.SecondOrderConeT(int(q)) for q in dims.soc]
    return cones


class _DataMap:
    """cvxpy's map from the parameters to a compiled program's numbers (``ParamConeProg``: the
    tensors that cvxpy's own refill multiplies by the parameter vector), applied as three sparse
    matrix-vector products into the fixed structure, without building scipy matrices each time.
    ``matches`` checks it against cvxpy's ``get_problem_data`` of the same values."""

    def __init__(self, prog, P) -> None:
        prog.reduced_A.cache()
        self._params = [
            (prog.id_to_param[pid], col, prog.param_id_to_size[pid])
            for pid, col in prog.param_id_to_col.items()
            if pid in prog.id_to_param
        ]
        self._const = [col for pid, col in prog.param_id_to_col.items() if pid not in prog.id_to_param]
        self._size = prog.total_param_size + 1
        indices, indptr, shape = prog.reduced_A.problem_data_index
        self._n = n = shape[1] - 1
        self._m = shape[0]
        self._nA = indptr[n]
        self._A = sp.csc_matrix((np.zeros(self._nA), indices[: self._nA], indptr[: n + 1]), shape=(shape[0], n))
        self._b_rows = np.asarray(indices[self._nA :])
        self._mA = prog.reduced_A.reduced_mat.tocsr()
        self._mq = sp.csr_matrix(prog.q)
        self._mP = None
        if P is not None and prog.P is not None:
            prog.reduced_P.cache()
            p_ind, p_ptr, p_shape = prog.reduced_P.problem_data_index
            full = sp.csc_matrix((np.arange(1.0, len(p_ind) + 1.0), p_ind, p_ptr), shape=p_shape)
            upper = sp.triu(full).tocsc()
            self._p_take = upper.data.astype(np.int64) - 1  # which of cvxpy's P values, in triu order
            self._P = sp.csc_matrix((np.zeros(upper.nnz), upper.indices, upper.indptr), shape=p_shape)
            self._mP = prog.reduced_P.reduced_mat.tocsr()

    def apply(self, values: Mapping[int, np.ndarray] | None = None) -> tuple:
        """The program's (P, q, A, b) at the parameters' values, or at ``values`` (parameter id ->
        value) for the parameters it names."""
        v = np.zeros(self._size)
        v[self._const] = 1.0
        for par, col, size in self._params:
            value = par.value if values is None or par.id not in values else values[par.id]
            v[col : col + size] = np.ravel(value, order="F")
        flat = self._mA @ v
        A = self._A.copy()
        A.data = -flat[: self._nA]  # cvxpy's conic form is A x + s = b with its A negated
        b = np.zeros(self._m)
        b[self._b_rows] = flat[self._nA :]
        q = (self._mq @ v)[: self._n]
        if self._mP is None:
            return None, q, A, b
        P = self._P.copy()
        P.data = (self._mP @ v)[self._p_take]
        return P, q, A, b

    def matches(self, P, q, A, b) -> bool:
        mine = self.apply()
        same = np.array_equal(mine[2].indptr, A.indptr) and np.array_equal(mine[2].indices, A.indices)
        same = same and np.allclose(mine[2].data, A.data, rtol=1e-14, atol=0.0)
        same = same and np.allclose(mine[1], q, rtol=1e-14, atol=0.0) and np.allclose(mine[3], b, rtol=1e-14, atol=0.0)
        if mine[0] is None:
            return same and P.nnz == 0
        return same and np.array_equal(mine[0].indices, P.indices) and np.allclose(mine[0].data, P.data, rtol=1e-14)


class DirectClarabel:
    """One compiled parametric subproblem and its persistent Clarabel solver.

    ``variables``: name -> the cvxpy variables whose values the caller reads (``values``).
    """

    @property
    def dimensions(self) -> dict:
        """The cone program's size: variables, rows, nonzeros of A, the zero and nonnegative cones'
        rows and the second-order cones' sizes."""
        P, q, A, b = self._data
        kinds = {"ZeroConeT": "zero", "NonnegativeConeT": "nonneg"}
        out = {"variables": q.size, "rows": b.size, "nnz_A": A.nnz, "zero": 0, "nonneg": 0, "soc": []}
        for c in self._cones:
            name = type(c).__name__
            if name in kinds:
                out[kinds[name]] += int(c.dim)
            else:
                out["soc"].append(int(c.dim))
        return out

    def program(self) -> tuple:
        """The cone program as Clarabel receives it: (P upper triangle, q, A, b, cones) at the last
        refill (benchmarks of other solvers on the same data)."""
        P, q, A, b = self._data
        return P.copy(), q.copy(), A.copy(), b.copy(), list(self._cones)

    @property
    def own_refill(self) -> bool:
        """Whether refills apply cvxpy's parameter map directly (else ``get_problem_data``)."""
        return self._map is not None

    def __init__(self, problem: cp.Problem, variables: Mapping[str, cp.Variable]) -> None:
        if not problem.is_dcp(dpp=True):
            raise ValueError("the direct Clarabel interface needs a DPP (parametric) problem")
        self._problem = problem
        data, _, _ = problem.get_problem_data(cp.CLARABEL, enforce_dpp=True)
        # the columns of each variable in the compiled program's primal vector
        offsets = data["param_prob"].var_id_to_col
        if not all(v.id in offsets for v in variables.values()):
            raise ValueError("cvxpy's compiled problem does not hold the subproblem's variables as they are")
        self._slices = {name: (offsets[v.id], v.size, v.shape) for name, v in variables.items()}
        self._cones = _cones(data["dims"])
        self._data = self._matrices(data)
        self._pattern = self._structure(*self._data)
        # the fast refill where it reproduces cvxpy's data for the build's values, else cvxpy's own
        self._map: _DataMap | None = None
        try:
            dmap = _DataMap(data["param_prob"], data.get("P"))
            self._map = dmap if dmap.matches(*self._data) else None
        except (AttributeError, KeyError, TypeError, ValueError):
            self._map = None
        self._solver: clarabel.DefaultSolver | None = None
        self._settings_key: tuple | None = None
        self.builds = 0  # Clarabel setups (a new solver) so far; the rest were updates
        self.last_iterations = 0  # Clarabel's interior-point iterations in the last solve

    @staticmethod
    def _matrices(data) -> tuple:
        n = data["c"].size
        P = data.get("P")
        P = sp.csc_matrix((n, n)) if P is None else sp.triu(P).tocsc()
        A = sp.csc_matrix(data["A"])
        return P, np.asarray(data["c"], dtype=float), A, np.asarray(data["b"], dtype=float)

    @staticmethod
    def _structure(P, q, A, b) -> tuple:
        return (P.shape, P.indptr.copy(), P.indices.copy(), A.shape, A.indptr.copy(), A.indices.copy())

    def refill(self, values: Mapping[int, np.ndarray] | None = None) -> None:
        """Take the problem's current parameter values into the cone program's numbers; with
        ``values`` (parameter id -> value, needs ``own_refill``) those instead of the named
        parameters' own, which are left as they are."""
        if values is not None and self._map is None:
            raise ValueError("refill(values) needs the direct parameter map (own_refill)")
        if self._map is not None:
            P, q, A, b = self._map.apply(values)
            n = q.size
            self._data = (sp.csc_matrix((n, n)) if P is None else P, q, A, b)
            return
        data, _, _ = self._problem.get_problem_data(cp.CLARABEL, enforce_dpp=True)
        self._data = self._matrices(data)

    def _same_structure(self) -> bool:
        return all(
            (a == b) if isinstance(a, tuple) else np.array_equal(a, b)
            for a, b in zip(self._pattern, self._structure(*self._data))
        )

    @staticmethod
    def _settings(tol: float, max_iter: int, refine: bool):
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = tol
        st.max_iter = max_iter
        st.iterative_refinement_enable = refine
        # updates of the data need presolve off; it only drops rows with infinite bounds, which
        # the subproblems have none of
        st.presolve_enable = False
        return st

    def solve(self, tol: float, max_iter: int, refine: bool, fresh: bool) -> tuple[str, float, dict | None]:
        """(cvxpy-style status, Clarabel's solve time [s], name -> value or None when unsolved).
        ``fresh``: a new solver (setup and equilibration) rather than an update of the last one."""
        P, q, A, b = self._data
        key = (tol, max_iter, refine)
        # the own map's data keep the build's structure by construction; cvxpy's are checked
        if fresh or self._solver is None or (self._map is None and not self._same_structure()):
            self._solver = clarabel.DefaultSolver(P, q, A, b, self._cones, self._settings(*key))
            self._pattern = self._structure(P, q, A, b)
            self._settings_key = key
            self.builds += 1
        else:
            settings = None if key == self._settings_key else self._settings(*key)
            if settings is None:
                self._solver.update(P=P.data, q=q, A=A.data, b=b)
            else:
                self._solver.update(P=P.data, q=q, A=A.data, b=b, settings=settings)
                self._settings_key = key
        sol = self._solver.solve()
        self.last_iterations = int(sol.iterations)
        status = STATUSES.get(str(sol.status), f"solver_error: Clarabel {sol.status}")
        if status not in _SOLVED:
            return status, float(sol.solve_time), None
        x = np.asarray(sol.x)
        values = {name: x[o : o + n].reshape(shape, order="F") for name, (o, n, shape) in self._slices.items()}
        return status, float(sol.solve_time), values
