"""EPOpt-eps (Rajeswaran, Ghotra, Ravindran & Levine, ICLR 2017): policy gradient on the worst
eps of each batch: EPOpt's surrogate for the gradient of CVaR_eps of the episode's penalty under
p (with a critic fitted on all N episodes rather than the tail's VaR as baseline, the step is not
an unbiased estimate of that gradient, Tamar et al. 2015; as in EPOpt's own code).

Each iteration draws N = ``config.batch_size`` episodes with z ~ p (psi is p's parameters and is
never updated) and keeps the k = floor(eps N) with the highest episode penalties,
eps = ``config.epopt_epsilon``. The shared loop's gradient is ``weighted_mean(w, g_raw)`` =
(1/N) sum_j w_j g_j (``core/train.py``), so a kept episode has w = N/k and the rest w = 0: the
step follows the mean of the kept episodes' g_raw (Newton's curvature estimate too). When
k = N the weights are the constant 1, so that the program is pg's and eps = 1 gives pg's numbers
exactly (a computed weight of 1 is the same in exact arithmetic, but XLA then compiles w g_raw
otherwise and theta drifts from pg's by a few ulps).

Decisions, and where this departs from the paper:

- k = floor(eps N), exactly k kept. The paper keeps the episodes at or beyond the eps
  percentile, which with ties may be more; ``Config`` refuses eps N < 1, so k >= 1 (eps N is
  rounded to 9 decimals first, so that 0.29 x 100 keeps 29, not 28).
- The ranking is by the undiscounted episode penalty sum_t penalty_t mask_t, whatever
  ``config.gamma``: the quantity made robust is the episode's total penalty, the one the
  evaluation reports (and ranks for its CVaR); gamma only shapes the gradient estimator.
- Ties at the cut go to the lower episode index (a stable sort of the negated penalties); a NaN
  penalty sorts last, so such an episode is kept only when fewer than k others are finite.
- The baseline is the shared critic, fitted on all N episodes every iteration (as the paper's
  code fits its baseline on all N), not a value function fitted on the kept ones; there is no
  TRPO step: the primary step is this package's (Alg. 4).
- No warm-up: the paper runs eps = 1 (plain policy gradient) for its first 100 iterations; here
  eps is fixed from the start, so every step is CVaR_eps's (a warm-up would need a schedule on
  ``epopt_epsilon``, which ``Config`` does not have).
- No source-domain adaptation: p stays the task's, as in the paper's EPOpt-eps without it.
- N = 20 by default (``defaults``): with eps = 0.1 that keeps 2 episodes per iteration, the
  smallest batch that keeps more than one. The paper used far larger batches for its neural
  network policies (TRPO); a small N keeps a run's episode budget to many steps, and
  ``batch_size`` sets a larger one.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import optax

from offer.core.algorithm import register


def kept_count(batch_size: int, epsilon: float) -> int:
    """k = floor(eps N) (eps N rounded to 9 decimals first), between 1 and N."""
    return min(batch_size, max(1, math.floor(round(batch_size * epsilon, 9))))


def episode_penalties(trajs: Any) -> jax.Array:
    """Each episode's undiscounted total penalty sum_t penalty_t mask_t (a leading axis m)."""
    return jnp.sum(trajs.penalty * trajs.mask, axis=-1)


def worst_episodes(penalties: jax.Array, k: int) -> jax.Array:
    """True for the k highest penalties of a batch; ties go to the lower index, NaN sorts last."""
    order = jnp.argsort(-penalties, stable=True)
    return jnp.zeros(penalties.shape, bool).at[order[:k]].set(True)


def cvar_weights(penalties: jax.Array, k: int) -> jax.Array:
    """N/k on the k worst episodes and 0 elsewhere, so that the mean of w g is theirs."""
    n = penalties.shape[0]
    return jnp.where(worst_episodes(penalties, k), jnp.float32(n / k), jnp.float32(0.0))


class EPOpt:
    """EPOpt-eps: z ~ p, and only the worst eps of each batch's episodes in the gradient."""

    name = "epopt"
    defaults: dict[str, Any] = {"batch_size": 20}  # noqa: RUF012 - read only

    def psi_init(self, envvars: Any, config: Any) -> jax.Array:
        """The proposal is p itself."""
        return envvars.psi_true()

    def proposal_state(self, optimizer: optax.GradientTransformation, psi: jax.Array) -> Any:
        """Adam's state, never stepped (z ~ p throughout)."""
        return optimizer.init(psi)

    def sample(self, envvars: Any, config: Any, key: jax.Array, psi: jax.Array) -> jax.Array:
        """z ~ p, drawn as ``pg`` draws it (the same keys give the same z)."""
        return envvars.sample_f(key, psi)

    def log_q(self, envvars: Any, config: Any, psi: jax.Array, z: jax.Array) -> jax.Array:
        """log f_psi(z), the distribution ``sample`` draws from."""
        return envvars.log_f(psi, z)

    def weights(self, envvars: Any, config: Any, psi: jax.Array, trajs: Any) -> jax.Array:
        """N/k for the k = floor(eps N) episodes of highest penalty, 0 for the others."""
        n = trajs.z.shape[0]
        k = kept_count(n, config.epopt_epsilon)
        if k == n:  # every episode kept, weight 1: pg's very program (see ``EPOpt``)
            return jnp.ones(n, jnp.float32)
        return cvar_weights(episode_penalties(trajs), k)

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
        """f stays p."""
        return psi, opt_state


EPOPT = register(EPOpt())
