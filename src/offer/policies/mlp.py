"""Neural policies: a flax MLP from (optionally normalised) inputs to a softmax or a Gaussian.

The network reads the dense input vector x of a state (the features ``(idx, val)`` scattered
into ``obs_dim`` entries: the raw observation when the features are ``features.Raw``), and
outputs the softmax's logits (``Discrete``) or the Gaussian's mean (``Gaussian``, with a
state-independent log-std, fixed or learned). Actions are not squashed: the environment clips
them, as the linear Gaussian's are.

Parameters are ``{"net": flax params[, "log_std": (A,)][, "obs": running statistics]}``. With
``normalize`` the input is (x - mean) / std under running statistics of the inputs seen in
training (updated after each batch by ``update``, outside the gradient), clipped to +-CLIP.

``fisher`` uses the exact per-layer form (docs/design.md s.10): a dense layer's per-step
gradient is the outer product of its input x_t and the backpropagated error delta_t at its
output, so sum_t c_t (grad)^2 = (x^2)^T (c delta^2), and one backward pass (``flax``'s
``perturb``) gives every delta_t. Memory is that of the activations, not T copies of params.
The same pass gives the score, x^T (c delta) (``score_and_fisher``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from offer.errors import InputError
from offer.policies.base import Params, Policy, categorical_from_uniform, uniform_block

ACTIVATIONS = {"tanh": jnp.tanh, "relu": jax.nn.relu}
CLIP = 10.0  # normalised inputs are clipped to +-CLIP
OUT_SCALE = 0.01  # the output layer starts small: a near-uniform softmax, a near-zero mean
VAR_FLOOR = 1e-8


@dataclass(frozen=True)
class Discrete:
    """``n`` discrete actions, pi(.|s) = softmax(network(s))."""

    n: int


@dataclass(frozen=True)
class Gaussian:
    """``n`` continuous action dimensions, N(network(s), exp(log_std)^2 I)."""

    n: int
    log_std: float = -0.5
    learn_std: bool = False


class Network(nn.Module):
    """Dense layers ``hidden`` with an activation, then a linear output of size ``outputs``.

    Each layer's input is sown into ``"inputs"`` and its output can be perturbed
    (``"perturbations"``), which is how ``MLP.fisher`` reads per-step inputs and errors.
    """

    hidden: tuple[int, ...]
    outputs: int
    activation: str
    use_bias: bool

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        """The network's output at x (any leading axes)."""
        widths = [*self.hidden, self.outputs]
        for i, width in enumerate(widths):
            name = layer_name(i, len(widths))
            self.sow("inputs", f"{name}_input", x)
            dense = nn.Dense(width, use_bias=self.use_bias, name=name)
            x = self.perturb(f"{name}_output", dense(x))
            if i < len(widths) - 1:
                x = ACTIVATIONS[self.activation](x)
        return x


def layer_name(i: int, layers: int) -> str:
    """``hidden_<i>`` for the hidden layers, ``out`` for the last."""
    return "out" if i == layers - 1 else f"hidden_{i}"


@dataclass(frozen=True)
class MLP(Policy):
    """A multi-layer perceptron policy over an input of ``obs_dim`` entries."""

    obs_dim: int
    actions: Discrete | Gaussian
    hidden: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    normalize: bool = True
    use_bias: bool = True
    network: Network = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.actions, Discrete | Gaussian):
            raise InputError(f"actions must be Discrete(n) or Gaussian(n), got {self.actions!r}")
        if self.actions.n < 1 or self.obs_dim < 1:
            raise InputError(f"obs_dim and actions.n must be >= 1, got {self.obs_dim}, {self}")
        if any(int(w) < 1 for w in self.hidden):
            raise InputError(f"hidden widths must be >= 1, got {self.hidden}")
        if isinstance(self.actions, Gaussian) and not math.isfinite(self.actions.log_std):
            raise InputError(f"log_std must be a finite number, got {self.actions.log_std}")
        if self.activation not in ACTIVATIONS:
            raise InputError(
                f"unknown activation {self.activation!r}; choose from {', '.join(ACTIVATIONS)}"
            )
        object.__setattr__(self, "hidden", tuple(int(w) for w in self.hidden))
        network = Network(self.hidden, self.actions.n, self.activation, self.use_bias)
        object.__setattr__(self, "network", network)

    @property
    def dim(self) -> int:
        """The number of inputs (the features' dim)."""
        return self.obs_dim

    @property
    def n_actions(self) -> int:
        """Discrete actions, or continuous action dimensions."""
        return self.actions.n

    @property
    def discrete(self) -> bool:
        """Whether the actions are discrete (softmax) rather than continuous (Gaussian)."""
        return isinstance(self.actions, Discrete)

    def init(self, key: jax.Array) -> Params:
        """Flax's default initialisation, the output layer scaled by OUT_SCALE; statistics of
        no inputs yet (mean 0, variance 1)."""
        variables = self.network.init(key, jnp.zeros((self.obs_dim,), jnp.float32))
        net = dict(variables["params"])
        net["out"] = jax.tree.map(lambda x: OUT_SCALE * x, net["out"])
        params: dict[str, Any] = {"net": net}
        if not self.discrete and self.actions.learn_std:
            params["log_std"] = jnp.full((self.actions.n,), self.actions.log_std, jnp.float32)
        if self.normalize:
            params["obs"] = {
                "mean": jnp.zeros((self.obs_dim,), jnp.float32),
                "var": jnp.ones((self.obs_dim,), jnp.float32),
                "count": jnp.zeros((), jnp.float32),
            }
        return params

    def inputs(self, params: Params, idx: jax.Array, val: jax.Array) -> jax.Array:
        """The network's input at a state: features scattered densely, then normalised."""
        x = self._raw(idx, val)
        if not self.normalize:
            return x
        stats = jax.lax.stop_gradient(params["obs"])
        return jnp.clip((x - stats["mean"]) / jnp.sqrt(stats["var"] + VAR_FLOOR), -CLIP, CLIP)

    def log_std(self, params: Params) -> jax.Array:
        """The Gaussian's log standard deviations (A,)."""
        if self.actions.learn_std:
            return params["log_std"]
        return jnp.full((self.actions.n,), self.actions.log_std)

    def noise(self, key: jax.Array, steps: int) -> jax.Array:
        """One uniform per step (discrete), or a standard normal vector per step."""
        if self.discrete:
            return jax.random.uniform(key, (steps,))
        return jax.random.normal(key, (steps, self.actions.n))

    def noise_block(self, key: jax.Array, start: jax.Array | int, steps: int) -> jax.Array | None:
        """Steps [start, start + steps) of a discrete policy's ``noise``, drawn alone."""
        if not self.discrete or type(self).noise is not MLP.noise:
            return None
        return uniform_block(key, start, steps)

    def output(self, params: Params, idx: jax.Array, val: jax.Array) -> jax.Array:
        """The network's output at a state: the softmax's logits or the Gaussian's mean."""
        return self.network.apply({"params": params["net"]}, self.inputs(params, idx, val))

    def act(self, params: Params, idx: jax.Array, val: jax.Array, noise: jax.Array):
        """a ~ pi(.|s) given the step's noise; returns a and pi(.|s) (or the mean)."""
        out = self.output(params, idx, val)
        if self.discrete:
            pi = jax.nn.softmax(out)
            return categorical_from_uniform(pi, noise), pi
        return out + jnp.exp(self.log_std(params)) * noise, out

    def _log_prob_out(
        self, out: jax.Array, action: jax.Array, log_std: jax.Array | None
    ) -> jax.Array:
        """log pi(a|s) from the network's output(s) (leading axes allowed)."""
        if self.discrete:
            logp = jax.nn.log_softmax(out)
            return jnp.take_along_axis(logp, action[..., None].astype(jnp.int32), -1)[..., 0]
        z = (action - out) * jnp.exp(-log_std)
        return jnp.sum(-0.5 * z**2 - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)

    def log_prob(self, params: Params, idx: jax.Array, val: jax.Array, action: jax.Array):
        """log pi(a|s)."""
        out = self.output(params, idx, val)
        return self._log_prob_out(out, action, None if self.discrete else self.log_std(params))

    def fisher(self, params: Params, traj: Any, coef: jax.Array) -> Params:
        """sum_t coef_t (grad log pi(a_t|s_t))^2, exactly, from per-layer inputs and errors."""
        return self.score_and_fisher(params, traj, None, coef)[1]

    def score_and_fisher(
        self, params: Params, traj: Any, coef_g: jax.Array | None, coef_h: jax.Array
    ) -> tuple[Params | None, Params]:
        """sum_t coef_g_t grad log pi and sum_t coef_h_t (grad log pi)^2 from one backward pass:
        a dense layer's are x^T (c delta) and (x^2)^T (c delta^2) (skipped if coef_g is None)."""
        x = jax.vmap(self.inputs, (None, 0, 0))(params, traj.idx, traj.val)
        steps = x.shape[0]
        widths = [*self.hidden, self.actions.n]
        names = [layer_name(i, len(widths)) for i in range(len(widths))]
        zeros = {
            "net": {
                f"{n}_output": jnp.zeros((steps, w), x.dtype)
                for n, w in zip(names, widths, strict=True)
            },
            "log_std": jnp.zeros((steps, self.actions.n), x.dtype),
        }

        def total(perturbation: dict) -> tuple[jax.Array, Any]:
            out, sown = self.network.apply(
                {"params": params["net"], "perturbations": perturbation["net"]},
                x,
                mutable=["inputs"],
            )
            log_std = None if self.discrete else self.log_std(params) + perturbation["log_std"]
            return jnp.sum(self._log_prob_out(out, traj.action, log_std)), sown["inputs"]

        delta, sown = jax.grad(total, has_aux=True)(zeros)

        def sums(coef: jax.Array, power: int) -> Params:
            net = {}
            for name in names:
                inputs = sown[f"{name}_input"][0] ** power
                error = coef[:, None] * delta["net"][f"{name}_output"] ** power
                net[name] = {"kernel": inputs.T @ error}
                if self.use_bias:
                    net[name]["bias"] = jnp.sum(error, axis=0)
            result = {"net": net}
            if "log_std" in params:
                result["log_std"] = coef @ delta["log_std"] ** power
            if "obs" in params:
                result["obs"] = jax.tree.map(jnp.zeros_like, params["obs"])
            return result

        return (None if coef_g is None else sums(coef_g, 1)), sums(coef_h, 2)

    def explored(self, params: Params) -> Params:
        """Every leaf but the input statistics (``update`` keeps them)."""
        mask = jax.tree.map(lambda _: True, params)
        if "obs" in params:
            mask["obs"] = jax.tree.map(lambda _: False, params["obs"])
        return mask

    def update(self, params: Params, trajs: Any) -> Params:
        """Merge the inputs of a batch's steps (mask-weighted) into the running statistics."""
        if not self.normalize:
            return params
        x = jax.vmap(jax.vmap(self._raw))(trajs.idx, trajs.val).reshape(-1, self.obs_dim)
        mask = trajs.mask.reshape(-1)
        n_b = jnp.sum(mask)
        mean_b = mask @ x / jnp.maximum(n_b, 1.0)
        var_b = mask @ (x - mean_b) ** 2 / jnp.maximum(n_b, 1.0)
        old = params["obs"]
        n = old["count"] + n_b
        share = n_b / jnp.maximum(n, 1.0)
        delta = mean_b - old["mean"]
        mean = old["mean"] + delta * share
        var = old["var"] * (1.0 - share) + var_b * share + delta**2 * share * (1.0 - share)
        fresh = {"mean": mean, "var": var, "count": n}
        return {**params, "obs": jax.tree.map(lambda a, b: jnp.where(n_b > 0, a, b), fresh, old)}

    def _raw(self, idx: jax.Array, val: jax.Array) -> jax.Array:
        return jnp.zeros((self.obs_dim,), val.dtype).at[idx].add(val)

    def describe(self) -> dict[str, Any]:
        """Kind and architecture, for config.json."""
        actions = (
            {"kind": "discrete", "n": self.actions.n}
            if self.discrete
            else {
                "kind": "gaussian",
                "n": self.actions.n,
                "log_std": self.actions.log_std,
                "learn_std": self.actions.learn_std,
            }
        )
        return {
            "kind": "mlp",
            "obs_dim": self.obs_dim,
            "actions": actions,
            "hidden": list(self.hidden),
            "activation": self.activation,
            "normalize": self.normalize,
            "use_bias": self.use_bias,
        }
