"""An SB3 ``VecEnv`` whose envs are Ray actors: ``train.py --vec-env ray``.

Each env (and so, for the residual, its prior: the SCvx expert plans inside the actor) lives in
its own Ray actor, so on a Ray cluster the training envs spread over its nodes. The semantics
are SubprocVecEnv's: SB3's autoreset (``terminal_observation`` and ``TimeLimit.truncated`` in the
info of the step that ended an episode), seeds and options used at the next ``reset()`` only.

Ray is used as it is found: a running instance (``ray.init()`` called before, or
``RAY_ADDRESS``) or, when none is running, a local one started here with Ray's defaults.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

logger = logging.getLogger(__name__)


class _EnvHost:
    """The actor's body: one env, stepped with SB3's VecEnv conventions."""

    def __init__(self, env_fn: Callable[[], gym.Env]) -> None:
        self.env = env_fn()

    def spaces(self):
        return self.env.observation_space, self.env.action_space, getattr(self.env, "render_mode", None)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        done = terminated or truncated
        info["TimeLimit.truncated"] = truncated and not terminated
        reset_info: dict = {}
        if done:
            info["terminal_observation"] = obs
            obs, reset_info = self.env.reset()
        return obs, reward, done, info, reset_info

    def reset(self, seed, options):
        return self.env.reset(seed=seed, **({"options": options} if options else {}))

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    def get_attr(self, name: str):
        return self.env.get_wrapper_attr(name)

    def has_attr(self, name: str) -> bool:
        try:
            self.env.get_wrapper_attr(name)
        except AttributeError:
            return False
        return True

    def set_attr(self, name: str, value) -> None:
        setattr(self.env, name, value)

    def env_method(self, name: str, args, kwargs):
        return self.env.get_wrapper_attr(name)(*args, **kwargs)

    def is_wrapped(self, wrapper_class) -> bool:
        from stable_baselines3.common.env_util import is_wrapped

        return is_wrapped(self.env, wrapper_class)


class RayVecEnv(VecEnv):
    """``len(env_fns)`` envs, each built by its ``env_fn`` inside a Ray actor.

    ``num_cpus``: CPUs Ray reserves for each actor (default 1; 0 lets more envs than CPUs share a
    small machine). ``ray_init``: keywords for ``ray.init`` when no Ray instance is running.
    """

    def __init__(
        self, env_fns: list[Callable[[], gym.Env]], num_cpus: float = 1.0, ray_init: dict | None = None
    ) -> None:
        import ray

        if not env_fns:
            raise ValueError("env_fns is empty; allowed: a list of at least one env constructor")
        if isinstance(num_cpus, bool) or not isinstance(num_cpus, (int, float)) or num_cpus < 0:
            raise ValueError(f"num_cpus = {num_cpus!r}; allowed: a number >= 0 (CPUs per env actor)")
        if not ray.is_initialized():
            ray.init(**(ray_init or {}))
        cpus = float(ray.cluster_resources().get("CPU", 0.0))
        if num_cpus * len(env_fns) > cpus:
            logger.warning(
                "%d env actors x %g CPUs each > the Ray cluster's %g CPUs: the actors that do not fit wait "
                "for CPUs (pass num_cpus=0 to share them, or use fewer envs)",
                len(env_fns),
                num_cpus,
                cpus,
            )
        actor = ray.remote(num_cpus=num_cpus)(_EnvHost)
        self._ray = ray
        self.actors = [actor.remote(fn) for fn in env_fns]
        self._pending: list | None = None
        self.closed = False
        obs_space, act_space, render_mode = ray.get(self.actors[0].spaces.remote())
        super().__init__(len(env_fns), obs_space, act_space)
        self.render_mode = render_mode

    def _call(self, method: str, *args, indices: VecEnvIndices = None) -> list:
        actors = [self.actors[i] for i in self._get_indices(indices)]
        return self._ray.get([getattr(a, method).remote(*args) for a in actors])

    def step_async(self, actions: np.ndarray) -> None:
        self._pending = [a.step.remote(act) for a, act in zip(self.actors, actions)]

    def step_wait(self):
        if self._pending is None:
            raise RuntimeError("step_wait() without step_async(); call step(actions)")
        results, self._pending = self._ray.get(self._pending), None
        obs, rews, dones, infos, self.reset_infos = zip(*results)
        return np.stack(obs), np.stack(rews), np.stack(dones), list(infos)

    def reset(self):
        results = self._ray.get([a.reset.remote(self._seeds[i], self._options[i]) for i, a in enumerate(self.actors)])
        obs, self.reset_infos = zip(*results)
        self._reset_seeds()
        self._reset_options()
        return np.stack(obs)

    def close(self) -> None:
        if self.closed:
            return
        if self._pending is not None:
            self._ray.get(self._pending)
        self._ray.get([a.close.remote() for a in self.actors])
        for a in self.actors:
            self._ray.kill(a)
        self.closed = True

    def get_images(self) -> Sequence[np.ndarray | None]:
        return self._call("render")

    def has_attr(self, attr_name: str) -> bool:
        return all(self._call("has_attr", attr_name))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", attr_name, indices=indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._call("set_attr", attr_name, value, indices=indices)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self._call("env_method", method_name, method_args, method_kwargs, indices=indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._call("is_wrapped", wrapper_class, indices=indices)
