"""The smallest sweep file: mountain car, OFFER and PG, 2 seeds x 2 alphas of 2 runs each."""

TINY = """
tasks = ["mountain-car-unaliased"]
algos = ["offer", "pg"]
runs = 2
seeds = [0, 1]
[config]
episodes = 20
eval_every = 10
eval_episodes = 2
[grid]
alpha = [0.03, 0.05]
"""
