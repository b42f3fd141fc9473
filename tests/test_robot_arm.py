"""The robot arm: forward kinematics, wall collisions, step limits, and the rare event's weight."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import offer
from offer.envs.robot_arm import RobotArm, RobotArmParams, forward_kinematics, hits_wall

LINKS = (0.5, 0.5, 0.5)


@pytest.mark.parametrize(
    "q,points",
    [
        ((0.0, 0.0, 0.0), [(0, 0), (0.5, 0), (1.0, 0), (1.5, 0)]),
        ((-math.pi / 2, 0.0, 0.0), [(0, 0), (0, -0.5), (0, -1.0), (0, -1.5)]),
        ((math.pi / 2, -math.pi / 2, 0.0), [(0, 0), (0, 0.5), (0.5, 0.5), (1.0, 0.5)]),
        ((0.0, math.pi / 2, math.pi / 2), [(0, 0), (0.5, 0), (0.5, 0.5), (0.0, 0.5)]),
        (
            (math.pi / 4, 0.0, -math.pi / 4),
            [
                (0, 0),
                (0.5 / math.sqrt(2),) * 2,
                (1 / math.sqrt(2),) * 2,
                (1 / math.sqrt(2) + 0.5, 1 / math.sqrt(2)),
            ],
        ),
    ],
)
def test_forward_kinematics_hand_computed(q, points):
    np.testing.assert_allclose(forward_kinematics(jnp.asarray(q), LINKS), points, atol=1e-6)


def test_wall_collision_cases():
    straight = forward_kinematics(jnp.zeros(3), LINKS)  # tip at x = 1.5
    assert bool(hits_wall(straight, jnp.float32(1.5)))  # touching
    assert bool(hits_wall(straight, jnp.float32(1.2)))  # crossing: the last link passes x = 1.2
    assert not bool(hits_wall(straight, jnp.float32(1.6)))  # clear
    folded = forward_kinematics(jnp.asarray([0.0, math.pi / 2, math.pi / 2]), LINKS)
    assert bool(hits_wall(folded, jnp.float32(0.5)))  # the elbow touches
    assert not bool(hits_wall(folded, jnp.float32(0.51)))


def test_steps_move_each_joint_by_at_most_thirty_percent_and_detect_swept_hits():
    pr = RobotArmParams()
    env = RobotArm(pr)
    state = env.reset(jax.random.PRNGKey(0), jnp.array([0.0]))
    ranges = np.asarray(pr.high) - np.asarray(pr.low)
    new, penalty, done = env.step(None, state, jnp.array([5.0, -5.0, 0.2]))
    np.testing.assert_allclose(
        np.asarray(new.q) - np.asarray(state.q),
        [0.3 * ranges[0], -0.3 * ranges[1], 0.06 * ranges[2]],
        rtol=1e-5,
    )
    tip = forward_kinematics(new.q, pr.links)[-1]
    np.testing.assert_allclose(
        float(penalty), np.linalg.norm(np.asarray(tip) - pr.target), rtol=1e-5
    )
    assert not bool(done)
    # a swing of the straight arm from -0.3 to +0.3 rad: both ends are clear of x = 1.45 (tip
    # at 1.5 cos 0.3 = 1.433) but the arm passes through it on the way (tip at 1.5 at 0 rad)
    positional = RobotArm(pr, wall_from="position")
    start = state._replace(q=jnp.asarray([-0.3, 0.0, 0.0]), z=jnp.array([1.45]))
    swing = jnp.array([0.6 / (0.3 * ranges[0]), 0.0, 0.0])
    assert not bool(hits_wall(forward_kinematics(start.q, pr.links), 1.45))
    new, penalty, done = positional.step(None, start, swing)
    assert not bool(hits_wall(forward_kinematics(new.q, pr.links), 1.45))
    assert float(penalty) == pr.wall_penalty and bool(done)
    _, penalty, done = positional.step(None, start._replace(z=jnp.array([1.55])), swing)
    assert float(penalty) < 1 and not bool(done)
    # after the hit the episode is over: frozen state, no more penalty
    again, penalty, done = positional.step(None, new, swing)
    assert float(penalty) == 0 and bool(done)
    np.testing.assert_array_equal(again.q, new.q)


@pytest.mark.slow
def test_rare_event_dominates_for_a_policy_trained_on_far_walls_only():
    """docs/design.md s.8.3: p(near) x far-trained policy's near-wall penalty must dominate."""
    task = offer.make("robot-arm")
    config = offer.Config(algo="pg", episodes=1500, eval_every=1500)
    curves = offer.train(task.with_p(near=1e-6), config, runs=4, seed=0)
    far, near = curves.penalty_strata[:, -1, 0], curves.penalty_strata[:, -1, 1]
    assert far.mean() < 20  # it learned to reach the target
    assert 0.02 * near.mean() > 2 * 0.98 * far.mean()  # and the rare event dominates


def test_a_near_miss_costs_in_proportion_to_the_gap_and_only_with_near_miss_set():
    """The graded penalty (issue 12's ablation b): the straight arm's tip at x = 1.5 with a wall
    at 1.65 is 0.15 inside a margin of 0.3, so it pays half of ``near_miss`` on top of the
    distance; beyond the margin, or with near_miss = 0 (the paper's task), nothing is added."""
    faithful = RobotArmParams(start=(0.0, 0.0, 0.0))
    graded = RobotArmParams(**{**faithful.__dict__, "near_miss": 20.0})
    still = jnp.zeros(3)

    def penalty(params, wall):
        env = RobotArm(params, wall_from="position")
        _, cost, _ = env.step(jax.random.PRNGKey(0), env.reset(None, jnp.asarray([wall])), still)
        return float(cost)

    distance = float(np.hypot(1.5 - 0.9, 0.4))
    assert penalty(faithful, 1.65) == pytest.approx(distance, abs=1e-6)
    assert penalty(graded, 1.65) == pytest.approx(distance + 10.0, abs=1e-4)
    assert penalty(graded, 1.9) == pytest.approx(distance, abs=1e-6)  # 0.4 away: outside
    assert penalty(graded, 1.5) == 2000.0  # touching is still a hit


def test_separate_features_share_nothing_between_far_and_near():
    """ModulatedTileCoding(shared=False): a far wall's episode uses only the first part's
    features and a near wall's only the second's; shared=True uses the first in both."""
    task = offer.make("robot-arm")
    separate = dataclasses.replace(task.features, shared=False)
    q = jnp.asarray([-1.0, 0.3, 0.2])
    half = task.features.tiling.dim
    for wall, active in ((3.0, "first"), (1.2, "second")):
        idx, val = separate(jnp.concatenate([q, jnp.asarray([wall])]))
        first = np.asarray(val)[np.asarray(idx) < half]
        second = np.asarray(val)[np.asarray(idx) >= half]
        assert np.all((first > 0) if active == "first" else (first == 0))
        assert np.all((second > 0) if active == "second" else (second == 0))
    idx, val = task.features(jnp.concatenate([q, jnp.asarray([1.2])]))
    assert np.all(np.asarray(val) > 0)  # shared: both parts active near the wall
