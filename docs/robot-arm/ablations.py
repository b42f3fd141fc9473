"""The arm's ablations of issue 12 that change the task (docs/robot-arm/README.md).

Each function is a task for ``offer run`` / ``offer sweep`` (``docs/robot-arm/ablations.py:NAME``)
that changes one thing of ``robot-arm``; the other two ablations are Config fields (``q_min``,
``critic``), see ``ablations.toml``.
"""

from dataclasses import replace

import offer
from offer.envs import RobotArm
from offer.policies import LinearGaussian

NEAR_MISS = 20.0  # at most 20 per step (a hit costs 2000) within 0.3 of the wall


def separate_features() -> offer.Task:
    """(a) Far-wall and near-wall episodes have separate tile codings: nothing is shared."""
    task = offer.make("robot-arm")
    features = replace(task.features, shared=False)
    return replace(
        task,
        name="robot-arm-separate",
        features=features,
        policy=LinearGaussian(features.dim, 3, sigma=task.policy.sigma),
    )


def graded_penalty() -> offer.Task:
    """(b) A near miss costs up to ``NEAR_MISS`` per step, linear in the gap to the wall."""
    task = offer.make("robot-arm")
    return replace(
        task,
        name="robot-arm-graded",
        env=RobotArm(replace(task.env.params, near_miss=NEAR_MISS), task.env.wall_from),
    )
