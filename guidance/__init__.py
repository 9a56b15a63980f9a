"""Optimal guidance: a generic SCvx engine and the problems it solves."""

from guidance.discretize import Discretization, control_at, discretize, propagate
from guidance.scvx import (
    IterationRecord,
    JacobianCheck,
    Scaling,
    SCvxError,
    SCvxProblem,
    SCvxResult,
    SCvxSettings,
    SCvxSolver,
    SolveStatus,
    check_jacobians,
)

__all__ = [
    "Discretization",
    "control_at",
    "discretize",
    "propagate",
    "IterationRecord",
    "JacobianCheck",
    "Scaling",
    "SCvxError",
    "SCvxProblem",
    "SCvxResult",
    "SCvxSettings",
    "SCvxSolver",
    "SolveStatus",
    "check_jacobians",
]
