"""Statistical (slow): with the robust preset on both, OFFER beats PG on ``helicopter-gust``.

8 runs x 10,000 episodes each (seed 0), final policies evaluated with 100 episodes per stratum
and run under common random numbers (``studies.helicopter.final_strata``); the paired
difference PG - OFFER of the expected cost and of the gust crash rate must exceed 2 of its
standard errors (over the 8 pairs). docs/helicopter/README.md reports the 48-run figures.
"""

import numpy as np
import pytest

import offer
from offer.experiment.stats import mean_se
from offer.studies.helicopter import final_strata

RUNS = 8


@pytest.fixture(scope="module")
def finals():
    task = offer.make("helicopter-gust")
    config = task.defaults.robust()
    out = {}
    for algo in ("offer", "pg"):
        curves = offer.train(task, config.replace(algo=algo, eval_every=5000), runs=RUNS, seed=0)
        out[algo] = final_strata(task, curves.final_state.theta, episodes=100)
    return out


@pytest.mark.slow
def test_robust_offer_beats_robust_pg_on_the_helicopter(finals):
    gain, se = mean_se(finals["pg"].combined - finals["offer"].combined)
    assert gain > 2 * se, (gain, se)
    crashes, crashes_se = mean_se(finals["pg"].crashed[:, 1] - finals["offer"].crashed[:, 1])
    assert crashes > 2 * crashes_se, (crashes, crashes_se)
    assert np.all(finals["offer"].crashed[:, 0] == 0)  # no run ends crashing in calm air
