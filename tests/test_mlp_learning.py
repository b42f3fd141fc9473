"""Learning with a neural policy (slow, and full): an MLP (64, 64) on raw observations, 8 runs.

On the unaliased mountain car OFFER's combined penalty must be below PG's beyond 2 s.e. (of the
difference of two independent means) with both primary optimisers: the diagonal Newton step
with the Fisher curvature (``pytest -m full``) and Adam (the slow suite, which CI runs). The
seed is fixed; the threshold is the issue's.

The power kept at 8 runs (16 before issue 41): docs/policies.md's 48-run means and spreads
(Newton: OFFER 2,290, s.d. 2,290; PG 7,117, s.d. 970; Adam: 1,226, s.d. 42; 5,697, s.d. 2,080)
put the expected difference at 5.5 and 6.1 of its standard errors at 8 runs, against the 2
asked: a run of the code as it is fails it rarely, a sampler that stopped helping always.
"""

import numpy as np
import pytest

import offer
from offer.tasks.mlp import with_mlp

RUNS = 8


def final_penalties(task, **changes):
    out = {}
    for algo in ("offer", "pg"):
        config = task.defaults.replace(algo=algo, **changes)
        out[algo] = offer.train(task, config, runs=RUNS, seed=0).penalty[:, -1]
    return out["offer"], out["pg"]


@pytest.mark.parametrize(
    "primary",  # the slow suite: Adam (3 minutes); -m full: the Newton step too (4 minutes)
    [pytest.param("newton", marks=pytest.mark.full), pytest.param("adam", marks=pytest.mark.slow)],
)
def test_offer_beats_pg_with_a_network_on_mountain_car(primary):
    task = with_mlp(offer.make("mountain-car-unaliased"), hidden=(64, 64))
    j_offer, j_pg = final_penalties(task, primary=primary)
    se = np.sqrt(j_offer.var(ddof=1) / RUNS + j_pg.var(ddof=1) / RUNS)
    assert j_pg.mean() - j_offer.mean() > 2 * se, (j_offer.mean(), j_pg.mean(), se)
