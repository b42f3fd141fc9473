"""The paper's learner: a critic (Alg. 1 or 2) and the weighted primary step of Alg. 4.

Every episode follows theta, with the policy's own noise on every action; the step is
``primary.step`` on the weighted mean of the episodes' g_raw = sum_t gamma^t grad log pi u_t
(and of their curvature H for Newton), and Alg. 5 gets each episode's ||g_raw||^2. This is the
default learner of every sampler, and ``learner="paper"`` gives the numbers of the package before
learners were an axis (tests/test_regression.py).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from offer.core.critics import make_critic
from offer.core.learner import Learning, Step, register, squared_norms, weighted_mean
from offer.core.primary import gradient_and_hessian, make_primary
from offer.core.rollout import Trajectory
from offer.policies import Params, Policy


class Paper:
    """Algs. 1, 2 and 4 of the paper on a weighted batch of m trajectories."""

    name = "paper"
    spread = 1
    defaults: dict[str, Any] = {}  # noqa: RUF012 - read only
    batched = False  # m = 1 episode per iteration, as in the paper

    def policy(self, policy: Policy) -> Policy:
        """The task's policy, as it is."""
        return policy

    def build(self, task: Any, config: Any) -> Learning:
        """The critic and the primary step of ``config`` on ``task``'s policy."""
        envvars, policy = task.envvars, task.policy
        critic = make_critic(config, envvars.n_strata, task.env.max_steps, policy.dim)
        primary = make_primary(config, policy)

        def init(theta: Params) -> tuple[Any, Any]:
            return primary.init(theta), critic.init()

        def learn(
            theta: Params,
            primary_state: Any,
            critic_state: Any,
            trajs: Trajectory,
            w: jax.Array,
            keys: jax.Array,
        ) -> Step:
            """Alg. 4 on a batch of m trajectories with weights w (Alg. 4 lines 7-11)."""
            strata = jax.vmap(envvars.stratum_index)(trajs.z)
            u, q, critic_state = critic.advantages(critic_state, trajs, strata)
            g_raw, h_raw = jax.vmap(gradient_and_hessian, (None, None, 0, 0, 0, None, None))(
                policy, theta, trajs, u, q, config.gamma, primary.curvature
            )
            g = weighted_mean(w, g_raw)
            h = None if h_raw is None else weighted_mean(w, h_raw)
            primary_state, d_theta = primary.step(primary_state, g, h)
            theta = jax.tree.map(jnp.add, theta, d_theta)
            return Step(
                policy.update(theta, trajs),
                primary_state,
                critic_state,
                trajs.z,
                w,
                squared_norms(g_raw),
            )

        return Learning(init, None, learn)


PAPER = register(Paper())
