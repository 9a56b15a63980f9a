"""Settings of a training run: :class:`TrainConfig` (validated when built) and the resolution of
the rl-zoo3-format hyperparameter YAML into :class:`Hyperparams`.

The agent names are :data:`agents.learned.AGENTS`, the env ids ``titan_env.ENV_ID`` (ppo) and
:data:`agents.residual.RESIDUAL_ENV_ID` (residual), the wind names
:data:`titan_physics.wind.WIND_NAMES`; each is defined once, there.
"""

from __future__ import annotations

import ast
import inspect
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import titan_env
from titan_physics.dispersions import DISPERSION_PRESETS
from titan_physics.truth import TRUTH_PRESETS
from titan_physics.wind import WIND_NAMES

from ..learned import AGENTS, OPTION_KEYS, TrainingOptions
from ..residual import DEFAULT_RESIDUAL_SCALE, RESIDUAL_ENV_ID, check_residual_scale

ENV_IDS = {"ppo": titan_env.ENV_ID, "residual": RESIDUAL_ENV_ID}
logger = logging.getLogger(__name__)
HYPERPARAMS_FILE = Path(__file__).resolve().parents[2] / "hyperparams" / "ppo.yml"
WINDS = WIND_NAMES
STARTS = ("nominal", "random")
# "auto": native for ppo, else SubprocVecEnv when n_envs > 1, else DummyVecEnv; "ray": each env a Ray actor;
# "native": the batched vector env of titan_env.vector through agents.vec_adapter (ppo only)
VEC_ENVS = ("auto", "subproc", "dummy", "ray", "native")
MAX_SEED = 999_000  # training envs use seed + i (i < n_envs <= MAX_ENVS) < EVAL_SEED
MAX_ENVS = 256
EVAL_SEED = 1_000_000
# keys of an rl-zoo3 entry that are not PPO arguments
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "env_wrapper")
# the one env_wrapper the entries may name (rl-zoo3 calls it as wrapper(env, **kwargs)): the training options
OPTIONS_WRAPPER = "titan_env.wrappers.with_training_options"


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


@dataclass(frozen=True)
class TrainConfig:
    """Settings of one training run; validated when built (``ValueError`` naming the field).

    agent: "ppo" (from scratch) or "residual" (on ``prior``).
    timesteps: total env steps of the run (a resumed run trains up to this total); None: the
        YAML's ``n_timesteps``.
    seed: training envs are seeded seed + i; torch and SB3 with ``seed``. In [0, 999000).
    n_envs: parallel training envs; None: the YAML's ``n_envs``.
    wind, start: env options of the training envs (evaluation always uses start="nominal").
    dispersions: the env's model dispersions preset (``titan_physics.dispersions.DISPERSION_PRESETS``)
        of the training and evaluation envs (domain randomisation: each episode flies a model drawn
        from its seed); "none" flies the exact model.
    truth: the env's truth model preset (``titan_physics.truth.TRUTH_PRESETS``) of the training and
        evaluation envs: "rigid" flies the design model; "structural" (with ``dispersions``, the
        mismatch study's "both" world) trains where the vehicle is not the model its prior plans on.
    design_envs: with a truth model, the first this many of the training envs fly the design model
        instead (truth "rigid", the same dispersions), so that the training world holds the vehicle
        the prior plans on too: a residual learns where there is nothing to correct. 0: none.
    out: parent directory of the run directory.
    prior, prior_kwargs: the residual's prior, ``load_policy(prior, env, **prior_kwargs)``
        (e.g. the expert with a cheaper planning setting).
    residual_scale: in (0, 2]; None: the YAML's ``env_kwargs.residual_scale``, else 0.5.
    prior_features: the residual also observes its prior's guidance state (an SCvx expert's
        ``guidance_features``: tracking error, time to go, aim point, wind estimate); residual only.
    hyperparams_file: rl-zoo3-format YAML; hyperparams: overrides of its entry (key -> value).
    env_kwargs: extra TitanParafoil-v0 options, over the YAML's ``env_kwargs``.
    critic_warmup_steps: env steps (all envs together) of zero-residual rollouts to fit the
        critic on before training (residual only; 0: off); critic_warmup_epochs: fitting epochs.
    decision_interval, features, shaping_gamma, shaping_weight: the training options
        (:class:`~agents.learned.TrainingOptions`; ppo only); None: the YAML entry's
        ``env_wrapper: [{titan_env.wrappers.with_training_options: {...}}]``, else the defaults
        (1, False, no shaping, 1.0). ``shaping_weight = 0`` turns shaping off.
    eval_freq, checkpoint_freq: every so many env steps (all envs together; with a decision
        interval k an env step is one decision, k control steps); 0: off.
    eval_episodes: episodes per evaluation (13: each paper cell once).
    resume: a checkpoint zip, a run directory or a saved agent directory to continue from.
    vec_env: "auto" (ppo: "native"; residual: SubprocVecEnv when n_envs > 1, else DummyVecEnv),
        "subproc", "dummy", "ray"
        (each training env a Ray actor; needs ``ray``, uses a running Ray instance or starts a
        local one) or "native" (ppo only: the batched ``titan_env.vector`` env through
        ``agents.vec_adapter``, where they are installed).
    torch_threads: ``torch.set_num_threads`` for the learner process (None: torch's default).
        One thread is fastest for these small MLPs, and several threads spinning on a busy
        machine slowed PPO updates down ~6x in our measurements.
    """

    agent: str = "residual"
    timesteps: int | None = None
    seed: int = 0
    n_envs: int | None = None
    wind: str = "titan"
    start: str = "random"
    dispersions: str = "none"
    truth: str = "rigid"
    design_envs: int = 0
    out: str = "runs"
    prior: str = "expert"
    prior_kwargs: dict = field(default_factory=dict)
    residual_scale: float | None = None
    prior_features: bool = False
    hyperparams_file: str = str(HYPERPARAMS_FILE)
    hyperparams: dict = field(default_factory=dict)
    env_kwargs: dict = field(default_factory=dict)
    critic_warmup_steps: int = 0
    critic_warmup_epochs: int = 10
    decision_interval: int | None = None
    features: bool | None = None
    shaping_gamma: float | None = None
    shaping_weight: float | None = None
    eval_freq: int = 50_000
    eval_episodes: int = 13
    checkpoint_freq: int = 100_000
    resume: str | None = None
    vec_env: str = "auto"
    progress_bar: bool = True
    tensorboard: bool = True
    device: str = "cpu"
    torch_threads: int | None = 1
    verbose: int = 0

    def __post_init__(self) -> None:
        if self.agent not in AGENTS:
            raise ValueError(f"agent = {self.agent!r} is unknown; allowed: {AGENTS}")
        if self.timesteps is not None and (not _is_int(self.timesteps) or self.timesteps < 1):
            raise ValueError(f"timesteps = {self.timesteps!r}; allowed: None or an integer >= 1")
        if not _is_int(self.seed) or not 0 <= self.seed < MAX_SEED:
            raise ValueError(f"seed = {self.seed!r}; allowed: an integer in [0, {MAX_SEED})")
        if self.n_envs is not None and (not _is_int(self.n_envs) or not 1 <= self.n_envs <= MAX_ENVS):
            raise ValueError(f"n_envs = {self.n_envs!r}; allowed: None or an integer in [1, {MAX_ENVS}]")
        if self.wind not in WINDS:
            raise ValueError(f"wind = {self.wind!r} is unknown; allowed: {WINDS}")
        if self.start not in STARTS:
            raise ValueError(f"start = {self.start!r} is unknown; allowed: {STARTS}")
        if self.dispersions not in DISPERSION_PRESETS:
            raise ValueError(f"dispersions = {self.dispersions!r} is unknown; allowed: {list(DISPERSION_PRESETS)}")
        if self.truth not in TRUTH_PRESETS:
            raise ValueError(f"truth = {self.truth!r} is unknown; allowed: {list(TRUTH_PRESETS)}")
        if not _is_int(self.design_envs) or self.design_envs < 0:
            raise ValueError(f"design_envs = {self.design_envs!r}; allowed: an integer >= 0")
        if self.design_envs and self.truth == "rigid":
            raise ValueError("design_envs with truth = 'rigid': every env flies the design model; allowed: 0")
        if not isinstance(self.out, (str, Path)) or not str(self.out):
            raise ValueError(f"out = {self.out!r}; allowed: a directory path")
        if not isinstance(self.prior, str) or not self.prior:
            raise ValueError(f"prior = {self.prior!r}; allowed: a registered policy name, e.g. 'expert', 'unguided'")
        for name in ("prior_kwargs", "hyperparams", "env_kwargs"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name} = {getattr(self, name)!r}; allowed: a dict")
        if self.residual_scale is not None:
            check_residual_scale(self.residual_scale)
        if not isinstance(self.prior_features, bool):
            raise ValueError(f"prior_features = {self.prior_features!r}; allowed: true or false")
        if self.prior_features and self.agent != "residual":
            raise ValueError(f"prior_features with agent = {self.agent!r}; allowed: only for 'residual'")
        for name in ("critic_warmup_steps", "eval_freq", "checkpoint_freq"):
            v = getattr(self, name)
            if not _is_int(v) or v < 0:
                raise ValueError(f"{name} = {v!r}; allowed: an integer >= 0 (0: off)")
        if self.critic_warmup_steps and self.agent != "residual":
            raise ValueError(
                f"critic_warmup_steps = {self.critic_warmup_steps} with agent = {self.agent!r}; "
                "allowed: only for agent 'residual' (0 otherwise)"
            )
        for name in ("critic_warmup_epochs", "eval_episodes"):
            v = getattr(self, name)
            if not _is_int(v) or v < 1:
                raise ValueError(f"{name} = {v!r}; allowed: an integer >= 1")
        given = {k: getattr(self, k) for k in OPTION_KEYS if getattr(self, k) is not None}
        TrainingOptions(**given)  # the values' ranges (ValueError naming the field)
        if given and self.agent != "ppo":
            raise ValueError(f"training options {given} with agent = {self.agent!r}; allowed: only for agent 'ppo'")
        if self.torch_threads is not None and (not _is_int(self.torch_threads) or self.torch_threads < 1):
            raise ValueError(f"torch_threads = {self.torch_threads!r}; allowed: None or an integer >= 1")
        if self.vec_env not in VEC_ENVS:
            raise ValueError(f"vec_env = {self.vec_env!r} is unknown; allowed: {VEC_ENVS}")
        if self.resume is not None and not isinstance(self.resume, (str, Path)):
            raise ValueError(f"resume = {self.resume!r}; allowed: None or a path")
        for name in ("progress_bar", "tensorboard"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} = {getattr(self, name)!r}; allowed: True or False")

    @property
    def env_id(self) -> str:
        return ENV_IDS[self.agent]


# -- hyperparameters -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Hyperparams:
    """One rl-zoo3 entry, resolved: ``entry`` as read (after overrides) for the record, the rest
    parsed for use."""

    entry: dict
    n_envs: int
    n_timesteps: int
    policy: str
    normalize: dict | None  # VecNormalize keywords, None: no normalisation
    env_kwargs: dict
    residual_scale: float | None
    ppo_kwargs: dict  # PPO keywords, policy_kwargs and schedules parsed
    options: TrainingOptions = TrainingOptions()


def _ppo_arg_names() -> set[str]:
    from stable_baselines3 import PPO

    return set(inspect.signature(PPO.__init__).parameters) - {"self", "policy", "env"}


#: the torch.nn activations a policy_kwargs string may name (``nn.Tanh`` or ``torch.nn.Tanh``)
ACTIVATIONS = ("CELU", "ELU", "GELU", "Hardtanh", "Identity", "LeakyReLU", "Mish", "ReLU", "SELU", "SiLU")
ACTIVATIONS += ("Sigmoid", "Softplus", "Softsign", "Tanh")
_POLICY_KWARGS_FORMS = (
    "dict(key=value, ...) or {'key': value}, with numbers, strings, booleans, None, lists, dicts and the "
    f"torch.nn activations nn.{{{', '.join(ACTIVATIONS)}}}"
)


def _plain_value(node: ast.AST, where: str, text: str):
    """The value of the expression ``node`` of a policy_kwargs string, built without running it: only
    the forms of ``_POLICY_KWARGS_FORMS``; ValueError naming the part that is not one of them."""
    import torch.nn as nn

    if isinstance(node, ast.Constant) and (node.value is None or isinstance(node.value, (bool, int, float, str))):
        return node.value
    if (
        isinstance(node, ast.UnaryOp)
        and isinstance(node.op, (ast.USub, ast.UAdd))
        and isinstance(node.operand, ast.Constant)
        and type(node.operand.value) in (int, float)
    ):
        return -node.operand.value if isinstance(node.op, ast.USub) else node.operand.value
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_plain_value(e, where, text) for e in node.elts]
    if isinstance(node, ast.Dict) and all(isinstance(k, ast.Constant) and isinstance(k.value, str) for k in node.keys):
        return {k.value: _plain_value(v, where, text) for k, v in zip(node.keys, node.values)}
    if (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id == "dict"
        and not node.args
        and all(k.arg is not None for k in node.keywords)
    ):
        return {k.arg: _plain_value(k.value, where, text) for k in node.keywords}
    if isinstance(node, ast.Attribute) and node.attr in ACTIVATIONS:
        base = node.value
        if (isinstance(base, ast.Name) and base.id == "nn") or (
            isinstance(base, ast.Attribute)
            and base.attr == "nn"
            and isinstance(base.value, ast.Name)
            and base.value.id == "torch"
        ):
            return getattr(nn, node.attr)
    raise ValueError(
        f"{where}: policy_kwargs = {text!r}: {ast.unparse(node)[:200]!r} is not allowed (the string is read, "
        f"never run); allowed: {_POLICY_KWARGS_FORMS}"
    )


def parse_policy_kwargs(value, where: str) -> dict:
    """``policy_kwargs`` of an rl-zoo3 entry: a dict, or a string such as
    ``"dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"`` read with ``ast`` into
    plain values and named ``torch.nn`` activations (:data:`ACTIVATIONS`), never evaluated; anything
    else (a call, a name, a comprehension, an attribute of anything but ``nn``) is a ValueError."""
    if isinstance(value, dict):
        return dict(value)
    if not isinstance(value, str):
        raise ValueError(f'{where}: policy_kwargs = {value!r}; allowed: a dict or a string like "dict(net_arch=...)"')
    try:
        tree = ast.parse(value.strip(), mode="eval")
    except SyntaxError as e:
        raise ValueError(f"{where}: policy_kwargs = {value!r} is not an expression ({e.msg})") from None
    parsed = _plain_value(tree.body, where, value)
    if not isinstance(parsed, dict):
        raise ValueError(f"{where}: policy_kwargs = {value!r}; allowed: {_POLICY_KWARGS_FORMS}, giving a dict")
    return parsed


def _linear_schedule(initial: float):
    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def _parse_schedule(name: str, value, where: str):
    """A number, or rl-zoo3's ``lin_<x>`` (linear decay from x to 0)."""
    if isinstance(value, str) and value.startswith("lin_"):
        try:
            return _linear_schedule(float(value[4:]))
        except ValueError as e:
            raise ValueError(f"{where}: {name} = {value!r}; allowed: a number or 'lin_<number>'") from e
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where}: {name} = {value!r}; allowed: a number or 'lin_<number>'")
    return float(value)


def _parse_normalize(value, where: str) -> dict | None:
    if isinstance(value, bool):
        return {"norm_obs": True, "norm_reward": True} if value else None
    if isinstance(value, str):
        try:
            value = ast.literal_eval(value)
        except (ValueError, SyntaxError) as e:
            raise ValueError(f"{where}: normalize = {value!r}; allowed: true/false or a dict string") from e
    if not isinstance(value, dict):
        raise ValueError(f"{where}: normalize = {value!r}; allowed: true/false or VecNormalize keywords")
    allowed = {"norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon", "gamma"}
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise ValueError(f"{where}: normalize has unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    return dict(value)


def _parse_env_wrapper(value, where: str) -> dict:
    """The keywords of the training-options wrapper in an entry's ``env_wrapper`` (rl-zoo3's format: a
    name, a {name: kwargs} mapping, or a list of one of them); {} when absent."""
    if value is None:
        return {}
    items = value if isinstance(value, list) else [value]
    allowed = f"a list with one {{{OPTIONS_WRAPPER}: {{key: value}}}}, keys {list(OPTION_KEYS)}"
    if len(items) != 1:
        raise ValueError(f"{where}: env_wrapper = {value!r}; allowed: {allowed}")
    item = items[0]
    name, kwargs = (item, {}) if isinstance(item, str) else (next(iter(item.items())) if len(item) == 1 else ("", {}))
    if name != OPTIONS_WRAPPER or not isinstance(kwargs, dict) or set(kwargs) - set(OPTION_KEYS):
        raise ValueError(f"{where}: env_wrapper = {value!r}; allowed: {allowed}")
    return dict(kwargs)


def resolve_options(config: TrainConfig, entry: dict, where: str) -> TrainingOptions:
    """The training options: the entry's ``env_wrapper`` keywords, the TrainConfig's fields over them."""
    kwargs = _parse_env_wrapper(entry.get("env_wrapper"), where)
    kwargs.update({k: getattr(config, k) for k in OPTION_KEYS if getattr(config, k) is not None})
    try:
        options = TrainingOptions(**kwargs)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from e
    if options != TrainingOptions() and config.agent != "ppo":
        raise ValueError(f"{where}: training options {options.as_dict()}; allowed: only for agent 'ppo'")
    gamma = entry.get("gamma", 0.99)
    if options.env_options()["shaping_gamma"] not in (None, gamma):
        logger.warning("%s: shaping_gamma %s differs from the agent's gamma %s", where, options.shaping_gamma, gamma)
    return options


def load_hyperparams(path, env_id: str) -> dict:
    """The entry ``env_id`` of the rl-zoo3-format YAML at ``path`` (a dict, as read)."""
    from ..files import MiB, read_text

    p = Path(path)
    text = read_text(p, "an rl-zoo3-format hyperparameter YAML", 4 * MiB)
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ValueError(f"{p} is not valid YAML: {e}") from e
    if not isinstance(doc, dict) or env_id not in doc or not isinstance(doc[env_id], dict):
        keys = sorted(doc) if isinstance(doc, dict) else []
        raise ValueError(f"{p} has no entry {env_id!r} (a mapping of hyperparameters); entries: {keys}")
    return dict(doc[env_id])


def resolve_hyperparams(config: TrainConfig) -> Hyperparams:
    """The YAML entry of ``config.env_id`` with ``config.hyperparams`` over it, then the fields of
    ``config`` over that: n_envs, timesteps, residual_scale; env options in the order YAML
    ``env_kwargs`` < ``wind``/``start``/``dispersions``/``truth`` < ``config.env_kwargs``."""
    where = f"{config.hyperparams_file} [{config.env_id}]"
    entry = load_hyperparams(config.hyperparams_file, config.env_id)
    entry.update(config.hyperparams)
    allowed = _ppo_arg_names() | set(ZOO_KEYS)
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown hyperparameter(s) {unknown}; allowed: {sorted(allowed)}")
    for k in ("env", "seed", "tensorboard_log", "device", "verbose", "_init_setup_model"):
        if k in entry:
            raise ValueError(f"{where}: {k!r} is set by train(), not by the hyperparameters")
    ppo = {k: v for k, v in entry.items() if k not in ZOO_KEYS}
    if "policy_kwargs" in ppo:
        ppo["policy_kwargs"] = parse_policy_kwargs(ppo["policy_kwargs"], where)
    for k in ("learning_rate", "clip_range"):
        if k in ppo:
            ppo[k] = _parse_schedule(k, ppo[k], where)
    n_envs = config.n_envs if config.n_envs is not None else entry.get("n_envs", 1)
    if not _is_int(n_envs) or not 1 <= n_envs <= MAX_ENVS:
        raise ValueError(f"{where}: n_envs = {n_envs!r}; allowed: an integer in [1, {MAX_ENVS}]")
    if config.design_envs >= n_envs:
        raise ValueError(
            f"design_envs = {config.design_envs} of n_envs = {n_envs}; allowed: fewer than n_envs (the others fly "
            "the truth model)"
        )
    n_timesteps = config.timesteps if config.timesteps is not None else entry.get("n_timesteps")
    if isinstance(n_timesteps, float) and n_timesteps.is_integer():
        n_timesteps = int(n_timesteps)
    if not _is_int(n_timesteps) or n_timesteps < 1:
        raise ValueError(f"{where}: n_timesteps = {n_timesteps!r}; allowed: an integer >= 1 (or pass timesteps)")
    policy = entry.get("policy", "MlpPolicy")
    normalize = _parse_normalize(entry.get("normalize", False), where)
    if normalize is not None:
        normalize.setdefault("gamma", float(ppo.get("gamma", 0.99)))  # rl-zoo3: match the agent's gamma
    if not isinstance(entry.get("env_kwargs") or {}, dict):
        raise ValueError(f"{where}: env_kwargs = {entry['env_kwargs']!r}; allowed: a mapping")
    env_kwargs = dict(entry.get("env_kwargs") or {})
    scale = env_kwargs.pop("residual_scale", None)
    if config.residual_scale is not None:
        scale = config.residual_scale
    if config.agent == "residual":
        scale = check_residual_scale(DEFAULT_RESIDUAL_SCALE if scale is None else scale)
    elif scale is not None:
        raise ValueError(f"{where}: residual_scale is set for agent 'ppo'; allowed: only for 'residual'")
    env_kwargs.update(wind=config.wind, start=config.start)
    if config.dispersions != "none":  # only when set, so that the runs made before it resume unchanged
        env_kwargs["dispersions"] = config.dispersions
    if config.truth != "rigid":  # likewise
        env_kwargs["truth"] = config.truth
    env_kwargs.update(config.env_kwargs)  # explicit env options win
    titan_env.EnvConfig.from_kwargs(None, **env_kwargs)  # validates names and values now, not in a worker
    return Hyperparams(
        entry=entry,
        n_envs=int(n_envs),
        n_timesteps=int(n_timesteps),
        policy=policy,
        normalize=normalize,
        env_kwargs=env_kwargs,
        residual_scale=scale,
        ppo_kwargs=ppo,
        options=resolve_options(config, entry, where),
    )


def parse_assignments(items, what: str) -> dict[str, Any]:
    """``["k=v", ...]`` -> ``{k: yaml(v)}`` (CLI overrides); a malformed item raises ValueError."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = str(item).partition("=")
        if not sep or not key:
            raise ValueError(f"{what} {item!r}; allowed: key=value")
        try:
            v = yaml.safe_load(value)
        except yaml.YAMLError as e:
            raise ValueError(f"{what} {item!r}: the value is not valid YAML: {e}") from e
        if isinstance(v, str):  # YAML 1.1 reads 1e-4 as a string
            try:
                v = float(v)
            except ValueError:
                pass
        out[key] = v
    return out


def plain_data(obj):
    """``obj`` with anything that YAML/JSON cannot hold as plain data written as its repr."""
    if isinstance(obj, dict):
        return {str(k): plain_data(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain_data(v) for v in obj]
    if obj is None or isinstance(obj, bool):
        return obj
    for t in (int, float, str):  # subclasses (TorchVersion, IntEnum...) as the plain type
        if isinstance(obj, t):
            return t(obj)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    return repr(obj)
