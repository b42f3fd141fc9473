"""The hyper-parameters of one training run, resolved from defaults, the task and the user."""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from offer.errors import InputError

ALPHA_SCHEDULES = ("constant", "robbins-monro")
CRITICS = ("reinforce", "ac")
PRIMARIES = ("newton", "adam")
ALLOCATIONS = ("iid", "systematic")  # core/allocation.py
CURVATURES = ("auto", "hessian", "fisher")
ROBUST = {"defensive": 0.1, "trust_ratio": 3.0}  # Config.robust's levers (docs/design.md s.11)
PRESETS = ("faithful", "robust")  # ``offer run --preset``: the paper's algorithm, or ROBUST on


MAX_INT = 2**31 - 1  # the largest count a field takes (episodes, eval_every, ...)
MAX_POINTS = 1_000_000  # evaluation points a run may have (episodes / eval_every)


class ConfigError(InputError):
    """A configuration value that cannot be used; the message names it."""


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'alpha'?)`` for the closest of ``choices`` to a misspelled ``name``."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


@dataclass(frozen=True)
class Config:
    """Everything a run of Alg. 3 needs besides the task; see docs/config.md for each field.

    ``episodes`` counts iterations of Alg. 3 per run; each samples ``batch_size`` episodes (m),
    so with m > 1 a run trains on episodes x m episodes (the paper's m = 1 is the default).

    Defaults were chosen on mountain car (8 runs x 10,000 episodes, seed 1, both tasks): a
    constant alpha of 0.05 beat 0.03, 0.1, 0.15, 0.3, 1.0 and a Robbins-Monro decay from 0.1 on
    OFFER's combined penalty and PG's normal-event penalty. The proposal starts at 0.5, not p
    (see docs/design.md s.8.5 and tests/test_secondary.py).
    """

    algo: str = "offer"
    learner: str = "paper"  # the paper's Algs. 1, 2, 4, "pgpe" (parameter-space pairs), "ppo"
    critic: str = "reinforce"
    primary: str = "newton"  # Alg. 4's diagonal Newton step, or "adam" (optax, adam_lr)
    curvature: str = "auto"  # Newton's H: "hessian" (exact, linear), "fisher" (any); auto picks
    episodes: int = 10_000
    batch_size: int = 1
    allocation: str = "iid"  # a batch's z: "iid" draws, or "systematic" over discrete strata
    gamma: float = 1.0
    alpha: float = 0.05
    alpha_schedule: str = "constant"
    alpha_tau: float = 1000.0
    alpha_power: float = 0.6
    damping: float = 1e-2
    adam_lr: float = 1e-3
    baseline_lr: float = 0.05
    critic_lr: float = 0.01
    critic_lambda: float = 0.9
    proposal_lr: float = 0.05
    proposal_b1: float = 0.9
    proposal_b2: float = 0.999
    proposal_init: float = 0.5
    q_min: float = 1e-3
    trust_ratio: float = 0.0  # the primary step's norm <= this x its running scale; 0: no bound
    defensive: float = 0.0  # lam of the defensive mixture lam p + (1 - lam) f_psi; 0: the paper
    fixed_q: str = ""  # oversample's and fixed-is's proposal: "" OFFER's start, or "gust=0.3,..."
    epopt_epsilon: float = 0.1  # EPOpt's epsilon: the share of each batch's worst episodes kept
    active_rate: float = 0.1  # active-is: the weight of each batch in the proposal's statistics
    pgpe_sigma: float = 0.01  # pgpe: the hyper-policy's initial std of every parameter
    pgpe_sigma_lr: float = 0.0  # pgpe: Adam's step on log sigma; 0: sigma stays pgpe_sigma
    # ppo (PureJaxRL's ppo_continuous_action defaults; Adam's step is adam_lr, 3e-4 under ppo)
    ppo_epochs: int = 4  # ppo: epochs of Adam over each batch
    ppo_minibatches: int = 32  # ppo: minibatches per epoch, of the batch's steps
    ppo_clip: float = 0.2  # ppo: epsilon of the ratio's clip, [1 - eps, 1 + eps]
    ppo_lambda: float = 0.95  # ppo: GAE's lambda
    ppo_vf_coef: float = 0.5  # ppo: the value loss's weight
    ppo_ent_coef: float = 0.0  # ppo: the entropy bonus's weight
    ppo_max_grad_norm: float = 0.5  # ppo: global-norm clip of each minibatch's gradient
    eval_every: int = 250
    eval_episodes: int = 10

    def replace(self, **changes: Any) -> Config:
        """A copy with some fields changed, validated."""
        names = [f.name for f in dataclasses.fields(self)]
        unknown = sorted(set(changes) - set(names))
        if unknown:
            raise ConfigError(
                "unknown config field(s): "
                + ", ".join(f"{u}{did_you_mean(u, names)}" for u in unknown)
            )
        typed = {k: _coerce(k, type(getattr(self, k)), v) for k, v in changes.items()}
        return dataclasses.replace(self, **typed).validated()

    def validated(self) -> Config:
        """Self, after checking every field; raises ConfigError naming the first bad one."""
        from offer.core.algorithm import algorithms  # the registry loads the algorithms

        if self.algo not in algorithms():
            raise ConfigError(f"unknown algo {self.algo!r}; choose from {', '.join(algorithms())}")
        from offer.core.learner import learners

        if self.learner not in learners():
            raise ConfigError(
                f"unknown learner {self.learner!r}; choose from {', '.join(learners())}"
            )
        if self.critic not in CRITICS:
            raise ConfigError(f"unknown critic {self.critic!r}; choose from {', '.join(CRITICS)}")
        for name, choices in (("primary", PRIMARIES), ("curvature", CURVATURES)):
            if getattr(self, name) not in choices:
                raise ConfigError(
                    f"unknown {name} {getattr(self, name)!r}; choose from {', '.join(choices)}"
                )
        if self.allocation not in ALLOCATIONS:
            raise ConfigError(
                f"unknown allocation {self.allocation!r}; choose from {', '.join(ALLOCATIONS)}"
            )
        if self.alpha_schedule not in ALPHA_SCHEDULES:
            raise ConfigError(
                f"unknown alpha_schedule {self.alpha_schedule!r}; "
                f"choose from {', '.join(ALPHA_SCHEDULES)}"
            )
        for name in ("episodes", "batch_size", "eval_every", "eval_episodes"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        points = -(-self.episodes // self.eval_every)
        if points > MAX_POINTS:
            raise ConfigError(
                f"episodes / eval_every = {points:,} evaluation points, more than {MAX_POINTS:,}: "
                "raise eval_every"
            )
        for name in ("alpha", "alpha_tau", "proposal_lr", "adam_lr"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0.5 < self.alpha_power <= 1.0:
            raise ConfigError(
                f"alpha_power must be in (0.5, 1] (Robbins-Monro), got {self.alpha_power}"
            )
        if not self.pgpe_sigma > 0:
            raise ConfigError(f"pgpe_sigma must be > 0, got {self.pgpe_sigma}")
        if self.pgpe_sigma_lr < 0:
            raise ConfigError(
                f"pgpe_sigma_lr must be >= 0 (0: sigma fixed), got {self.pgpe_sigma_lr}"
            )
        for name in ("ppo_epochs", "ppo_minibatches"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("ppo_clip", "ppo_max_grad_norm"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.ppo_lambda <= 1.0:
            raise ConfigError(f"ppo_lambda must be in [0, 1], got {self.ppo_lambda}")
        for name in ("ppo_vf_coef", "ppo_ent_coef"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.damping < 0:
            raise ConfigError(f"damping must be >= 0, got {self.damping}")
        if not 0.0 < self.gamma <= 1.0:
            raise ConfigError(f"gamma must be in (0, 1], got {self.gamma}")
        if not 0.0 < self.baseline_lr <= 1.0:
            raise ConfigError(f"baseline_lr must be in (0, 1], got {self.baseline_lr}")
        if not self.critic_lr > 0:
            raise ConfigError(f"critic_lr must be > 0, got {self.critic_lr}")
        if not 0.0 <= self.critic_lambda <= 1.0:
            raise ConfigError(f"critic_lambda must be in [0, 1], got {self.critic_lambda}")
        for name in ("proposal_b1", "proposal_b2"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ConfigError(f"{name} must be in [0, 1), got {getattr(self, name)}")
        if not (self.trust_ratio == 0.0 or self.trust_ratio >= 1.0):
            raise ConfigError(
                f"trust_ratio must be 0 (no bound) or >= 1 (a multiple of the steps' running "
                f"scale), got {self.trust_ratio}"
            )
        if not 0.0 <= self.defensive < 1.0:
            raise ConfigError(
                f"defensive must be in [0, 1) (the share of episodes drawn from p), got "
                f"{self.defensive}"
            )
        for name in ("epopt_epsilon", "active_rate"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in (0, 1], got {getattr(self, name)}")
        if self.algo == "epopt" and self.batch_size * self.epopt_epsilon < 1.0:
            raise ConfigError(
                f"epopt keeps the worst epopt_epsilon = {self.epopt_epsilon:g} of each batch: "
                f"batch_size must be at least {math.ceil(1 / self.epopt_epsilon)}, got "
                f"{self.batch_size}"
            )
        if self.algo == "active-is" and self.defensive == 0.0:
            raise ConfigError(
                "active-is fits its proposal inside a defensive mixture: defensive must be > 0 "
                "(its default is 0.1)"
            )
        for item in filter(None, (p.strip() for p in self.fixed_q.split(","))):
            if item.count("=") != 1 or not all(part.strip() for part in item.split("=")):
                raise ConfigError(f"fixed_q takes NAME=VALUE pairs, e.g. gust=0.3; got {item!r}")
        if not 0.0 < self.q_min < 0.5:
            raise ConfigError(f"q_min must be in (0, 0.5), got {self.q_min}")
        if not self.q_min <= self.proposal_init <= 1.0 - self.q_min:
            raise ConfigError(
                f"proposal_init must be a probability in [q_min, 1 - q_min] = "
                f"[{self.q_min}, {1 - self.q_min}], got {self.proposal_init}"
            )
        return self

    def robust(self) -> Config:
        """A copy with the robust levers on (``ROBUST``: the defensive mixture and the trust
        region; docs/design.md s.11), the rest unchanged."""
        return self.replace(**ROBUST)

    def preset(self, name: str) -> Config:
        """A preset on top of this config: ``faithful`` (itself) or ``robust`` (``robust()``)."""
        if name not in PRESETS:
            raise ConfigError(f"unknown preset {name!r}; choose from {', '.join(PRESETS)}")
        return self.robust() if name == "robust" else self

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (for config.json)."""
        return dataclasses.asdict(self)


def _coerce(name: str, kind: type, value: Any) -> Any:
    """A value (a command-line string, or a JSON/TOML value) as a field's type, never by silent
    rounding: an int field takes an integer (``1e4`` as a string too), not 100.9 or true; a
    float field a finite number; a str field a string."""
    wrong = ConfigError(f"{name} must be {kind.__name__}, got {value!r}")
    if isinstance(value, bool) and kind is not bool:
        raise wrong
    if kind is str:
        if not isinstance(value, str):
            raise wrong
        return value
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise wrong from None
    if not math.isfinite(number):
        raise wrong
    if kind is int:
        if isinstance(value, float | str) and not number.is_integer():
            raise wrong
        if abs(number) > MAX_INT:
            raise ConfigError(f"{name} must be at most {MAX_INT:,}, got {value!r}")
        return int(value) if isinstance(value, int) else int(number)
    return kind(value)
