"""Load or compile the simulator's numba kernels up front, and say so when that means compiling.

The kernels are compiled on first use and cached on disk (``cache=True``), which makes a first run
silent for 40-70 s. Entry points call :func:`ensure_compiled` before any progress bar, so that the
compilation is announced and ETAs are true::

    from titan_physics.warmup import ensure_compiled
    ensure_compiled(announce=print)

``announce(COMPILE_MESSAGE)`` is called once, only when the cache is cold: at once when a kernel's
cache index is missing or stale (numba's own check of the source file's stamp), and otherwise after
``ANNOUNCE_AFTER`` seconds if loading still has not finished (a cache that holds other signatures
only). Layers above add their own kernels through ``extra`` (e.g. the guidance's), as
``(dispatcher, args)`` pairs called with those arguments.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from . import batch
from . import dynamics as d
from . import wind as wind_models
from .frames import enu_to_ned, quat_from_euler

COMPILE_MESSAGE = "compiling the simulator, first run only, about a minute"
ANNOUNCE_AFTER = 5.0  # [s]; a warm load of the core kernels: ensure_compiled().seconds = 1.4 s on a busy 2-core box


@dataclass(frozen=True)
class WarmupReport:
    """What :func:`ensure_compiled` did: seconds spent, whether it announced, kernels compiled (not
    loaded from the cache)."""

    seconds: float
    announced: bool
    compiled: tuple[str, ...]


def core_kernels() -> list[tuple[Callable, tuple]]:
    """The physics core's kernels with arguments of the types the env, the expert and the guidance use
    (float64 C arrays, the read-only packed parameters of ``Model.build``, int substeps)."""
    p = d.Model.build().p
    x = np.zeros(d.N_STATE)
    x[0:3] = enu_to_ned(np.array([9.0, -7.0, 183.0]))
    x[3:6] = enu_to_ned(np.array([9.0, 0.0, -8.0]))
    x[6:10] = quat_from_euler(0.0, 0.0, np.pi / 2)
    u = np.zeros(d.N_CONTROL)
    w = np.zeros(3)
    X = np.tile(x, (3, 1))
    U = np.zeros((3, d.N_CONTROL))
    return [
        (batch.control_step, (x, u, w, p, 0.1, 4, np.empty(d.N_STATE, dtype=np.float32))),
        (d.integrate, (x, u, w, p, 0.1, 4)),
        (d.rk4_step, (x, u, w, p, 0.025)),
        (d.derivative, (x, u, w, p, np.empty(d.N_STATE))),
        (d.aero_loads, (x, w, p)),
        (d.jacobians, (x, u, w, p)),
        (d.derivative_batch, (X, U, w, p)),
        (d.jacobians_batch, (X, U, w, p)),
        (d.wind_sensitivity, (x, u, w, p, 0.1, 4)),
        (d.simulate, (x, u, w, p, 0.5, 4, 2)),
        (batch.inside_bounds, (np.zeros(15, dtype=np.float32), np.zeros((2, 15)))),
        *_env_step_kernels(x, w, p),
        (wind_models.log_profile, (100.0, 200.0, 0.01, 400.0)),
        (
            wind_models.titan_sample,
            (np.zeros(3), 0.1, 5.0, np.ones(3), np.zeros((2, 3)), 0, 1.0, 0.0, 1.0) + (1.0,) * 4,
        ),
    ]


def _env_step_kernels(x: np.ndarray, w: np.ndarray, p: np.ndarray) -> list[tuple[Callable, tuple]]:
    """The single env's step kernels with its argument types: float32 (the action space's) and float64
    actions, a TitanWind's realisation; each call on copies (the kernels write their arguments)."""
    bounds = np.stack([np.full(d.N_STATE, -1e5), np.full(d.N_STATE, 1e5)])
    constants = batch.env_step_constants(p, 0.1, 4, bounds, 1e-6)
    titan = wind_models.TitanWind()
    out = []
    for dtype in (np.float32, np.float64):
        a = np.zeros(d.N_CONTROL, dtype=dtype)
        outputs = (np.empty(d.N_STATE, dtype=np.float32), np.empty(3), np.empty(3))
        out.append((batch.env_step, (x.copy(), a, w, constants) + outputs))
        realisation = titan.compiled_state().copy()
        out.append((batch.env_step_titan, (x.copy(), a, w, constants) + outputs + (0.0, np.empty(3), realisation)))
    out.append((wind_models.titan_advance, (np.empty(3), titan.compiled_state().copy(), 0.1, 10.0)))
    return out


def _cache_is_cold(dispatchers: Sequence) -> bool:
    """True if some kernel is neither compiled in this process nor has a fresh cache index on disk.

    Uses numba's cache index check (not public API); if that is unavailable the answer is False and
    the timer in :func:`ensure_compiled` announces instead.
    """
    for disp in dispatchers:
        if disp.signatures:
            continue
        try:
            fresh = bool(disp._cache._cache_file._load_index())
        except Exception:  # numba internals moved: fall back to the timer
            return False
        if not fresh:
            return True
    return False


def ensure_compiled(
    announce: Callable[[str], object] | None = print,
    extra: Iterable[tuple[Callable, tuple]] = (),
    *,
    kernels: Iterable[tuple[Callable, tuple]] | None = None,
) -> WarmupReport:
    """Load (or compile) every kernel of ``kernels`` (default :func:`core_kernels`) and ``extra``;
    announce a cold cache.

    announce: called with :data:`COMPILE_MESSAGE` at most once (None: silent).
    """
    kernels = (core_kernels() if kernels is None else list(kernels)) + list(extra)
    dispatchers = [k for k, _ in kernels]
    before = {id(k): sum(k.stats.cache_misses.values()) for k in dispatchers}
    said = threading.Event()
    lock = threading.Lock()

    def say() -> None:
        with lock:
            if announce is not None and not said.is_set():
                said.set()
                announce(COMPILE_MESSAGE)

    timer = threading.Timer(ANNOUNCE_AFTER, say)
    timer.daemon = True
    t0 = time.perf_counter()
    if _cache_is_cold(dispatchers):
        say()
    else:
        timer.start()
    try:
        for kernel, args in kernels:
            kernel(*args)
    finally:
        timer.cancel()
    compiled = tuple(k.__name__ for k in dispatchers if sum(k.stats.cache_misses.values()) > before[id(k)])
    return WarmupReport(time.perf_counter() - t0, said.is_set(), compiled)
