"""Paired evaluation of landing policies over the paper's sensitivity grid.

``run_evaluation(config)`` flies every policy in ``config.policies`` from every cell of the grid
with ``config.seeds`` wind/start seeds, appending one row per episode to ``DIR/results.csv`` as it
finishes (so an interrupted run resumes), and then calls ``build_report(DIR)``, which rebuilds
``summary.json``, ``report.md`` and every plot from the saved ``results.csv`` and
``trajectories.npz`` alone.

Paired comparison: the episode seed of (cell, seed index) is derived from
``(base_seed, r0_scale, v0_scale, seed index)`` only, so every policy flies the same start and the
same wind realisation, whatever the worker count or backend.

Statistics (``miss_statistics``, ``bootstrap_ci``, ``paired_differences``) are pure functions of
arrays or tables; miss-distance statistics use the episodes that did not fail, success rates count
a failed episode as a miss.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

logger = logging.getLogger(__name__)

GRIDS = ("paper", "full")
WINDS = ("none", "constant", "shear", "titan")
BACKENDS = ("local", "ray")
DEFAULT_POLICIES = ("expert", "residual", "ppo", "homing", "unguided")
SUCCESS_RADII = (1.0, 5.0, 10.0)  # [m]
REFERENCE_POLICY = "expert"
KEY = ("policy", "r0_scale", "v0_scale", "seed")
COLUMNS = (
    "policy",
    "r0_scale",
    "v0_scale",
    "seed",
    "episode_seed",
    "wind",
    "miss_distance",
    "touchdown_speed",
    "control_effort",
    "flight_time",
    "upwind_heading_error",
    "final_e",
    "final_n",
    "final_u",
    "touched_down",
    "failed",
    "error",
    "wall_time",
    "planner_time",
    "policy_stats",
)
# Columns that depend on the seeds only (not on the machine's speed): compared for reproducibility.
DETERMINISTIC_COLUMNS = tuple(c for c in COLUMNS if c not in ("wall_time", "planner_time", "policy_stats"))
# Fields of EvalConfig that change results: a resumed run must match them.
RESULT_FIELDS = ("policies", "grid", "wind", "seeds", "base_seed", "max_time", "trajectory_seeds")


def _default_workers() -> int:
    return max(os.cpu_count() or 1, 1)


@dataclass(frozen=True)
class EvalConfig:
    """A resolved evaluation run.

    policies: registered policy names, flown in this order; grid: "paper" (13 cells) or "full"
    (49 cells); wind: "none" | "constant" | "shear" | "titan"; seeds: seeds per cell (>= 1);
    workers: local processes (>= 1); out: output directory; backend: "local" or "ray";
    base_seed: root of the episode seeds; max_time: episode time limit [s];
    trajectory_seeds: seed indices whose trajectories are recorded for the trajectory cells
    (nominal and the two extreme cells); bootstrap_samples / bootstrap_seed: the report's
    bootstrap; command: the command line that made the run (recorded, not interpreted).
    """

    policies: tuple = DEFAULT_POLICIES
    grid: str = "paper"
    wind: str = "titan"
    seeds: int = 3
    workers: int = field(default_factory=_default_workers)
    out: str = "runs/eval"
    backend: str = "local"
    base_seed: int = 0
    max_time: float = 200.0
    trajectory_seeds: tuple = (0,)
    bootstrap_samples: int = 2000
    bootstrap_seed: int = 0
    command: str = ""

    def __post_init__(self) -> None:
        pols = self.policies
        if isinstance(pols, str):
            pols = tuple(p.strip() for p in pols.split(",") if p.strip())
        pols = tuple(pols)
        if not pols or not all(isinstance(p, str) and p for p in pols):
            raise ValueError(f"policies = {self.policies!r}; allowed: a non-empty list of policy names")
        if len(set(pols)) != len(pols):
            raise ValueError(f"policies = {list(pols)} names a policy twice; allowed: distinct names")
        object.__setattr__(self, "policies", pols)
        if self.grid not in GRIDS:
            raise ValueError(f"grid = {self.grid!r} is unknown; allowed: {list(GRIDS)}")
        if self.wind not in WINDS:
            raise ValueError(f"wind = {self.wind!r} is unknown; allowed: {list(WINDS)}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend = {self.backend!r} is unknown; allowed: {list(BACKENDS)}")
        for name, lo in (("seeds", 1), ("workers", 1), ("bootstrap_samples", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name} = {v!r}; allowed: an integer >= {lo}")
        for name in ("base_seed", "bootstrap_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{name} = {v!r}; allowed: an integer >= 0")
        if not (isinstance(self.max_time, (int, float)) and 0 < self.max_time <= 1e5):
            raise ValueError(f"max_time = {self.max_time!r}; allowed: a number in (0, 1e5] [s]")
        ts = tuple(int(s) for s in self.trajectory_seeds)
        if any(s < 0 for s in ts):
            raise ValueError(f"trajectory_seeds = {self.trajectory_seeds!r}; allowed: seed indices >= 0")
        object.__setattr__(self, "trajectory_seeds", ts)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["policies"] = list(self.policies)
        d["trajectory_seeds"] = list(self.trajectory_seeds)
        return d

    def result_fields(self) -> dict:
        d = self.to_dict()
        return {k: d[k] for k in RESULT_FIELDS}


# -- seeds, cells, tasks -------------------------------------------------------------------------


def episode_seed(base_seed: int, r0_scale: float, v0_scale: float, seed_index: int) -> int:
    """The env seed of (cell, seed index): independent of the policy, worker count and grid."""
    key = (int(round(r0_scale * 10000)), int(round(v0_scale * 10000)), int(seed_index))
    return int(np.random.SeedSequence(int(base_seed), spawn_key=key).generate_state(1, dtype=np.uint32)[0])


def grid_cells(grid: str) -> list[tuple[float, float]]:
    from titan_env.scenarios import grid as scenario_grid

    return [(float(r), float(v)) for r, v in scenario_grid(grid)]


def trajectory_cells(cells: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """Nominal (if present) and the two extreme cells (smallest and largest r0_scale + v0_scale)."""
    out = [c for c in cells if c == (1.0, 1.0)]
    for pick in (min, max):
        c = pick(cells, key=lambda rv: rv[0] + rv[1])
        if c not in out:
            out.append(c)
    return out


@dataclass(frozen=True)
class Task:
    policy: str
    r0_scale: float
    v0_scale: float
    seed: int
    episode_seed: int
    wind: str
    max_time: float
    record_trajectory: bool

    @property
    def key(self) -> tuple:
        return (self.policy, self.r0_scale, self.v0_scale, self.seed)


def make_tasks(config: EvalConfig) -> list[Task]:
    cells = grid_cells(config.grid)
    traj = set(trajectory_cells(cells))
    return [
        Task(
            p,
            r,
            v,
            s,
            episode_seed(config.base_seed, r, v, s),
            config.wind,
            float(config.max_time),
            (r, v) in traj and s in config.trajectory_seeds,
        )
        for p in config.policies
        for (r, v) in cells
        for s in range(config.seeds)
    ]


# -- policies ------------------------------------------------------------------------------------


def make_env(wind: str = "none", max_time: float = 200.0):
    import gymnasium as gym

    import titan_env  # noqa: F401  (registers the id)

    return gym.make("TitanParafoil-v0", wind=wind, max_time=max_time)


def check_policies(names: Iterable[str], env=None) -> dict[str, str]:
    """``{name: reason}`` for every name that is not registered or fails to load (e.g. a missing
    model file); empty when all load."""
    import agents

    env = env if env is not None else make_env()
    problems = {}
    registered = agents.available_policies()
    for name in names:
        if name not in registered:
            problems[name] = f"not registered (registered: {registered})"
            continue
        try:
            agents.load_policy(name, env)
        except Exception as exc:
            problems[name] = f"fails to load: {type(exc).__name__}: {exc}"
    return problems


# -- one episode ---------------------------------------------------------------------------------


def run_episode(env, policy, task: Task) -> tuple[dict, np.ndarray | None]:
    """Fly one episode; never raises for policy or numerical failures (they are recorded)."""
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
    )
    points: list = []
    start = time.perf_counter()
    info: dict = {}
    try:
        obs, info = env.reset(
            seed=task.episode_seed,
            options={
                "r0_scale": task.r0_scale,
                "v0_scale": task.v0_scale,
                "wind": task.wind,
                "max_time": task.max_time,
            },
        )
        if callable(getattr(policy, "reset", None)):
            policy.reset()
        if task.record_trajectory:
            points.append((info["time"], *info["position_enu"]))
        terminated = truncated = False
        while not (terminated or truncated):
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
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
        import agents

        env = self._envs.get(task.wind)
        if env is None:
            env = self._envs[task.wind] = make_env(task.wind, task.max_time)
        policy = self._policies.get((task.wind, task.policy))
        if policy is None:
            try:
                policy = self._policies[(task.wind, task.policy)] = agents.load_policy(task.policy, env)
            except Exception as exc:
                row = {c: math.nan for c in COLUMNS}
                row.update(
                    policy=task.policy,
                    r0_scale=task.r0_scale,
                    v0_scale=task.v0_scale,
                    seed=task.seed,
                    episode_seed=task.episode_seed,
                    wind=task.wind,
                    touched_down=0,
                    failed=1,
                    error=f"policy failed to load: {type(exc).__name__}: {exc}",
                    policy_stats="",
                )
                return row, None
        return run_episode(env, policy, task)


_RUNNER: EpisodeRunner | None = None  # the per-process runner of a pool worker


def _init_worker(setup: Callable[[], None] | None) -> None:
    global _RUNNER
    if setup is not None:
        setup()
    _RUNNER = EpisodeRunner()


def _run_in_worker(task: Task):
    return task, *_RUNNER.run(task)


# -- results file --------------------------------------------------------------------------------


def _format(value) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


class ResultsWriter:
    """Appends rows to results.csv and flushes each one (the resume log)."""

    def __init__(self, path: Path) -> None:
        new = not path.exists() or path.stat().st_size == 0
        self._f = open(path, "a", newline="", encoding="utf-8")
        self._w = csv.writer(self._f)
        if new:
            self._w.writerow(COLUMNS)
            self._f.flush()

    def write(self, row: dict) -> None:
        self._w.writerow([_format(row[c]) for c in COLUMNS])
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()


def read_results(path: str | Path) -> pd.DataFrame:
    """results.csv as a DataFrame (exact float round trip), sorted by policy, cell and seed."""
    exact = (
        {"float_precision": "round_trip"} if int(pd.__version__.split(".")[0]) < 3 else {}
    )  # exact by default from 3
    df = pd.read_csv(
        path,
        **exact,
        keep_default_na=False,
        na_values={c: [""] for c in COLUMNS if c not in ("error", "policy_stats", "policy", "wind")},
        dtype={"policy": str, "wind": str, "error": str, "policy_stats": str},
    )
    missing = [c for c in KEY if c not in df.columns]
    if missing:
        raise ValueError(f"{path} lacks the column(s) {missing}; is it a results.csv of evaluate.py?")
    return sort_results(df)


def sort_results(df: pd.DataFrame, policy_order: Sequence[str] | None = None) -> pd.DataFrame:
    df = df.drop_duplicates(subset=list(KEY), keep="last")
    order = list(policy_order) if policy_order else sorted(df["policy"].unique())
    order += sorted(set(df["policy"]) - set(order))
    rank = {p: i for i, p in enumerate(order)}
    return (
        df.assign(_rank=df["policy"].map(rank))
        .sort_values(["_rank", "r0_scale", "v0_scale", "seed"], kind="mergesort")
        .drop(columns="_rank")
        .reset_index(drop=True)
    )


def _load_trajectories(path: Path) -> dict[str, np.ndarray]:
    if not path.exists():
        return {}
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def _save_trajectories(path: Path, trajectories: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez_compressed(tmp, **trajectories)
    os.replace(tmp, path)


def trajectory_key(policy: str, r0_scale: float, v0_scale: float, seed: int) -> str:
    """Key of a trajectory in trajectories.npz; its array is (k, 4): time [s], E, N, U [m]."""
    return f"{policy}|{r0_scale:g}|{v0_scale:g}|{int(seed)}"


# -- the run ---------------------------------------------------------------------------------------


def prepare_output(config: EvalConfig) -> Path:
    """Create DIR and write config.json, or check that an existing DIR was made with the same
    result-affecting settings (``RESULT_FIELDS``)."""
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "config.json"
    if path.exists():
        old = json.loads(path.read_text())
        old_fields = old.get("result_fields", {})
        new_fields = config.result_fields()
        diff = {k: (old_fields.get(k), new_fields[k]) for k in new_fields if old_fields.get(k) != new_fields[k]}
        if diff:
            detail = "; ".join(f"{k}: {a!r} there, {b!r} now" for k, (a, b) in diff.items())
            raise ValueError(
                f"{out} holds a run with a different configuration ({detail}); "
                "use another --out or the same settings to resume"
            )
    elif (out / "results.csv").exists():
        raise ValueError(f"{out} holds a results.csv without config.json; refusing to resume into it")
    record = {"config": config.to_dict(), "result_fields": config.result_fields(), "command": config.command}
    path.write_text(json.dumps(record, indent=2))
    return out


def run_evaluation(
    config: EvalConfig,
    progress: Callable[[dict], None] | None = None,
    worker_setup: Callable[[], None] | None = None,
    report: bool = True,
) -> pd.DataFrame:
    """Run (or resume) the evaluation; returns all rows of results.csv, sorted.

    progress: called with each finished row (and once with ``{"total": n, "done": k}`` first);
    worker_setup: a picklable callable run once in each worker process before it builds its
    policies (e.g. to register a test policy); report: also call :func:`build_report`.
    Raises ValueError up front if a policy is not registered or does not load.
    """
    problems = (
        check_policies(config.policies, make_env(config.wind, config.max_time))
        if worker_setup is None
        else _check_with_setup(config, worker_setup)
    )
    if problems:
        detail = "; ".join(f"{k}: {v}" for k, v in problems.items())
        raise ValueError(f"cannot evaluate policies {sorted(problems)}: {detail}")
    if config.backend == "ray":
        import importlib.util

        if importlib.util.find_spec("ray") is None:
            raise ValueError("backend = 'ray' needs Ray, which is not installed: pip install 'titan-parafoil[ray]'")
    out = prepare_output(config)
    csv_path = out / "results.csv"
    done: set = set()
    if csv_path.exists() and csv_path.stat().st_size > 0:
        prev = read_results(csv_path)
        done = {(r.policy, float(r.r0_scale), float(r.v0_scale), int(r.seed)) for r in prev.itertuples()}
    tasks = [t for t in make_tasks(config) if t.key not in done]
    logger.info("%d episodes to run, %d already in %s", len(tasks), len(done), csv_path)
    if progress is not None:
        progress({"total": len(tasks) + len(done), "done": len(done)})
    traj_path = out / "trajectories.npz"
    trajectories = _load_trajectories(traj_path)
    writer = ResultsWriter(csv_path)
    try:
        for _, row, traj in _execute(tasks, config, worker_setup):
            writer.write(row)
            if traj is not None:
                trajectories[trajectory_key(row["policy"], row["r0_scale"], row["v0_scale"], row["seed"])] = traj
                _save_trajectories(traj_path, trajectories)
            if progress is not None:
                progress(row)
    finally:
        writer.close()
    df = sort_results(read_results(csv_path), config.policies)
    if report:
        build_report(out)
    return df


def _check_with_setup(config: EvalConfig, worker_setup: Callable[[], None]) -> dict:
    worker_setup()
    return check_policies(config.policies, make_env(config.wind, config.max_time))


def _execute(tasks: list[Task], config: EvalConfig, worker_setup):
    if not tasks:
        return
    if config.backend == "ray":
        yield from _execute_ray(tasks, config, worker_setup)
        return
    if config.workers == 1:
        if worker_setup is not None:
            worker_setup()
        runner = EpisodeRunner()
        for task in tasks:
            yield (task, *runner.run(task))
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=min(config.workers, len(tasks)), mp_context=ctx, initializer=_init_worker, initargs=(worker_setup,)
    ) as pool:
        futures = [pool.submit(_run_in_worker, t) for t in tasks]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


def _execute_ray(tasks: list[Task], config: EvalConfig, worker_setup):
    try:
        import ray
    except ImportError as exc:
        raise ValueError("backend = 'ray' needs Ray: pip install 'titan-parafoil[ray]'") from exc

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(num_cpus=config.workers, include_dashboard=False, log_to_driver=False)

    @ray.remote
    class _RayWorker:
        def __init__(self, setup):
            _init_worker(setup)

        def run(self, task):
            return _run_in_worker(task)

    try:
        n = max(1, min(config.workers, len(tasks)))
        actors = [_RayWorker.remote(worker_setup) for _ in range(n)]
        pending = {}
        queue = list(tasks)
        for actor in actors:
            if queue:
                pending[actor.run.remote(queue.pop(0))] = actor
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            ref = ready[0]
            actor = pending.pop(ref)
            if queue:
                pending[actor.run.remote(queue.pop(0))] = actor
            yield ray.get(ref)
    finally:
        if started_here:
            ray.shutdown()


# -- statistics ------------------------------------------------------------------------------------


def miss_statistics(miss, failed=None, radii: Sequence[float] = SUCCESS_RADII) -> dict:
    """Median, mean, 95th percentile, worst and CEP50 of the miss distances [m] of the episodes that
    did not fail, and the success rates within each radius over all episodes (a failed episode
    counts as a miss). CEP50 is the median radial miss: the radius holding half the touchdowns."""
    miss = np.asarray(miss, dtype=float)
    failed = np.zeros(miss.shape, bool) if failed is None else np.asarray(failed).astype(bool)
    ok = miss[~failed & np.isfinite(miss)]
    n = int(miss.size)
    out = {"n": n, "n_failed": int(n - ok.size)}
    if ok.size:
        out.update(
            median=float(np.median(ok)),
            mean=float(np.mean(ok)),
            p95=float(np.percentile(ok, 95)),
            worst=float(np.max(ok)),
            cep50=float(np.median(ok)),
        )
    else:
        out.update(median=math.nan, mean=math.nan, p95=math.nan, worst=math.nan, cep50=math.nan)
    for r in radii:
        out[f"success_{r:g}m"] = float(np.sum(ok <= r) / n) if n else math.nan
    return out


def bootstrap_ci(
    values, statistic: Callable = np.mean, n_samples: int = 2000, seed: int = 0, level: float = 0.95
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of ``statistic`` (a numpy reduction taking
    ``axis``), reproducible with ``seed``. NaNs are dropped; an empty input gives (nan, nan)."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n_samples, x.size))
    stats = statistic(x[idx], axis=1)
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(stats, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def paired_differences(df: pd.DataFrame, reference: str = REFERENCE_POLICY) -> pd.DataFrame:
    """Per-episode miss difference (policy minus reference) on matching (cell, seed), for every
    other policy; episodes where either failed are left out."""
    cols = ["r0_scale", "v0_scale", "seed"]
    ok = df[(df["failed"] == 0) & np.isfinite(df["miss_distance"])]
    ref = ok[ok["policy"] == reference][cols + ["miss_distance"]].rename(columns={"miss_distance": "reference_miss"})
    others = ok[ok["policy"] != reference][["policy"] + cols + ["miss_distance"]]
    merged = others.merge(ref, on=cols, how="inner")
    merged["difference"] = merged["miss_distance"] - merged["reference_miss"]
    return merged.reset_index(drop=True)


def _cell_name(r0: float, v0: float) -> str:
    return f"r0={r0:g},v0={v0:g}"


def summarize(df: pd.DataFrame, n_samples: int = 2000, seed: int = 0, reference: str = REFERENCE_POLICY) -> dict:
    """The summary.json content: per policy overall and per cell statistics with bootstrap CIs of
    the median and the mean, and paired differences against ``reference`` if it is present."""

    def block(sub: pd.DataFrame) -> dict:
        s = miss_statistics(sub["miss_distance"], sub["failed"])
        ok = sub.loc[sub["failed"] == 0, "miss_distance"].to_numpy(float)
        s["median_ci95"] = list(bootstrap_ci(ok, np.median, n_samples, seed))
        s["mean_ci95"] = list(bootstrap_ci(ok, np.mean, n_samples, seed))
        for col in (
            "touchdown_speed",
            "control_effort",
            "flight_time",
            "upwind_heading_error",
            "wall_time",
            "planner_time",
        ):
            vals = sub.loc[sub["failed"] == 0, col].to_numpy(float)
            vals = vals[np.isfinite(vals)]
            s[f"mean_{col}"] = float(vals.mean()) if vals.size else math.nan
        return s

    policies = list(dict.fromkeys(df["policy"]))
    summary: dict = {
        "policies": {},
        "paired_vs_" + reference: None,
        "n_episodes": int(len(df)),
        "bootstrap": {"samples": n_samples, "seed": seed},
    }
    for p in policies:
        sub = df[df["policy"] == p]
        cells = {}
        for (r0, v0), cell in sub.groupby(["r0_scale", "v0_scale"], sort=True):
            cells[_cell_name(r0, v0)] = {"r0_scale": float(r0), "v0_scale": float(v0), **block(cell)}
        summary["policies"][p] = {"overall": block(sub), "cells": cells}
    if reference in policies and len(policies) > 1:
        diffs = paired_differences(df, reference)
        paired = {}
        for p in policies:
            if p == reference:
                continue
            d = diffs.loc[diffs["policy"] == p, "difference"].to_numpy(float)
            paired[p] = {
                "n_pairs": int(d.size),
                "mean": float(d.mean()) if d.size else math.nan,
                "median": float(np.median(d)) if d.size else math.nan,
                "mean_ci95": list(bootstrap_ci(d, np.mean, n_samples, seed)),
                "median_ci95": list(bootstrap_ci(d, np.median, n_samples, seed)),
            }
        summary["paired_vs_" + reference] = paired
    return summary


def _json_clean(obj):
    if isinstance(obj, dict):
        return {k: _json_clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


# -- report ----------------------------------------------------------------------------------------


def build_report(out_dir: str | Path) -> dict:
    """Rebuild summary.json, report.md and every plot in ``out_dir`` from results.csv (and
    trajectories.npz, config.json if present). Returns the summary."""
    from . import evaluation_plots as plots

    out = Path(out_dir)
    csv_path = out / "results.csv"
    if not csv_path.exists():
        raise ValueError(f"{csv_path} does not exist; allowed: a directory written by evaluate.py")
    cfg = json.loads((out / "config.json").read_text()).get("config", {}) if (out / "config.json").exists() else {}
    df = sort_results(read_results(csv_path), cfg.get("policies"))
    n_samples = int(cfg.get("bootstrap_samples", 2000))
    seed = int(cfg.get("bootstrap_seed", 0))
    summary = summarize(df, n_samples, seed)
    (out / "summary.json").write_text(json.dumps(_json_clean(summary), indent=2))
    trajectories = _load_trajectories(out / "trajectories.npz")
    figures = plots.make_all(df, trajectories, out)
    (out / "report.md").write_text(render_markdown(df, summary, cfg, figures))
    return summary


def _fmt(x, digits: int = 2) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def _ci(pair) -> str:
    return f"[{_fmt(pair[0])}, {_fmt(pair[1])}]"


def render_markdown(df: pd.DataFrame, summary: dict, cfg: dict, figures: list[str]) -> str:
    """report.md from the results table and its summary (pure)."""
    lines = ["# Landing evaluation", ""]
    if cfg:
        lines += [
            f"Grid `{cfg.get('grid')}`, wind `{cfg.get('wind')}`, {cfg.get('seeds')} seed(s) per cell, "
            f"base seed {cfg.get('base_seed')}; {len(df)} episodes.",
            "",
        ]
        if cfg.get("command"):
            lines += [f"Command: `{cfg['command']}`", ""]
    lines += [
        "Miss distance [m] over all cells (failed episodes excluded from the miss statistics, counted "
        "as misses in the success rates; 95 % percentile-bootstrap CIs).",
        "",
        "| policy | n | failed | median [CI] | mean [CI] | p95 | worst | CEP50 | <=1 m | <=5 m | <=10 m "
        "| touchdown speed [m/s] | effort [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p, s in summary["policies"].items():
        o = s["overall"]
        lines.append(
            f"| {p} | {o['n']} | {o['n_failed']} | {_fmt(o['median'])} {_ci(o['median_ci95'])} | "
            f"{_fmt(o['mean'])} {_ci(o['mean_ci95'])} | {_fmt(o['p95'])} | {_fmt(o['worst'])} | "
            f"{_fmt(o['cep50'])} | {_fmt(o['success_1m'] * 100, 0)} % | {_fmt(o['success_5m'] * 100, 0)} % | "
            f"{_fmt(o['success_10m'] * 100, 0)} % | {_fmt(o['mean_touchdown_speed'])} | "
            f"{_fmt(o['mean_control_effort'])} |"
        )
    paired = summary.get("paired_vs_" + REFERENCE_POLICY)
    if paired:
        lines += [
            "",
            f"## Paired difference against `{REFERENCE_POLICY}` (miss minus expert's miss, same cell and seed) [m]",
            "",
            "| policy | pairs | mean [CI] | median [CI] |",
            "|---|---|---|---|",
        ]
        for p, d in paired.items():
            lines.append(
                f"| {p} | {d['n_pairs']} | {_fmt(d['mean'])} {_ci(d['mean_ci95'])} | "
                f"{_fmt(d['median'])} {_ci(d['median_ci95'])} |"
            )
    policies = list(summary["policies"])
    cells = sorted({(float(r), float(v)) for r, v in zip(df["r0_scale"], df["v0_scale"])})
    lines += [
        "",
        "## Median miss per cell [m] (mean, worst in brackets)",
        "",
        "| r0_scale | v0_scale | " + " | ".join(policies) + " |",
        "|---|---|" + "---|" * len(policies),
    ]
    for r0, v0 in cells:
        vals = []
        for p in policies:
            c = summary["policies"][p]["cells"].get(_cell_name(r0, v0))
            vals.append("-" if c is None else f"{_fmt(c['median'])} ({_fmt(c['mean'])}, {_fmt(c['worst'])})")
        lines.append(f"| {r0:g} | {v0:g} | " + " | ".join(vals) + " |")
    failed = df[df["failed"] == 1]
    if len(failed):
        lines += [
            "",
            f"## Failed episodes ({len(failed)})",
            "",
            "| policy | r0_scale | v0_scale | seed | error |",
            "|---|---|---|---|---|",
        ]
        for r in failed.head(50).itertuples():
            err = str(r.error).replace("|", "/").replace("\n", " ")[:200]
            lines.append(f"| {r.policy} | {r.r0_scale:g} | {r.v0_scale:g} | {r.seed} | {err} |")
        if len(failed) > 50:
            lines.append(f"| ... | | | | {len(failed) - 50} more in results.csv |")
    if figures:
        lines += ["", "## Figures", ""] + [f"![{Path(f).stem}]({f})" for f in figures]
    return "\n".join(lines) + "\n"
