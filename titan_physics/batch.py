"""The environment's compiled control step (``control_step``), the single env's whole step around it
(``env_step``, and ``env_step_titan`` with the next Titan wind sample) and the batch kernels of the
native vector environment (``titan_env.vector``).

``advance`` moves the listed rows of a batch of independent environments by one control step each,
calling the single environment's compiled :func:`~titan_physics.dynamics.control_step` for every
row, so a batch row and a single environment run the very same machine code; it also does the
env's per-step bookkeeping (time, effort, running reward, truncation) and advances the Titan wind
(:class:`~titan_physics.wind.TitanWind`) of the rows that use it with the scalar model's
arithmetic in the same order, so the batch reproduces the single env bit for bit.
``advance_parallel`` is the same loop over ``numba.prange`` (threads over envs); ``BatchKernel``
calls one of them (serial, threaded, or chosen by timing).

Arrays (N envs), updated in place for the stepped rows: ``X`` (N, 15) states (layout of
``titan_physics.layout``), ``W`` (N, 3) winds ENU [m/s] (the next step's), ``OBS`` (N, obs_dim)
float32 observations (the first 15 entries), ``T`` (N,) times [s], ``EFF`` (N,) accumulated
control effort [s]. Inputs: ``rows`` int64 indices, ``A`` (N, 2) actions, ``P`` (N, N_PARAMS)
packed model parameters, ``DT`` (N,) control steps [s], ``NSUB`` (N,) substeps, ``WU`` (N,) effort
weights, ``MAXT`` (N,) time limits [s], ``TITAN`` (N,) bool, ``WS`` the Titan wind state tuple
(GUST (N, 3), WT (N,) time of the last wind call, NOISE (N, B, 3) pre-drawn white noise, K (N,)
next noise row, MEAN, SIN, COS (N,), STD (N, 3), PAR (N, 4) = gust_time, reference_height,
roughness, depth), ``BOUNDS`` (2, 15) the observation space's low and high of the first 15
entries, ``TOL`` the touchdown tolerance [m] (|altitude| of a confirmed touchdown). Outputs per
stepped row: ``R`` step reward without the touchdown terms, ``TOUCHED``, ``TRUNC`` flags,
``STATUS`` (``OK`` or the divergence, an index of ``PROBLEMS``), ``EL`` elapsed time [s],
``POS`` / ``VEL`` (N, 3) the info's ENU position (altitude 0 at touchdown) and velocity.

Divergence: the single env's checks (``TitanParafoilEnv._advance``) per row, in its order: a division
by zero in the aerodynamics (the serial kernel raises ``ZeroDivisionError`` out of ``control_step``
as the single env does, leaving that row's ``STATUS`` at ``ZERO_DIVISION``, the rows before it
stepped and the rows after it not; the threaded kernel cannot raise it from its threads: numba
returns a ``SystemError`` whose ``__context__`` is the ``ZeroDivisionError``), a non-finite state, a touchdown with
|altitude| > ``TOL``, observation entries outside ``BOUNDS``. A diverged row
is left as it was (state, time, wind; its observation, ``POS`` and ``VEL`` rows hold the diverged
state) and counted.
"""

from __future__ import annotations

import math
import statistics
import time

import numba as nb
import numpy as np

from .dynamics import integrate
from .frames import altitude, swap_enu_ned
from .wind import advance_gust, log_profile, titan_advance


@nb.njit(cache=True)
def control_step(x, a, w_enu, p, dt, substeps, obs):
    """One environment step, compiled end to end (the env's hot path).

    a: (2,) actions in [-1, 1] for (left, right), mapped to brake commands (a + 1)/2 and clipped;
    w_enu: (3,) wind [m/s] ENU, held over the step. Writes the new observation's first 15 entries
    (ENU position, ENU velocity, quaternion, body rates, brakes) into ``obs`` (float32).
    Returns (x_new, elapsed [s], touched_down, finite, effort = (delta_s^2 + delta_a^2) elapsed).
    """
    u = np.empty(2)
    for i in range(2):
        c = 0.5 * (a[i] + 1.0)
        u[i] = 0.0 if c < 0.0 else (1.0 if c > 1.0 else c)
    w = np.empty(3)
    w[0], w[1], w[2] = swap_enu_ned(w_enu[0], w_enu[1], w_enu[2])
    xn, elapsed, touched, finite = integrate(x, u, w, p, dt, substeps)
    ds, da = 0.5 * (u[0] + u[1]), u[1] - u[0]
    # the observation layout of titan_physics.layout (ENU position and velocity), inlined for numba
    obs[0], obs[1], obs[2] = swap_enu_ned(xn[0], xn[1], xn[2])
    obs[3], obs[4], obs[5] = swap_enu_ned(xn[3], xn[4], xn[5])
    for i in range(6, 15):
        obs[i] = xn[i]
    return xn, elapsed, touched, finite, (ds * ds + da * da) * elapsed


#: STATUS codes of a stepped row; ``PROBLEMS[code]`` describes a divergence as the single env does.
OK, ZERO_DIVISION, NON_FINITE, FALSE_GROUND, OUTSIDE_BOUNDS = range(5)
PROBLEMS = (
    "",
    "a division by zero in the aerodynamics (zero airspeed)",
    "a non-finite state",
    "a false ground crossing",
    "a state outside the observation bounds",
)

#: ``env_step``'s status for an action with a NaN or inf entry (nothing is stepped).
BAD_ACTION = -1


def env_step_constants(p: np.ndarray, dt: float, substeps: int, BOUNDS: np.ndarray, TOL: float) -> np.ndarray:
    """The constants of an episode's ``env_step`` calls packed in one float64 array, one argument for five
    (numba's dispatch costs per argument): (dt, substeps, TOL, BOUNDS (2, 15) row by row, p)."""
    return np.concatenate(((dt, substeps, TOL), np.ravel(BOUNDS), p)).astype(np.float64)


@nb.njit(cache=True)
def env_step(x, a, w_enu, constants, obs, r_enu, v_enu):
    """The single env's step in one compiled call: the action's check, ``control_step``, the divergence
    checks of a batch row (``_divergence``) and the info's ENU position and velocity.

    a: (2,) float32 or float64 actions (the action space's dtype passes without a conversion); constants:
    ``env_step_constants(p, dt, substeps, BOUNDS, TOL)``. Writes, in place: the new state into ``x`` (15,)
    when the step is valid (status ``OK``), the observation's first 15 entries into ``obs`` (float32), and
    the new state's ENU position [m] (altitude 0 at a valid touchdown) and velocity [m/s] into ``r_enu``
    and ``v_enu`` (3,). Returns (elapsed [s], touched_down, status, effort): status is ``OK``,
    ``BAD_ACTION`` (nothing stepped) or the divergence's index of ``PROBLEMS`` (x unchanged);
    ZeroDivisionError propagates out of ``control_step`` (x unchanged). Outputs are the caller's arrays:
    numba's boxing of a returned array costs several times passing one in.
    """
    u = np.empty(2)
    u[0], u[1] = a[0], a[1]
    if not (np.isfinite(u[0]) and np.isfinite(u[1])):
        return 0.0, False, BAD_ACTION, 0.0
    dt, substeps, TOL = constants[0], int(constants[1]), constants[2]
    n = x.shape[0]
    BOUNDS = constants[3 : 3 + 2 * n].reshape((2, n))
    p = constants[3 + 2 * n :]
    xn, elapsed, touched, finite, effort = control_step(x, u, w_enu, p, dt, substeps, obs)
    status = _divergence(0, xn, touched, finite, obs.reshape((1, obs.shape[0])), BOUNDS, TOL)
    r_enu[0], r_enu[1], r_enu[2] = swap_enu_ned(xn[0], xn[1], xn[2])
    v_enu[0], v_enu[1], v_enu[2] = swap_enu_ned(xn[3], xn[4], xn[5])
    if status == OK:
        x[:] = xn
        if touched:
            r_enu[2] = 0.0
    return elapsed, touched, status, effort


@nb.njit(cache=True)
def env_step_titan(x, a, w_enu, constants, obs, r_enu, v_enu, t, w_next, realisation):
    """``env_step``, then the next step's Titan wind sampled as ``TitanWind.velocity(t + elapsed, r_enu)``
    samples it (``titan_physics.wind.titan_advance`` on the model's ``compiled_state()``) into ``w_next``
    (3,) [m/s] ENU, unless the step touched down or was refused. t: the time [s] before the step. Returns
    ``env_step``'s tuple and the wind's outcome: ``TITAN_DONE``, another outcome of ``titan_advance``
    (nothing changed: the caller samples through ``velocity``) or -1 (not sampled)."""
    elapsed, touched, status, effort = env_step(x, a, w_enu, constants, obs, r_enu, v_enu)
    wind = -1
    if status == OK and not touched:
        wind = titan_advance(w_next, realisation, t + elapsed, r_enu[2])
    return elapsed, touched, status, effort, wind


@nb.njit(cache=True, inline="always")
def _titan_row(i, T, X, GUST, WT, NOISE, K, MEAN, SIN, COS, STD, PAR, W):
    """TitanWind.velocity(T[i], position of X[i]) for row i: the scalar model's compiled gust step and
    log profile, composed as ``titan_sample`` composes them (``titan_sample`` itself, called inside
    ``advance_parallel``'s prange loop, gave the rows wrong winds: tests/test_vector_env.py)."""
    dt = T[i] - WT[i]
    if dt > 0:
        advance_gust(GUST[i], dt, PAR[i, 0], STD[i], NOISE[i, K[i]])
        K[i] += 1
        WT[i] = T[i]
    m = MEAN[i] * log_profile(altitude(X[i]), PAR[i, 1], PAR[i, 2], PAR[i, 3])
    W[i, 0] = m * SIN[i] + GUST[i, 0]
    W[i, 1] = m * COS[i] + GUST[i, 1]
    W[i, 2] = GUST[i, 2]


@nb.njit(cache=True, inline="always")
def inside_bounds(obs, BOUNDS) -> bool:
    """Whether the first ``BOUNDS.shape[1]`` entries of ``obs`` lie within (BOUNDS[0], BOUNDS[1]), inclusive."""
    for j in range(BOUNDS.shape[1]):
        if not BOUNDS[0, j] <= obs[j] <= BOUNDS[1, j]:
            return False
    return True


@nb.njit(cache=True, inline="always")
def _divergence(i, xn, touched, finite, OBS, BOUNDS, TOL):
    """The STATUS of row i's new state (titan_env.env's checks, in its order)."""
    if not finite:
        return NON_FINITE
    if touched and abs(xn[2]) > TOL:
        return FALSE_GROUND
    if not inside_bounds(OBS[i], BOUNDS):
        return OUTSIDE_BOUNDS
    return OK


@nb.njit(cache=True, inline="always")
def _advance_row(
    i, X, A, W, P, DT, NSUB, OBS, T, EFF, WU, MAXT, TITAN, WS, BOUNDS, TOL, R, TOUCHED, TRUNC, STATUS, EL, POS, VEL
):
    """One control step of row i; returns 1 if it touched down, 2 if truncated, 3 if diverged."""
    begin_row(i, R, TOUCHED, TRUNC, STATUS, EL)
    xn, el, touched, finite, eff = control_step(X[i], A[i], W[i], P[i], DT[i], NSUB[i], OBS[i])
    return finish_row(
        i, xn, el, touched, finite, eff, X, W, OBS, T, EFF, WU, MAXT, TITAN, WS, BOUNDS, TOL,
        R, TOUCHED, TRUNC, STATUS, EL, POS, VEL,
    )  # fmt: skip


@nb.njit(cache=True, inline="always")
def begin_row(i, R, TOUCHED, TRUNC, STATUS, EL):
    """Clear row i's outputs before its control step."""
    TOUCHED[i] = False
    TRUNC[i] = False
    R[i] = 0.0
    EL[i] = 0.0
    STATUS[i] = ZERO_DIVISION  # until the step returns (it raises ZeroDivisionError in the serial kernel)


@nb.njit(cache=True, inline="always")
def finish_row(
    i, xn, el, touched, finite, eff, X, W, OBS, T, EFF, WU, MAXT, TITAN, WS, BOUNDS, TOL,
    R, TOUCHED, TRUNC, STATUS, EL, POS, VEL,
):  # fmt: skip
    """Row i's bookkeeping after its control step returned (xn (15,), elapsed, touched, finite,
    effort) and wrote ``OBS[i]``: the checks, state, time, effort, reward, flags and the next Titan
    wind (shared by ``advance`` and ``titan_physics.truth_batch``). Returns as ``_advance_row``."""
    EL[i] = el
    # the info's ENU position and velocity
    POS[i, 0], POS[i, 1], POS[i, 2] = swap_enu_ned(xn[0], xn[1], xn[2])
    VEL[i, 0], VEL[i, 1], VEL[i, 2] = swap_enu_ned(xn[3], xn[4], xn[5])
    STATUS[i] = _divergence(i, xn, touched, finite, OBS, BOUNDS, TOL)
    if STATUS[i] != OK:
        return 3
    for j in range(xn.shape[0]):
        X[i, j] = xn[j]
    T[i] += el
    EFF[i] += eff
    R[i] = -WU[i] * eff
    if touched:
        POS[i, 2] = 0.0  # the env reports the touchdown altitude as exactly 0
        TOUCHED[i] = True
        return 1
    if TITAN[i]:
        GUST, WT, NOISE, K, MEAN, SIN, COS, STD, PAR = WS
        _titan_row(i, T, X, GUST, WT, NOISE, K, MEAN, SIN, COS, STD, PAR, W)
    if T[i] >= MAXT[i] - 1e-9:
        TRUNC[i] = True
        return 2
    return 0


@nb.njit(cache=True)
def advance(
    rows, X, A, W, P, DT, NSUB, OBS, T, EFF, WU, MAXT, TITAN, WS, BOUNDS, TOL, R, TOUCHED, TRUNC, STATUS, EL, POS, VEL
):
    """One control step of the given rows, serially; returns the counts (touched down, truncated,
    diverged). See the module docstring for the arrays."""
    n_touched = n_truncated = n_bad = 0
    for j in range(rows.shape[0]):
        c = _advance_row(
            rows[j], X, A, W, P, DT, NSUB, OBS, T, EFF, WU, MAXT, TITAN, WS, BOUNDS, TOL,
            R, TOUCHED, TRUNC, STATUS, EL, POS, VEL,
        )  # fmt: skip
        n_touched += 1 if c == 1 else 0
        n_truncated += 1 if c == 2 else 0
        n_bad += 1 if c == 3 else 0
    return n_touched, n_truncated, n_bad


@nb.njit(cache=True, parallel=True)
def advance_parallel(
    rows, X, A, W, P, DT, NSUB, OBS, T, EFF, WU, MAXT, TITAN, WS, BOUNDS, TOL, R, TOUCHED, TRUNC, STATUS, EL, POS, VEL
):
    """``advance`` with the rows spread over numba's threads (``prange``)."""
    n_touched = n_truncated = n_bad = 0
    for j in nb.prange(rows.shape[0]):
        c = _advance_row(
            rows[j], X, A, W, P, DT, NSUB, OBS, T, EFF, WU, MAXT, TITAN, WS, BOUNDS, TOL,
            R, TOUCHED, TRUNC, STATUS, EL, POS, VEL,
        )  # fmt: skip
        n_touched += 1 if c == 1 else 0
        n_truncated += 1 if c == 2 else 0
        n_bad += 1 if c == 3 else 0
    return n_touched, n_truncated, n_bad


class BatchKernel:
    """The batch step: serial, threaded, or automatic (``parallel=None``). Automatic: every
    ``REPROBE`` calls, time up to ``PROBE`` calls of each kernel, alternating, and use the faster per
    stepped env; a threaded call slower than twice the serial time falls back to serial at once, in a
    probe or after it (threads lose badly, and suddenly, on a loaded machine). Both kernels give the
    same numbers, so switching is exact."""

    PROBE, REPROBE = 6, 2000

    def __init__(self, parallel: bool | None, serial=advance, threaded=advance_parallel) -> None:
        self.serial, self.threaded = serial, threaded  # two kernels of the same signature and numbers
        self.fixed = None if parallel is None else (threaded if parallel else serial)
        self.best = serial
        self.serial_time = math.inf  # per stepped env [s], median of the last probe
        self.calls = 0
        self.times: tuple[list, list] = ([], [])
        self.probed = [0, 0]  # probe calls of (serial, threaded)
        self.fallbacks = 0  # threaded -> serial switches between probes

    def __call__(self, rows, *args):
        advance, advance_parallel = self.serial, self.threaded
        if self.fixed is not None:
            return self.fixed(rows, *args)
        phase = self.calls % self.REPROBE
        self.calls += 1
        if phase >= 2 * self.PROBE + 2:
            if self.best is advance:
                return advance(rows, *args)
            t0 = time.perf_counter()
            out = advance_parallel(rows, *args)
            if (time.perf_counter() - t0) / max(rows.size, 1) > 2 * self.serial_time:
                self.best = advance  # until the next probe
                self.fallbacks += 1
            return out
        k = phase % 2
        t0 = time.perf_counter()
        out = (advance, advance_parallel)[k](rows, *args)
        self.probed[k] += 1
        if phase < 2:  # the first call of each may load or compile it
            return out
        serial, threaded = self.times
        (serial, threaded)[k].append((time.perf_counter() - t0) / max(rows.size, 1))
        self.serial_time = statistics.median(serial)
        if k == 1 and threaded[-1] > 2 * self.serial_time:
            self._decide(advance)
        elif phase == 2 * self.PROBE + 1:
            self._decide(advance_parallel if statistics.median(threaded) < self.serial_time else advance)
        return out

    def _decide(self, kernel) -> None:
        self.best = kernel
        self.times = ([], [])
        self.calls += 2 * self.PROBE + 2 - self.calls % self.REPROBE  # skip the rest of this probe
