"""Policies for TitanParafoil-v0: baselines, the SCvx expert and learned agents.

``load_policy(name, env)`` returns any registered policy (``available_policies()`` lists them).
Importing this package also registers the Gymnasium id ``TitanParafoilResidual-v0`` (the env seen by
the residual agent, :func:`agents.residual.make_residual_env`).

This package holds what flies. The machinery around it lives in subpackages that ``import agents``
does not load: ``agents.training`` (train.py) and ``agents.evaluation`` (evaluate.py);
``agents.demo`` flies one episode and plots it. ``make_residual_ppo`` and ``warm_up_critic`` are
still importable from here (from ``agents.training.residual_ppo``, on first use).
"""

from gymnasium.envs.registration import register as _register_env
from gymnasium.envs.registration import registry as _env_registry

from .learned import LearnedPolicy, LearnedResidualPolicy, load_ppo, load_residual
from .registry import available_policies, load_policy, register_policy
from .residual import RESIDUAL_ENV_ID, ResidualWrapper, make_residual_env
from .unguided import UnguidedPolicy

register_policy("unguided", lambda env, **kw: UnguidedPolicy(env, **kw))
register_policy(
    "homing", lambda env, **kw: __import__("agents.homing", fromlist=["HomingPolicy"]).HomingPolicy(env, **kw)
)
register_policy("expert", lambda env, **kw: __import__("agents.expert", fromlist=["SCvxExpert"]).SCvxExpert(env, **kw))
# the expert that identifies the aerodynamic coefficients online (deployable: it reads only the flight)
register_policy(
    "expert-identify",
    lambda env, **kw: __import__("agents.expert", fromlist=["SCvxExpert"]).SCvxExpert(
        env, **({"identify": "all", "measurement_std": (1e-3, 1e-2, 1e-3)} | kw)
    ),
)
# an analysis bound, not a deployable policy: the expert told the simulator's true wind
register_policy(
    "expert-true-wind",
    lambda env, **kw: __import__("agents.expert", fromlist=["TrueWindExpert"]).TrueWindExpert(env, **kw),
)
register_policy(
    "expert-true-model",
    lambda env, **kw: __import__("agents.bounds", fromlist=["TrueModelExpert"]).TrueModelExpert(env, **kw),
)
register_policy("ppo", lambda env, **kw: load_ppo(env, **kw))
register_policy("residual", lambda env, **kw: load_residual(env, **kw))

if RESIDUAL_ENV_ID not in _env_registry:
    _register_env(id=RESIDUAL_ENV_ID, entry_point="agents.residual:make_residual_env")

_TRAINING_NAMES = ("make_residual_ppo", "warm_up_critic")


def __getattr__(name: str):
    if name in _TRAINING_NAMES:
        from .training import residual_ppo

        return getattr(residual_ppo, name)
    raise AttributeError(f"module 'agents' has no attribute {name!r}")


__all__ = [
    "available_policies",
    "load_policy",
    "register_policy",
    "UnguidedPolicy",
    "LearnedPolicy",
    "LearnedResidualPolicy",
    "RESIDUAL_ENV_ID",
    "ResidualWrapper",
    "load_ppo",
    "load_residual",
    "make_residual_env",
    "make_residual_ppo",
    "warm_up_critic",
]
