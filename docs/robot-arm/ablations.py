"""The arm's ablations of issue 12 that change the task (docs/robot-arm/README.md).

Each function is a task for ``offer run`` / ``offer sweep`` (``docs/robot-arm/ablations.py:NAME``)
that changes one thing of ``robot-arm``; the other two ablations are Config fields (``q_min``,
``critic``), see ``ablations.toml``.
"""

import json
import sys
from dataclasses import replace
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import offer
from offer.core.critics import Baseline, make_critic
from offer.core.learner import squared_norms
from offer.core.primary import gradient_and_hessian
from offer.core.rollout import rollout_batch
from offer.envs.robot_arm import RobotArm
from offer.experiment.checkpoint import restore_params
from offer.experiment.results import curves_of_results
from offer.experiment.saved import evaluate_saved
from offer.studies.forgetting import forgetting_table
from offer.studies.reproduce import arm_safe_line

NEAR_MISS = 20.0  # at most 20 per step (a hit costs 2000) within 0.3 of the wall


def separate_features() -> offer.Task:
    """(a) Far-wall and near-wall episodes have separate tile codings: nothing is shared."""
    task = offer.make("robot-arm")
    return replace(task, name="robot-arm-separate", features=replace(task.features, shared=False))


def graded_penalty() -> offer.Task:
    """(b) A near miss costs up to ``NEAR_MISS`` per step, linear in the gap to the wall."""
    task = offer.make("robot-arm")
    return replace(
        task,
        name="robot-arm-graded",
        env=RobotArm(replace(task.env.params, near_miss=NEAR_MISS), task.env.wall_from),
    )


def gradient_norms(out: str | Path, algo: str = "offer", episodes: int = 200) -> list[dict]:
    """Per run of a ``robot-arm`` results directory, at its final policy: the mean ||g_raw||^2
    of far- and near-wall episodes (as Alg. 5 sees them, with the run's own baseline) and the
    fraction of steps whose Gaussian mean is beyond 1 + 3 sigma (saturated: the action clip at
    1 makes the step's outcome all but deterministic)."""
    task = offer.make("robot-arm")
    config = task.defaults
    saved = restore_params(out, algo)
    theta, state = jnp.asarray(saved["theta"]), saved["state"]
    critic = make_critic(config, task.envvars.n_strata, task.env.max_steps, task.policy.dim)
    rows = []
    for run in range(theta.shape[0]):
        baseline = Baseline(**{k: jnp.asarray(v[run]) for k, v in state["critic"].items()})
        row = {"run": run}
        for label, flag in (("far", 0.0), ("near", 1.0)):
            keys = jax.random.split(jax.random.PRNGKey(run), episodes)
            z = jnp.full((episodes, 1), flag)
            owner = jnp.zeros(episodes, jnp.int32)
            trajs = rollout_batch(keys, task, theta[run][None], z, owner)
            strata = jax.vmap(task.envvars.stratum_index)(trajs.z)
            u, q, _ = critic.advantages(baseline, trajs, strata)
            g, _ = jax.vmap(gradient_and_hessian, (None, None, 0, 0, 0, None, None))(
                task.policy, theta[run], trajs, u, q, config.gamma, None
            )
            saturated = jnp.abs(trajs.dist) > 1 + 3 * task.policy.sigma
            row[f"g2_{label}"] = float(jnp.mean(squared_norms(g)))
            row[f"saturated_{label}"] = float(
                jnp.sum(saturated * trajs.mask[..., None]) / (3 * jnp.sum(trajs.mask))
            )
        rows.append(row)
    return rows


def table(sweep: str | Path) -> str:
    """The ablation table of a sweep of ``ablations.toml``: per cell and algorithm, the final
    penalties (mean ± s.e. and median over runs), runs safe near the wall, runs that lost it,
    and the learned P(near); the graded cells' policies also re-evaluated on the faithful arm."""
    arm = offer.make("robot-arm")
    line = arm_safe_line(arm)
    head = (
        "| cell | algo | combined | far | near | median near | safe at the end | lost | "
        "final q near | near, faithful penalty |\n|---|---|---|---|---|---|---|---|---|---|"
    )
    rows = [head]
    index = json.loads((Path(sweep) / "sweep.json").read_text())["cells"]
    for name in index:
        out = Path(sweep) / name
        faithful = evaluate_saved(out, task=arm)["algos"] if "graded" in name else {}
        for algo, c in curves_of_results(out).items():
            near = c.penalty_strata[:, :, 1]
            q = c.q[:, :, 0]
            events = forgetting_table(c.episode, near, q, np.full(q.shape, np.nan), line)
            lost = sum(e["lost"] is not None for e in events)
            cells = [name.replace("--seed=0", ""), algo]
            for x in (c.penalty, c.penalty_strata[:, :, 0], near):
                cells.append(
                    f"{x[:, -1].mean():,.1f} ± {x[:, -1].std(ddof=1) / np.sqrt(len(x)):,.1f}"
                )
            cells += [
                f"{np.median(near[:, -1]):,.1f}",
                f"{(near[:, -1] < line).sum()} of {len(near)}",
            ]
            cells += [str(lost), f"{q[:, -1].mean():.3f}"]
            if algo in faithful:
                hit = np.asarray(faithful[algo]["penalty_near"]["per_run"])
                cells.append(f"{hit.mean():,.1f} ({(hit < line).sum()} safe)")
            else:
                cells.append("")
            rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--gradients":  # a robot-arm results directory
        print(json.dumps(gradient_norms(sys.argv[2]), indent=1))
    else:
        print(table(sys.argv[1]))
