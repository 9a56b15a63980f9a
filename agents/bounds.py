"""Analysis bounds: the SCvx expert told hidden truth it cannot have in flight. Not policies to deploy.

``expert-true-model`` (:class:`TrueModelExpert`): the expert planning, tracking and estimating the
wind on the model the simulator flies (``env.unwrapped.true_model``, the per-episode draw of the
``dispersions`` option) instead of the nominal one (``env.unwrapped.model``). Without dispersions the
two are the same model and it flies exactly as the expert does. Under dispersions, the gap between
``expert`` and ``expert-true-model`` on the same seeds is the part of the expert's miss that comes
from flying a vehicle it does not know (``evaluate.py --dispersions titan``).
"""

from __future__ import annotations

import numpy as np

from agents.expert import SCvxExpert, simulator_env
from titan_physics.multibody import MB_Q1, MB_STATE_DIM, MB_W1


class _TrueModelView:
    """The env with ``model`` replaced by the simulator's true model (every other attribute the env's)."""

    def __init__(self, env) -> None:
        self._env = env

    @property
    def model(self):
        return self._env.true_model

    def __getattr__(self, name: str):
        return getattr(self._env, name)


class TrueModelExpert(SCvxExpert):
    """The SCvx expert on the simulator's true (dispersed) model: an analysis bound, **not a policy
    to deploy** (it reads hidden state; ``load_policy("expert-true-model", env)``).

    Everything else is the expert's: the same settings, plans, re-plans, tracking and wind filter,
    which all read the model through ``_base()``. The planner is rebuilt whenever the true model
    changes, i.e. every dispersed episode. ``env`` must be the TitanParafoil env itself or a wrapper
    of it (``env.unwrapped`` is read).
    """

    def __init__(self, env, *args, **kwargs) -> None:
        base = simulator_env(env, "TrueModelExpert", "model")
        super().__init__(env, *args, **kwargs)
        self._view = _TrueModelView(base)

    def _base(self):
        return self._view


class CanopyAttitudeExpert(SCvxExpert):
    """The SCvx expert whose measured attitude and body rates are the canopy's (``MB_Q1``, ``MB_W1``
    of ``env.unwrapped.truth_state``, the current ones, without the navigation's latency or noise)
    instead of the payload's: an analysis bound, **not a policy to deploy** (it reads hidden state;
    ``load_policy("expert-canopy-attitude", env)``). The position, velocity and brakes are the
    observation's. In a rigid world (no multibody truth) it is the expert. One episode at a time
    (the single env's truth is read)."""

    def __init__(self, env, *args, **kwargs) -> None:
        self._sim = simulator_env(env, "CanopyAttitudeExpert", "canopy attitude")
        super().__init__(env, *args, **kwargs)

    def _measured_state(self, i: int, obs: np.ndarray) -> np.ndarray:
        x = super()._measured_state(i, obs)
        truth = self._sim.truth_state
        if truth.shape[0] != MB_STATE_DIM:
            return x
        if i != 0:
            raise ValueError("CanopyAttitudeExpert flies one episode at a time (the single env's truth); got a batch")
        x = np.array(x, dtype=float)
        x[6:10], x[10:13] = truth[MB_Q1], truth[MB_W1]
        return x
