"""A slow, obvious NumPy implementation of OFFER on the mountain-car tasks (Algs. 1, 3, 4, 5).

Written from the paper with plain loops, one episode at a time, as a researcher would: the
tests check the JAX core against it update by update, and the benchmark uses it as a peer.
It shares no code with the JAX core beyond the task's constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offer.core.config import Config
from offer.core.task import Task
from offer.envvars import Bernoulli


def tile_indices(task: Task, obs: np.ndarray) -> list[int]:
    """Active tiles of the task's tile coding, one tiling at a time."""
    tc = task.features
    n = len(tc.low)
    out = []
    for tiling in range(tc.tilings):
        index = 0
        for d in range(n):
            x = min(max(float(obs[d]), tc.low[d]), tc.high[d])
            scaled = (x - tc.low[d]) / (tc.high[d] - tc.low[d]) * tc.tiles
            offset = (tiling * (2 * d + 1) / tc.tilings) % 1.0
            cell = min(max(math.floor(scaled + offset), 0), tc.tiles)
            index = index * (tc.tiles + 1) + cell
        index += tiling * tc.cells_per_tiling
        if tc.copies > 1:
            index += int(obs[n]) * tc.tilings * tc.cells_per_tiling
        out.append(index)
    return out


def mountain_car_step(
    task: Task,
    position: float,
    velocity: float,
    max_reached: float,
    time: int,
    rare: bool,
    action: int,
) -> tuple[float, float, float, bool]:
    """One mountain-car transition: (position, velocity, penalty, done)."""
    pr = task.env.params
    shift = pr.rare_shift if rare else 0.0
    velocity += (action - 1) * pr.force - pr.gravity * math.cos(3 * (position - shift))
    velocity = min(max(velocity, -pr.max_speed), pr.max_speed)
    position = min(max(position + velocity, pr.min_position), pr.max_position)
    if position == pr.min_position and velocity < 0:
        velocity = 0.0
    max_reached = max(max_reached, position)
    at_goal = position >= pr.goal_position and velocity >= pr.goal_velocity
    timed_out = time + 1 >= pr.max_steps and not at_goal
    penalty = 1.0
    if timed_out:
        penalty += (
            pr.timeout_penalty
            * (pr.goal_position - max_reached)
            / (pr.goal_position - pr.min_position)
        )
    if rare:
        penalty *= pr.rare_scale
    return position, velocity, penalty, at_goal or timed_out


@dataclass
class ReferenceTrajectory:
    """Lists of per-step features, actions and penalties, and the episode's z."""

    tiles: list[list[int]]
    actions: list[int]
    penalties: list[float]
    z: np.ndarray


def softmax_probs(theta: np.ndarray, tiles: list[int]) -> np.ndarray:
    """pi(.|s) for binary features at ``tiles``."""
    pref = theta[tiles].sum(axis=0)
    e = np.exp(pref - pref.max())
    return e / e.sum()


def rollout(
    rng: np.random.Generator, task: Task, theta: np.ndarray, z: np.ndarray
) -> ReferenceTrajectory:
    """Alg. 3 line 2 for mountain car (rare flag z[0], no slippery/jittery), stepping in Python."""
    if task.env.rare_from != (0,) or task.env.slippery_from is not None:
        raise NotImplementedError("the reference covers the unaliased and aliased mountain cars")
    pr = task.env.params
    rare = bool(z[0])
    position = rng.uniform(pr.start_low, pr.start_high)
    velocity, max_reached = 0.0, position
    traj = ReferenceTrajectory([], [], [], z)
    for t in range(pr.max_steps):
        obs = [position, velocity] + ([float(rare)] if task.env.observe_event else [])
        tiles = tile_indices(task, np.array(obs))
        action = int(rng.choice(3, p=softmax_probs(theta, tiles)))
        position, velocity, penalty, done = mountain_car_step(
            task, position, velocity, max_reached, t, rare, action
        )
        max_reached = max(max_reached, position)
        traj.tiles.append(tiles)
        traj.actions.append(action)
        traj.penalties.append(penalty)
        if done:
            break
    return traj


@dataclass
class ReferenceState:
    """theta, H_M, i, psi, Adam's moments and the baseline, as NumPy arrays."""

    theta: np.ndarray
    h_mean: np.ndarray
    i: int
    psi: np.ndarray
    adam_m: np.ndarray
    adam_v: np.ndarray
    adam_t: int
    baseline: np.ndarray
    baseline_count: np.ndarray
    critic_w: np.ndarray


def init_state(task: Task, config: Config) -> ReferenceState:
    """theta = 0, empty running means, proposal at ``proposal_init`` (or p for PG)."""
    d, a = task.policy.dim, task.policy.n_actions
    q = (
        np.full(task.envvars.size, config.proposal_init)
        if config.algo == "offer"
        else _flag_p(task)
    )
    psi = np.log(q) - np.log1p(-q)
    if config.algo == "offer":
        bound = math.log(1 - config.q_min) - math.log(config.q_min)
        psi = np.clip(psi, -bound, bound)
    horizon = task.env.max_steps
    zeros = np.zeros(task.envvars.size)
    return ReferenceState(
        np.zeros((d, a)),
        np.zeros((d, a)),
        0,
        psi,
        zeros.copy(),
        zeros.copy(),
        0,
        np.zeros((task.envvars.n_strata, horizon)),
        np.zeros((task.envvars.n_strata, horizon)),
        np.zeros(d),
    )


def _flag_p(task: Task) -> np.ndarray:
    """True probabilities of a task whose environment variables are all flags."""
    members = task.envvars.members.values()
    if not all(isinstance(m, Bernoulli) for m in members):
        raise ValueError("the NumPy reference handles Bernoulli environment variables only")
    return np.array([m.p for m in members], np.float64)


def _bernoulli_prob(q: np.ndarray, z: np.ndarray) -> float:
    """Product over variables of q^z (1-q)^(1-z)."""
    return float(np.prod([qi if zi else 1 - qi for qi, zi in zip(q, z, strict=True)]))


def learn(
    state: ReferenceState, task: Task, config: Config, trajs: list[ReferenceTrajectory]
) -> ReferenceState:
    """Alg. 4 then Alg. 5 (and the baseline update) on a batch of trajectories, with loops."""
    d, n_actions = state.theta.shape
    gamma = config.gamma
    p = _flag_p(task)
    q_prop = 1 / (1 + np.exp(-state.psi))
    g_sum, h_sum = np.zeros((d, n_actions)), np.zeros((d, n_actions))
    trace_grad = np.zeros_like(state.psi)
    returns = []
    for traj in trajs:
        stratum = int(sum(int(b) << k for k, b in enumerate(traj.z)))
        n = len(traj.actions)
        # Alg. 1: returns-to-go of rewards r = -penalty, minus the baseline.
        q = [0.0] * n
        following = 0.0
        for t in reversed(range(n)):
            following = -traj.penalties[t] + gamma * following
            q[t] = following
        if config.critic == "reinforce":
            u = [q[t] - state.baseline[stratum, t] for t in range(n)]
        else:  # Alg. 2, TD(lambda), V = 0 after the last step
            u, trace = [], np.zeros(d)
            for t in range(n):
                v_now = state.critic_w[traj.tiles[t]].sum()
                v_next = state.critic_w[traj.tiles[t + 1]].sum() if t + 1 < n else 0.0
                delta = -traj.penalties[t] + gamma * v_next - v_now
                trace *= gamma * config.critic_lambda
                trace[traj.tiles[t]] += 1.0
                state.critic_w = state.critic_w + config.critic_lr * delta * trace
                u.append(delta)
        if config.algo == "offer":
            w = _bernoulli_prob(p, traj.z) / _bernoulli_prob(q_prop, traj.z)
        else:
            w = 1.0
        g_raw, h_raw = np.zeros((d, n_actions)), np.zeros((d, n_actions))
        for t in range(n):
            pi = softmax_probs(state.theta, traj.tiles[t])
            for j in traj.tiles[t]:
                for b in range(n_actions):
                    grad = (1.0 if b == traj.actions[t] else 0.0) - pi[b]
                    g_raw[j, b] += gamma**t * grad * u[t]
                    h_raw[j, b] += gamma**t * (-pi[b] * (1 - pi[b])) * q[t]
        g_sum += w * g_raw
        h_sum += w * h_raw
        # Eq. (7): -(p/f)^2 ||g_raw||^2 d log f / d psi, with d log f / d psi = z - q.
        trace_grad += -(w**2) * float(np.sum(g_raw**2)) * (traj.z - q_prop)
        returns.append((stratum, q))
    m = len(trajs)
    g, h = g_sum / m, h_sum / m
    state.i += 1
    state.h_mean = (state.i - 1) / state.i * state.h_mean + h / state.i
    if config.alpha_schedule == "constant":
        alpha_i = config.alpha
    else:
        alpha_i = config.alpha * (config.alpha_tau / (config.alpha_tau + state.i - 1)) ** (
            config.alpha_power
        )
    visited = state.h_mean > 0
    step = alpha_i * g / np.where(visited, state.h_mean + config.damping, 1.0)
    state.theta = state.theta + np.where(visited, step, 0.0)
    if config.algo == "offer":
        grad = trace_grad / m
        b1, b2 = config.proposal_b1, config.proposal_b2
        state.adam_t += 1
        state.adam_m = b1 * state.adam_m + (1 - b1) * grad
        state.adam_v = b2 * state.adam_v + (1 - b2) * grad**2
        m_hat = state.adam_m / (1 - b1**state.adam_t)
        v_hat = state.adam_v / (1 - b2**state.adam_t)
        state.psi = state.psi - config.proposal_lr * m_hat / (np.sqrt(v_hat) + 1e-8)
        bound = math.log(1 - config.q_min) - math.log(config.q_min)
        state.psi = np.clip(state.psi, -bound, bound)
    for stratum, q in returns if config.critic == "reinforce" else []:
        for t, value in enumerate(q):
            state.baseline_count[stratum, t] += 1
            rate = max(1.0 / state.baseline_count[stratum, t], config.baseline_lr)
            state.baseline[stratum, t] += rate * (value - state.baseline[stratum, t])
    return state
