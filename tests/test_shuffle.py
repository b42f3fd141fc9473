"""The sort-free permutation of PPO's minibatches (``offer.core.shuffle``): a permutation for
every n, the same for the same key, and uniform: every element's position, and whether two
neighbours share a minibatch, as often as under a uniformly random permutation, within s.e."""

import jax
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from offer.core.shuffle import feistel, half_bits, permutation


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 5000), seed=st.integers(0, 2**31 - 1))
def test_it_is_a_permutation_of_0_to_n(n, seed):
    got = np.asarray(permutation(jax.random.PRNGKey(seed), n))
    assert got.dtype == np.int32
    np.testing.assert_array_equal(np.sort(got), np.arange(n))


def test_the_feistel_network_is_a_bijection_of_its_domain():
    h = half_bits(1000)
    assert 4 ** (h - 1) < 1000 <= 4**h
    y = np.asarray(feistel(jax.random.PRNGKey(0), np.arange(4**h, dtype=np.uint32), h))
    np.testing.assert_array_equal(np.sort(y), np.arange(4**h))


def test_the_same_key_gives_the_same_permutation_and_another_key_another():
    a, b = jax.random.PRNGKey(1), jax.random.PRNGKey(2)
    np.testing.assert_array_equal(permutation(a, 300), permutation(a, 300))
    assert not np.array_equal(permutation(a, 300), permutation(b, 300))


N, DRAWS = 48, 6000  # 48 elements (not a power of 4: the restriction is used), 6000 keys


def draws() -> np.ndarray:
    keys = jax.random.split(jax.random.PRNGKey(11), DRAWS)
    return np.asarray(jax.vmap(lambda k: permutation(k, N))(keys))


def test_every_element_lands_at_every_position_equally_often():
    """The N x N table of (element, position) counts against DRAWS / N each: Pearson's statistic
    on a random permutation matrix's counts has mean (N - 1)^2 and sd sqrt(2) (N - 1); within 5
    sd."""
    perms = draws()
    counts = np.zeros((N, N))
    for p in perms:
        counts[p, np.arange(N)] += 1
    expected = DRAWS / N
    chi2 = np.sum((counts - expected) ** 2 / expected)
    df = (N - 1) ** 2
    assert abs(chi2 - df) < 5 * np.sqrt(2 * df), (chi2, df)


def test_neighbours_share_a_minibatch_as_often_as_under_a_random_permutation():
    """Steps i and i + 1 (one episode's consecutive steps) in the same one of 4 minibatches of
    12: per draw the count over the 47 neighbour pairs has mean 47 x 11/47 = 11; the mean over
    draws within 4 s.e. of 11; the same for pairs i, i + 16 (a power of two apart)."""
    perms = draws()
    batch = np.empty_like(perms)
    rows = np.arange(DRAWS)[:, None]
    batch[rows, perms] = np.arange(N)[None, :] // 12  # the minibatch of each element
    for gap in (1, 16):
        same = np.sum(batch[:, :-gap] == batch[:, gap:], axis=1)
        expected = (N - gap) * 11 / (N - 1)
        se = same.std(ddof=1) / np.sqrt(DRAWS)
        assert abs(same.mean() - expected) < 4 * se, (gap, same.mean(), expected, se)
