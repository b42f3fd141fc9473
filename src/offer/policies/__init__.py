"""Policies pi_theta(a|s): the interface (``base``), the paper's linear ones, flax MLPs,
the residual network on a linear controller, and tanh squashing."""

from offer.policies.base import Params, Policy, categorical_from_uniform
from offer.policies.linear import LinearGaussian, LinearPolicy, LinearSoftmax, scatter
from offer.policies.mlp import MLP, Discrete, Gaussian
from offer.policies.residual import Residual
from offer.policies.squashed import Squashed

__all__ = [
    "MLP",
    "Discrete",
    "Gaussian",
    "LinearGaussian",
    "LinearPolicy",
    "LinearSoftmax",
    "Params",
    "Policy",
    "Residual",
    "Squashed",
    "categorical_from_uniform",
    "scatter",
]
