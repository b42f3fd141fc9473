"""offer's PPO against a public one (rejax's) on gymnax CartPole-v1, no rare event (issue 33).

Both train 8 seeds with the same hyper-parameters (``SHARED``: a 64x64 tanh network for the
policy and the value, no observation or reward normalisation, Adam 3e-4 after a 0.5 global-norm
clip, 4 epochs of 8 minibatches, clip 0.2, GAE(0.99, 0.95), value coefficient 0.5, no entropy bonus)
for about as many environment steps; each prints one JSON line: the final policies' returns
(mean over evaluation episodes, per seed) and the steps trained. ``--table`` prints the markdown
table of saved lines (docs/ppo/README.md). What differs by design: rejax rolls out 16
environments for 128 steps and bootstraps across fragments, clips the value loss and steps actor
and critic with separate Adams; offer's batch is 10 whole episodes per iteration (its unit), with
one Adam over both. offer runs first (its steps per seed vary with the episodes' lengths);
rejax then trains for offer's median steps. rejax runs in its own environment (it is not a
dependency of offer; rejax 0.1.3 fails on gymnax 1.x, whose step it unpacks into five values):

    python -m venv /tmp/rejax && /tmp/rejax/bin/pip install rejax==0.1.3 gymnax==0.0.9
    python benchmarks/ppo_cartpole.py offer 1000 > docs/ppo/cartpole.jsonl
    /tmp/rejax/bin/python benchmarks/ppo_cartpole.py rejax 234171 >> docs/ppo/cartpole.jsonl

(234,171: offer's median steps in that first line.)
    python benchmarks/ppo_cartpole.py --table docs/ppo/cartpole.jsonl
"""

import json
import sys
import time

import numpy as np

SEEDS = 8
SHARED = {
    "learning_rate": 3e-4,
    "max_grad_norm": 0.5,
    "num_epochs": 4,
    "num_minibatches": 8,
    "clip_eps": 0.2,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "vf_coef": 0.5,
    "ent_coef": 0.0,
    "hidden": (64, 64),
    "activation": "tanh",
}
EVAL_EPISODES = 100


def run_rejax(steps: int) -> dict:
    """rejax's PPO: 16 envs x 128 steps per iteration, 8 seeds vmapped."""
    import jax
    from rejax import PPO

    algo = PPO.create(
        env="CartPole-v1",
        num_envs=16,
        num_steps=128,
        total_timesteps=steps,
        eval_freq=steps,
        skip_initial_evaluation=True,
        normalize_observations=False,  # offer's PPO has none
        learning_rate=SHARED["learning_rate"],
        max_grad_norm=SHARED["max_grad_norm"],
        num_epochs=SHARED["num_epochs"],
        num_minibatches=SHARED["num_minibatches"],
        clip_eps=SHARED["clip_eps"],
        gamma=SHARED["gamma"],
        gae_lambda=SHARED["gae_lambda"],
        vf_coef=SHARED["vf_coef"],
        ent_coef=SHARED["ent_coef"],
        agent_kwargs={"hidden_layer_sizes": SHARED["hidden"], "activation": SHARED["activation"]},
    )
    start = time.perf_counter()
    train = jax.jit(jax.vmap(algo.train))
    _, (_, returns) = train(jax.random.split(jax.random.PRNGKey(0), SEEDS))
    returns = np.asarray(returns)  # (seeds, evaluations, episodes)
    return {
        "ppo": "rejax 0.1.3",
        "final_return": returns[:, -1].mean(axis=-1).tolist(),
        "env_steps": [-(-steps // 2048) * 2048] * SEEDS,  # whole iterations of 16 x 128
        "seconds": round(time.perf_counter() - start),
    }


def run_offer(episodes: int) -> dict:
    """offer's PPO (``learner="ppo"``, sampler ``pg``): 10 whole episodes per iteration."""
    from importlib.metadata import version

    import offer
    from offer.envvars import Bernoulli, Product

    task = offer.adapters.gymnax(
        "CartPole-v1",
        Product(unused=Bernoulli(0.5)),  # no rare event: the simulator ignores it
        apply=lambda params, z: params,
    )
    task = offer.with_mlp(task, hidden=SHARED["hidden"], activation=SHARED["activation"])
    batch = 10
    config = offer.Config(
        algo="pg",
        learner="ppo",
        batch_size=batch,
        episodes=episodes // batch,
        eval_every=episodes // batch,
        eval_episodes=EVAL_EPISODES // 2,  # per stratum of the unused flag: 100 in all
        adam_lr=SHARED["learning_rate"],
        ppo_max_grad_norm=SHARED["max_grad_norm"],
        ppo_epochs=SHARED["num_epochs"],
        ppo_minibatches=SHARED["num_minibatches"],
        ppo_clip=SHARED["clip_eps"],
        gamma=SHARED["gamma"],
        ppo_lambda=SHARED["gae_lambda"],
        ppo_vf_coef=SHARED["vf_coef"],
        ppo_ent_coef=SHARED["ent_coef"],
    )
    start = time.perf_counter()
    curves = offer.train(task, config, runs=SEEDS, seed=0)
    return {
        "ppo": f"offer {version('offer')}",
        "final_return": (-np.asarray(curves.penalty)[:, -1]).tolist(),
        "env_steps": np.asarray(curves.final_state.env_steps).tolist(),
        "seconds": round(time.perf_counter() - start),
    }


def table(rows: list[dict]) -> str:
    """Final return (mean ± s.e. over seeds) and steps per row; each row against the first."""
    lines = ["| PPO | seeds | final return | env steps per seed (median) | − first, unpaired |"]
    lines.append("|---|---|---|---|---|")
    first = np.asarray(rows[0]["final_return"])
    for r in rows:
        x = np.asarray(r["final_return"])
        se = x.std(ddof=1) / np.sqrt(len(x))
        diff = x.mean() - first.mean()
        both = np.sqrt(se**2 + first.var(ddof=1) / len(first))
        versus = "" if r is rows[0] else f"{diff:+.1f} ± {both:.1f} ({abs(diff) / both:.1f} s.e.)"
        steps = int(np.median(r["env_steps"]))
        mean = f"{x.mean():.1f} ± {se:.1f}"
        lines.append(f"| {r['ppo']} | {len(x)} | {mean} | {steps:,} | {versus} |")
    return "\n".join(lines)


def main() -> None:
    """``rejax STEPS``, ``offer EPISODES`` (one JSON line each) or ``--table FILE``."""
    what, arg = sys.argv[1], sys.argv[2]
    if what == "--table":
        with open(arg) as f:
            print(table([json.loads(line) for line in f if line.strip()]))
    elif what == "rejax":
        print(json.dumps(run_rejax(int(arg))))
    else:
        print(json.dumps(run_offer(int(arg))))


if __name__ == "__main__":
    main()
