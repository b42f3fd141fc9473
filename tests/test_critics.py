"""Critics: Alg. 2's TD(lambda) converges to a chain MDP's known value function; Alg. 1 returns."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from offer.core.critics import critic_ac, critic_reinforce, returns_to_go
from offer.core.rollout import Trajectory

N = 6  # states 0..5; from s the episode takes N - s steps, each with penalty 1


def _chain_episode(start: int) -> Trajectory:
    """Deterministic chain: s -> s + 1 with penalty 1 until the end; padded to N steps."""
    t = np.arange(N)
    states = np.minimum(start + t, N - 1)
    mask = (t < N - start).astype(np.float32)
    return Trajectory(
        idx=jnp.asarray(states[:, None], jnp.int32),
        val=jnp.ones((N, 1), jnp.float32),
        action=jnp.zeros(N, jnp.int32),
        dist=jnp.ones((N, 3)) / 3,
        penalty=jnp.asarray(mask),
        mask=jnp.asarray(mask),
        z=jnp.zeros(1),
    )


@pytest.mark.parametrize("gamma,lam", [(1.0, 0.0), (1.0, 0.9), (0.9, 0.5), (0.9, 1.0)])
def test_td_lambda_converges_to_chain_values(gamma, lam):
    episodes = [_chain_episode(s) for s in range(N)]
    batch = jax.tree.map(lambda *x: jnp.stack(x), *episodes)
    step = jax.jit(lambda w, traj: critic_ac(w, traj, gamma, lam, 0.1))

    def sweep(w, _):
        for s in range(N):
            _, w = step(w, jax.tree.map(lambda x, s=s: x[s], batch))
        return w, None

    w, _ = jax.lax.scan(sweep, jnp.zeros(N), None, length=400)
    remaining = N - np.arange(N)
    expected = -(1 - gamma**remaining) / (1 - gamma) if gamma < 1 else -remaining.astype(float)
    np.testing.assert_allclose(w, expected, atol=1e-3)
    # at the fixed point every TD error is zero
    u, _ = step(w, episodes[0])
    np.testing.assert_allclose(u, 0.0, atol=1e-3)


def test_reinforce_critic_is_return_to_go_minus_baseline():
    traj = _chain_episode(2)
    baseline = jnp.arange(N, dtype=jnp.float32)
    u, q = critic_reinforce(traj, baseline, 0.5)
    expected_q = np.array([-(1 - 0.5 ** (4 - t)) / 0.5 for t in range(4)] + [0, 0])
    np.testing.assert_allclose(q, expected_q, rtol=1e-6)
    np.testing.assert_allclose(u, (expected_q - np.arange(N)) * np.asarray(traj.mask), rtol=1e-6)
    np.testing.assert_allclose(returns_to_go(jnp.ones(3), 1.0), [3, 2, 1])
