"""The paper's tasks: an environment, its environment variables, features, policy, defaults."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from offer.config import Config, ConfigError
from offer.envs import MountainCar
from offer.envs.robot_arm import RobotArm, RobotArmParams
from offer.envvars import Bernoulli, Normal, Product
from offer.features import ModulatedTileCoding, TileCoding
from offer.policies import LinearGaussian, LinearSoftmax, Policy


@dataclass(frozen=True, eq=False)
class Task:
    """What Alg. 3 needs to know about a problem; bring your own by constructing one."""

    name: str
    env: Any
    envvars: Product
    features: TileCoding | ModulatedTileCoding
    policy: Policy
    defaults: Config = field(default_factory=Config)
    description: str = ""

    def with_p(self, **p: float) -> Task:
        """The same task with some true probabilities of environment variables replaced."""
        return replace(self, envvars=self.envvars.with_p(**p))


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
    )


def _robot_arm() -> Task:
    """Figure 1d: a three-joint arm; the wall is usually far, near with probability 0.02."""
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


_REGISTRY = {
    "mountain-car-unaliased": lambda: _mountain_car(aliased=False),
    "mountain-car-aliased": lambda: _mountain_car(aliased=True),
    "mountain-car-4feature": _mountain_car_4feature,
    "robot-arm": _robot_arm,
    "robot-arm-continuous": _robot_arm_continuous,
}


def tasks() -> list[str]:
    """Names of the built-in tasks."""
    return list(_REGISTRY)


def make(name: str) -> Task:
    """The built-in task called ``name``."""
    if name not in _REGISTRY:
        raise ConfigError(f"unknown task {name!r}; choose from {', '.join(_REGISTRY)}")
    return _REGISTRY[name]()
