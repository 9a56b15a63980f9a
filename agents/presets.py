"""The named policies: one table of builders and typed settings (``load_policy(name, env, **options)``).

Each name is a :class:`~agents.registry.PolicySpec`: the policy's class (or loader) and its settings, a
frozen dataclass instance. Options given to ``load_policy`` or ``evaluate.py --variant`` replace
fields of these presets, checked against the dataclass (``agents.registry.policy_options``).

====================== ===================== ===========================================================
name                   settings              what flies
====================== ===================== ===========================================================
unguided               ``NoSettings``        brakes released (``agents.unguided``)
homing                 ``HomingParams``      the landing-pattern law (``agents.homing``)
expert                 ``ExpertSettings``    the SCvx expert (``agents.expert``)
expert-identify        ``ExpertSettings``    the expert identifying every aerodynamic coefficient online
                                             (deployable: it reads only the flight)
expert-true-wind       ``ExpertSettings``    analysis bound: the expert told the true wind
expert-true-model      ``ExpertSettings``    analysis bound: the expert on the true (dispersed) model
expert-canopy-attitude ``ExpertSettings``    analysis bound: the expert told the canopy's attitude and
                                             rates in a multibody world (``agents.bounds``)
ppo                    ``SavedAgent``        the saved PPO agent (``models/ppo/``)
residual               ``SavedResidual``     the saved residual agent on its prior (``models/residual/``)
====================== ===================== ===========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

from .expert.settings import ExpertSettings
from .homing import HomingParams
from .learned import SavedAgent, SavedResidual
from .registry import PolicySpec


@dataclass(frozen=True)
class NoSettings:
    """The settings of a policy that takes no options."""


#: The expert's named settings. "expert-identify" estimates the multipliers of every aerodynamic
#: coefficient with the filter (``identify="all"``, prior ``IDENTIFICATION_PRIORS["titan"]``), with
#: the measurement noise it was evaluated with (docs/results/identify_dispersions_paper_grid).
EXPERT_PRESETS = {
    "expert": ExpertSettings(),
    "expert-identify": ExpertSettings(identify="all", measurement_std=(1e-3, 1e-2, 1e-3), innovation_gate=100.0),
    "expert-true-wind": ExpertSettings(),
    "expert-true-model": ExpertSettings(),
    "expert-canopy-attitude": ExpertSettings(payload_attitude="measured"),
}


POLICIES = {
    "unguided": PolicySpec("agents.unguided:UnguidedPolicy", NoSettings()),
    "homing": PolicySpec("agents.homing:HomingPolicy", HomingParams()),
    "expert": PolicySpec("agents.expert:SCvxExpert", EXPERT_PRESETS["expert"]),
    "expert-identify": PolicySpec("agents.expert:SCvxExpert", EXPERT_PRESETS["expert-identify"]),
    "expert-true-wind": PolicySpec("agents.expert:TrueWindExpert", EXPERT_PRESETS["expert-true-wind"]),
    "expert-true-model": PolicySpec("agents.bounds:TrueModelExpert", EXPERT_PRESETS["expert-true-model"]),
    "expert-canopy-attitude": PolicySpec(
        "agents.bounds:CanopyAttitudeExpert", EXPERT_PRESETS["expert-canopy-attitude"]
    ),
    "ppo": PolicySpec("agents.learned:ppo_from_settings", SavedAgent()),
    "residual": PolicySpec("agents.learned:residual_from_settings", SavedResidual()),
}
