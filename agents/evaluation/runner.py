"""Running or resuming a whole evaluation: :func:`run_evaluation` owns the output directory
(:class:`~agents.evaluation.lock.OutputLock`) from before it reads ``config.json`` to its end, flies
the tasks not yet in ``results.csv`` through the workers (``agents.evaluation.workers``) and ends by
checking that every task has exactly one row."""

from __future__ import annotations

import contextlib
import json
import logging
import os
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from ..files import write_text
from .config import REPO_ROOT, EvalConfig, Task, make_tasks, recorded_dir
from .episode import check_policies, make_env
from .lock import OutputLock
from .results import (
    RESULTS_FILE,
    TRAJECTORIES_FILE,
    ResultsWriter,
    describe_bad,
    load_trajectories,
    read_record,
    read_results,
    repair_results,
    save_trajectories,
    scan_results,
    sort_results,
    trajectory_key,
)
from .workers import execute

logger = logging.getLogger(__name__)
# -- the run ---------------------------------------------------------------------------------------


def prepare_output(config: EvalConfig):
    """Create DIR and write config.json, or check that an existing DIR was made with the same
    result-affecting settings (``RESULT_FIELDS``). Call it holding the directory's lock
    (:func:`run_evaluation` does): the check and the write are then one step. config.json records the
    code version and the versions of the numerical packages (:func:`run_versions`); those of earlier
    runs into the same directory, when they differ, stay listed under ``earlier_runs``."""
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "config.json"
    earlier: list = []
    if path.exists() or path.is_symlink():
        old = read_record(path)
        old_fields = old.get("result_fields", {})
        if not isinstance(old_fields, dict):
            raise ValueError(f"{path}: 'result_fields' is a {type(old_fields).__name__}; restore the file")
        if isinstance(old_fields.get("agent_dirs"), dict):  # an absolute path inside the repository: the same directory
            dirs = {k: recorded_dir(v) if os.path.isabs(str(v)) else v for k, v in old_fields["agent_dirs"].items()}
            old_fields = {**old_fields, "agent_dirs": dirs}
        new_fields = config.result_fields()
        keys = list(dict.fromkeys([*new_fields, *old_fields]))
        diff = {k: (old_fields.get(k), new_fields.get(k)) for k in keys if old_fields.get(k) != new_fields.get(k)}
        if diff:
            detail = "; ".join(f"{k}: {a!r} there, {b!r} now" for k, (a, b) in diff.items())
            raise ValueError(
                f"{out} holds a run with a different configuration ({detail}); "
                "use another --out or the same settings to resume"
            )
        earlier = [r for r in old.get("earlier_runs", []) if isinstance(r, dict)]
        if "code" in old:
            earlier.append({"code": old.get("code"), "versions": old.get("versions")})
    elif (out / RESULTS_FILE).exists():
        raise ValueError(f"{out} holds a results.csv without config.json; refusing to resume into it")
    record = {"config": config.to_dict(), "result_fields": config.result_fields(), "command": config.command}
    record.update(run_versions())
    earlier = [r for i, r in enumerate(earlier) if r not in earlier[:i] and r != {k: record[k] for k in r}]
    if earlier:
        record["earlier_runs"] = earlier
    write_text(path, json.dumps(record, indent=2) + "\n")
    return out


VERSIONED_PACKAGES = ("numpy", "numba", "cvxpy", "clarabel", "torch", "stable-baselines3")


def run_versions() -> dict:
    """``{"code": {"package", "version", "git_commit", "git_dirty"}, "versions": {package: version}}``:
    what made the rows (git fields None outside a git checkout; a package not installed: None)."""
    from importlib import metadata

    def version(name: str):
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return None

    code = {"package": "titan-parafoil", "version": version("titan-parafoil"), "git_commit": None, "git_dirty": None}
    root = REPO_ROOT
    if root is not None and (root / ".git").exists():
        import subprocess

        try:
            run = dict(cwd=root, capture_output=True, text=True, timeout=20)
            head = subprocess.run(["git", "rev-parse", "HEAD"], **run)
            if head.returncode == 0:
                code["git_commit"] = head.stdout.strip()
                dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], **run)
                code["git_dirty"] = bool(dirty.stdout.strip()) if dirty.returncode == 0 else None
        except (OSError, subprocess.SubprocessError):
            pass
    return {"code": code, "versions": {name: version(name) for name in VERSIONED_PACKAGES}}


def _resume(csv_path, config: EvalConfig) -> tuple[set, list[str]]:
    """The episodes already in results.csv, after dropping its bad lines (returned, described)."""
    if not (csv_path.exists() or csv_path.is_symlink()):
        return set(), []
    scan = scan_results(csv_path, config.base_seed) if _nonempty(csv_path) else None
    if scan is None:
        return set(), []
    dropped = [describe_bad(csv_path, b) for b in repair_results(csv_path, scan)]
    return {(r["policy"], r["r0_scale"], r["v0_scale"], r["seed"]) for r in scan.rows}, dropped


def _nonempty(path) -> bool:
    from ..files import check_regular

    return check_regular(path, "the results.csv of an evaluation").st_size > 0


def check_complete(df: pd.DataFrame, tasks: list[Task], csv_path) -> None:
    """ValueError naming the missing episodes unless every task has exactly one row in ``df`` (a
    repeated episode is refused when results.csv is read) and no row belongs to no task."""
    have = {(r.policy, r.r0_scale, r.v0_scale, r.seed) for r in df.itertuples()}
    want = {t.key for t in tasks}
    missing = sorted(want - have)
    extra = sorted(have - want)
    if len(df) != len(have):
        raise ValueError(f"{csv_path} holds {len(df)} rows for {len(have)} episodes; an episode is repeated")
    if missing or extra:

        def show(keys):
            shown = ", ".join(f"{p} r0x{r:g} v0x{v:g} seed {s}" for p, r, v, s in keys[:10])
            return shown + (f" and {len(keys) - 10} more" if len(keys) > 10 else "")

        parts = [f"{len(missing)} of {len(want)} episodes have no row ({show(missing)})"] if missing else []
        parts += [f"{len(extra)} rows belong to no episode of this run ({show(extra)})"] if extra else []
        raise ValueError(f"{csv_path} is incomplete: {'; '.join(parts)}; run the same command again to fly them")


def _check_up_front(config: EvalConfig, worker_setup) -> None:
    if worker_setup is not None:
        worker_setup()
    variants = {label: (name, opts) for label, name, opts in config.variants}
    env = make_env(config.wind, config.max_time)
    problems = check_policies(config.policies, env, dict(config.agent_dirs), variants)
    if problems:
        detail = "; ".join(f"{k}: {v}" for k, v in problems.items())
        raise ValueError(f"cannot evaluate policies {sorted(problems)}: {detail}")
    if config.backend == "ray":
        import importlib.util

        if importlib.util.find_spec("ray") is None:
            raise ValueError("backend = 'ray' needs Ray, which is not installed: pip install 'titan-parafoil[ray]'")


def run_evaluation(
    config: EvalConfig,
    progress: Callable[[dict], None] | None = None,
    worker_setup: Callable[[], None] | None = None,
    report: bool = True,
    lock: OutputLock | None = None,
) -> pd.DataFrame:
    """Run (or resume) the evaluation; returns all rows of results.csv, sorted.

    progress: called once first with ``{"total": n, "done": k, "dropped": [text, ...], "out": DIR}`` (the bad
    lines of an existing results.csv that were dropped to be flown again; without ``progress`` they
    are logged as warnings), then with each finished row; worker_setup: a picklable callable run
    once in each worker process before it builds its policies (e.g. to register a test policy);
    report: also call ``build_report``; lock: the held lock of ``config.out`` (None: taken here, and
    released at the end).
    Raises ValueError up front if a policy is not registered or does not load, if another run owns
    ``config.out`` (:class:`~agents.evaluation.lock.DirectoryInUse`), and at the end if a task has no row.
    """
    _check_up_front(config, worker_setup)
    with contextlib.ExitStack() as stack:
        if lock is None:
            lock = stack.enter_context(OutputLock(config.out))
        elif not lock.held or lock.directory.resolve() != Path(config.out).resolve():
            raise ValueError(f"lock = {lock.path} is not a held lock of {config.out}")
        return _run_locked(config, progress, worker_setup, report)


def _run_locked(config: EvalConfig, progress, worker_setup, report: bool) -> pd.DataFrame:
    out = prepare_output(config)
    csv_path, traj_path = out / RESULTS_FILE, out / TRAJECTORIES_FILE
    done, dropped = _resume(csv_path, config)
    all_tasks = make_tasks(config)
    tasks = [t for t in all_tasks if t.key not in done]
    logger.info("%d episodes to run, %d already in %s", len(tasks), len(done), csv_path)
    if progress is not None:
        progress({"total": len(tasks) + len(done), "done": len(done), "dropped": dropped, "out": str(out)})
    else:
        for d in dropped:
            logger.warning("dropped %s; that episode is flown again", d)
    trajectories = load_trajectories(traj_path)
    writer = ResultsWriter(csv_path)
    try:
        with contextlib.closing(execute(tasks, config, worker_setup)) as results:
            for _, row, traj in results:
                if traj is not None:  # the trajectory first: a row on disk always has its trajectory
                    key = trajectory_key(row["policy"], row["r0_scale"], row["v0_scale"], row["seed"])
                    trajectories[key] = traj
                    save_trajectories(traj_path, trajectories)
                writer.write(row)
                if progress is not None:
                    progress(row)
        if not writer.holds(csv_path):
            raise ValueError(f"{csv_path} was replaced or removed while this run appended its rows to it")
    finally:
        writer.close()
    df = sort_results(read_results(csv_path, config.base_seed), config.policies)
    check_complete(df, all_tasks, csv_path)
    if report:
        from .report import build_report

        build_report(out)
    return df
