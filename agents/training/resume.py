"""Resuming a training run: which checkpoint, whether it is whole, and what a resume may change.

``find_resume(path)`` picks the model to continue from: a checkpoint zip, a saved agent's
``model.zip``, or a run directory, where the newest whole model wins (its checkpoints and its
``model.zip``, by timestep) and a torn or corrupt one is passed over with a warning that names it and
why (:func:`checkpoint_problem`).

A resume keeps its word. What the model *is* and the task it learned cannot change (the agent, the
training options -- decision interval, features, shaping --, the world -- wind, dispersions, the truth
model's vehicle, aero, atmosphere and integrator, the reward, the wind-estimate noise --, the network
and the normalisation, and for the residual its scale, prior and whether it observes the prior's
guidance features): :func:`check_fixed` refuses a
resume that changes any of them, naming each. The learning settings (:data:`RESUMABLE_PPO_KEYS`,
``n_envs``, ``seed``, the vector-env kind and the start distribution :data:`RESUMABLE_ENV_KEYS`) may
change; ``train`` applies them to the loaded model and records them, with the timestep they apply
from, in ``config.yaml``'s ``segments``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import re
import zipfile
from pathlib import Path

import yaml

import titan_env

from ..files import MiB, check_regular, read_text
from ..learned import META_FILE, MODEL_FILE, VECNORM_FILE, TrainingOptions, load_vec_normalize
from .config import parse_policy_kwargs, plain_data

logger = logging.getLogger(__name__)

CONFIG_FILE = "config.yaml"
MAX_MODEL_BYTES = 4096 * MiB
MAX_RECORD_BYTES = 16 * MiB
CHECKPOINT = re.compile(r"^rl_model_(\d+)_steps\.zip$")
#: PPO settings a resume may change (passed to ``PPO.load``, so the loaded model uses them)
RESUMABLE_PPO_KEYS = (
    "learning_rate",
    "n_steps",
    "batch_size",
    "n_epochs",
    "gamma",
    "gae_lambda",
    "clip_range",
    "clip_range_vf",
    "normalize_advantage",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "target_kl",
    "stats_window_size",
)
#: env options a resume may change: the start distribution and the episode time limit
RESUMABLE_ENV_KEYS = ("start", "random_start", "r0_scale", "v0_scale", "r0", "v0", "max_time")


def checkpoint_vecnormalize(zip_path: Path) -> Path:
    """The VecNormalize pickle saved beside the model zip ``zip_path``."""
    m = CHECKPOINT.match(zip_path.name)
    return zip_path.with_name(f"rl_model_vecnormalize_{m.group(1)}_steps.pkl" if m else VECNORM_FILE)


def checkpoint_problem(zip_path: Path, vn_path: Path | None) -> str | None:
    """Why the model zip ``zip_path`` (with the VecNormalize pickle ``vn_path``, None: a run without
    normalisation) cannot be resumed from, or None if it can: not a regular file, not a whole zip (a
    kill while SB3 wrote it in place), an archive without SB3's ``data`` and ``policy.pth``, a member
    that fails its CRC, ``data`` that is not JSON, or missing or unreadable statistics."""
    try:
        check_regular(zip_path, "an SB3 model zip", MAX_MODEL_BYTES)
        with zipfile.ZipFile(zip_path) as archive:
            missing = sorted({"data", "policy.pth"} - set(archive.namelist()))
            if missing:
                return f"the archive lacks {missing}"
            bad = archive.testzip()
            if bad is not None:
                return f"{bad} in the archive fails its CRC check"
            json.loads(archive.read("data"))
    except json.JSONDecodeError as exc:
        return f"its 'data' is not valid JSON ({exc})"
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile, UnicodeDecodeError) as exc:
        return f"{type(exc).__name__}: {exc}"
    if vn_path is not None:
        try:
            load_vec_normalize(vn_path)
        except (FileNotFoundError, ValueError) as exc:
            return str(exc)
    return None


def _meta_timesteps(d: Path) -> int:
    try:
        steps = json.loads(read_text(d / META_FILE, "an agent description", MiB)).get("num_timesteps", -1)
    except (OSError, ValueError, AttributeError):
        return -1
    return steps if isinstance(steps, int) and not isinstance(steps, bool) else -1


def _candidates(d: Path) -> list[tuple[int, int, Path]]:
    """The models of the run directory ``d``, newest first: (timestep, rank, zip); at one timestep a
    checkpoint before ``model.zip``."""
    out = []
    for sub in (d / "checkpoints", d):
        out += [(int(m.group(1)), 1, f) for f in sub.glob("rl_model_*_steps.zip") if (m := CHECKPOINT.match(f.name))]
    if (d / MODEL_FILE).exists():
        out.append((_meta_timesteps(d), 0, d / MODEL_FILE))
    return sorted(out, key=lambda c: (c[0], c[1]), reverse=True)


def find_resume(path, normalize: bool = True) -> tuple[Path, Path]:
    """(model zip, VecNormalize pickle) to resume from ``path``: a checkpoint zip
    (``rl_model_<N>_steps.zip``), a saved agent's ``model.zip``, a directory of checkpoints, or a run
    directory (its newest whole model; torn ones are passed over with a warning). ``normalize``: the
    run normalises (the pickle must be whole too). ``FileNotFoundError`` when there is nothing to
    resume from, ``ValueError`` naming the file and what is wrong with it otherwise."""
    p = Path(path)
    if p.is_dir():
        skipped = []
        for _, _, z in _candidates(p):
            vn = checkpoint_vecnormalize(z)
            why = checkpoint_problem(z, vn if normalize else None)
            if why is None:
                for bad, reason in skipped:
                    logger.warning("%s cannot be resumed from (%s); passed over for %s", bad, reason, z)
                return z, vn
            skipped.append((z, why))
        if skipped:
            detail = "; ".join(f"{z}: {why}" for z, why in skipped)
            raise ValueError(f"{p} holds no model that can be resumed from: {detail}")
        raise FileNotFoundError(
            f"{p} holds no checkpoint rl_model_<N>_steps.zip or model.zip; expected a train.py run directory, its "
            "checkpoints/ or a saved agent directory (resume)"
        )
    if not (p.exists() or p.is_symlink()):
        raise FileNotFoundError(
            f"{p} not found; expected a checkpoint rl_model_<N>_steps.zip, a model.zip, or a run "
            "directory holding them (resume)"
        )
    vn = checkpoint_vecnormalize(p)
    why = checkpoint_problem(p, vn if normalize else None)
    if why is not None:
        raise ValueError(f"{p} cannot be resumed from: {why}")
    return p, vn


# -- what a resume may not change -------------------------------------------------------------------


def read_record(path: Path) -> dict:
    """A run's ``config.yaml`` as a dict; ValueError naming the file when it is not one."""
    try:
        record = yaml.safe_load(read_text(path, "the config.yaml of a train.py run", MAX_RECORD_BYTES))
    except yaml.YAMLError as exc:
        raise ValueError(f"{path} is not valid YAML: {exc}") from None
    if not isinstance(record, dict) or not isinstance(record.get("train_config"), dict):
        raise ValueError(f"{path} is not the config.yaml of a train.py run (no 'train_config' mapping)")
    return record


def previous_run(zip_path: Path) -> tuple[Path, dict, str]:
    """(file, record, kind) describing what ``zip_path`` was trained with: the ``config.yaml`` of its
    run directory (kind "config") or the ``agent.json`` beside it (kind "agent"). ValueError when
    neither is there: a resume that cannot be checked is refused."""
    d = zip_path.parent
    for run in (d, d.parent) if d.name in ("checkpoints", "best") else (d,):
        if (run / CONFIG_FILE).exists():
            return run / CONFIG_FILE, read_record(run / CONFIG_FILE), "config"
    if (d / META_FILE).exists():
        try:
            meta = json.loads(read_text(d / META_FILE, "an agent description (agent.json)", MiB))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{d / META_FILE} is not valid JSON: {exc}") from None
        if not isinstance(meta, dict):
            raise ValueError(f"{d / META_FILE} holds a {type(meta).__name__}; expected a JSON object")
        return d / META_FILE, meta, "agent"
    raise ValueError(
        f"resume = {zip_path}: no {CONFIG_FILE} or {META_FILE} beside it says what it was trained with, so the "
        "resume cannot be checked; resume from its run directory or from a saved agent directory"
    )


def _world(env_kwargs: dict) -> dict:
    """The env options a resume cannot change, with every default filled in (so that a field left out
    and the same field set to its default compare equal)."""
    kwargs = {k: v for k, v in dict(env_kwargs or {}).items() if k not in RESUMABLE_ENV_KEYS}
    try:
        resolved = dataclasses.asdict(titan_env.EnvConfig.from_kwargs(None, **kwargs))
    except (TypeError, ValueError):
        resolved = kwargs
    return {k: v for k, v in plain_data(resolved).items() if k not in RESUMABLE_ENV_KEYS}


def _network(entry: dict, resolved: dict, agent: str) -> dict:
    kwargs = entry.get("policy_kwargs") or {}
    try:
        kwargs = parse_policy_kwargs(kwargs, "policy_kwargs")
    except ValueError:
        pass
    if agent == "residual" and isinstance(kwargs, dict):
        kwargs = {"log_std_init": -3.0, **kwargs}  # make_residual_ppo's default
    return {
        "policy": resolved.get("policy", "MlpPolicy"),
        "policy_kwargs": plain_data(kwargs),
        "use_sde": bool(entry.get("use_sde", False)),
        "sde_sample_freq": entry.get("sde_sample_freq", -1),
    }


def _normalisation(normalize) -> dict:
    if not isinstance(normalize, dict):
        return {"on": bool(normalize)}
    return {"on": True, **{k: v for k, v in normalize.items() if k != "gamma"}}  # gamma follows the agent's


def fixed_settings(record: dict, kind: str = "config") -> dict:
    """The settings a resume cannot change, from a run's ``config.yaml`` record (kind "config") or an
    ``agent.json`` (kind "agent", which does not record the network)."""
    if kind == "agent":
        agent, options, env_kwargs = record.get("agent"), record, record.get("env_kwargs") or {}
        fixed = {"agent": agent, "normalize": _normalisation(record.get("normalize", True))}
        residual = record
    else:
        tc, res, entry = record.get("train_config") or {}, record.get("resolved") or {}, record.get("hyperparams") or {}
        agent, options, env_kwargs = tc.get("agent"), res.get("training_options") or {}, res.get("env_kwargs") or {}
        fixed = {
            "agent": agent,
            "network": _network(entry, res, agent),
            "normalize": _normalisation(res.get("normalize")),
        }
        residual = {**tc, "residual_scale": res.get("residual_scale")}
    try:
        fixed["training_options"] = TrainingOptions.from_meta(options).as_dict()
    except ValueError:
        fixed["training_options"] = {k: options.get(k) for k in TrainingOptions().as_dict()}
    fixed["world"] = _world(env_kwargs)
    if agent == "residual":
        fixed["residual"] = {
            "residual_scale": residual.get("residual_scale"),
            "prior": residual.get("prior", "expert"),
            "prior_kwargs": residual.get("prior_kwargs") or {},
            "prior_features": bool(residual.get("prior_features", False)),
        }
    return fixed


def _differences(old, new, prefix: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in dict.fromkeys([*old, *new]):
            if k in old and k in new:
                out += _differences(old[k], new[k], f"{prefix}{k}.")
            elif not (prefix == "normalize." and k not in old):  # agent.json records only whether
                out.append(f"{prefix}{k}: {old.get(k, '(not set)')!r} there, {new.get(k, '(not set)')!r} now")
        return out
    return [] if old == new else [f"{prefix[:-1]}: {old!r} there, {new!r} now"]


def check_fixed(zip_path: Path, source: Path, previous: dict, current: dict) -> None:
    """ValueError listing every setting that differs between the run that saved ``zip_path``
    (``previous``, from ``source``) and this one (``current``, both :func:`fixed_settings`)."""
    if previous.get("agent") != current.get("agent"):
        raise ValueError(
            f"resume = {zip_path} belongs to a {previous.get('agent')!r} run ({source}); this run's agent is "
            f"{current.get('agent')!r}"
        )
    common = {k: previous[k] for k in previous if k in current}
    diff = _differences(common, {k: current[k] for k in common})
    if diff:
        raise ValueError(
            f"resume = {zip_path}: a resume cannot change what the model is or the task it learned, and these "
            f"differ from {source}: {'; '.join(diff)}. Resume with the same agent, training options, world, "
            f"network and normalisation; these may change: {', '.join(RESUMABLE_PPO_KEYS)}, n_envs, seed, "
            f"vec_env and {', '.join(RESUMABLE_ENV_KEYS)}"
        )
