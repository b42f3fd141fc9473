"""The JAX core computes the same updates as the slow, obvious NumPy reference (Algs. 1, 4, 5)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import offer
from offer.core.rollout import rollout
from offer.core.train import make_train
from offer.studies import reference


def _to_reference(traj, j):
    """Batch element j of a JAX trajectory as the reference's lists (steps taken only)."""
    n = int(np.asarray(traj.mask[j]).sum())
    return reference.ReferenceTrajectory(
        tiles=np.asarray(traj.idx[j, :n]).tolist(),
        actions=np.asarray(traj.action[j, :n]).tolist(),
        penalties=np.asarray(traj.penalty[j, :n], np.float64).tolist(),
        z=np.asarray(traj.z[j]),
    )


# one case in the default suite, the rest in the slow suite
# (issue 41: the default suite's four minutes)
@pytest.mark.parametrize(
    "task_name,changes",
    [
        ("mountain-car-unaliased", {"algo": "offer"}),
        pytest.param(
            "mountain-car-aliased",
            {"algo": "offer", "batch_size": 2, "gamma": 0.99},
            marks=pytest.mark.slow,
        ),
        pytest.param(  # the slow suite: three of the six cases (docs/testing.md)
            "mountain-car-aliased",
            {"algo": "pg", "alpha_schedule": "robbins-monro", "alpha_tau": 3.0},
            marks=pytest.mark.slow,
        ),
        pytest.param(
            "mountain-car-unaliased",
            {"algo": "offer", "critic": "ac", "batch_size": 2},
            marks=pytest.mark.slow,
        ),
        pytest.param(
            "mountain-car-unaliased", {"algo": "offer", "damping": 0.0}, marks=pytest.mark.slow
        ),
        pytest.param(
            "mountain-car-aliased",
            {"algo": "pg", "critic": "ac", "gamma": 0.95, "critic_lambda": 0.5},
            marks=pytest.mark.slow,
        ),
    ],
)
def test_updates_equal_reference(task_name, changes):
    task = offer.make(task_name)
    config = offer.Config().replace(**changes)
    trainer = make_train(task, config)
    learn = jax.jit(trainer.learn)
    state = trainer.init(jax.random.PRNGKey(0))
    ref = reference.init_state(task, config)
    m = config.batch_size
    batch_rollout = jax.jit(jax.vmap(rollout, (0, None, None, 0)), static_argnums=1)
    steps = 0
    for update in range(6):
        # alternate the events so that both strata, and their baselines, are exercised
        z = jnp.asarray([[float((update + j) % 2)] for j in range(m)])
        keys = jax.random.split(jax.random.PRNGKey(100 + update), m)
        trajs = batch_rollout(keys, task, state.theta, z)
        ref = reference.learn(ref, task, config, [_to_reference(trajs, j) for j in range(m)])
        state = learn(state, trajs, keys)
        assert np.all(np.isfinite(state.theta))  # never-visited features step by 0, not 0/0
        scale = np.abs(ref.theta).max()
        np.testing.assert_allclose(state.theta, ref.theta, rtol=2e-4, atol=2e-5 * scale)
        np.testing.assert_allclose(
            state.primary.h_mean, ref.h_mean, rtol=2e-4, atol=1e-5 * np.abs(ref.h_mean).max()
        )
        np.testing.assert_allclose(state.psi, ref.psi, rtol=1e-4, atol=1e-5)
        if config.critic == "reinforce":
            np.testing.assert_allclose(state.critic.value, ref.baseline, rtol=1e-5, atol=1e-2)
        else:
            np.testing.assert_allclose(
                state.critic, ref.critic_w, rtol=1e-4, atol=1e-4 * np.abs(ref.critic_w).max()
            )
        steps += sum(len(_to_reference(trajs, j).actions) for j in range(m))
        assert int(state.env_steps) == steps
