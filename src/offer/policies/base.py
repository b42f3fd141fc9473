"""The policy interface of Alg. 3 and Alg. 4 over parameter pytrees, with autodiff defaults.

A policy maps a state's features ``(idx, val)`` (``features.py``) to a distribution over
actions. Its noise for an episode is one draw from the episode's key (``noise``); a policy
whose noise is one uniform per step can also give any block of steps of that draw alone
(``noise_block``), so the rollout draws only the blocks it steps. It then acts
deterministically given the noise of a step (``act``), which returns the action and the
distribution's parameters at that state (``dist``: probabilities, or the mean), as a
trajectory stores them. Its parameters ``params`` (the paper's theta) may be any pytree.

Alg. 4 needs three sums over a trajectory's steps, each weighted by a coefficient per step
(zero on padding): ``score`` (sum_t c_t grad log pi(a_t|s_t), the gradient of line 7),
``fisher`` (sum_t c_t (grad log pi(a_t|s_t))^2 elementwise, the curvature that works for any
policy, docs/design.md s.10) and ``hessian`` (sum_t c_t diag hess log pi(a_t|s_t), the paper's
curvature, where a policy has it in closed form). A subclass gives ``init``, ``noise``, ``act``
and ``log_prob``; ``score`` and ``fisher`` then come from ``jax.grad``, and a subclass may
replace them with faster exact forms (the linear policies' sparse rows, the MLP's per-layer
products).
"""

from __future__ import annotations

from typing import Any, ClassVar

import jax
import jax.numpy as jnp
from jax.extend.random import threefry2x32_p

Params = Any  # a pytree of arrays
FISHER_CHUNK = 25  # steps whose per-step gradients ``Policy.fisher`` holds at once


def categorical_from_uniform(pi: jax.Array, u: jax.Array) -> jax.Array:
    """The action whose interval of pi's CDF contains the uniform u (exact categorical sampling)."""
    return jnp.sum(u > jnp.cumsum(pi)[:-1]).astype(jnp.int32)


def uniform_block(key: jax.Array, start: jax.Array | int, steps: int) -> jax.Array | None:
    """``jax.random.uniform(key, (n,))[start:start + steps]``, drawn alone, bit for bit.

    That holds for any n that covers the block under JAX's default generator, the partitionable
    threefry, which hashes element i from counter i alone, with float32 uniforms; elsewhere
    (another generator, a typed key, x64) the answer is None (tests/test_policies.py).
    """
    reproducible = (
        not jax.config.jax_enable_x64
        and getattr(jax.config, "jax_threefry_partitionable", True)
        and getattr(jax.config, "jax_default_prng_impl", "threefry2x32") == "threefry2x32"
        and key.dtype == jnp.uint32
        and key.shape == (2,)
    )
    if not reproducible:
        return None
    counter = (start + jnp.arange(steps)).astype(jnp.uint32)
    high, low = threefry2x32_p.bind(key[0], key[1], jnp.zeros_like(counter), counter)
    mantissa = ((high ^ low) >> 9) | jnp.uint32(0x3F800000)  # 23 random bits in [1, 2)
    return jnp.maximum(0.0, jax.lax.bitcast_convert_type(mantissa, jnp.float32) - 1.0)


def zeros_like_tree(tree: Params) -> Params:
    """A pytree of zeros shaped like ``tree``."""
    return jax.tree.map(jnp.zeros_like, tree)


class Policy:
    """What the rollout and Alg. 4 need of a policy; subclass it to bring your own.

    ``dim`` is the number of features it reads (the features' ``dim``), ``n_actions`` the
    number of discrete actions or of continuous action dimensions. ``exact_hessian`` says
    whether ``hessian`` exists (``curvature="hessian"``), ``discrete`` whether the actions are
    discrete.
    """

    dim: int
    n_actions: int
    exact_hessian: ClassVar[bool] = False
    discrete: ClassVar[bool] = False  # True for a policy with discrete actions

    def init(self, key: jax.Array) -> Params:
        """The initial parameters."""
        raise NotImplementedError

    def noise(self, key: jax.Array, steps: int) -> jax.Array:
        """The policy's randomness for ``steps`` steps (a leading axis of steps)."""
        raise NotImplementedError

    def noise_block(self, key: jax.Array, start: jax.Array | int, steps: int) -> jax.Array | None:
        """``noise(key, n)[start:start + steps]`` drawn alone with the same numbers, or None.

        None (the default) makes the rollout draw ``noise`` for the whole episode up front. A
        subclass that changes ``noise`` must change this too.
        """
        return None

    def act(self, params: Params, idx: jax.Array, val: jax.Array, noise: jax.Array):
        """a ~ pi(.|s) given the step's noise; returns the action and the distribution's
        parameters (probabilities, or the mean)."""
        raise NotImplementedError

    def log_prob(self, params: Params, idx: jax.Array, val: jax.Array, action: jax.Array):
        """log pi(a|s)."""
        raise NotImplementedError

    def env_action(self, action: jax.Array) -> jax.Array:
        """What the environment receives for a stored action: the action itself, by default
        (``Squashed`` maps its Gaussian sample into the bounds)."""
        return action

    def score(self, params: Params, traj: Any, coef: jax.Array) -> Params:
        """sum_t coef_t grad log pi(a_t|s_t) (Alg. 4 line 7 with coef_t = gamma^t u_t)."""

        def total(p: Params) -> jax.Array:
            steps = jax.vmap(self.log_prob, (None, 0, 0, 0))(p, traj.idx, traj.val, traj.action)
            return jnp.sum(coef * steps)

        return jax.grad(total)(params)

    def fisher(self, params: Params, traj: Any, coef: jax.Array) -> Params:
        """sum_t coef_t (grad log pi(a_t|s_t))^2 elementwise (the Fisher curvature, s.10).

        Per-step gradients are formed ``FISHER_CHUNK`` steps at a time, so memory is
        ``FISHER_CHUNK`` copies of ``params`` whatever the episode's length.
        """
        per_step = jax.vmap(jax.grad(self.log_prob), (None, 0, 0, 0))
        steps = coef.shape[0]
        size = min(FISHER_CHUNK, steps)
        n = -(-steps // size)

        def chunked(x: jax.Array) -> jax.Array:
            pad = [(0, n * size - steps)] + [(0, 0)] * (x.ndim - 1)
            return jnp.pad(x, pad).reshape(n, size, *x.shape[1:])

        xs = jax.tree.map(chunked, (traj.idx, traj.val, traj.action, coef))

        def body(acc: Params, chunk: tuple) -> tuple[Params, None]:
            idx, val, action, c = chunk
            grads = per_step(params, idx, val, action)
            return jax.tree.map(lambda s, g: s + jnp.tensordot(c, g**2, axes=1), acc, grads), None

        return jax.lax.scan(body, zeros_like_tree(params), xs)[0]

    def score_and_fisher(
        self, params: Params, traj: Any, coef_g: jax.Array, coef_h: jax.Array
    ) -> tuple[Params, Params]:
        """``score`` with ``coef_g`` and ``fisher`` with ``coef_h`` (a subclass may share work)."""
        return self.score(params, traj, coef_g), self.fisher(params, traj, coef_h)

    def hessian(self, params: Params, traj: Any, coef: jax.Array) -> Params:
        """sum_t coef_t diag hess log pi(a_t|s_t), for policies with a closed form."""
        raise NotImplementedError(
            f"{type(self).__name__} has no closed-form Hessian diagonal; use curvature='fisher'"
        )

    def update(self, params: Params, trajs: Any) -> Params:
        """Statistics kept besides the learned parameters, after a batch (none by default)."""
        return params

    def explored(self, params: Params) -> Params:
        """Which leaves of ``params`` are learned (True) rather than statistics that ``update``
        keeps (False): what PGPE perturbs. Every leaf by default."""
        return jax.tree.map(lambda _: True, params)

    def describe(self) -> dict[str, Any]:
        """The policy's kind and architecture, for config.json."""
        return {"kind": type(self).__name__, "dim": int(self.dim), "n_actions": int(self.n_actions)}
