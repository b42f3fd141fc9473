"""Where the helicopter's time goes: prints the figures behind docs/performance.md.

On one XLA device pinned to one core (the steadiest timing this machine gives), 48 episodes of
the task's 600 steps with the baseline controller, each variant compiled first and then timed in
turn, best of five rounds:

- the bare simulator as ``offer bench`` flies it (one ``fold_in`` key per step);
- the same with one key for every step, so XLA hoists the step's random draw out of the loop:
  the difference is what the per-step process noise costs;
- the 10 Euler substeps alone (``helicopter.substep``, fixed action, noise and wind): the floor of
  this formulation of the dynamics, whatever the rest of the step costs.

Then one training iteration of ``helicopter-gust`` at its defaults (48 runs), split into the
rollout of the 48 episodes and the learning step.

    python benchmarks/helicopter_profile.py
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

import jax
import jax.numpy as jnp

from offer.core.rollout import rollout_batch
from offer.core.train import make_train, run_keys
from offer.envs.helicopter import SUBSTEPS, baseline_controller, substep
from offer.tasks.loading import make

RUNS, ROUNDS = 48, 5
STEPS = make("helicopter-gust").env.max_steps


def best_ms(fns: dict, args: dict) -> dict[str, float]:
    """Each compiled function's best wall time over ``ROUNDS`` rounds that take them in turn."""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(ROUNDS):
        for name, fn in fns.items():
            start = time.perf_counter()
            jax.block_until_ready(fn(*args[name]))
            times[name].append(time.perf_counter() - start)
    return {name: 1e3 * min(t) for name, t in times.items()}


def simulator_variants() -> tuple[dict, dict]:
    """The bare simulator, with and without a fresh key per step, and the substeps alone."""
    task = make("helicopter-gust")
    env = task.env
    z = jnp.zeros((RUNS, task.envvars.size)).at[:, env.n_wind].set(1.0)

    def fly(fresh_keys: bool):
        def episode(k: jax.Array, z: jax.Array) -> jax.Array:
            def body(state, t):
                key = jax.random.fold_in(k, t) if fresh_keys else k
                state, cost, _ = env.step(key, state, baseline_controller(env.observation(state)))
                return state, cost

            return jax.lax.scan(body, env.reset(k, z), jnp.arange(STEPS))[1].sum()

        return lambda key: jax.vmap(episode)(jax.random.split(key, RUNS), z)

    def substeps_alone(key: jax.Array) -> jax.Array:
        def episode(k: jax.Array, z: jax.Array) -> jax.Array:
            state = env.reset(k, z)._replace(noise=0.01 * jax.random.normal(k, (6,)))
            action = jnp.asarray([0.02, 0.0, 0.0, 0.23])

            def body(state, tau):
                return substep(state, tau, action, env.gust.duration)[0], None

            def step(state, t):
                taus = 0.1 * t + 0.01 * jnp.arange(SUBSTEPS)
                return jax.lax.scan(body, state, taus)[0], None

            return jax.lax.scan(step, state, jnp.arange(STEPS))[0].velocity.sum()

        return jax.vmap(episode)(jax.random.split(key, RUNS), z)

    fns = {
        "bare simulator": fly(True),
        "one key for every step": fly(False),
        "substeps alone": substeps_alone,
    }
    key = jax.random.PRNGKey(0)
    compiled = {name: jax.jit(f).lower(key).compile() for name, f in fns.items()}
    return compiled, {name: (key,) for name in fns}


def training_split() -> tuple[dict, dict, int]:
    """One iteration of ``helicopter-gust`` training: the rollout, the learning step, both."""
    task = make("helicopter-gust")
    trainer = make_train(task, task.defaults)
    states = jax.jit(jax.vmap(trainer.init))(run_keys(0, RUNS))
    drawn, keys, z, owner = jax.jit(trainer.draw)(states)

    def roll(keys, theta, z, owner):
        return rollout_batch(keys, task, theta, z, owner)

    def iteration(states):
        states, keys, z, owner = trainer.draw(states)
        trajs = rollout_batch(keys, task, states.theta, z, owner)
        return trainer.learn_batch(states, trajs, keys)

    rolled = jax.jit(roll).lower(keys, drawn.theta, z, owner).compile()
    trajs = rolled(keys, drawn.theta, z, owner)
    fns = {
        "rollout": rolled,
        "learning step": jax.jit(trainer.learn_batch).lower(drawn, trajs, keys).compile(),
        "iteration": jax.jit(iteration).lower(states).compile(),
    }
    args = {"rollout": (keys, drawn.theta, z, owner), "learning step": (drawn, trajs, keys)}
    args["iteration"] = (states,)
    return fns, args, int(trajs.mask.sum())


def main() -> None:
    """Print both tables."""
    print(f"helicopter-gust, {RUNS} episodes of {STEPS} steps, 1 device on 1 core")
    fns, args = simulator_variants()
    for name, ms in best_ms(fns, args).items():
        rate = RUNS * STEPS / ms * 1e3
        print(f"  {name:24s} {ms / STEPS * 1e3:6.1f} us per step  {rate / 1e6:5.2f} M steps/s")
    fns, args, steps = training_split()
    print(f"one training iteration at its defaults, {RUNS} runs ({steps:,} used steps)")
    for name, ms in best_ms(fns, args).items():
        print(f"  {name:24s} {ms:6.1f} ms")


if __name__ == "__main__":
    main()
