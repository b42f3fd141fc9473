"""Training-throughput benchmark of OFFER against a NumPy implementation and raw Gymnasium.

Counting: ``env_steps`` are the steps the learner used, i.e. steps taken before each training
episode ended (padding of a fixed-length loop and evaluation episodes are not counted). Compile
time is measured separately (ahead-of-time ``lower().compile()``) and excluded from rates.
Each training row is timed ``OFFER_ROUNDS`` times from the same starting state and the
median round is reported (``rates`` lists every round's rate in order): on a shared or virtual
machine identical runs can differ by a quarter.
Every row names its ``policy`` and ``primary``; ``xla_mib`` is XLA's own memory estimate of the
compiled training chunk (temporaries + arguments + outputs - donated aliases, summed over the
devices the runs are split across), and ``peak_rss_mib`` the benchmark process's peak so far.

Next to the linear-policy rows, an MLP (64, 64) policy on the raw observations (running
normalisation; curvature "auto", i.e. the Fisher form) is timed at 48 and 256 runs, and with
Adam in place of Newton at 48 runs; each MLP row runs in a fresh subprocess, so that its
``peak_rss_mib`` is that row's alone.

The robust preset (``bench_robust``: the defensive mixture's sampling and the trust region; the
weight diagnostics are always on) is timed at 48 runs on mountain car and
on the helicopter, next to the faithful rows.

The helicopter row (``bench_helicopter``) trains ``helicopter-gust`` at its defaults (48 runs)
and flies the bare simulator with the baseline controller, to show what the learner adds.

The Gymnasium adapter's rows (``bench_host``) time ``rollout_batch`` of B episodes of
CartPole-v1 (ragged: a random policy drops the pole after 10 to 100 steps) and Pendulum-v1
(always 200 steps) stepped on the host (theta = 0; steps counted by the mask;
the first call, which compiles, is not timed) against the same B sub-environments stepped raw
by a ``SyncVectorEnv`` with random actions (SAME_STEP autoreset, so every vector step is B real
``env.step`` calls). The two alternate in short rounds and the medians are reported, so a busy
machine slows both alike.
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import numpy as np

from offer.core.algorithm import algorithms, with_algorithm
from offer.core.config import Config
from offer.core.devices import parallel_over_runs
from offer.core.learner import episodes_per_iteration, learners, with_learner
from offer.core.primary import resolve_curvature
from offer.core.task import Task
from offer.core.train import make_train, run_keys
from offer.experiment.provenance import machine, peak_rss_mib
from offer.studies import reference
from offer.tasks.loading import make
from offer.tasks.mlp import with_mlp

RUNS = (1, 8, 48, 256)
TASK = "mountain-car-unaliased"
HOST_ENVS = ("CartPole-v1", "Pendulum-v1")  # ragged episodes (random policy), fixed length
HOST_BATCHES = (16, 64)
GYMNAX_BATCH = 1024
MLP_HIDDEN = (64, 64)
MLP_RUNS = (48, 256)  # Newton (Fisher curvature)
MLP_ADAM_RUNS = (48,)  # Adam: the MLP's cost without curvature
HELICOPTER_RUNS = 48
METHOD_RUNS = 48  # the peer methods' rows (issue 22: within 15% of offer's rate)
METHOD_ROUNDS = 5
OFFER_ROUNDS = 3  # each OFFER row: the median of this many timed rounds
ROBUST_RUNS = 48  # the robust preset's row (and the helicopter's) at this many runs


def policy_label(task: Task) -> str:
    """``linear``, or ``mlp`` and the hidden widths (``mlp 64x64``)."""
    hidden = getattr(task.policy, "hidden", None)
    if hidden is None:
        return "linear"
    return "mlp " + ("x".join(map(str, hidden)) or "no hidden layer")


def xla_memory_mib(compiled: Any, devices: int) -> dict[str, float | None]:
    """XLA's memory estimate of a compiled function, in MiB: temporaries + arguments + outputs
    less the outputs that reuse donated arguments, per device and over ``devices`` devices."""
    try:
        stats = compiled.memory_analysis()
    except Exception:  # noqa: BLE001 - not every backend implements it
        stats = None
    parts = [
        getattr(stats, name, None)
        for name in ("temp_size_in_bytes", "argument_size_in_bytes", "output_size_in_bytes")
    ]
    if stats is None or any(part is None for part in parts):
        return {"xla_mib": None, "xla_mib_per_device": None}
    per_device = (sum(parts) - (getattr(stats, "alias_size_in_bytes", 0) or 0)) / 2**20
    return {"xla_mib": per_device * devices, "xla_mib_per_device": per_device}


@dataclass
class Prepared:
    """A compiled training of ``runs`` vmapped runs, ready to be timed chunk by chunk."""

    state: Any
    chunk: Any
    chunks: int
    compile_s: float
    eval_s: float
    devices: int
    memory: dict[str, float | None]

    def time(self) -> tuple[int, float]:
        """Train ``chunks`` chunks from the prepared state (the same work at every call): (used
        environment steps, seconds); the chunk donates its input, so it trains a copy."""
        state = jax.tree.map(lambda x: jax.device_put(x.copy(), x.sharding), self.state)
        jax.block_until_ready(state)
        start = time.perf_counter()
        for _ in range(self.chunks):
            state, _ = self.chunk(state)
        jax.block_until_ready(state)
        seconds = time.perf_counter() - start
        return int(np.sum(state.env_steps)) - int(np.sum(self.state.env_steps)), seconds


def prepare(task: Task, config: Config, runs: int) -> Prepared:
    """Compile ``config``'s training chunk and evaluation for ``runs`` runs (compile timed
    ahead of time) and time one evaluation."""
    trainer = make_train(task, config)
    state = jax.jit(jax.vmap(trainer.init))(run_keys(0, runs))
    evaluate, state = parallel_over_runs(trainer.evaluate, state, None)
    chunk, _ = parallel_over_runs(trainer.chunk, state, None)
    devices = len(state.key.sharding.device_set)
    start = time.perf_counter()
    chunk = chunk.lower(state).compile()
    evaluate = evaluate.lower(state).compile()
    compile_s = time.perf_counter() - start
    state, _ = evaluate(state)
    jax.block_until_ready(state)
    start = time.perf_counter()
    state, _ = evaluate(state)
    jax.block_until_ready(state)
    eval_s = time.perf_counter() - start
    chunks = config.episodes // config.eval_every
    memory = xla_memory_mib(chunk, devices)
    return Prepared(state, chunk, chunks, compile_s, eval_s, devices, memory)


def bench_offer(
    task: Task, config: Config, runs: int, rounds: int = OFFER_ROUNDS
) -> dict[str, Any]:
    """Time ``config.episodes`` episodes of full OFFER training for ``runs`` vmapped runs,
    ``rounds`` times from the same starting state: the round of median rate is reported."""
    prepared = prepare(task, config, runs)
    timed = [prepared.time() for _ in range(rounds)]
    used, train_s = sorted(timed, key=lambda us: us[0] / us[1])[len(timed) // 2]
    newton = config.primary == "newton"
    return {
        "policy": policy_label(task),
        "primary": config.primary,
        "curvature": resolve_curvature(config.curvature, task.policy) if newton else None,
        "runs": runs,
        "episodes_per_run": config.episodes,
        "env_steps": used,
        "env_steps_per_s": used / train_s,
        "rates": [u / t for u, t in timed],
        "train_s": train_s,
        "s_per_1000_episodes_per_run": train_s / config.episodes * 1000,
        "compile_s": prepared.compile_s,
        "eval_share": min(1.0, prepared.eval_s * prepared.chunks / train_s),
        "devices": prepared.devices,
        **prepared.memory,
        "peak_rss_mib": peak_rss_mib(),
        "rss_scope": "process so far",
    }


def _equal_episodes(config: Config) -> Config:
    """``config`` training its ``episodes`` episodes per run in one chunk when an iteration draws
    several of them (EPOpt's batch, PGPE's pairs), so that every algorithm's row trains as many
    episodes."""
    per_iteration = episodes_per_iteration(config)
    if per_iteration == 1:
        return config
    iterations = max(1, config.episodes // per_iteration)
    return config.replace(episodes=iterations, eval_every=iterations)


def bench_methods(
    task: Task, config: Config, runs: int, rounds: int = METHOD_ROUNDS
) -> list[dict[str, Any]]:
    """Every registered algorithm (``offer`` first) at ``runs`` runs, each with its own
    defaults (EPOpt's batch of 20 episodes per iteration): each compiled once, then timed in
    ``rounds`` rounds that take the algorithms in turn, so that a busy machine slows all alike;
    the median rate per algorithm and its ratio to OFFER's median."""
    names = ("offer", *(a for a in algorithms() if a != "offer"))
    configs = {a: _equal_episodes(with_algorithm(config, a)) for a in names}
    prepared = {a: prepare(task, c, runs) for a, c in configs.items()}
    rates: dict[str, list[float]] = {a: [] for a in names}
    for _ in range(rounds):
        for a in names:
            used, seconds = prepared[a].time()
            rates[a].append(used / seconds)
    offer_rate = float(np.median(rates["offer"]))
    return [
        {
            "algo": a,
            "runs": runs,
            "episodes_per_run": configs[a].episodes * episodes_per_iteration(configs[a]),
            "episodes_per_iteration": episodes_per_iteration(configs[a]),
            "env_steps_per_s": float(np.median(rates[a])),
            "rates": rates[a],
            "vs_offer": float(np.median(rates[a])) / offer_rate,
            "compile_s": prepared[a].compile_s,
        }
        for a in names
    ]


def bench_learners(
    task: Task, config: Config, runs: int, rounds: int = METHOD_ROUNDS
) -> list[dict[str, Any]]:
    """``offer`` and ``pg`` under each registered learner at ``runs`` runs, as many episodes per
    run (a batched learner's defaults, its budget converted: ``with_learner``), timed in rounds
    that take them in turn; the median rate and its ratio to the paper's learner's, same algo;
    the median episodes per second, and offer's over pg's under the same learner (what OFFER's
    proposal, weights and Alg. 5 cost per episode, whatever its episodes' lengths)."""
    cases = [(a, lr) for a in ("offer", "pg") for lr in learners()]
    tuned = task.learner_defaults
    configs = {
        (a, lr): with_learner(with_algorithm(config, a).replace(learner=lr), (), tuned)
        for a, lr in cases
    }
    prepared = {case: prepare(task, c, runs) for case, c in configs.items()}
    rates: dict[tuple[str, str], list[float]] = {case: [] for case in cases}
    per_episode: dict[tuple[str, str], list[float]] = {case: [] for case in cases}
    for _ in range(rounds):
        for case in cases:
            used, seconds = prepared[case].time()
            rates[case].append(used / seconds)
            episodes = configs[case].episodes * episodes_per_iteration(configs[case]) * runs
            per_episode[case].append(episodes / seconds)
    median = {case: float(np.median(r)) for case, r in rates.items()}
    episodes_s = {case: float(np.median(r)) for case, r in per_episode.items()}
    return [
        {
            "task": task.name,
            "algo": a,
            "learner": lr,
            "runs": runs,
            "episodes_per_run": configs[a, lr].episodes * episodes_per_iteration(configs[a, lr]),
            "episodes_per_iteration": episodes_per_iteration(configs[a, lr]),
            "env_steps_per_s": median[a, lr],
            "rates": rates[a, lr],
            "vs_paper": median[a, lr] / median[a, "paper"],
            "episodes_per_s": episodes_s[a, lr],
            "offer_vs_pg": episodes_s["offer", lr] / episodes_s["pg", lr],
            "compile_s": prepared[a, lr].compile_s,
        }
        for a, lr in cases
    ]


def mlp_task(hidden: tuple[int, ...] = MLP_HIDDEN) -> Task:
    """The benchmark's task with an MLP policy on the raw observations (running normalisation)."""
    return with_mlp(make(TASK), hidden=tuple(hidden))


def bench_mlp_row(spec: dict[str, Any]) -> dict[str, Any]:
    """One MLP row, in this process: ``spec`` has ``hidden``, ``config`` (a dict), ``runs``."""
    config = Config(**spec["config"]).validated()
    return bench_offer(mlp_task(tuple(spec["hidden"])), config, int(spec["runs"]))


_CHILD = (
    "import json, sys\n"
    "from offer.studies.bench import bench_mlp_row\n"
    "row = bench_mlp_row(json.loads(sys.argv[1]))\n"
    "print('OFFER-BENCH-ROW ' + json.dumps(row))\n"
)


def bench_mlp_isolated(
    config: Config, runs: int, hidden: tuple[int, ...] = MLP_HIDDEN, log=print
) -> dict[str, Any]:
    """``bench_mlp_row`` in a fresh Python process (same environment, ``XLA_FLAGS`` included, so
    the same devices), so that its peak RSS is the row's alone; in this process if that fails."""
    spec = {"hidden": list(hidden), "config": config.to_dict(), "runs": runs}
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(spec)],
        env=dict(os.environ),
        capture_output=True,
        text=True,
        check=False,
    )
    for line in reversed(proc.stdout.splitlines()):
        if proc.returncode == 0 and line.startswith("OFFER-BENCH-ROW "):
            row = json.loads(line.split(" ", 1)[1])
            row["rss_scope"] = "own process"
            return row
    tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    log(f"  mlp row in a subprocess failed (exit {proc.returncode}: {tail}); timing it here")
    return bench_mlp_row(spec)


def bench_robust(task: Task, config: Config, runs: int) -> dict[str, Any]:
    """``bench_offer`` with the robust preset (the mixture's sampling, the trust region)."""
    row = bench_offer(task, config.robust(), runs)
    row["preset"] = "robust"
    return row


def bench_helicopter(runs: int = HELICOPTER_RUNS, episodes: int = 50) -> dict[str, Any]:
    """``helicopter-gust``: full OFFER training of ``runs`` runs (its defaults, 600-step
    episodes), faithful and robust, and the bare simulator flying ``runs`` episodes with the
    baseline controller."""
    from offer.envs.helicopter import baseline_controller

    task = make("helicopter-gust")
    config = task.defaults.replace(episodes=episodes, eval_every=episodes)
    row = bench_offer(task, config, runs)
    row["robust_env_steps_per_s"] = bench_robust(task, config, runs)["env_steps_per_s"]
    env = task.env
    z = jax.numpy.zeros((runs, task.envvars.size))

    def fly(key: jax.Array) -> jax.Array:
        def episode(k: jax.Array, z: jax.Array) -> jax.Array:
            def body(state: Any, t: jax.Array) -> tuple[Any, jax.Array]:
                action = baseline_controller(env.observation(state))
                state, cost, _ = env.step(jax.random.fold_in(k, t), state, action)
                return state, cost

            return jax.lax.scan(body, env.reset(k, z), jax.numpy.arange(env.max_steps))[1].sum()

        return jax.vmap(episode)(jax.random.split(key, runs), z)

    compiled = jax.jit(fly).lower(jax.random.PRNGKey(0)).compile()
    times = []
    for r in range(5):
        start = time.perf_counter()
        jax.block_until_ready(compiled(jax.random.PRNGKey(r)))
        times.append(time.perf_counter() - start)
    row["task"] = task.name
    row["simulator_steps_per_s"] = runs * env.max_steps / float(np.median(times))
    return row


def bench_numpy(task: Task, config: Config, seconds: float) -> dict[str, Any]:
    """Full OFFER training with the NumPy reference, one episode at a time, for ~``seconds``."""
    rng = np.random.default_rng(0)
    state = reference.init_state(task, config)
    steps, episodes = 0, 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        q = 1 / (1 + np.exp(-state.psi))
        z = (rng.random(q.shape) < q).astype(np.float32)
        traj = reference.rollout(rng, task, state.theta, z)
        state = reference.learn(state, task, config, [traj])
        steps += len(traj.actions)
        episodes += 1
    elapsed = time.perf_counter() - start
    return {"env_steps_per_s": steps / elapsed, "episodes": episodes, "env_steps": steps}


def bench_gymnasium(steps: int) -> dict[str, Any]:
    """Gymnasium's MountainCar-v0 stepped with random actions and no learning."""
    try:
        import gymnasium
    except ImportError:
        return {"env_steps_per_s": None, "note": "gymnasium not installed"}
    env = gymnasium.make("MountainCar-v0")
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(3, size=steps)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    return {"env_steps_per_s": steps / elapsed, "env_steps": steps}


def _host_task(env_id: str) -> Task:
    """``env_id`` through the Gymnasium adapter, with a gust flag that changes its physics."""
    from offer.adapters import gymnasium as gymnasium_task
    from offer.envvars import Bernoulli, Product

    def apply(env: Any, z: dict[str, Any]) -> None:
        if env_id == "CartPole-v1":
            env.unwrapped.force_mag = 10.0 + 20.0 * z["gust"]
        else:
            env.unwrapped.m = 1.0 + z["gust"]

    return gymnasium_task(env_id, Product(gust=Bernoulli(0.5)), apply)


def bench_host(
    batches: tuple[int, ...] = HOST_BATCHES, seconds: float = 4.0, rounds: int = 8
) -> list[dict[str, Any]] | dict[str, Any]:
    """The Gymnasium adapter's env steps/s against raw ``SyncVectorEnv`` stepping, per env, B."""
    try:
        import gymnasium
        from gymnasium.vector import AutoresetMode, SyncVectorEnv
    except ImportError:
        return {"note": "gymnasium not installed"}
    rows = []
    for env_id, batch in itertools.product(HOST_ENVS, batches):
        task = _host_task(env_id)
        theta = jax.numpy.zeros((batch, task.policy.dim, task.policy.n_actions))
        z = jax.numpy.asarray(np.arange(batch)[:, None] % 2, jax.numpy.float32)
        owner = jax.numpy.arange(batch)
        key = jax.random.PRNGKey(0)
        start = time.perf_counter()
        jax.block_until_ready(task.env.rollout_batch(jax.random.split(key, batch), task, theta, z))
        first_s = time.perf_counter() - start
        vec = SyncVectorEnv(
            [lambda env_id=env_id: gymnasium.make(env_id)] * batch,
            autoreset_mode=AutoresetMode.SAME_STEP,
        )
        vec.reset(seed=0)
        vec.action_space.seed(0)
        actions = [vec.action_space.sample() for _ in range(256)]
        adapter, raw, rollouts, total = [], [], 0, 0.0
        # keys as the learner would have them, drawn ahead so that drawing them is not timed
        all_keys = np.asarray(jax.random.split(key, 1024 * batch)).reshape(1024, batch, -1)
        for _ in range(rounds):
            steps, start = 0.0, time.perf_counter()
            while time.perf_counter() - start < seconds / rounds / 2:
                keys = all_keys[(rollouts + 1) % len(all_keys)]
                traj = task.env.rollout_batch(keys, task, theta, z, owner)
                steps += float(np.asarray(traj.mask).sum())
                rollouts += 1
            adapter.append(steps / (time.perf_counter() - start))
            total += steps
            n, start = 0, time.perf_counter()
            while time.perf_counter() - start < seconds / rounds / 2:
                vec.step(actions[n % len(actions)])
                n += 1
            raw.append(n * batch / (time.perf_counter() - start))
        vec.close()
        task.env.close()
        a, b = float(np.median(adapter)), float(np.median(raw))
        rows.append(
            {
                "env": env_id,
                "batch": batch,
                "adapter_steps_per_s": a,
                "raw_steps_per_s": b,
                "overhead": b / a,
                "rollouts": rollouts,
                "mean_episode_steps": total / (rollouts * batch),
                "first_call_s": first_s,
            }
        )
    return rows


def bench_gymnax(batch: int = GYMNAX_BATCH, repeats: int = 5) -> dict[str, Any]:
    """The gymnax adapter's rollout of ``batch`` CartPole-v1 episodes (theta = 0) against raw
    gymnax: ``step`` (with its auto-reset) vmapped over ``batch`` envs in a jitted scan of
    ``max_steps`` steps with random actions. Both count real env steps; compile excluded."""
    try:
        import gymnax
    except ImportError:
        return {"note": "gymnax not installed"}
    from offer.adapters import gymnax as gymnax_task
    from offer.core.rollout import rollout_batch
    from offer.envvars import Bernoulli, Product

    task = gymnax_task(
        "CartPole-v1",
        Product(gust=Bernoulli(0.5)),
        apply=lambda params, z: params.replace(force_mag=10.0 + 20.0 * z["gust"]),
    )
    theta = jax.numpy.zeros((batch, task.policy.dim, task.policy.n_actions))
    z = jax.numpy.asarray(np.arange(batch)[:, None] % 2, jax.numpy.float32)
    adapter = jax.jit(lambda k: jax.numpy.sum(rollout_batch(k, task, theta, z).mask))
    env, params = gymnax.make("CartPole-v1")
    horizon = task.env.max_steps

    def raw(key: jax.Array) -> jax.Array:
        keys = jax.random.split(key, batch)
        _, state = jax.vmap(env.reset, (0, None))(keys, params)

        def body(state, k):
            k_act, k_step = jax.random.split(k)
            action = jax.random.randint(k_act, (batch,), 0, 2)
            step_keys = jax.random.split(k_step, batch)
            _, state, reward, _, _, _ = jax.vmap(env.step, (0, 0, 0, None))(
                step_keys, state, action, params
            )
            return state, jax.numpy.sum(reward)

        _, rewards = jax.lax.scan(body, state, jax.random.split(key, horizon))
        return jax.numpy.sum(rewards)  # returned so that no step can be optimised away

    out: dict[str, Any] = {"env": "CartPole-v1", "batch": batch}
    cases = (
        ("adapter", adapter, lambda r: jax.random.split(jax.random.PRNGKey(r), batch)),
        ("raw", jax.jit(raw), jax.random.PRNGKey),
    )
    for name, fn, make_arg in cases:
        compiled = fn.lower(make_arg(1)).compile()
        times, steps = [], []
        for r in range(repeats):
            arg = make_arg(2 + r)
            start = time.perf_counter()
            value = jax.block_until_ready(compiled(arg))
            times.append(time.perf_counter() - start)
            steps.append(int(value) if name == "adapter" else batch * horizon)
        out[f"{name}_steps_per_s"] = float(np.median(np.array(steps) / np.array(times)))
    return out


def run_benchmark(
    runs: tuple[int, ...] = RUNS,
    episodes: int = 250,
    numpy_seconds: float = 20.0,
    gym_steps: int = 200_000,
    log=print,
    host_batches: tuple[int, ...] = HOST_BATCHES,
    host_seconds: float = 4.0,
    mlp_runs: tuple[int, ...] = MLP_RUNS,
    mlp_adam_runs: tuple[int, ...] = MLP_ADAM_RUNS,
    helicopter_runs: int = HELICOPTER_RUNS,
    robust_runs: int = ROBUST_RUNS,
    method_runs: int = METHOD_RUNS,
    learner_runs: int = METHOD_RUNS,
) -> dict[str, Any]:
    """The whole benchmark: OFFER (linear policy) at each runs value, the MLP policy (Newton at
    ``mlp_runs``, Adam at ``mlp_adam_runs``, each row in a fresh process), both peers, then the
    Gymnasium adapter against raw Gymnasium (``bench_host``; no rows if ``host_batches`` is
    empty) and the helicopter (``bench_helicopter``; none if ``helicopter_runs`` is 0); the
    robust preset at ``robust_runs`` when that is one of ``runs``; every algorithm at
    ``method_runs`` runs (``bench_methods``; none if 0); offer and pg under every learner at
    ``learner_runs`` runs, on mountain car and (with ``helicopter_runs``) the helicopter
    (``bench_learners``; none if 0)."""
    task = make(TASK)
    config = Config(episodes=episodes, eval_every=min(episodes, Config().eval_every)).validated()
    rows = []
    for r in runs:
        rows.append(bench_offer(task, config, r))
        log(f"  runs {r:>4}: {rows[-1]['env_steps_per_s']:.3g} steps/s")
    if robust_runs in runs:
        rows.append(bench_robust(task, config, robust_runs))
        log(f"  robust runs {robust_runs}: {rows[-1]['env_steps_per_s']:.3g} steps/s")
    methods = bench_methods(task, config, method_runs) if method_runs else []
    for row in methods:
        log(
            f"  {row['algo']} runs {row['runs']}: {row['env_steps_per_s']:.3g} steps/s "
            f"({row['vs_offer']:.2f}x offer's)"
        )
    learner_rows = bench_learners(task, config, learner_runs) if learner_runs else []
    if learner_runs and helicopter_runs:
        heli = make("helicopter-gust")
        heli_config = heli.defaults.replace(episodes=500, eval_every=500)
        learner_rows += bench_learners(heli, heli_config, learner_runs)
    for row in learner_rows:
        log(
            f"  {row['task']} {row['algo']} learner {row['learner']} runs {row['runs']}: "
            f"{row['env_steps_per_s']:.3g} steps/s ({row['vs_paper']:.2f}x the paper's learner)"
        )
    mlp_rows = []
    for primary, mlp_r in [("newton", r) for r in mlp_runs] + [("adam", r) for r in mlp_adam_runs]:
        mlp_rows.append(bench_mlp_isolated(config.replace(primary=primary), mlp_r, log=log))
        row = mlp_rows[-1]
        log(f"  {row['policy']} {primary} runs {mlp_r:>4}: {row['env_steps_per_s']:.3g} steps/s")
    helicopter = bench_helicopter(helicopter_runs) if helicopter_runs else {}
    if helicopter:
        log(
            f"  helicopter-gust runs {helicopter['runs']}: {helicopter['env_steps_per_s']:.3g} "
            f"steps/s (bare simulator {helicopter['simulator_steps_per_s']:.3g})"
        )
    numpy_peer = bench_numpy(task, config, numpy_seconds)
    gym_peer = bench_gymnasium(gym_steps)
    host = bench_host(host_batches, host_seconds) if host_batches else []
    gymnax_row = bench_gymnax() if host_batches else {}
    if "adapter_steps_per_s" in gymnax_row:
        log(
            f"  gymnax adapter: {gymnax_row['adapter_steps_per_s']:.3g} steps/s "
            f"(raw gymnax {gymnax_row['raw_steps_per_s']:.3g})"
        )
    for row in host if isinstance(host, list) else []:
        log(
            f"  gymnasium adapter B={row['batch']}: {row['adapter_steps_per_s']:.3g} steps/s "
            f"(raw {row['raw_steps_per_s']:.3g})"
        )
    ref = next((row for row in rows if row["runs"] == 48 and "preset" not in row), rows[0])
    ratios = {"vs_numpy": ref["env_steps_per_s"] / numpy_peer["env_steps_per_s"]}
    if gym_peer["env_steps_per_s"]:
        ratios["vs_gymnasium"] = ref["env_steps_per_s"] / gym_peer["env_steps_per_s"]
    return {
        "task": TASK,
        "algo": "offer",
        "machine": machine(),
        "offer": rows + mlp_rows,
        "methods": methods,
        "learners": learner_rows,
        "numpy": numpy_peer,
        "gymnasium": gym_peer,
        "ratios_at_runs": ref["runs"],
        "ratios": ratios,
        "eval_share": ref["eval_share"],
        "eval_every": config.eval_every,
        "gymnasium_adapter": host,
        "gymnax_adapter": gymnax_row,
        "helicopter": helicopter,
    }


def format_learners(rows: list[dict[str, Any]]) -> list[str]:
    """The learner rows' lines of the table (none without rows)."""
    if not rows:
        return []
    lines = [
        "",
        f"offer and pg under each learner at {rows[0]['runs']} runs, as many episodes per run "
        "(medians of rounds taking them in turn)",
        "",
        "| task | algo | learner | episodes per iteration | used env steps/s | "
        "/ the paper's learner's | episodes/s | offer / pg, episodes/s | compile s |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        lines.append(
            f"| {row['task']} | {row['algo']} | {row['learner']} | "
            f"{row['episodes_per_iteration']} | {row['env_steps_per_s']:,.0f} | "
            f"{row['vs_paper']:.2f}x | {row['episodes_per_s']:,.0f} | "
            f"{row['offer_vs_pg']:.2f}x | {row['compile_s']:.1f} |"
        )
    return lines


def format_table(result: dict[str, Any]) -> str:
    """The benchmark as a Markdown table."""
    m = result["machine"]
    lines = [
        f"OFFER training on {result['task']} ({m['cpu']}, {m['cores']} cores, "
        f"JAX {m['jax']} {m['backend']})",
        "",
        "| policy | primary | runs | used env steps/s | s per 1,000 episodes per run | "
        "compile s | eval share | XLA MiB | peak RSS MiB |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    cumulative = False
    for row in result["offer"]:
        primary = row.get("primary", "newton")
        if row.get("curvature"):
            primary += f" ({row['curvature']})"
        xla = row.get("xla_mib")
        own = row.get("rss_scope") == "own process"
        cumulative |= not own
        policy = row.get("policy", "linear") + (" (robust)" if row.get("preset") else "")
        lines.append(
            f"| {policy} | {primary} | {row['runs']} | "
            f"{row['env_steps_per_s']:,.0f} | "
            f"{row['s_per_1000_episodes_per_run']:.2f} | {row['compile_s']:.1f} | "
            f"{row['eval_share']:.1%} | {'n/a' if xla is None else f'{xla:,.1f}'} | "
            f"{row['peak_rss_mib']:,.0f}{'' if own else '*'} |"
        )
    lines += [
        "",
        "XLA MiB: XLA's estimate for the compiled training chunk (temporaries + arguments + "
        "outputs - donated), over all devices. MLP rows: raw observations, running "
        "normalisation, each row timed in a fresh process whose peak RSS is the row's alone.",
    ]
    if cumulative:
        lines.append("* peak RSS of the benchmark process so far (earlier rows included).")
    methods = result.get("methods", [])
    if methods:
        lines += [
            "",
            f"Every algorithm at {methods[0]['runs']} runs, its own defaults, as many episodes "
            "per run as OFFER (medians of rounds taking the algorithms in turn)",
            "",
            "| algo | episodes per iteration | used env steps/s | / offer's | compile s |",
            "|---|---:|---:|---:|---:|",
        ]
        for row in methods:
            lines.append(
                f"| {row['algo']} | {row['episodes_per_iteration']} | "
                f"{row['env_steps_per_s']:,.0f} | {row['vs_offer']:.2f}x | {row['compile_s']:.1f} |"
            )
    lines += format_learners(result.get("learners", []))
    gym = result["gymnasium"]["env_steps_per_s"]
    lines += [
        "",
        f"NumPy reference (one episode at a time): "
        f"{result['numpy']['env_steps_per_s']:,.0f} steps/s",
        "Gymnasium MountainCar-v0, random actions, no learning: "
        + (f"{gym:,.0f} steps/s" if gym else result["gymnasium"]["note"]),
        f"ratios at {result['ratios_at_runs']} runs: "
        + ", ".join(f"{k} {v:,.1f}x" for k, v in result["ratios"].items()),
        f"evaluation share of training time (every {result['eval_every']} episodes): "
        f"{result['eval_share']:.1%}",
    ]
    host = result.get("gymnasium_adapter", [])
    if isinstance(host, dict):
        lines += ["", f"Gymnasium adapter: {host['note']}"]
    elif host:
        lines += [
            "",
            "Gymnasium adapter (theta = 0, compile excluded) against raw SyncVectorEnv "
            "stepping with random actions",
            "",
            "| env | B episodes | adapter env steps/s | raw env steps/s | raw / adapter | "
            "mean episode steps |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for row in host:
            lines.append(
                f"| {row['env']} | {row['batch']} | {row['adapter_steps_per_s']:,.0f} | "
                f"{row['raw_steps_per_s']:,.0f} | {row['overhead']:.2f}x | "
                f"{row['mean_episode_steps']:.1f} |"
            )
    heli = result.get("helicopter", {})
    if heli:
        lines += [
            "",
            f"{heli['task']} (linear Gaussian, {heli['episodes_per_run']} episodes of 600 steps "
            f"per run, {heli['runs']} runs): {heli['env_steps_per_s']:,.0f} used env steps/s "
            f"in training ({heli['s_per_1000_episodes_per_run']:.1f} s per 1,000 episodes per "
            f"run); the bare simulator with the baseline controller, {heli['runs']} episodes "
            f"vmapped: {heli['simulator_steps_per_s']:,.0f} steps/s"
            + (
                f"; the robust preset: {heli['robust_env_steps_per_s']:,.0f} used env steps/s "
                f"({heli['robust_env_steps_per_s'] / heli['env_steps_per_s']:.1%} of faithful)"
                if "robust_env_steps_per_s" in heli
                else ""
            ),
        ]
    gx = result.get("gymnax_adapter", {})
    if "note" in gx:
        lines += ["", f"gymnax adapter: {gx['note']}"]
    elif gx:
        lines += [
            "",
            f"gymnax adapter on {gx['env']}, {gx['batch']} episodes (theta = 0): "
            f"{gx['adapter_steps_per_s']:,.0f} env steps/s against raw gymnax (vmapped step, "
            f"random actions, auto-reset) {gx['raw_steps_per_s']:,.0f} "
            f"({gx['raw_steps_per_s'] / gx['adapter_steps_per_s']:.2f}x)",
        ]
    return "\n".join(lines)


def write_json(result: dict[str, Any], path: str | Path) -> None:
    """Write the benchmark result as JSON."""
    Path(path).write_text(json.dumps(result, indent=2))
