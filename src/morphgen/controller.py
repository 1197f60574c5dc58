"""The controller: a one-hidden-layer feed-forward network, flat for the optimiser, batched for rollouts.

Flat layout of one candidate's weights: W1 (obs x hidden, row-major), b1 (hidden),
W2 (hidden x act, row-major), b2 (act). The output layer always uses tanh (actions in [-1, 1]).
The paper puts tanh on the hidden layer too; the authors' network (nn.py) has none there and
feeds the output layer's bias a constant tanh(1) instead of 1 (``output_bias_input``).

The forward pass is ``fixedmath``'s: every product, sum and tanh rounds the same on any CPU, so an
episode does not depend on which BLAS or SIMD kernels the machine would pick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphgen.core import fixedmath
from morphgen.core.checks import int_at_least, one_of
from morphgen.errors import ConfigError

ACTIVATIONS = ("tanh", "identity")


@dataclass(frozen=True)
class Controller:
    """Shape and activation of the network; the weights live elsewhere."""

    obs_dim: int
    act_dim: int
    hidden: int = 20
    hidden_activation: str = "tanh"
    output_bias_input: float = 1.0
    """The constant the output layer's bias weights multiply (the authors': tanh(1))."""

    def __post_init__(self) -> None:
        int_at_least("controller.hidden", self.hidden, 1)
        one_of("controller.hidden_activation", self.hidden_activation, ACTIVATIONS)
        value = self.output_bias_input
        if not isinstance(value, int | float) or isinstance(value, bool) or not np.isfinite(value):
            raise ConfigError(f"controller.output_bias_input must be a finite number, got {value!r}")

    @property
    def n_weights(self) -> int:
        return (self.obs_dim + 1) * self.hidden + (self.hidden + 1) * self.act_dim

    def layers(self, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """K candidates' flat weights (K, n_weights) as their layers: W1 (K, obs, hidden), b1 (K, hidden),
        W2 (K, hidden, act) and the output bias times ``output_bias_input`` (K, act)."""
        weights = np.asarray(weights, dtype=np.float64)
        if weights.ndim != 2 or weights.shape[1] != self.n_weights:
            raise ConfigError(f"weights must have shape (K, {self.n_weights}), got {weights.shape}")
        k, i, h, o = len(weights), self.obs_dim, self.hidden, self.act_dim
        w1, b1, w2, b2 = np.split(weights, np.cumsum([i * h, h, h * o]), axis=1)
        return w1.reshape(k, i, h), b1, w2.reshape(k, h, o), b2 * self.output_bias_input

    def policy(self, weights: np.ndarray) -> BatchPolicy:
        """A batched policy for ``weights`` of shape (K, n_weights): one call acts for all K."""
        return BatchPolicy(self, weights)


class BatchPolicy:
    """K networks acting on K observations with one batched call.

    Rows can be swapped, so a rollout can keep its still-running episodes in a prefix.
    """

    def __init__(self, controller: Controller, weights: np.ndarray):
        w1, b1, w2, self.b2 = controller.layers(weights)
        # Input-major (inputs, K, units): each input's slice of the products is one contiguous block.
        self.w1 = np.ascontiguousarray(w1.transpose(1, 0, 2))
        self.b1 = np.ascontiguousarray(b1)
        self.w2 = np.ascontiguousarray(w2.transpose(1, 0, 2))
        self.obs = np.zeros((len(b1), 1, controller.obs_dim))
        self._tanh_hidden = controller.hidden_activation == "tanh"

    def act(self, n: int) -> np.ndarray:
        """Actions (n, act_dim) for the observations in ``self.obs[:n]``."""
        hid = fixedmath.sum_leading(self.obs[:n, 0].T[:, :, None] * self.w1[:, :n])
        hid += self.b1[:n]
        if self._tanh_hidden:
            hid = fixedmath.tanh(hid)
        out = fixedmath.sum_leading(hid.T[:, :, None] * self.w2[:, :n])
        out += self.b2[:n]
        return fixedmath.tanh(out)

    def swap(self, a: int, b: int) -> None:
        """Exchange rows a and b (weights and pending observation)."""
        for arr in (self.b1, self.b2, self.obs):
            arr[[a, b]] = arr[[b, a]]
        for arr in (self.w1, self.w2):
            arr[:, [a, b]] = arr[:, [b, a]]
