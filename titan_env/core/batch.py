"""Compiled batch kernels of the native vector environment (``titan_env.vector``).

``step_batch`` advances N independent environments by one control step each, calling the single
environment's compiled :func:`~titan_env.core.dynamics.control_step` for every row, so a batch row
and a single environment run the very same machine code. ``step_batch_parallel`` is the same loop
over ``numba.prange`` (threads over envs). ``titan_wind_batch`` advances the Titan wind
(:class:`~titan_env.core.wind.TitanWind`) of selected rows with the same arithmetic, in the same
order, as the scalar model, so the batch reproduces it bit for bit.

Arrays (N envs): ``X`` (N, 15) states (layout of ``titan_env.core.layout``), ``A`` (N, 2) actions,
``W`` (N, 3) winds ENU [m/s], ``P`` (N, N_PARAMS) packed model parameters, ``DT`` (N,) control
steps [s], ``NSUB`` (N,) substeps, ``OBS`` (N, obs_dim) float32 observations (the first 15
entries are written). Only the rows listed in ``rows`` (int64 indices) are stepped. Outputs: ``XN``
(N, 15) new states, ``EL`` (N,) elapsed times [s], ``TOUCHED`` / ``FINITE`` (N,) flags, ``EFFORT``
(N,) control effort of the step [s].
"""

from __future__ import annotations

import math

import numba as nb

from .dynamics import control_step


@nb.njit(cache=True, inline="always")
def _step_row(i, X, A, W, P, DT, NSUB, OBS, XN, EL, TOUCHED, FINITE, EFFORT):
    xn, elapsed, touched, finite, effort = control_step(X[i], A[i], W[i], P[i], DT[i], NSUB[i], OBS[i])
    for j in range(xn.shape[0]):
        XN[i, j] = xn[j]
    EL[i] = elapsed
    TOUCHED[i] = touched
    FINITE[i] = finite
    EFFORT[i] = effort


@nb.njit(cache=True)
def step_batch(rows, X, A, W, P, DT, NSUB, OBS, XN, EL, TOUCHED, FINITE, EFFORT):
    """One control step of the given rows (int64 indices), serially (see the module docstring)."""
    for j in range(rows.shape[0]):
        _step_row(rows[j], X, A, W, P, DT, NSUB, OBS, XN, EL, TOUCHED, FINITE, EFFORT)


@nb.njit(cache=True, parallel=True)
def step_batch_parallel(rows, X, A, W, P, DT, NSUB, OBS, XN, EL, TOUCHED, FINITE, EFFORT):
    """``step_batch`` with the rows spread over numba's threads (``prange``)."""
    for j in nb.prange(rows.shape[0]):
        _step_row(rows[j], X, A, W, P, DT, NSUB, OBS, XN, EL, TOUCHED, FINITE, EFFORT)


@nb.njit(cache=True)
def titan_wind_batch(rows, T, XN, GUST, WT, NOISE, K, MEAN, SIN, COS, STD, PAR, W):
    """Advance the Titan wind of the given rows to time T[i] at the position of state XN[i] and write
    the wind into W[i] (ENU), exactly as ``TitanWind.velocity`` does.

    GUST (N, 3) gust state, WT (N,) time of the previous call, NOISE (N, B, 3) pre-drawn white
    noise with K (N,) the next row to use (the caller refills a block before it runs out), MEAN,
    SIN, COS (N,) mean speed and the sine and cosine of its direction, STD (N, 3) gust standard
    deviations, PAR (N, 4) = (gust_time, reference_height, roughness, depth).
    """
    for j in range(rows.shape[0]):
        i = rows[j]
        dt = T[i] - WT[i]
        if dt > 0:
            phi = math.exp(-dt / PAR[i, 0])
            k = math.sqrt(1 - phi * phi)
            n = K[i]
            for c in range(3):
                GUST[i, c] = phi * GUST[i, c] + k * STD[i, c] * NOISE[i, n, c]
            K[i] = n + 1
            WT[i] = T[i]
        altitude = -XN[i, 2]
        h = min(max(altitude, 0.0), PAR[i, 3])
        m = MEAN[i] * (math.log1p(h / PAR[i, 2]) / math.log1p(PAR[i, 1] / PAR[i, 2]))
        W[i, 0] = m * SIN[i] + GUST[i, 0]
        W[i, 1] = m * COS[i] + GUST[i, 1]
        W[i, 2] = GUST[i, 2]
