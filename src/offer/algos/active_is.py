"""Active importance sampling on z: the proposal fitted by cross-entropy, inside a mixture.

After Papini, Manganini, Metelli & Restelli, "Policy Gradient with Active Importance Sampling"
(RLC 2024; docs/design.md s.6): the trace of the weighted gradient's covariance is smallest
under f*(z) ∝ p(z) sqrt(E[||g_raw||^2 | z]), and the proposal is learned by cross-entropy,
psi <- argmax sum_i w_i ||g_i|| log f_psi(z_i), a weighted moment match in each family
(``weighted_fit``: a flag's or a categorical's weighted frequencies, a Normal's weighted mean
and variance, a Beta's method of moments), then projected (``envvars.project``). Sampling and
weights are OFFER's under the defensive mixture f_lam = lam p + (1 - lam) f_psi
(``core/defensive.py``): w = p / f_lam <= 1/lam and E_{f_lam}[w g] = E_p[g].

Where it departs from the source:

- It proposes environment variables z, not actions: the behavioural distribution is f_psi(z)
  and the policy's own trajectory distribution given z is left alone.
- There the whole trajectory is proposed and the cross-entropy target p(tau) ||g(tau)|| is the
  optimum itself. Here only z is proposed, so the optimum is p(z) sqrt(E[||g||^2 | z]) while
  the fit targets p(z) E[||g|| | z]; since E||g|| <= sqrt(E||g||^2) (Jensen), it gives less
  mass than f* to the z whose ||g|| varies most. The two agree when ||g|| is constant given z,
  or when its law given z is one law scaled.
- The fit is over every episode seen with exponential forgetting: with S the fit weights'
  running total, S <- (1 - rate) S + rate A for a batch of mean fit weight A, and the new psi
  matches the moments of (1 - rho) f_psi + rho (the batch, weighted), rho = rate A / S. So a
  batch of typical weight counts ``config.active_rate``, and one episode per batch (m = 1)
  still reaches f*: a batch's own normalised fit would ignore the weights at m = 1 and drift
  back to p. A ratio of averages over about 2 / rate batches, the fit hovers around its
  target, biased low where that window holds few of the episodes that carry the weight (m = 1,
  rate 0.1, an event drawn 8% of the time: f = 0.04 on average against f* = 0.09; rate 0.01
  or m = 8 reach it, tests/test_active_is.py). S is the proposal step's own state
  (``proposal_state``, checkpointed with the run); S = 0 (the start) gives the first batch the
  weight rate.
- The fitted f_psi is drawn from inside the defensive mixture (lam > 0 is required;
  ``Config`` refuses lam = 0), which bounds the weights however wrong the fit.

A batch whose fit weights are all zero (or not a number) keeps psi; S still ages.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

from offer.core.algorithm import register
from offer.core.defensive import log_f_defensive, sample_defensive, weights_defensive


class ActiveIS:
    """z ~ lam p + (1 - lam) f_psi, w = p / f_lam; f_psi fitted by cross-entropy to p ||g||."""

    name = "active-is"
    defaults: dict[str, Any] = {"defensive": 0.1}  # noqa: RUF012 - read only

    def psi_init(self, envvars: Any, config: Any) -> jax.Array:
        """OFFER's start: ``config.proposal_init`` for flags, floored at ``q_min``."""
        return envvars.psi_init(config.proposal_init, config.q_min)

    def proposal_state(self, optimizer: optax.GradientTransformation, psi: jax.Array) -> Any:
        """S, the fit weights' running total: 0 before the first batch."""
        return jnp.zeros((), jnp.float32)

    def sample(self, envvars: Any, config: Any, key: jax.Array, psi: jax.Array) -> jax.Array:
        """z ~ f_lam: from p with probability lam, else from f_psi."""
        return sample_defensive(envvars, key, psi, config.defensive)

    def log_q(self, envvars: Any, config: Any, psi: jax.Array, z: jax.Array) -> jax.Array:
        """log f_lam(z), the mixture ``sample`` draws from (f_psi at lam = 0)."""
        return log_f_defensive(envvars, psi, z, config.defensive)

    def weights(self, envvars: Any, config: Any, psi: jax.Array, trajs: Any) -> jax.Array:
        """w = p(z) / f_lam(z) <= 1/lam."""
        return weights_defensive(envvars, psi, trajs.z, config.defensive)

    def proposal_step(
        self,
        envvars: Any,
        config: Any,
        optimizer: optax.GradientTransformation,
        opt_state: optax.OptState,
        psi: jax.Array,
        z: jax.Array,
        w: jax.Array,
        g_sqnorm: jax.Array,
    ) -> tuple[jax.Array, optax.OptState]:
        """The batch's fit (weights w ||g_raw||) folded into the running fit, then projected;
        ``opt_state`` is S (``proposal_state``)."""
        del optimizer
        if envvars.psi_size == 0:
            return psi, opt_state
        rate = config.active_rate
        fit = w * jnp.sqrt(g_sqnorm)
        total = jnp.sum(fit)
        some = total > 0
        mass = total / fit.shape[0]
        seen = opt_state
        prior = jnp.where(seen > 0, seen, mass)
        new_total = jnp.where(some, (1.0 - rate) * prior + rate * mass, (1.0 - rate) * seen)
        share = jnp.where(some, rate * mass / jnp.where(some, new_total, 1.0), 0.0)
        weights = jnp.where(some, fit / jnp.where(some, total, 1.0), 0.0)
        fitted = envvars.project(envvars.weighted_fit(psi, z, weights, share), config.q_min)
        return jnp.where(some, fitted, psi), new_total


ACTIVE_IS = register(ActiveIS())
