"""Policies by name: ``load_policy(name, env)`` returns an object with SB3's ``predict``.

Every policy follows SB3's interface, ``predict(obs, state=None, episode_start=None,
deterministic=True) -> (action, state)``, on a single observation (shape (n,)) or a batch
(shape (k, n)), and may offer ``reset()`` to start a new episode. Policies register a factory
``factory(env, **kwargs) -> policy`` with :func:`register_policy`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np


class Policy(Protocol):
    def predict(
        self, observation: np.ndarray, state=None, episode_start=None, deterministic: bool = True
    ) -> tuple[np.ndarray, object]: ...


_FACTORIES: dict[str, Callable[..., Policy]] = {}


def register_policy(name: str, factory: Callable[..., Policy]) -> None:
    """Make ``load_policy(name, env, **kwargs)`` call ``factory(env, **kwargs)``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"policy name = {name!r}; allowed: a non-empty string")
    _FACTORIES[name] = factory


def available_policies() -> list[str]:
    return sorted(_FACTORIES)


def load_policy(name: str, env, **kwargs) -> Policy:
    """The policy registered as ``name``, bound to ``env`` (a TitanParafoil env or a vector env)."""
    if name not in _FACTORIES:
        raise ValueError(f"policy {name!r} is unknown; allowed: {available_policies()}")
    return _FACTORIES[name](env, **kwargs)
