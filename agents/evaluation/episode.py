"""One episode of an evaluation: the env, the task's policy, and :func:`run_episode`, which flies it
into a results row; :class:`EpisodeRunner` keeps one env per wind and each policy built once."""

from __future__ import annotations

import json
import logging
import math
import time
import traceback
from collections.abc import Iterable

import numpy as np

from .config import Task, agent_kind
from .results import (
    COLUMNS,
)

logger = logging.getLogger(__name__)


def make_env(wind: str = "none", max_time: float = 200.0):
    import gymnasium as gym

    from titan_env import ENV_ID

    return gym.make(ENV_ID, wind=wind, max_time=max_time)


def load_task_policy(name: str, env, agent_dir: str = "", variant_of: str = "", options: str = ""):
    """The policy ``name`` (registered), the trained agent saved in ``agent_dir``, or the variant
    ``load_policy(variant_of, env, **json.loads(options))``."""
    import agents

    if agent_dir:
        return agents.load_policy(agent_kind(agent_dir), env, path=agent_dir)
    if variant_of:
        return agents.load_policy(variant_of, env, **json.loads(options or "{}"))
    return agents.load_policy(name, env)


def check_policies(
    names: Iterable[str], env=None, agent_dirs: dict | None = None, variants: dict | None = None
) -> dict[str, str]:
    """``{name: reason}`` for every name that is not registered or fails to load (e.g. a missing
    model file or an unknown option); empty when all load. agent_dirs: ``{label: directory}`` of
    trained agents; variants: ``{label: (registered name, options JSON)}``."""
    import agents

    env = env if env is not None else make_env()
    agent_dirs, variants = agent_dirs or {}, variants or {}
    problems = {}
    registered = agents.available_policies()
    for name in names:
        base = variants[name][0] if name in variants else name
        if base not in registered and name not in agent_dirs:
            problems[name] = f"not registered (registered: {registered}) and not a trained-agent directory"
            continue
        try:
            load_task_policy(name, env, agent_dirs.get(name, ""), *variants.get(name, ("", "")))
        except Exception as exc:
            problems[name] = f"fails to load: {type(exc).__name__}: {exc}"
    return problems


# -- one episode ---------------------------------------------------------------------------------


def _base_row(task: Task) -> dict:
    row = {c: math.nan for c in COLUMNS}
    row.update(
        policy=task.policy,
        r0_scale=task.r0_scale,
        v0_scale=task.v0_scale,
        seed=task.seed,
        episode_seed=task.episode_seed,
        wind=task.wind,
        touched_down=0,
        failed=0,
        error="",
        policy_stats="",
        dispersion="",
        truth="",
    )
    return row


def _fly(env, policy, task: Task, row: dict, points: list, last: dict) -> None:
    """Fly the episode, filling ``row``, ``points`` and ``last`` (the latest info, kept when a step
    raises). Raises what the env or policy raise."""
    options = {"r0_scale": task.r0_scale, "v0_scale": task.v0_scale, "wind": task.wind, "max_time": task.max_time}
    options |= {"dispersions": task.dispersions, "truth": task.truth}
    obs, info = env.reset(seed=task.episode_seed, options=options)
    if task.dispersions != "none":
        row["dispersion"] = json.dumps(info["dispersion"])
    if task.truth != "rigid":
        row["truth"] = json.dumps(info["truth"])
    last.update(info)
    if callable(getattr(policy, "reset", None)):
        policy.reset()
    if task.record_trajectory:
        points.append((info["time"], *info["position_enu"]))
    terminated = truncated = False
    while not (terminated or truncated):
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        last.update(info)
        if task.record_trajectory:
            points.append((info["time"], *info["position_enu"]))
    if terminated:
        row.update(
            touched_down=1,
            miss_distance=float(info["miss_distance"]),
            touchdown_speed=float(info["touchdown_speed"]),
            control_effort=float(info["control_effort"]),
            upwind_heading_error=float(info["upwind_heading_error"]),
        )
    else:
        row.update(failed=1, error=f"no touchdown within max_time = {task.max_time} s")


def run_episode(env, policy, task: Task) -> tuple[dict, np.ndarray | None]:
    """Fly one episode; never raises for policy or numerical failures (they are recorded)."""
    row = _base_row(task)
    points: list = []
    start = time.perf_counter()
    info: dict = {}
    try:
        _fly(env, policy, task, row, points, info)
    except Exception as exc:
        row.update(failed=1, error=f"{type(exc).__name__}: {exc}"[:2000])
        logger.debug("episode %s failed:\n%s", task.key, traceback.format_exc())
    row["wall_time"] = time.perf_counter() - start
    if "time" in info:
        row["flight_time"] = float(info["time"])
    if "position_enu" in info:
        row["final_e"], row["final_n"], row["final_u"] = (float(x) for x in info["position_enu"])
    stats = getattr(policy, "last_episode_stats", None)
    if isinstance(stats, dict):
        for k in ("planner_time", "solve_time", "plan_time"):
            if k in stats:
                row["planner_time"] = float(stats[k])
                break
        row["policy_stats"] = json.dumps(stats, default=float, sort_keys=True)
    traj = np.array(points, dtype=float) if task.record_trajectory and points else None
    return row, traj


class EpisodeRunner:
    """One env per wind and each policy built once, reused across episodes (one per worker)."""

    def __init__(self) -> None:
        self._envs: dict = {}
        self._policies: dict = {}

    def run(self, task: Task) -> tuple[dict, np.ndarray | None]:
        env = self._envs.get(task.wind)
        if env is None:
            env = self._envs[task.wind] = make_env(task.wind, task.max_time)
        policy = self._policies.get((task.wind, task.policy))
        if policy is None:
            try:
                policy = load_task_policy(task.policy, env, task.agent_dir, task.variant_of, task.options)
                prepare = getattr(policy, "prepare", None)
                if callable(prepare):  # an SCvx expert builds its formulations before its first flight
                    prepare()
            except Exception as exc:
                row = _base_row(task)
                row.update(failed=1, error=f"policy failed to load: {type(exc).__name__}: {exc}")
                return row, None
            self._policies[(task.wind, task.policy)] = policy
        return run_episode(env, policy, task)
