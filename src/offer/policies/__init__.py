"""Policies pi_theta(a|s): the interface (``base``), the paper's linear ones, flax MLPs."""

from offer.policies.base import Params, Policy, categorical_from_uniform
from offer.policies.linear import LinearGaussian, LinearPolicy, LinearSoftmax, scatter
from offer.policies.mlp import MLP, Discrete, Gaussian

__all__ = [
    "MLP",
    "Discrete",
    "Gaussian",
    "LinearGaussian",
    "LinearPolicy",
    "LinearSoftmax",
    "Params",
    "Policy",
    "categorical_from_uniform",
    "scatter",
]
