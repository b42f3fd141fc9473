"""The built-in tasks: the paper's four panels and the tasks beyond it (``BUILTIN``)."""

from __future__ import annotations

from dataclasses import replace

from offer.core.config import Config
from offer.core.task import PolicyDefaults, Task
from offer.envs import MountainCar
from offer.envs.helicopter import BASELINE_GAINS, Gust, Helicopter, HelicopterParams
from offer.envs.robot_arm import RobotArm, RobotArmParams
from offer.envvars import Bernoulli, Normal, Product
from offer.features import Linear, ModulatedTileCoding, TileCoding
from offer.policies import LinearGaussian, LinearSoftmax

# PGPE's Adam step on the paper's tasks: the best of 0.003, 0.01, 0.03, 0.1 (0.3 for mountain car)
# by the mean of OFFER's and PG's final expected penalty (8 runs, 10,000 episodes, seed 1, sigma
# 0.01; docs/pgpe/README.md, "The other tasks"); mountain car's three tasks take unaliased's
MOUNTAIN_CAR_PGPE = {"adam_lr": 0.1}
ROBOT_ARM_PGPE = {"adam_lr": 0.01}


def _mountain_car(aliased: bool) -> Task:
    """Mountain car with a rare event; aliased tasks share features across events."""
    features = TileCoding(
        low=(-1.2, -0.07), high=(0.6, 0.07), tiles=6, tilings=4, copies=1 if aliased else 2
    )
    name = "mountain-car-aliased" if aliased else "mountain-car-unaliased"
    how = (
        "one tile coding shared by both events, flag unobserved"
        if aliased
        else "the flag is observed and the tile coding is duplicated per event"
    )
    return Task(
        name=name,
        env=MountainCar(observe_event=not aliased),
        envvars=Product(rare=Bernoulli(0.01, labels=("normal", "rare"))),
        features=features,
        policy=LinearSoftmax(features.dim, 3),
        description=f"Figure 1{'b' if aliased else 'a'}: mountain car, P(rare)=0.01, {how}",
        learner_defaults={"pgpe": MOUNTAIN_CAR_PGPE},
    )


def _mountain_car_4feature() -> Task:
    """Figure 1c: two triggers that make the rare event together, slippery and jittery."""
    features = TileCoding(low=(-1.2, -0.07), high=(0.6, 0.07), tiles=6, tilings=4, copies=2)
    return Task(
        name="mountain-car-4feature",
        env=MountainCar(observe_event=True, rare_from=(0, 1), slippery_from=2, jittery_from=3),
        envvars=Product(
            trigger_a=Bernoulli(0.1),
            trigger_b=Bernoulli(0.1),
            slippery=Bernoulli(0.2),
            jittery=Bernoulli(0.2),
        ),
        features=features,
        policy=LinearSoftmax(features.dim, 3),
        description="Figure 1c: mountain car, rare event iff both triggers (0.1 each, so P=0.01),"
        " slippery (0.2: weaker engine) and jittery (0.2: noisy velocity); rare flag observed",
        learner_defaults={"pgpe": MOUNTAIN_CAR_PGPE},
    )


def _robot_arm() -> Task:
    """Figure 1d: a three-joint arm; the wall is usually far, near with probability 0.02.

    Faithful defaults (the paper does not give the arm's features; q_min is ours). Recommended
    where the paper is silent (docs/robot-arm/README.md, 48 runs each): 8 of OFFER's 48 runs
    learn the near wall and lose it (shared tile weights, saturated actions); separate far and
    near features (``ModulatedTileCoding(shared=False)``) or a floor ``q_min = 0.2`` on P(near)
    leave 1 lost run, at no cost on the far wall.
    """
    pr = RobotArmParams()
    tiling = TileCoding(low=pr.low, high=pr.high, tiles=5, tilings=4)
    features = ModulatedTileCoding(tiling, mod_index=3, mod_low=pr.wall_near, mod_high=pr.wall_far)
    return Task(
        name="robot-arm",
        env=RobotArm(pr),
        envvars=Product(near=Bernoulli(0.02, labels=("far", "near"))),
        features=features,
        policy=LinearGaussian(features.dim, 3, sigma=0.2),
        description="Figure 1d: 3-joint arm reaching a target; the wall is near (x=1.2, in the"
        " way of the direct swing) with probability 0.02, else far; penalty distance, 2000 on a"
        " hit",
        learner_defaults={"pgpe": ROBOT_ARM_PGPE},
    )


def _robot_arm_continuous() -> Task:
    """Beyond the paper: the wall's position is N(3.0, 0.6^2), whose thin tail nears the arm."""
    task = _robot_arm()
    return replace(
        task,
        name="robot-arm-continuous",
        env=RobotArm(task.env.params, wall_from="position"),
        envvars=Product(wall=Normal(3.0, 0.6)),
        description="beyond the paper: the arm with the wall at x ~ N(3.0, 0.6^2), so P(x < 1.5)"
        " = 0.6%; the proposal is a Normal with learned mean and std",
    )


HOVER_STEPS = 600  # 60 s of flight: the competition's 6000 would cost 10x the compute per run
HOVER_WIND_STD = 0.2  # 2008 wind parameters ~ N(0, 0.2^2) per axis: 1 m/s std, 5 m/s at 5 std
HOVER_SIGMA = 0.02  # the policy's exploration noise on each of the four controls in [-1, 1]
# the largest of 0.01, 0.003, 0.001 at which neither OFFER's nor PG's median run diverged on
# helicopter-gust (16 runs, 10,000 episodes, seed 0; docs/helicopter/README.md); at 0.05 both do
HOVER_ALPHA = 0.001
GUST = Gust(speed=15.0, duration=4.0, earliest=5.0, latest=45.0)
# PGPE on the helicopter: the best sigma of the levers (0.01, 0.003, 0.001 at Adam 0.0002) and
# that step, which beat Adam 0.001 (docs/pgpe/README.md, helicopter-gust, 8 runs, seed 0)
HOVER_PGPE = {"pgpe_sigma": 0.001, "adam_lr": 2e-4}
# PPO on the helicopter: Adam at 3e-6, the best of 3e-4 (PureJaxRL's), 3e-5 and 3e-6 (4 runs,
# 2,000 episodes, seed 1; docs/ppo/README.md): at 3e-4 every run ends far above the start
HOVER_PPO = {"adam_lr": 3e-6}
# the residual network on helicopter-gust (--policy residual): 64x64 under PGPE at sigma 0.002
# and Adam 2e-4, the best OFFER row of widths 32/64/128 x sigma 0.0005-0.004 (8 runs, seed 0,
# 10,000 episodes; docs/helicopter/README.md, "The residual network")
GUST_RESIDUAL = PolicyDefaults(
    {"hidden": (64, 64)}, {"pgpe": {"pgpe_sigma": 0.002, "adam_lr": 2e-4}}
)


def _helicopter(gust: bool) -> Task:
    """Beyond the paper: hovering in a random static wind, with (``gust``) a rare 1-cos gust."""
    features = Linear(center=(0.0,) * 12, scale=(1.0,) * 12)
    envvars = {"wind": Normal(0.0, HOVER_WIND_STD, shape=(2,), cells=1)}
    if gust:
        envvars["gust"] = Bernoulli(0.01, labels=("calm", "gust"))
    what = (
        f"; with probability 0.01 a {GUST.speed:g} m/s 1-cos gust of {GUST.duration:g} s from"
        f" a random direction at a random moment in [{GUST.earliest:g}, {GUST.latest:g}] s"
        if gust
        else ""
    )
    return Task(
        name="helicopter-gust" if gust else "helicopter-hover",
        env=Helicopter(HelicopterParams(max_steps=HOVER_STEPS), GUST if gust else None),
        envvars=Product(**envvars),
        features=features,
        policy=LinearGaussian(features.dim, 4, sigma=HOVER_SIGMA, initial=BASELINE_GAINS),
        defaults=Config(alpha=HOVER_ALPHA, eval_every=500),
        learner_defaults={"pgpe": HOVER_PGPE, "ppo": HOVER_PPO},
        policy_defaults={"residual": GUST_RESIDUAL} if gust else {},
        description=f"beyond the paper: XCell Tempest hovering for {HOVER_STEPS // 10} s in a"
        f" static wind ~ N(0, {5 * HOVER_WIND_STD:g} m/s) per axis{what}; linear Gaussian"
        " policy on the 12 observations and a bias, from the competition's baseline controller",
    )


BUILTIN = {
    "mountain-car-unaliased": lambda: _mountain_car(aliased=False),
    "mountain-car-aliased": lambda: _mountain_car(aliased=True),
    "mountain-car-4feature": _mountain_car_4feature,
    "robot-arm": _robot_arm,
    "robot-arm-continuous": _robot_arm_continuous,
    "helicopter-hover": lambda: _helicopter(gust=False),
    "helicopter-gust": lambda: _helicopter(gust=True),
}
