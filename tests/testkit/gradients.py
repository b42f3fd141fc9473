"""One episode's REINFORCE gradient and returns-to-go (Alg. 1 with Alg. 4 line 7, no weight),
for the unbiasedness checks of the weighted gradient."""

import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from offer.core.critics import critic_reinforce
from offer.core.primary import gradient_and_hessian
from offer.core.rollout import rollout


def episode_gradient(task, theta, baseline, key, z):
    """sum_t grad log pi(a_t|s_t) (R_t - b_t) of one episode at z, flattened (gamma = 1)."""
    traj = rollout(key, task, theta, z)
    u, q = critic_reinforce(traj, baseline[task.envvars.stratum_index(z)], 1.0)
    return ravel_pytree(gradient_and_hessian(task.policy, theta, traj, u, q, 1.0, None)[0])[0]


def returns_to_go(task, theta, key, z):
    """The returns-to-go R_t of one episode at z (the baselines' pilot estimates)."""
    traj = rollout(key, task, theta, z)
    return critic_reinforce(traj, jnp.zeros(traj.mask.shape), 1.0)[1]
