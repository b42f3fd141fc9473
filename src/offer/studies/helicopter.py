"""Beyond the paper: what OFFER and PG learned on ``helicopter-gust``, per stratum and to look at.

``final_strata`` evaluates each run's final policy with many episodes per stratum (calm, gust):
its expected cost and how often it crashed. ``trace_episode`` flies one episode with a policy's
mean actions and records position, attitude and the gust; ``plot_episodes`` draws such
episodes side by side (the baseline controller, PG's and OFFER's policies), and
``study_lines`` writes both into a results directory with a markdown table.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from offer.core.evaluate import combine_strata, evaluate_strata
from offer.core.learner import trained_task
from offer.core.task import Task
from offer.core.train import Curves
from offer.envs.helicopter import gust_at
from offer.errors import InputError
from offer.experiment.checkpoint import restore_params
from offer.experiment.results import load_results
from offer.experiment.saved import learner_of, task_of
from offer.experiment.stats import fmt, mean_se

STUDY_EPISODES = 100  # per stratum and run: crash rates to about +-5% per run
STUDY_SEED = 0x4E11
NAMES = {"offer": "OFFER", "pg": "PG"}


class FinalStrata(NamedTuple):
    """Per run (R, n_strata): mean cost and crash fraction of the final policy; combined (R,)."""

    cost: np.ndarray
    crashed: np.ndarray
    combined: np.ndarray


def final_strata(task: Task, theta: Any, episodes: int = STUDY_EPISODES) -> FinalStrata:
    """Evaluate a batch of final policies (leading axis R on theta's leaves) per stratum."""
    theta = jax.tree.map(jnp.asarray, theta)
    runs = jax.tree.leaves(theta)[0].shape[0]
    keys = jax.random.split(jax.random.PRNGKey(STUDY_SEED), runs)
    run = jax.jit(lambda k, th: evaluate_strata(k, task, th, episodes))
    est = jax.device_get(run(keys, theta))
    combined = np.asarray(combine_strata(task, jnp.asarray(est.mean)))
    return FinalStrata(np.asarray(est.mean), np.asarray(est.ended_early), combined)


def euler_degrees(quat: jax.Array) -> jax.Array:
    """Roll, pitch and yaw (degrees, ZYX) of a quaternion (x, y, z, w)."""
    x, y, z, w = quat[0], quat[1], quat[2], quat[3]
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return jnp.degrees(jnp.stack([roll, pitch, yaw]))


def trace_episode(task: Task, theta: Any, z: jax.Array, key: jax.Array) -> dict[str, np.ndarray]:
    """One episode with the policy's mean actions: time (s), position (m), attitude (degrees),
    gust speed (m/s) per step, and the steps flown."""
    env, policy, features = task.env, task.policy, task.features
    theta = jax.tree.map(jnp.asarray, theta)  # a run's saved parameters may be NumPy arrays
    duration = env.gust.duration if env.gust is not None else 1.0
    zero_noise = jnp.zeros(policy.noise(key, 1).shape[1:])

    def body(state, t):
        idx, val = features(env.observation(state))
        _, mean = policy.act(theta, idx, val, zero_noise)
        new, _, _ = env.step(jax.random.fold_in(key, t), state, policy.env_action(mean))
        tau = 0.1 * (t + 1).astype(new.gust.dtype)  # the time of the state plotted
        gust = jnp.linalg.norm(gust_at(new.gust, duration, tau))
        return new, (new.position, euler_degrees(new.quat), gust)

    start = env.reset(jax.random.fold_in(key, 1), z)
    steps = jnp.arange(env.max_steps)
    final, (position, attitude, gust) = jax.jit(lambda s: jax.lax.scan(body, s, steps))(start)
    flown = int(final.time)
    return {
        "time": 0.1 * np.arange(1, flown + 1),
        "position": np.asarray(position)[:flown],
        "attitude": np.asarray(attitude)[:flown],
        "gust": np.asarray(gust)[:flown],
        "flown": np.asarray(flown),
        "crashed": np.asarray(flown < env.max_steps),
    }


def plot_episodes(traces: dict[str, dict[str, np.ndarray]], path: Path, title: str) -> Path:
    """Position and attitude over one episode for several policies (a 3 x 3 grid), the gust's
    speed on a twin axis, a cross where a policy crashed."""
    from matplotlib.figure import Figure

    colours = {"baseline controller": "tab:grey", "PG": "black", "OFFER": "tab:blue"}
    fig = Figure(figsize=(13, 6))
    axes = fig.subplots(2, 3, sharex=True)
    names = (("x (m)", "y (m)", "z (m, down)"), ("roll (deg)", "pitch (deg)", "yaw (deg)"))
    for row, key in enumerate(("position", "attitude")):
        for col in range(3):
            ax = axes[row, col]
            for label, tr in traces.items():
                colour = colours.get(label)
                ax.plot(tr["time"], tr[key][:, col], color=colour, label=label, linewidth=1.2)
                if tr["crashed"]:
                    ax.plot(tr["time"][-1], tr[key][-1, col], "x", color=colour, markersize=9)
            gust_ax = ax.twinx()
            longest = max(traces.values(), key=lambda tr: len(tr["time"]))
            gust_ax.fill_between(longest["time"], longest["gust"], color="tab:red", alpha=0.12)
            gust_ax.set_yticks([])
            ax.set_ylabel(names[row][col])
            if row == 1:
                ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=8, loc="upper left")
    fig.suptitle(f"{title} (shaded: the gust's speed; x: crash)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def study_lines(
    task: Task, thetas: dict[str, Any], finals: dict[str, np.ndarray], out: Path
) -> list[str]:
    """Evaluate each algorithm's final policies (``thetas``, runs on the leading axis) per
    stratum (crash rates), render one gust episode of the baseline controller and of each
    algorithm's median run by ``finals`` (its final expected cost per run); write the figure
    under ``out`` and return the report's markdown lines."""
    labels = task.envvars.stratum_names()
    p = task.envvars.stratum_p()
    initial = jax.tree.map(lambda x: x[None], task.policy.init(None))
    rows = {"baseline controller (start)": final_strata(task, initial)}
    for algo, theta in thetas.items():
        rows[NAMES.get(algo, algo)] = final_strata(task, theta)
    head = ["policy", "expected cost"]
    for s in labels:
        head += [f"cost {s}", f"crashed {s}"]
    lines = [
        f"Final policies, each evaluated with {STUDY_EPISODES} episodes per stratum (mean ± s.e."
        " over runs; crashed: fraction of episodes that ended before the 60 s):",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for name, r in rows.items():
        cells = [name, fmt(*mean_se(r.combined))]
        for i in range(len(labels)):
            cells += [fmt(*mean_se(r.cost[:, i])), f"{r.crashed[:, i].mean():.1%}"]
        lines.append("| " + " | ".join(cells) + " |")
    share = p[-1] * rows["baseline controller (start)"].cost[0, -1]
    lines += [
        "",
        f"Share of the gust in the starting policy's expected cost: {share:,.4g} of "
        f"{rows['baseline controller (start)'].combined[0]:,.4g}.",
        "",
    ]
    z = task.envvars.stratum_sample(jax.random.PRNGKey(STUDY_SEED), jnp.asarray(len(labels) - 1))
    key = jax.random.PRNGKey(STUDY_SEED + 1)
    traces = {"baseline controller": trace_episode(task, task.policy.init(None), z, key)}
    for algo, theta in thetas.items():
        run = int(np.argsort(finals[algo])[len(finals[algo]) // 2])
        median = jax.tree.map(lambda x, run=run: x[run], theta)
        traces[NAMES.get(algo, algo)] = trace_episode(task, median, z, key)
    wind = ", ".join(f"{5 * float(v):.2f}" for v in z[:2])
    path = plot_episodes(
        traces, out / "episode.png", f"{task.name}: one gust episode, wind ({wind}) m/s"
    )
    flown = ", ".join(f"{k} {int(t['flown'])}" for k, t in traces.items())
    lines += [
        f"![one gust episode]({path.name})",
        "",
        f"One gust episode (the same wind, gust and noise for each; PG's and OFFER's median runs"
        f" by final expected cost, mean actions); steps flown of {task.env.max_steps}: {flown}.",
        "",
    ]
    return lines


def study_of_curves(task: Task, curves: dict[str, Curves], out: Path) -> list[str]:
    """``study_lines`` for curves just trained (``offer reproduce``)."""
    thetas = {algo: c.final_state.theta for algo, c in curves.items()}
    return study_lines(task, thetas, {a: c.penalty[:, -1] for a, c in curves.items()}, out)


def study_dir(out: str | Path) -> Path:
    """``study_lines`` for a results directory of a helicopter task: writes ``study.md`` and
    ``episode.png`` into it and returns the path of ``study.md``."""
    out = Path(out)
    task, curves = task_of(out), load_results(out)["curves"]
    if getattr(task.env, "gust", None) is None:
        raise InputError(f"{out} holds results of {task.name}, not of a helicopter task with gusts")
    thetas, finals = {}, {}
    for algo in dict.fromkeys(curves["algo"]):
        if trained_task(task, learner_of(out, algo)) is not task:
            raise InputError(
                f"{out}: {algo} was trained with the {learner_of(out, algo)} learner, whose "
                "policy is not the task's own; the helicopter study reads the task's policies"
            )
        thetas[algo] = jax.tree.map(jnp.asarray, restore_params(out, algo)["theta"])
        sel = curves["algo"] == algo
        last = curves["episode"][sel].max()
        finals[algo] = curves["penalty"][sel & (curves["episode"] == last)]
    lines = [f"# What was learned on {task.name} ({out.name})", ""]
    lines += study_lines(task, thetas, finals, out)
    path = out / "study.md"
    path.write_text("\n".join(lines) + "\n")
    return path


if __name__ == "__main__":
    import sys

    if len(sys.argv) != 2:
        raise SystemExit("usage: python -m offer.studies.helicopter RESULTS_DIR")
    print(study_dir(sys.argv[1]))
