"""Wind models behind one small interface (MODEL_NOTES section 6).

A wind model gives the air velocity ``w_enu`` (3,) [m/s] in ENU at time ``t`` [s] and position
``r_enu`` (3,) [m]. ``reset(rng)`` starts a new realisation from a ``numpy.random.Generator`` (the
environment passes one seeded from its own RNG, so episodes are reproducible). Any object with
these two methods is accepted as a user-supplied model; subclassing :class:`WindModel` is optional.

The environment samples the wind once per control step, at the start-of-step position, and holds
it over the RK4 substeps (a zero-order hold; docs/model.md discusses the error, which is tiny for
Titan's weak winds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .validation import check_range


class WindModel:
    """Base class: still air. Subclasses override :meth:`velocity` and, if random, :meth:`reset`."""

    name = "none"

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new realisation."""

    def velocity(self, t: float, r_enu: np.ndarray) -> np.ndarray:
        """Air velocity (3,) [m/s], ENU, at time t [s] and position r_enu (3,) [m]."""
        return np.zeros(3)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class NoWind(WindModel):
    """Still air."""


def real_vec3(value, what: str, unit: str = "m/s") -> np.ndarray:
    """``value`` as a float64 (3,) array; ValueError naming ``what`` unless it is a finite real 3-vector.

    Strings, booleans, complex numbers, None and ragged or nested sequences are refused (numpy would
    convert some of them silently).
    """
    try:
        v = None if isinstance(value, (str, bytes, dict)) else np.asarray(value)
    except (ValueError, TypeError):
        v = None
    if v is None or v.dtype.kind not in "iuf" or v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{what} = {value!r}; allowed: a finite real 3-vector [{unit}], ENU")
    return v.astype(np.float64)


def wind_sample(model, t: float, r_enu: np.ndarray) -> np.ndarray:
    """``model.velocity(t, r_enu)`` checked at the boundary: a float64 (3,) array [m/s], ENU.

    A user model returning anything but a finite real 3-vector raises ValueError naming the model, the
    time and the value (not a numba error later). The common case (a float64 (3,) array) costs a few
    hundred nanoseconds. The models of ``WIND_MODELS`` themselves (exactly those types, validated when
    built) return float64 (3,) arrays of finite values and pass unchecked.
    """
    if type(model) in _OWN_MODELS:
        return model.velocity(t, r_enu)
    w = model.velocity(t, r_enu)
    if type(w) is np.ndarray and w.dtype == np.float64 and w.shape == (3,):
        e, n, u = w.tolist()
        if math.isfinite(e) and math.isfinite(n) and math.isfinite(u):
            return w
    return real_vec3(w, f"wind {model!r}.velocity(t={t:g} s, r_enu={np.asarray(r_enu).tolist()})")


@dataclass(frozen=True)
class ConstantWind(WindModel):
    """Uniform, steady wind. velocity_enu: (3,) air velocity [m/s], ENU (where the air goes)."""

    velocity_enu: tuple = (0.5, 0.0, 0.0)
    name = "constant"

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "velocity_enu", tuple(float(c) for c in real_vec3(self.velocity_enu, "ConstantWind.velocity_enu"))
        )

    def velocity(self, t: float, r_enu: np.ndarray) -> np.ndarray:
        return np.array(self.velocity_enu)


@nb.njit(cache=True, inline="always")
def log_profile(altitude: float, reference_height: float, roughness: float, depth: float) -> float:
    """Boundary-layer speed factor: ln(1 + h/z0) / ln(1 + h_ref/z0), constant above ``depth``
    (compiled: the batch kernels and the scalar models share it)."""
    h = min(max(altitude, 0.0), depth)
    return math.log1p(h / roughness) / math.log1p(reference_height / roughness)


@nb.njit(cache=True, inline="always")
def advance_gust(gust, dt, gust_time, std, noise) -> None:
    """Advance the AR(1) gust ``gust`` (3,) [m/s] in place by ``dt`` > 0 [s]: the exact discretisation
    of a first-order Gauss-Markov process of correlation time ``gust_time`` [s] and standard
    deviations ``std`` (3,) [m/s], driven by the white noise ``noise`` (3,)."""
    phi = math.exp(-dt / gust_time)
    k = math.sqrt(1 - phi * phi)
    for c in range(3):
        gust[c] = phi * gust[c] + k * std[c] * noise[c]


@nb.njit(cache=True, inline="always")
def titan_sample(gust, dt, gust_time, std, noise, k, mean, sin, cos, altitude, reference_height, roughness, depth):
    """One :class:`TitanWind` sample (the arithmetic of the scalar model and of the batch kernels, once):
    the gust (3,) advanced in place by ``dt`` [s] with the white-noise row ``noise[k]`` when dt > 0,
    then the wind (east, north, up) [m/s] at ``altitude`` [m]: the mean wind ``mean`` [m/s] along
    (sin, cos) of its direction, scaled by the log profile, plus the gust."""
    if dt > 0:
        advance_gust(gust, dt, gust_time, std, noise[k])
    m = mean * log_profile(altitude, reference_height, roughness, depth)
    return m * sin + gust[0], m * cos + gust[1], gust[2]


#: ``titan_advance``'s outcomes: the wind written and the realisation advanced; nothing done, the noise block
#: is used up (draw the next one into the realisation from row 0 and call again); nothing done, ``t`` is before
#: the previous call's.
TITAN_DONE, TITAN_NOISE_USED_UP, TITAN_EARLY = range(3)
#: ``titan_advance``'s realisation (1D float64), packed: the previous call's time [s] and the next noise row
#: (B: none left), gust (3,) [m/s], std (3,) [m/s], gust_time [s], sin and cos of the direction,
#: reference_height, roughness, depth [m], mean speed at the reference height [m/s], then the noise block
#: (B, 3) row by row.
_T, _K, _GUST, _STD, _GUST_TIME, _SIN, _COS, _HEIGHT, _ROUGHNESS, _DEPTH, _MEAN, _NOISE = (
    0, 1, slice(2, 5), slice(5, 8), 8, 9, 10, 11, 12, 13, 14, 15
)  # fmt: skip


@nb.njit(cache=True)
def titan_advance(w_enu, realisation, t, altitude) -> int:
    """One :class:`TitanWind` sample at time ``t`` [s] and ``altitude`` [m] into ``w_enu`` (3,) [m/s], ENU,
    the ``realisation`` (packed as ``_T`` ... ``_NOISE`` say) advanced in place as
    :meth:`TitanWind.velocity` advances it (``titan_sample``'s arithmetic); returns ``TITAN_DONE``, or
    ``TITAN_NOISE_USED_UP`` / ``TITAN_EARLY`` with nothing changed."""
    r = realisation
    dt = t - r[_T]
    if dt < 0:
        return TITAN_EARLY
    k = int(r[_K])
    noise = r[_NOISE:].reshape((-1, 3))
    if dt > 0:
        if k >= noise.shape[0]:
            return TITAN_NOISE_USED_UP
        r[_T], r[_K] = t, k + 1
    w_enu[0], w_enu[1], w_enu[2] = titan_sample(  # r[2:5], r[5:8]: _GUST, _STD (numba takes no slice constants)
        r[2:5], dt, r[_GUST_TIME], r[5:8], noise, k, r[_MEAN], r[_SIN], r[_COS], altitude,
        r[_HEIGHT], r[_ROUGHNESS], r[_DEPTH],
    )  # fmt: skip
    return TITAN_DONE


@dataclass(frozen=True)
class ShearWind(WindModel):
    """Steady horizontal wind with a logarithmic boundary-layer profile.

    speed: wind speed at ``reference_height`` [m/s]; direction: direction the air moves towards,
    from North towards East [rad]; roughness: z0 [m]; depth: boundary-layer depth [m], above which
    the speed stays at its value there.
    """

    speed: float = 1.0
    direction: float = 0.0
    reference_height: float = 200.0
    roughness: float = 0.01
    depth: float = 400.0
    name = "shear"

    def __post_init__(self) -> None:
        check_range(self, "speed", 0.0, 50.0)
        check_range(self, "direction", -4 * math.pi, 4 * math.pi)
        check_range(self, "reference_height", 1.0, 1e4)
        check_range(self, "roughness", 1e-5, 10.0)
        check_range(self, "depth", 1.0, 1e5)

    def velocity(self, t: float, r_enu: np.ndarray) -> np.ndarray:
        s = self.speed * log_profile(r_enu[2], self.reference_height, self.roughness, self.depth)
        return np.array([s * math.sin(self.direction), s * math.cos(self.direction), 0.0])


@dataclass(frozen=True)
class TitanWindParams:
    """Parameters of the Titan-like random wind (MODEL_NOTES section 6, Huygens descent data).

    max_mean_speed: the mean wind speed at ``reference_height`` is uniform in [0, max] [m/s];
    its direction is uniform in [0, 2 pi). The mean follows a log profile (roughness, depth [m]).
    gust_std: standard deviation of the horizontal gusts [m/s]; gust_std_vertical likewise;
    gust_time: correlation time of the AR(1) (first-order Gauss-Markov) gusts [s].
    """

    max_mean_speed: float = 1.0
    reference_height: float = 200.0
    roughness: float = 0.01
    depth: float = 400.0
    gust_std: float = 0.15
    gust_std_vertical: float = 0.05
    gust_time: float = 5.0

    def __post_init__(self) -> None:
        check_range(self, "max_mean_speed", 0.0, 20.0)
        check_range(self, "reference_height", 1.0, 1e4)
        check_range(self, "roughness", 1e-5, 10.0)
        check_range(self, "depth", 1.0, 1e5)
        check_range(self, "gust_std", 0.0, 10.0)
        check_range(self, "gust_std_vertical", 0.0, 10.0)
        check_range(self, "gust_time", 0.01, 1e4)


@dataclass(frozen=True)
class TitanWindState:
    """One realisation of :class:`TitanWind` at its last call: what a batch kernel needs to go on
    with it exactly (``titan_env.vector``). Arrays are copies.

    mean_speed: mean wind speed at the reference height [m/s]; direction: where the mean wind goes,
    from North towards East [rad] (``sin``, ``cos`` of it as the model uses them); gust: (3,) the
    current gust [m/s] ENU; t: the time of the last call [s]; std: (3,) the gust standard deviations
    [m/s]; noise: (B, 3) the white noise the model has drawn and not yet used, in order; rng: the
    generator it draws the next blocks of ``NOISE_BLOCK`` rows from.
    """

    mean_speed: float
    direction: float
    sin: float
    cos: float
    gust: np.ndarray
    t: float
    std: np.ndarray
    noise: np.ndarray
    rng: np.random.Generator


@dataclass
class TitanWind(WindModel):
    """Titan-like default: a random mean wind with shear plus AR(1) gusts.

    The gust state is advanced by the exact discretisation of a first-order Gauss-Markov process
    over the time elapsed since the previous call, so it is independent of the control step
    (given the same call times). Calls must come with non-decreasing ``t``. The white noise is drawn
    from the realisation's generator in blocks of ``NOISE_BLOCK`` rows (same stream, fewer calls).
    ``reset`` reads ``params`` and draws the realisation (``mean_speed``, ``direction``, the first gust).
    """

    params: TitanWindParams = field(default_factory=TitanWindParams)
    name = "titan"
    NOISE_BLOCK = 256

    def __post_init__(self) -> None:
        if not isinstance(self.params, TitanWindParams):
            raise ValueError(f"TitanWind.params = {self.params!r}; allowed: a TitanWindParams")
        self._rng = np.random.default_rng(0)
        self.reset(self._rng)

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        p = self.params
        mean_speed = float(rng.uniform(0.0, p.max_mean_speed))
        self.direction = float(rng.uniform(0.0, 2 * math.pi))
        self._sin, self._cos = math.sin(self.direction), math.cos(self.direction)
        std = np.array((p.gust_std, p.gust_std, p.gust_std_vertical))
        gust = std * rng.standard_normal(3)
        constants = (p.gust_time, self._sin, self._cos, p.reference_height, p.roughness, p.depth, mean_speed)
        # what titan_advance works on, in place; no noise drawn yet (the next row is past the block)
        self._realisation = np.concatenate(
            ((0.0, self.NOISE_BLOCK), gust, std, constants, np.empty(3 * self.NOISE_BLOCK))
        )

    @property
    def mean_speed(self) -> float:
        """The realisation's mean wind speed at the reference height [m/s]."""
        return float(self._realisation[_MEAN])

    @mean_speed.setter
    def mean_speed(self, value: float) -> None:
        self._realisation[_MEAN] = value

    def velocity(self, t: float, r_enu: np.ndarray) -> np.ndarray:
        w_enu = np.empty(3)
        outcome = titan_advance(w_enu, self._realisation, t, r_enu[2])
        if outcome == TITAN_NOISE_USED_UP:
            self._rng.standard_normal(out=self._noise())
            self._realisation[_K] = 0
            outcome = titan_advance(w_enu, self._realisation, t, r_enu[2])
        if outcome == TITAN_EARLY:
            raise ValueError(
                f"TitanWind.velocity called with t = {t} before the previous call's t = {float(self._realisation[_T])}"
            )
        return w_enu

    def compiled_state(self) -> np.ndarray:
        """The realisation's live array as :func:`titan_advance` takes it: a compiled caller samples the wind
        with ``titan_advance(w_enu, compiled_state(), t, altitude)`` exactly as :meth:`velocity` does, and
        calls :meth:`velocity` instead when it reports another outcome than ``TITAN_DONE`` (nothing changed
        then). The array stays the same object until the next ``reset``."""
        return self._realisation

    def _noise(self) -> np.ndarray:
        """The block of white noise (B, 3), a view into the realisation."""
        return self._realisation[_NOISE:].reshape(-1, 3)

    def mean_velocity(self, r_enu: np.ndarray) -> np.ndarray:
        """The mean (gust-free) wind (3,) [m/s], ENU, at r_enu."""
        p = self.params
        s = self.mean_speed * log_profile(r_enu[2], p.reference_height, p.roughness, p.depth)
        return np.array([s * math.sin(self.direction), s * math.cos(self.direction), 0.0])

    @property
    def state(self) -> TitanWindState:
        """The realisation's state at its last call (copies; see :class:`TitanWindState`)."""
        return TitanWindState(
            self.mean_speed,
            self.direction,
            self._sin,
            self._cos,
            self._realisation[_GUST].copy(),
            float(self._realisation[_T]),
            self._realisation[_STD].copy(),
            self._noise()[int(self._realisation[_K]) :].copy(),
            self._rng,
        )


WIND_MODELS = {"none": NoWind, "constant": ConstantWind, "shear": ShearWind, "titan": TitanWind}
_OWN_MODELS = frozenset(WIND_MODELS.values())  # wind_sample's unchecked types


def make_wind(spec) -> WindModel:
    """A wind model from a name in WIND_MODELS (defaults) or a user object with reset/velocity."""
    if isinstance(spec, str):
        if spec not in WIND_MODELS:
            raise ValueError(f"wind = {spec!r} is unknown; allowed: {sorted(WIND_MODELS)} or a wind model object")
        return WIND_MODELS[spec]()
    if callable(getattr(spec, "velocity", None)) and callable(getattr(spec, "reset", None)):
        return spec
    raise ValueError(
        f"wind = {spec!r}; allowed: one of {sorted(WIND_MODELS)} or an object with "
        "reset(rng) and velocity(t, r_enu) methods"
    )


#: The names ``make_wind`` accepts, in the order the docs list them (the one list of wind names).
WIND_NAMES: tuple[str, ...] = tuple(WIND_MODELS)
