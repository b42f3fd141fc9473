"""``offer bench`` at a tiny budget: the rows it promises exist and its table prints them."""

import pytest

from offer.core.algorithm import algorithms
from offer.studies.bench import OFFER_ROUNDS, format_table, run_benchmark


@pytest.mark.slow
def test_the_benchmark_has_robust_and_per_method_rows_next_to_the_faithful_one():
    result = run_benchmark(
        runs=(2,),
        episodes=40,
        numpy_seconds=0.5,
        gym_steps=1000,
        log=lambda m: None,
        host_batches=(),
        mlp_runs=(),
        mlp_adam_runs=(),
        helicopter_runs=0,
        robust_runs=2,
        method_runs=2,
        learner_runs=2,
    )
    faithful, robust = result["offer"]
    assert "preset" not in faithful and robust["preset"] == "robust"
    assert robust["runs"] == faithful["runs"] == 2 and robust["env_steps"] > 0
    rates = sorted(faithful["rates"])
    assert len(rates) == OFFER_ROUNDS and faithful["env_steps_per_s"] == rates[len(rates) // 2]
    table = format_table(result)
    assert "| linear | newton (hessian) | 2 |" in table
    assert "| linear (robust) | newton (hessian) | 2 |" in table
    methods = {row["algo"]: row for row in result["methods"]}
    assert set(methods) == set(algorithms()) and methods["offer"]["vs_offer"] == 1.0
    assert {row["episodes_per_run"] for row in methods.values()} == {40}  # EPOpt: 2 iterations x 20
    assert methods["epopt"]["episodes_per_iteration"] == 20 and methods["pg"]["rates"]
    for name in algorithms():
        assert f"| {name} | {methods[name]['episodes_per_iteration']} |" in table
    learners = {(row["algo"], row["learner"]): row for row in result["learners"]}
    assert set(learners) == {(a, lr) for a in ("offer", "pg") for lr in ("paper", "pgpe", "ppo")}
    assert learners["pg", "paper"]["vs_paper"] == 1.0 and learners["pg", "pgpe"]["rates"]
    assert learners["offer", "pgpe"]["episodes_per_iteration"] == 100  # 50 pairs
    assert learners["offer", "ppo"]["episodes_per_iteration"] == 50
    assert "| mountain-car-unaliased | offer | pgpe | 100 |" in table
    for lr in ("paper", "pgpe", "ppo"):  # offer's episodes per second over pg's, same learner
        offer, pg = learners["offer", lr], learners["pg", lr]
        assert offer["offer_vs_pg"] == offer["episodes_per_s"] / pg["episodes_per_s"]
        assert pg["offer_vs_pg"] == offer["offer_vs_pg"]


def test_a_negative_helicopter_runs_is_refused_in_one_line(capsys):
    from offer.cli import main

    assert main(["bench", "--helicopter-runs", "-1"]) == 2
    err = capsys.readouterr().err
    assert err == "offer: error: --helicopter-runs must be >= 0, got -1\n", err
