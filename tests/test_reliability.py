"""Issue 11's defects, each kept fixed by a test, and a bounded fuzz run of the environment.

The 10^5-step fuzz run is ``python benchmarks/fuzz.py``; the test below runs the same engine briefly.
"""

import importlib.util
import math
import subprocess
import sys
import time
import types
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import titan_env
from titan_env import NumericalError, VehicleParams, start

ENV_ID = titan_env.ENV_ID


def _load_fuzz():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "fuzz.py"
    spec = importlib.util.spec_from_file_location("fuzz_benchmark", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fly(env, action=(0.0, 0.0), max_steps=5000):
    for _ in range(max_steps):
        obs, _, term, trunc, info = env.step(np.asarray(action))
        if term or trunc:
            return obs, term, trunc, info
    raise AssertionError("episode did not end")


# -- item 2: no false touchdown at high speed ---------------------------------------------------


@pytest.mark.parametrize("v0", [[100, 0, -100], [0, 0, -60], [500, 0, 0]])
def test_fast_starts_are_refused_naming_the_envelope(v0):
    with pytest.raises(ValueError, match=r"v0.*envelope.*m/s"):
        gym.make(ENV_ID, wind="none", v0=v0)
    env = gym.make(ENV_ID, wind="none")
    with pytest.raises(ValueError, match=r"envelope"):
        env.reset(seed=0, options={"v0": v0})


def test_large_v0_scale_is_refused_at_make():
    with pytest.raises(ValueError, match=r"envelope"):
        gym.make(ENV_ID, v0_scale=100)
    with pytest.raises(ValueError, match=r"envelope"):  # the random start's largest scale counts too
        gym.make(ENV_ID, start="random", v0_scale=3.0)


def test_the_envelope_scales_with_the_substep():
    default = start.max_start_speed(titan_env.IntegratorParams(), titan_env.AtmosphereParams())
    finer = start.max_start_speed(titan_env.IntegratorParams(substeps=8), titan_env.AtmosphereParams())
    assert finer == pytest.approx(2 * default)
    assert 30.0 <= default <= 45.0  # benchmarks/fuzz.py --envelope: RK4 stable below 50 m/s at h = 0.025 s
    env = gym.make(ENV_ID, wind="none", v0=[0, 0, -60], integrator=titan_env.IntegratorParams(substeps=8))
    env.reset(seed=0)
    obs, term, _, info = fly(env)
    assert term and abs(obs[2]) < 1e-4 and info["position_enu"][2] == 0.0


@pytest.mark.parametrize("v0", [[28, 0, -28], [0, 0, -39], [39, 0, 0]])
def test_fast_starts_inside_the_envelope_touch_down_for_real(v0):
    env = gym.make(ENV_ID, wind="none", v0=v0)
    obs, _ = env.reset(seed=0)
    obs, term, trunc, info = fly(env)
    assert term and not trunc
    assert abs(obs[2]) < 1e-4 and info["position_enu"][2] == 0.0
    assert info["time"] > 3.0  # from 183 m; the false touchdown came after 0.025 s
    np.testing.assert_allclose(obs[:2], info["position_enu"][:2], atol=1e-3)
    assert info["miss_distance"] == pytest.approx(math.hypot(*info["position_enu"][:2]))


class StepWind:
    """Still air until ``t_jump`` [s], then ``value`` (a user wind that turns hostile mid-episode)."""

    def __init__(self, value, t_jump=1.0):
        self.value, self.t_jump = value, t_jump

    def reset(self, rng):
        pass

    def velocity(self, t, r):
        return np.zeros(3) if t < self.t_jump else self.value


def test_divergence_mid_episode_is_a_numerical_error_not_a_touchdown():
    # A 200 m/s gust is finite and well formed, but no fixed-step RK4 at h = 0.025 s can follow it.
    env = gym.make(ENV_ID, wind=StepWind(np.array([200.0, 0.0, 200.0])))
    env.reset(seed=0)
    with pytest.raises(NumericalError, match=r"envelope"):
        fly(env)
    with pytest.raises(RuntimeError, match=r"reset\(\)"):  # no stepping on from a diverged state
        env.step(np.zeros(2))


def test_zero_division_in_the_kernel_is_a_numerical_error(monkeypatch):
    import titan_env.env

    def zero_airspeed(*args):
        raise ZeroDivisionError("division by zero")

    env = gym.make(ENV_ID, wind="none")
    env.reset(seed=0)
    monkeypatch.setattr(titan_env.env, "env_step", zero_airspeed)
    with pytest.raises(NumericalError, match="zero airspeed"):
        env.step(np.zeros(2))


def test_zero_airspeed_start_is_refused():
    env = gym.make(ENV_ID, wind="none", v0=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"airspeed"):
        env.reset(seed=0)


# -- item 3: no stepping after the episode ended -----------------------------------------------


def test_step_after_termination_raises():
    env = gym.make(ENV_ID, wind="none")
    env.reset(seed=0)
    _, term, _, _ = fly(env)
    assert term
    with pytest.raises(RuntimeError, match=r"reset\(\)"):
        env.step(np.zeros(2))
    env.reset(seed=0)  # and reset() starts over
    env.step(np.zeros(2))


def test_step_after_truncation_raises():
    env = gym.make(ENV_ID, wind="none", max_time=0.5)
    env.reset(seed=0)
    _, term, trunc, _ = fly(env)
    assert trunc and not term
    with pytest.raises(RuntimeError, match=r"reset\(\)"):
        env.step(np.zeros(2))


# -- item 4: wind samples are validated ---------------------------------------------------------


class FixedWind:
    def __init__(self, value):
        self.value = value

    def reset(self, rng):
        pass

    def velocity(self, t, r):
        return self.value


@pytest.mark.parametrize(
    "value",
    [np.zeros(2), np.zeros(4), None, (math.nan, 0.0, 0.0), (0.1, 0.0, 1j), ("1", "0", "0"), np.zeros((3, 1))],
)
def test_bad_wind_samples_raise_a_clear_error(value):
    env = gym.make(ENV_ID, wind=FixedWind(value))
    with pytest.raises(ValueError, match=r"(?s)velocity.*allowed: a finite real 3-vector"):
        env.reset(seed=0)
    env = gym.make(ENV_ID, wind=StepWind(value, t_jump=0.5))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"(?s)velocity.*allowed: a finite real 3-vector"):
        fly(env)


def test_good_wind_samples_of_other_types_are_accepted():
    for value in ((0.3, 0.0, 0.0), [0, 0, 0], np.array([0.2, 0.1, 0.0], np.float32)):
        env = gym.make(ENV_ID, wind=FixedWind(value))
        env.reset(seed=0)
        env.step(np.zeros(2))


# -- item 7: smaller gaps --------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"r0_scale": "2"}, "r0_scale"),
        ({"v0_scale": "1"}, "v0_scale"),
        ({"max_time": "20"}, "max_time"),
        ({"wind_estimate_noise": "0.1"}, "wind_estimate_noise"),
        ({"r0_scale": 1 + 0j}, "r0_scale"),
        ({"r0": ["1", "2", "3"]}, "r0"),
        ({"r0": [1, 2, 3j]}, "r0"),
        ({"v0": "abc"}, "v0"),
        ({"r0": [2e5, 0, 100]}, r"r0.*envelope"),
        ({"r0": [0, 0, 5e4]}, r"r0.*envelope"),
        ({"r0_scale": 90.0}, r"r0.*envelope"),
    ],
)
def test_bad_config_values_are_refused_at_make_and_reset(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(ENV_ID, **kwargs)
    env = gym.make(ENV_ID)
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=kwargs)


def test_random_start_multiplies_the_user_scales():
    alts, speeds = [], []
    env = gym.make(ENV_ID, wind="none", start="random", r0_scale=0.5, v0_scale=2.0)
    for s in range(100):
        obs, _ = env.reset(seed=s)
        alts.append(obs[2])
        speeds.append(np.linalg.norm(obs[3:6]))
    rs = titan_env.RandomStart()
    nominal_speed = np.linalg.norm(titan_env.scenarios.NOMINAL_V0_ENU)
    assert 0.5 * rs.scale_low * 183 - 1e-3 <= min(alts) < 0.5 * 183 < max(alts) <= 0.5 * rs.scale_high * 183 + 1e-3
    assert min(speeds) >= 2 * rs.scale_low * nominal_speed - 1e-3
    assert max(speeds) <= 2 * rs.scale_high * nominal_speed + 1e-3 and max(speeds) > 2 * nominal_speed


@pytest.mark.parametrize("options", [[], 0, "r0_scale=2", (("r0_scale", 2.0),), {1: 2.0}])
def test_options_must_be_none_or_a_dict(options):
    env = gym.make(ENV_ID)
    with pytest.raises(ValueError, match="options"):
        env.reset(seed=0, options=options)
    env.reset(seed=0, options={})
    env.reset(seed=0, options=None)


@pytest.mark.parametrize(
    "action",
    [np.array([0.5 + 1j, 0.0]), ["0.5", "0.1"], "ab", {"left": 0.0, "right": 0.0}, None, [True, False], [0.1, None]],
)
def test_actions_that_are_not_real_numbers_are_refused(action):
    env = gym.make(ENV_ID, wind="none")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def test_observations_stay_inside_the_space_at_the_envelope_corners():
    env = gym.make(ENV_ID, wind="none", r0=[start.START_HORIZONTAL_MAX * 0.7, -start.START_HORIZONTAL_MAX * 0.7, 50.0])
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, *_ = env.step(np.zeros(2))
    assert env.observation_space.contains(obs)


# -- item 8: the model cache is bounded and building stays cheap --------------------------------


def test_model_cache_is_bounded():
    env = gym.make(ENV_ID, wind="none")
    base = env.unwrapped
    first = None
    for k in range(30):
        env.reset(seed=k, options={"vehicle": VehicleParams(mass=150.0 + k)})
        if k == 0:
            first = base.model
    assert start.model_for.cache_info().currsize <= start.MODEL_CACHE_SIZE
    env.reset(seed=0, options={"vehicle": VehicleParams(mass=150.0 + 29)})
    again = base.model
    env.reset(seed=0, options={"vehicle": VehicleParams(mass=150.0 + 29)})
    assert base.model is again  # a hit returns the same model
    assert first is not again and first.vehicle.mass == 150.0


# -- item 9: a bounded fuzz run ----------------------------------------------------------------


def test_bounded_fuzz_finds_no_fault():
    fuzz = _load_fuzz()
    counts = fuzz.fuzz(steps=3000, seed=11)
    assert counts["steps"] == 3000 and counts["episodes"] > 5
    assert counts["refused_starts"] > 0  # the fuzzer does probe outside the envelope
    faults = {k: v for k, v in counts.items() if k.startswith("fault")}
    assert sum(faults.values()) == 0, faults


def test_bounded_vector_fuzz_finds_no_fault():
    """benchmarks/fuzz.py --vector briefly: per-env random starts, actions and malformed batches."""
    fuzz = _load_fuzz()
    counts = fuzz.fuzz_vector(steps=3000, seed=11, num_envs=6)
    assert counts["steps"] >= 2900 and counts["episodes"] > 10, counts
    assert counts["refused_starts"] > 0 and counts["refused_actions"] > 0 and counts["touchdowns"] > 0, counts
    faults = {k: v for k, v in counts.items() if k.startswith("fault")}
    assert sum(faults.values()) == 0, faults


# -- issue 10 item 4: the first run announces the compilation ----------------------------------

TOY_KERNEL = """
import numba

@numba.njit(cache=True)
def twice(x):
    return 2.0 * x
"""

WARMUP_SCRIPT = """
import sys
sys.path.insert(0, sys.argv[1])
import toy_kernel
from titan_physics.warmup import ensure_compiled
report = ensure_compiled(announce=lambda m: print("ANNOUNCED:", m), kernels=[(toy_kernel.twice, (1.5,))])
print("COMPILED:", ",".join(report.compiled))
"""


def test_warmup_announces_only_when_the_cache_is_cold(tmp_path):
    from titan_physics.warmup import COMPILE_MESSAGE

    (tmp_path / "toy_kernel.py").write_text(TOY_KERNEL)

    def run():
        res = subprocess.run(
            [sys.executable, "-c", WARMUP_SCRIPT, str(tmp_path)], capture_output=True, text=True, timeout=120
        )
        assert res.returncode == 0, res.stderr
        return res.stdout

    cold = run()
    assert cold.count("ANNOUNCED:") == 1 and COMPILE_MESSAGE in cold and "COMPILED: twice" in cold
    warm = run()
    assert "ANNOUNCED:" not in warm and "COMPILED: \n" in warm
    (tmp_path / "toy_kernel.py").write_text(TOY_KERNEL + "\n# edited: the cache is stale\n")
    stale = run()
    assert stale.count("ANNOUNCED:") == 1 and "COMPILED: twice" in stale


class SlowKernel:
    """Stands in for a dispatcher whose cache index looks fresh but whose loading takes long."""

    __name__ = "slow"
    signatures = ("already",)

    def __init__(self):
        self.stats = types.SimpleNamespace(cache_misses={})

    def __call__(self, seconds):
        time.sleep(seconds)


def test_warmup_announces_a_slow_load_after_a_delay(monkeypatch):
    from titan_physics import warmup

    monkeypatch.setattr(warmup, "ANNOUNCE_AFTER", 0.2)
    said = []
    report = warmup.ensure_compiled(announce=said.append, kernels=[(SlowKernel(), (0.6,))])
    assert said == [warmup.COMPILE_MESSAGE] and report.announced
    said.clear()
    report = warmup.ensure_compiled(announce=said.append, kernels=[(SlowKernel(), (0.0,))])
    time.sleep(0.3)
    assert said == [] and not report.announced


def test_warmup_covers_the_env_kernels():
    from titan_physics import batch, dynamics
    from titan_physics.warmup import ensure_compiled

    ensure_compiled(announce=None)
    kernels = [batch.control_step] + [getattr(dynamics, n) for n in ("integrate", "rk4_step", "derivative")]
    before = [len(k.signatures) for k in kernels]
    assert all(before)
    env = gym.make(ENV_ID, wind="titan", start="random")
    env.reset(seed=0)
    fly(env, action=(0.3, -0.2))
    assert [len(k.signatures) for k in kernels] == before  # the env needed no new compilation
