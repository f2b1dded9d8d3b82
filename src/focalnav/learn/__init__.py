"""focalnav.learn: small networks and their trainers (layrecnet-style recurrent nets, trainbr, Adam)."""

from focalnav.learn.adam import AdamResult, train_adam
from focalnav.learn.recurrent import (
    LayerRecurrentNet,
    StepOperations,
    n_params_for,
    nguyen_widrow,
    phase_lead,
    step_operations,
    trim_inputs,
)
from focalnav.learn.trainbr import (
    LinearBRResult,
    TrainResult,
    bayesian_linear_regression,
    jacobian_through_time,
    normal_equations,
    trainbr,
)

__all__ = [
    "AdamResult",
    "LayerRecurrentNet",
    "LinearBRResult",
    "StepOperations",
    "TrainResult",
    "bayesian_linear_regression",
    "jacobian_through_time",
    "n_params_for",
    "nguyen_widrow",
    "normal_equations",
    "phase_lead",
    "step_operations",
    "train_adam",
    "trainbr",
    "trim_inputs",
]
