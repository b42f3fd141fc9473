"""Synthetic results directories of the robot arm's layout, for the figures and the readers."""

import numpy as np

import offer
from offer.core.train import Curves
from offer.experiment.results import save_results

RUNS, POINTS = 4, 3

# final and intermediate penalties of every run: (runs, points), all within the named range
RANGES = {
    "one decade (700..900)": np.linspace(700.0, 900.0, RUNS * POINTS).reshape(RUNS, POINTS),
    "constant (5)": np.full((RUNS, POINTS), 5.0),
    "zeros (0 and 3)": np.resize([0.0, 3.0, 3.0], (RUNS, POINTS)),
    "negative (-20..-5)": np.linspace(-20.0, -5.0, RUNS * POINTS).reshape(RUNS, POINTS),
    "0..1e5": np.resize([0.0, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5], (RUNS, POINTS)),
    "large (5e6..9e6)": np.linspace(5e6, 9e6, RUNS * POINTS).reshape(RUNS, POINTS),
}


def synthetic_curves(algo: str, penalty: np.ndarray) -> Curves:
    """Curves of ``penalty`` (runs, points), its strata far and near the same range reversed."""
    episode = np.arange(POINTS) * 10
    return Curves(
        algo=algo,
        episode=episode,
        env_steps=np.tile(episode * 30, (RUNS, 1)),
        penalty=penalty,
        penalty_strata=np.stack([penalty, penalty[::-1]], axis=-1),  # the same range
        eval_se=np.ones((RUNS, POINTS)),
        q=np.full((RUNS, POINTS, 1), 0.3),
        fstar=np.full((RUNS, POINTS, 1), 0.25),
    )


def synthetic_results(out, penalty, algos=("offer", "pg"), seed=0):
    """A results directory of the robot arm's layout (strata far and near, q near)."""
    arm = offer.make("robot-arm")
    config = {
        "configs": [{"episodes": int((POINTS - 1) * 10)}],
        "envvars": arm.envvars.describe(),
        "seed": seed,
        "wall_time_s": dict.fromkeys(algos, 1.0),
    }
    # each algorithm its own permutation of the runs: the same range, different curves
    rng = np.random.default_rng(seed)
    curves = [synthetic_curves(a, penalty[rng.permutation(RUNS)]) for a in algos]
    return save_results(out, arm, config, curves)
