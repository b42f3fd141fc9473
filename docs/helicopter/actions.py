"""What the residual network adds to the gains (issue 42): ``python docs/helicopter/actions.py
[RUNS [EPISODES [FLIGHTS]]]`` trains RUNS runs (seed 0) of OFFER with the task's defaults for
``offer run helicopter-gust --policy residual --set learner=pgpe`` for EPISODES episodes, then
flies FLIGHTS episodes per stratum and run with the mean actions and splits every step's action
(bias aside) into the linear part's feedback a = theta^T phi(s) and the network's r(s). Steps
are binned by the error's size, sqrt of the step's cost (``envs.helicopter.error``); per bin and
stratum the table gives the steps' share, mean |a| and |r|, and the gain the network puts on
top of the gains, k = 1 + sum <r, a> / sum |a|^2 (the least-squares multiple of a that r is),
with the share of r's energy along a. k rising with the error is gain scheduling. Last, how
much of r's variance a linear function of phi(s) explains (least squares over the steps): what
better gains could give, the rest being the network's nonlinear part."""

import sys

import jax
import jax.numpy as jnp
import numpy as np

import offer
from offer.core.learner import episodes_per_iteration, with_learner
from offer.core.task import learner_defaults_of
from offer.envs.helicopter import error
from offer.tasks.mlp import with_policy_kind

EDGES = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0, np.inf)  # the error's size, sqrt(cost) per step
FLIGHT_SEED = 0xAC7


def trained(runs: int, episodes: int) -> tuple[offer.Task, dict]:
    """The residual task and its OFFER-PGPE runs' final parameters (leading axis: runs)."""
    task = with_policy_kind(offer.make("helicopter-gust"), "residual")
    config = task.defaults.replace(algo="offer", learner="pgpe", episodes=episodes)
    config = with_learner(config, (), learner_defaults_of(task))
    config = config.replace(eval_every=config.episodes)
    if config.episodes * episodes_per_iteration(config) != episodes:
        per = episodes_per_iteration(config)
        raise SystemExit(f"EPISODES must be a positive multiple of {per} (one PGPE iteration)")
    return task, offer.train(task, config, runs=runs, seed=0).final_state.theta


def fly(task: offer.Task, theta: dict, z: jax.Array, key: jax.Array) -> dict[str, jax.Array]:
    """One episode with the mean actions: per step the error's size, phi(s) (dense), a, r, and
    whether flown."""
    env, policy, features = task.env, task.policy, task.features
    bias = theta["linear"][-1]  # the constant feature's row (phi's last entry)

    def body(state, t):
        idx, val = features(env.observation(state))
        a = policy.linear.mean(theta["linear"], idx, val) - bias
        r = policy.network.output(theta["network"], idx, val)
        new, _, _ = env.step(jax.random.fold_in(key, t), state, policy.env_action(a + bias + r))
        phi = jnp.zeros(features.dim).at[idx].add(val)
        step = {"size": jnp.sqrt(error(state)), "phi": phi, "a": a, "r": r}
        return new, {**step, "flown": ~state.done}

    start = env.reset(jax.random.fold_in(key, 1), z)
    return jax.lax.scan(body, start, jnp.arange(env.max_steps))[1]


def steps(task: offer.Task, theta: dict, flights: int) -> dict[str, dict[str, np.ndarray]]:
    """Per stratum (calm, gust), every flown step of FLIGHTS episodes per run, pooled."""
    runs = jax.tree.leaves(theta)[0].shape[0]

    def stratum_steps(key: jax.Array, stratum: jax.Array) -> dict[str, jax.Array]:
        keys = jax.random.split(key, (runs, flights, 2))
        z = jax.vmap(jax.vmap(lambda k: task.envvars.stratum_sample(k, stratum)))(keys[..., 0, :])
        episodes = jax.vmap(lambda th, zs, ks: jax.vmap(lambda z, k: fly(task, th, z, k))(zs, ks))
        return episodes(theta, z, keys[..., 1, :])

    out, run = {}, jax.jit(stratum_steps)
    for stratum, name in enumerate(("calm", "gust")):
        got = jax.device_get(run(jax.random.PRNGKey(FLIGHT_SEED + stratum), jnp.asarray(stratum)))
        flown = got["flown"].reshape(-1)
        out[name] = {k: v.reshape(flown.size, -1)[flown] for k, v in got.items() if k != "flown"}
    return out


def table(flown: dict[str, dict[str, np.ndarray]]) -> str:
    """The markdown table: per bin of the error's size and stratum, the network's gain on a."""
    lines = [
        "| error size | stratum | steps | mean abs(a) | mean abs(r) | k = 1 + <r, a> / abs(a)^2 |"
        " r's energy along a |",
        "|---|---|---|---|---|---|---|",
    ]
    for lo, hi in zip(EDGES, EDGES[1:], strict=False):
        for name, s in flown.items():
            size = s["size"][:, 0]
            inside = (size >= lo) & (size < hi)
            if not inside.any():
                continue
            a, r = s["a"][inside], s["r"][inside]
            along = np.sum(r * a)
            k = 1 + along / np.sum(a * a)
            energy = along**2 / (np.sum(a * a) * np.sum(r * r))
            size_a, size_r = np.linalg.norm(a, axis=1).mean(), np.linalg.norm(r, axis=1).mean()
            lines.append(
                f"| [{lo:g}, {hi:g}) | {name} | {inside.mean():.1%} | {size_a:.3f} | "
                f"{size_r:.3f} | {k:.2f} | {energy:.0%} |"
            )
    return "\n".join(lines)


def linear_share(flown: dict[str, dict[str, np.ndarray]]) -> str:
    """The share of r's variance (about its mean) that least squares on phi(s) explains, per
    stratum and over both."""
    both = {k: np.concatenate([s[k] for s in flown.values()]) for k in ("phi", "r")}
    shares = []
    for name, s in {**flown, "both": both}.items():
        fit, *_ = np.linalg.lstsq(s["phi"], s["r"], rcond=None)
        left = np.sum((s["r"] - s["phi"] @ fit) ** 2)
        shares.append(f"{name} {1 - left / np.sum((s['r'] - s['r'].mean(axis=0)) ** 2):.0%}")
    return "r's variance that a linear function of phi(s) explains: " + ", ".join(shares)


def main(runs: int = 4, episodes: int = 10_000, flights: int = 20) -> None:
    """Train, fly both strata, print the table."""
    task, theta = trained(runs, episodes)
    flown = steps(task, theta, flights)
    print(table(flown))
    print(linear_share(flown))


if __name__ == "__main__":
    main(*map(int, sys.argv[1:]))
