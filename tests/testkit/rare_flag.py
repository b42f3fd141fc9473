"""The synthetic rare flag of the secondary optimisation's tests: p(rare) = 0.01, 32 seeds."""

from offer.envvars import Bernoulli, Product

EV = Product(rare=Bernoulli(0.01))
SEEDS = 32  # independent runs of each statistical check (standard errors over these)
