"""What an evaluation flies: its settings (``EvalConfig``), the grids, the episode seeds and tasks.

A policy is a registered name (``agents.available_policies()``) or a trained-agent directory
(``resolve_policies``): a run directory of ``train.py``, its ``best/``, or ``models/<name>/``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from titan_physics.dispersions import DISPERSION_PRESETS
from titan_physics.truth import TRUTH_PRESETS
from titan_physics.wind import WIND_NAMES

GRIDS = ("paper", "full")
WINDS = WIND_NAMES
BACKENDS = ("local", "ray")
DEFAULT_POLICIES = ("expert", "residual", "ppo", "homing", "unguided")
SUCCESS_RADII = (1.0, 5.0, 10.0)  # [m]
REFERENCE_POLICY = "expert"
# Fields of EvalConfig that change results: a resumed run must match them (agent_dirs only when set,
# so that directories made before it existed still resume).
RESULT_FIELDS = ("policies", "grid", "wind", "seeds", "base_seed", "max_time", "trajectory_seeds")
_LABEL_FORBIDDEN = "|,\n\r"
# The checkout this package lies in (None for an installed copy): trained-agent directories inside it
# are recorded relative to it, so that a config.json names no machine's paths.
_REPO = Path(__file__).resolve().parents[2]
REPO_ROOT = _REPO if (_REPO / "pyproject.toml").is_file() else None


def recorded_dir(path: str, root: Path | None = REPO_ROOT) -> str:
    """How config.json records a trained-agent directory: relative to the repository ``root`` (POSIX
    separators) when the directory lies inside it, else its absolute path."""
    p = Path(path).resolve()
    if root is not None and p.is_relative_to(root):
        return p.relative_to(root).as_posix()
    return str(p)


def _default_workers() -> int:
    return max(os.cpu_count() or 1, 1)


@dataclass(frozen=True)
class EvalConfig:
    """A resolved evaluation run.

    policies: policy labels, flown in this order: registered names, or the labels of
    ``agent_dirs``; agent_dirs: ``{label: directory}`` of trained agents loaded from disk (see
    :func:`resolve_policies`); grid: "paper" (13 cells) or "full" (49 cells); wind: one of
    ``titan_physics.wind.WIND_NAMES``; seeds: seeds per cell (>= 1); workers: local processes
    (>= 1); out: output directory; backend: "local" or "ray"; base_seed: root of the episode
    seeds; max_time: episode time limit [s]; trajectory_seeds: seed indices whose trajectories are
    recorded for the trajectory cells (nominal and the two extreme cells); bootstrap_samples /
    bootstrap_seed: the report's bootstrap; command: the command line that made the run
    (recorded, not interpreted); dispersions: the env's model dispersions preset
    (``titan_physics.dispersions.DISPERSION_PRESETS``), "none" flies the exact model; truth: the
    env's truth model preset (``titan_physics.truth.TRUTH_PRESETS``), "rigid" flies the design model
    (a study with another truth is laid out by ``agents.evaluation.mismatch``); variants:
    ``{label: (name, options)}`` of registered policies built with keyword options,
    ``load_policy(name, env, **options)`` (e.g. the expert with other settings, see
    :func:`parse_variant`), each label one of ``policies``; paired_with: the policies the report
    pairs every other policy against (same cell and seed), each one of ``policies``; empty:
    ``REFERENCE_POLICY`` where it is flown (a report setting, not a result field).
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
    agent_dirs: tuple = ()
    dispersions: str = "none"
    variants: tuple = ()
    paired_with: tuple = ()
    truth: str = "rigid"

    def __post_init__(self) -> None:
        object.__setattr__(self, "policies", _check_labels(self.policies))
        object.__setattr__(self, "paired_with", check_paired_with(self.paired_with, self.policies))
        object.__setattr__(self, "agent_dirs", _check_agent_dirs(self.agent_dirs, self.policies))
        object.__setattr__(self, "variants", _check_variants(self.variants, self.policies, self.agent_dirs))
        if self.grid not in GRIDS:
            raise ValueError(f"grid = {self.grid!r} is unknown; allowed: {list(GRIDS)}")
        if self.wind not in WINDS:
            raise ValueError(f"wind = {self.wind!r} is unknown; allowed: {list(WINDS)}")
        if self.dispersions not in DISPERSION_PRESETS:
            raise ValueError(f"dispersions = {self.dispersions!r} is unknown; allowed: {list(DISPERSION_PRESETS)}")
        if self.truth not in TRUTH_PRESETS:
            raise ValueError(f"truth = {self.truth!r} is unknown; allowed: {list(TRUTH_PRESETS)}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend = {self.backend!r} is unknown; allowed: {list(BACKENDS)}")
        for name, lo in (
            ("seeds", 1),
            ("workers", 1),
            ("bootstrap_samples", 1),
            ("base_seed", 0),
            ("bootstrap_seed", 0),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name} = {v!r}; allowed: an integer >= {lo}")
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
        d["paired_with"] = list(self.paired_with)
        d["agent_dirs"] = {label: recorded_dir(path) for label, path in self.agent_dirs}
        d["variants"] = {label: {"policy": name, "options": json.loads(opts)} for label, name, opts in self.variants}
        return d

    def variant(self, label: str) -> tuple[str, str]:
        """``(registered name, options as JSON)`` of the variant labelled ``label``, or ``("", "")``
        for a plain registered policy or a trained-agent directory (``Task.variant_of, options``)."""
        for lab, name, opts in self.variants:
            if lab == label:
                return name, opts
        return "", ""

    def result_fields(self) -> dict:
        d = self.to_dict()
        out = {k: d[k] for k in RESULT_FIELDS}
        if self.agent_dirs:
            out["agent_dirs"] = d["agent_dirs"]
        if self.dispersions != "none":  # only when set, so that directories made before it still resume
            out["dispersions"] = self.dispersions
        if self.truth != "rigid":  # likewise
            out["truth"] = self.truth
        if self.variants:
            out["variants"] = d["variants"]
        return out


def _check_labels(policies) -> tuple:
    pols = policies
    if isinstance(pols, str):
        pols = tuple(p.strip() for p in pols.split(",") if p.strip())
    pols = tuple(pols)
    if not pols or not all(isinstance(p, str) and p for p in pols):
        raise ValueError(f"policies = {policies!r}; allowed: a non-empty list of policy names")
    if len(set(pols)) != len(pols):
        raise ValueError(f"policies = {list(pols)} names a policy twice; allowed: distinct names")
    bad = [p for p in pols if any(c in p for c in _LABEL_FORBIDDEN)]
    if bad:
        raise ValueError(f"policy labels {bad} contain one of {_LABEL_FORBIDDEN!r}; allowed: labels without them")
    return pols


def _check_agent_dirs(agent_dirs, policies: tuple) -> tuple:
    pairs = tuple((str(k), str(v)) for k, v in (agent_dirs.items() if isinstance(agent_dirs, dict) else agent_dirs))
    unknown = [k for k, _ in pairs if k not in policies]
    if unknown:
        raise ValueError(
            f"agent_dirs labels {unknown} are not in policies {list(policies)}; allowed: labels of policies"
        )
    return pairs


def check_paired_with(paired_with, policies) -> tuple:
    """``paired_with`` (a sequence of labels, or one comma-separated string) as a tuple of distinct
    labels of ``policies``; ValueError naming what is wrong."""
    items = paired_with.split(",") if isinstance(paired_with, str) else list(paired_with or ())
    out = tuple(str(p).strip() for p in items if str(p).strip())
    bad = [p for p in out if p not in policies]
    if bad or len(set(out)) != len(out):
        raise ValueError(
            f"paired_with = {list(out)}: {'unknown ' + str(bad) if bad else 'a policy named twice'}; "
            f"allowed: distinct labels of the policies {list(policies)}"
        )
    return out


def _check_variants(variants, policies: tuple, agent_dirs: tuple) -> tuple:
    """``((label, name, options JSON), ...)`` from ``{label: (name, options)}``, ``{label: {"policy":
    name, "options": options}}`` (a config.json's) or such triples; ValueError naming what is wrong."""
    items = variants.items() if isinstance(variants, dict) else ((v[0], v[1:]) for v in variants)
    out = []
    dirs = {k for k, _ in agent_dirs}
    for label, spec in items:
        if isinstance(spec, dict):
            spec = (spec.get("policy"), spec.get("options"))
        name, options = spec
        if isinstance(options, str):
            options = json.loads(options)
        if label not in policies or label in dirs:
            raise ValueError(
                f"variant label {label!r} is not a policy label of {list(policies)} (or names a directory)"
            )
        if not isinstance(name, str) or not name or name == label:
            raise ValueError(f"variant {label!r}: policy = {name!r}; allowed: a registered name other than the label")
        if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
            raise ValueError(f"variant {label!r}: options = {options!r}; allowed: a dict of keyword options")
        try:
            text = json.dumps(options, sort_keys=True, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"variant {label!r}: options {options!r} are not plain JSON values: {exc}") from None
        out.append((str(label), name, text))
    return tuple(out)


def parse_variant(items: Sequence[str]) -> tuple[str, str, dict]:
    """``(label, name, options)`` from ``--variant LABEL=NAME [key=value ...]`` (values YAML, as
    train.py's ``--prior-kwarg``), e.g. ``["expert-id=expert", "identify_turn_gain=true"]``. The options
    are checked here against the settings dataclass of NAME (``agents.policy_options``: names and
    types; the error lists the valid fields)."""
    from agents import policy_options
    from agents.training.config import parse_assignments

    if not items:
        raise ValueError("--variant needs LABEL=NAME [key=value ...]")
    label, sep, name = str(items[0]).partition("=")
    if not sep or not label or not name:
        raise ValueError(f"--variant {items[0]!r}; allowed: LABEL=NAME, then key=value options")
    options = parse_assignments(items[1:], f"--variant {label}")
    try:
        options = policy_options(name, options)
    except ValueError as exc:
        raise ValueError(f"--variant {label}: {exc}") from None
    return label, name, options


# -- policies given as directories -----------------------------------------------------------------


def agent_label(directory: str | Path) -> str:
    """The label of a trained-agent directory: its name; for a ``best/`` directory, the parent's
    name followed by ``/best`` (``runs/ppo_x/best`` -> ``ppo_x/best``)."""
    p = Path(directory).resolve()
    return f"{p.parent.name}/best" if p.name == "best" else p.name


def agent_kind(directory: str | Path) -> str:
    """The ``agent`` recorded in ``directory/agent.json`` ("ppo" or "residual"); ValueError if the
    directory holds no readable agent description."""
    from agents.learned import AGENTS, META_FILE

    from ..files import MiB, read_text

    path = Path(directory) / META_FILE
    if not (path.exists() or path.is_symlink()):
        raise ValueError(
            f"{directory} is not a trained-agent directory: {path} not found; allowed: a registered policy "
            "name, or a directory written by train.py (a run directory, its best/, or models/<name>/)"
        )
    try:
        kind = json.loads(read_text(path, "an agent description (agent.json)", MiB)).get("agent")
    except (json.JSONDecodeError, AttributeError) as exc:
        raise ValueError(f"{path} is not a valid agent description (a JSON object with 'agent'): {exc}") from exc
    if kind not in AGENTS:
        raise ValueError(f"{path}: 'agent' = {kind!r}; allowed: one of {list(AGENTS)}")
    return kind


def resolve_policies(items: Iterable[str], registered: Sequence[str]) -> tuple[tuple[str, ...], dict[str, str]]:
    """``(labels, agent_dirs)`` for the items of ``--policies``.

    An item that is a registered name is that policy (a directory of the same name needs a path
    that is not a bare name, e.g. ``./ppo``); any other item must be a trained-agent directory,
    labelled by :func:`agent_label` and loaded from its ``agent.json``, ``model.zip`` and
    ``vecnormalize.pkl``. Unknown names are passed on as labels, for the caller to refuse.
    """
    labels, dirs = [], {}
    for item in items:
        if item in registered or not (os.sep in item or "/" in item or Path(item).is_dir()):
            labels.append(item)
            continue
        if not Path(item).is_dir():
            raise ValueError(f"--policies item {item!r} is neither a registered policy nor a directory")
        agent_kind(item)
        label = agent_label(item)
        labels.append(label)
        dirs[label] = str(Path(item).resolve())
    return tuple(labels), dirs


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
    """One episode to fly. agent_dir: the trained-agent directory of ``policy``, or "" for a
    registered policy; dispersions: the env's ``dispersions`` preset (drawn from the episode seed, so
    every policy flies the same model in a cell and seed); variant_of, options: the registered
    name and keyword options (JSON) of a variant (``EvalConfig.variants``), else "" and ""; truth:
    the env's ``truth`` preset (its structural parameters drawn from the episode seed too)."""

    policy: str
    r0_scale: float
    v0_scale: float
    seed: int
    episode_seed: int
    wind: str
    max_time: float
    record_trajectory: bool
    agent_dir: str = ""
    dispersions: str = "none"
    variant_of: str = ""
    options: str = ""
    truth: str = "rigid"

    @property
    def key(self) -> tuple:
        return (self.policy, self.r0_scale, self.v0_scale, self.seed)


def make_tasks(config: EvalConfig) -> list[Task]:
    cells = grid_cells(config.grid)
    traj = set(trajectory_cells(cells))
    dirs = dict(config.agent_dirs)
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
            dirs.get(p, ""),
            config.dispersions,
            *config.variant(p),
            config.truth,
        )
        for p in config.policies
        for (r, v) in cells
        for s in range(config.seeds)
    ]
