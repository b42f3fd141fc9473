"""Distributions over environment variables: the true p and the proposal f_psi.

See docs/design.md s.1 (the importance weight) and s.4.3 (keeping f > 0).

An episode's environment variables ``z`` are drawn once at reset. The true distribution ``p`` is
what deployment sees; the proposal ``f_psi`` is what the simulator samples from during training.
A task's variables are a ``Product`` of named families, each in its own module:

- ``Bernoulli(p)``: a flag; the proposal is one logit.
- ``Categorical(probs)``: one of K values; the proposal is K logits.
- ``Normal(mean, std, shape=())``: a diagonal Normal; the proposal has a learned mean and log std.
- ``Beta(a, b, low=0, high=1)``: a variable that lives in an interval; the proposal is a Beta
  with learned log a and log b.
- ``Uncontrolled(v)``: any of these drawn from p only (no proposal is learned for it).

Each family owns log p, log f_psi, its gradient, sampling, the projection that keeps w = p/f
bounded, its strata for evaluation and what is reported. ``Product`` lays the families' z and psi
end to end as flat vectors, so the primary and secondary optimisations see one z and one psi.
"""

from offer.envvars.base import MAX_STRATA, importance_weight, logit
from offer.envvars.bernoulli import Bernoulli
from offer.envvars.beta import Beta
from offer.envvars.categorical import Categorical
from offer.envvars.normal import Normal
from offer.envvars.product import Product
from offer.envvars.uncontrolled import Uncontrolled

__all__ = [
    "MAX_STRATA",
    "Bernoulli",
    "Beta",
    "Categorical",
    "Normal",
    "Product",
    "Uncontrolled",
    "importance_weight",
    "logit",
]
