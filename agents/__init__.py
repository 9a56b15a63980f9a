"""Policies for TitanParafoil-v0: baselines, the SCvx expert and learned agents.

``load_policy(name, env)`` returns any registered policy (``available_policies()`` lists them).
"""

from .registry import available_policies, load_policy, register_policy
from .unguided import UnguidedPolicy

register_policy("unguided", lambda env, **kw: UnguidedPolicy(env, **kw))

__all__ = ["available_policies", "load_policy", "register_policy", "UnguidedPolicy"]
