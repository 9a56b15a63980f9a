"""Environment construction for training: the training VecEnv (one of several vector-env kinds),
the held-out evaluation env (:class:`ScenarioCycle` over the paper's cells) and the picklable
:class:`EnvFactory` that builds one env of either.
"""

from __future__ import annotations

import functools
import importlib.util
import multiprocessing
import signal
import threading

import gymnasium as gym

import titan_env
from titan_env.wrappers import with_training_options

from ..registry import load_policy
from ..residual import ResidualWrapper
from .config import EVAL_SEED, Hyperparams, TrainConfig


class ScenarioCycle(gym.Wrapper):
    """Held-out evaluation scenarios: episode j (counted from the last :meth:`rewind`) starts at
    cell ``cells[j % len(cells)]`` = (r0_scale, v0_scale) with ``start="nominal"`` and the env
    seeded ``seed + j % len(cells)``; ``reset``'s own seed is ignored, its options are kept."""

    def __init__(self, env: gym.Env, cells, seed: int = EVAL_SEED) -> None:
        super().__init__(env)
        self.cells = [(float(r), float(v)) for r, v in cells]
        if not self.cells:
            raise ValueError("cells is empty; allowed: a list of (r0_scale, v0_scale)")
        self.seed = int(seed)
        self._k = 0

    def rewind(self) -> None:
        self._k = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        j = self._k % len(self.cells)
        self._k += 1
        r, v = self.cells[j]
        opts = dict(options or {}, start="nominal", r0_scale=r, v0_scale=v)
        return self.env.reset(seed=self.seed + j, options=opts)


class EnvFactory:
    """Builds one (picklable, for SubprocVecEnv) env: TitanParafoil-v0 with ``env_kwargs``,
    optionally cycling through evaluation ``cells``, with the training ``options`` (keywords of
    ``with_training_options``), and for the residual wrapped with a fresh prior
    ``load_policy(prior, env, **prior_kwargs)`` (observing its guidance features with
    ``prior_features``)."""

    def __init__(
        self,
        agent: str,
        env_kwargs: dict,
        prior: str = "expert",
        prior_kwargs: dict | None = None,
        residual_scale: float | None = None,
        cells=None,
        options: dict | None = None,
        prior_features: bool = False,
    ) -> None:
        self.agent, self.env_kwargs, self.prior = agent, dict(env_kwargs), prior
        self.options, self.prior_features = dict(options or {}), prior_features
        self.prior_kwargs, self.residual_scale, self.cells = dict(prior_kwargs or {}), residual_scale, cells

    def __call__(self) -> gym.Env:
        if multiprocessing.parent_process() is not None and threading.current_thread() is threading.main_thread():
            # a SubprocVecEnv worker: a Ctrl-C reaches the whole process group, and the learner handles
            # it (saving the model); a worker that died of it would take the envs down with it
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        env = gym.make(titan_env.ENV_ID, **self.env_kwargs)
        if self.cells is not None:
            env = ScenarioCycle(env, self.cells)
        if self.options:
            env = with_training_options(env, **self.options)
        if self.agent == "residual":
            prior = self.prior if not isinstance(self.prior, str) else load_policy(self.prior, env, **self.prior_kwargs)
            env = ResidualWrapper(env, prior, self.residual_scale, self.prior_features)
        return env


def _factory(config: TrainConfig, hp: Hyperparams, cells=None, shaping: bool = True) -> EnvFactory:
    options = hp.options.env_options()
    if not shaping:
        options["shaping_gamma"] = None
    return EnvFactory(
        config.agent,
        hp.env_kwargs,
        config.prior,
        config.prior_kwargs,
        hp.residual_scale,
        cells,
        options,
        config.prior_features,
    )


def _rank_factory(config: TrainConfig, hp: Hyperparams, rank: int) -> EnvFactory:
    """Training env ``rank``'s factory: the design model (no truth model) for the first
    ``config.design_envs``, else the configured world."""
    factory = _factory(config, hp)
    if rank < config.design_envs:
        factory.env_kwargs.pop("truth", None)
    return factory


def _monitored(factory: EnvFactory, seed: int) -> gym.Env:
    """One training env in a Monitor, its action space seeded ``seed`` (as SB3's make_vec_env does)."""
    from stable_baselines3.common.monitor import Monitor

    env = factory()
    env.action_space.seed(seed)
    return Monitor(env)


def _native_available() -> bool:
    return all(importlib.util.find_spec(m) is not None for m in ("titan_env.vector", "agents.vec_adapter"))


def resolve_vec_env(config: TrainConfig, hp: Hyperparams) -> str:
    """The vector-env kind of the training envs ("auto" resolved); a kind that cannot run here
    raises ``ValueError``, before anything is written."""
    kind = config.vec_env
    if kind == "auto":
        if config.agent == "ppo" and _native_available():
            kind = "native"
        else:
            kind = "subproc" if hp.n_envs > 1 else "dummy"
    if kind == "ray" and importlib.util.find_spec("ray") is None:
        raise ValueError("vec_env = 'ray' needs the ray package (pip install 'titan-parafoil[ray]')")
    if kind == "native":
        if not _native_available():
            raise ValueError(
                "vec_env = 'native': the batched vector env (titan_env.vector, agents.vec_adapter) is not "
                "available yet; allowed now: 'auto', 'subproc', 'dummy', 'ray'"
            )
        if config.agent != "ppo":
            raise ValueError(
                f"vec_env = 'native' with agent = {config.agent!r}; allowed: only for 'ppo' (the residual's prior "
                "runs beside each single env: use 'subproc', 'dummy' or 'ray')"
            )
        if config.design_envs:
            raise ValueError(
                f"vec_env = 'native' with design_envs = {config.design_envs}: the batched env flies one world; "
                "allowed: 'subproc', 'dummy' or 'ray' (or design_envs = 0)"
            )
    return kind


def make_native_env(config: TrainConfig, hp: Hyperparams):
    """The ``hp.n_envs`` training envs as one batched native vector env (SB3 adapter, VecMonitor)
    with the training options, env ``i`` seeded ``config.seed + i`` at the first reset, as
    make_vec_env seeds the others."""
    from agents.vec_adapter import make_native_vec_env

    venv = make_native_vec_env(hp.n_envs, **hp.options.env_options(), **hp.env_kwargs)
    venv.seed(config.seed)
    return venv


def make_train_env(config: TrainConfig, hp: Hyperparams):
    """The training VecEnv: ``hp.n_envs`` envs from :class:`EnvFactory`, each in a Monitor and
    seeded ``config.seed + i`` (the first ``config.design_envs`` on the design model), vectorised
    as ``config.vec_env`` says (SubprocVecEnv, DummyVecEnv,
    :class:`~agents.training.ray_vec_env.RayVecEnv` or the native batched env), in VecNormalize
    when configured."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    kind = resolve_vec_env(config, hp)
    if kind == "native":
        venv = make_native_env(config, hp)
    else:
        if kind == "ray":
            from .ray_vec_env import RayVecEnv

            vec_env_cls = RayVecEnv
        else:
            vec_env_cls = SubprocVecEnv if kind == "subproc" else DummyVecEnv
        venv = vec_env_cls(
            [functools.partial(_monitored, _rank_factory(config, hp, i), config.seed + i) for i in range(hp.n_envs)]
        )
        venv.seed(config.seed)  # each env seeded seed + i at its first reset, as SB3's make_vec_env does
    return VecNormalize(venv, **hp.normalize) if hp.normalize is not None else venv


def make_eval_env(config: TrainConfig, hp: Hyperparams, cells=None):
    """One env cycling through ``cells`` (default the paper's 13), rewards unnormalised, with the
    training options but no shaping (its returns are the env's). Its wrappers mirror the training
    env's (a VecMonitor beside the native env, whose batch is in one), so that EvalCallback can copy
    the normalisation statistics over."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

    from titan_env import scenarios

    factory = _factory(config, hp, cells if cells is not None else scenarios.paper_cells(), shaping=False)
    if resolve_vec_env(config, hp) == "native":
        venv = VecMonitor(DummyVecEnv([factory]))
    else:
        venv = DummyVecEnv([lambda: Monitor(factory())])
    if hp.normalize is None:
        return venv
    kw = dict(hp.normalize, norm_reward=False)
    return VecNormalize(venv, training=False, **kw)
