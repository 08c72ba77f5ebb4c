"""Gaussian radial basis function networks over the normalised obstacle state.

Features
    The inputs (by default the method's obstacle state ``(ū, v̄, Õ)``, columns of the
    ``Avoid-v0`` observation named in :data:`~skydodge.envs.avoid.STATE_FEATURES`) are scaled to
    ``x̂ = (x − low) / (high − low)`` and compared with ``K`` centres ``c_k`` on a regular grid
    over ``[0, 1]^D`` (``centres[d]`` points along input ``d``)::

        z_k(x) = −½ Σ_d ((x̂_d − c_kd) / σ_d)²,      σ_d = width · (grid spacing along d)

    so ``width = 1`` makes neighbouring Gaussians cross at ``exp(−⅛) ≈ 0.88`` of their peak:
    smooth interpolation without washing out the grid. With ``normalised`` (the default) the
    features are ``φ = softmax(z)`` — a partition of unity, so the network extrapolates beyond
    the grid as its nearest centres instead of decaying to zero, and a constant needs no bias
    feature; otherwise ``φ = exp(z)``. Computing through ``z`` keeps far-away inputs finite.

Network
    ``f(x) = Wᵀ φ(x)`` with ``W`` of shape ``(K, outputs)``: linear in its weights, so the
    gradient with respect to ``W`` is ``φ(x)`` itself and least squares fits it in closed form.
    :meth:`RBFFeatures.jacobian` gives ``∂φ/∂x`` (for gradients through the input, and tested
    against finite differences).

Files
    A network is a few arrays (``centres``, ``weights``) and its config as JSON; it is stored in
    an ``.npz`` under a prefix (``actor_…``, ``critic_…``) so that one small file holds a whole
    agent.
"""

from __future__ import annotations

import itertools
from typing import Self

import numpy as np
from pydantic import Field, model_validator

from skydodge.config import StrictModel
from skydodge.envs.avoid import STATE_FEATURES


class RBFConfig(StrictModel):
    """Which observation columns the features read, their ranges and the grid over them."""

    inputs: tuple[str, ...] = ("u", "v", "size")
    low: tuple[float, ...] = (-1.0, -1.0, 0.0)
    high: tuple[float, ...] = (1.0, 1.0, 0.4)
    centres: tuple[int, ...] = Field((9, 5, 6), description="grid points along each input")
    width: float = Field(1.0, gt=0, description="σ_d in units of the grid spacing along d")
    normalised: bool = True

    @model_validator(mode="after")
    def _consistent(self) -> RBFConfig:
        dims = len(self.inputs)
        if dims == 0:
            raise ValueError("inputs must name at least one observation column")
        if not len(self.low) == len(self.high) == len(self.centres) == dims:
            raise ValueError(f"low, high and centres need one entry per input ({dims})")
        unknown = [name for name in self.inputs if name not in STATE_FEATURES]
        if unknown:
            raise ValueError(f"unknown inputs {unknown}; choose from {list(STATE_FEATURES)}")
        for name, low, high, count in zip(
            self.inputs, self.low, self.high, self.centres, strict=True
        ):
            if not low < high:
                raise ValueError(f"input {name!r}: low {low} must be below high {high}")
            if count < 2:
                raise ValueError(f"input {name!r}: the grid needs at least 2 centres")
        return self

    @property
    def columns(self) -> list[int]:
        return [STATE_FEATURES.index(name) for name in self.inputs]


class RBFFeatures:
    """``φ(observation)``: Gaussian features of the selected, scaled observation columns."""

    def __init__(self, config: RBFConfig | None = None) -> None:
        self.config = config or RBFConfig()
        self._axes = [np.linspace(0.0, 1.0, n) for n in self.config.centres]
        self.centres = np.array(list(itertools.product(*self._axes)))  # (K, D)
        self.sigma = self.config.width / (np.array(self.config.centres) - 1.0)  # (D,)
        self._low = np.array(self.config.low)
        self._scale = 1.0 / (np.array(self.config.high) - self._low)

    @property
    def size(self) -> int:
        return len(self.centres)

    def scaled(self, observation: np.ndarray) -> np.ndarray:
        """The selected columns of (N, obs) observations, mapped to ``x̂`` (N, D)."""
        x = np.asarray(observation, dtype=float)[:, self.config.columns]
        return (x - self._low) * self._scale

    def _logits(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``z`` (N, K) and the scaled offsets ``(x̂ − c) / σ²`` (N, K, D) its gradient needs."""
        offset = (self.scaled(observation)[:, None, :] - self.centres) / self.sigma
        return -0.5 * np.einsum("nkd,nkd->nk", offset, offset), offset / self.sigma

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """Features (N, K) of observations (N, obs).

        The grid makes the Gaussian separable: ``exp(z_k) = Π_d exp(−½((x̂_d − c_kd)/σ_d)²)``,
        so the features are the outer product of one short factor per input (9 + 5 + 6
        exponentials a row for the default grid instead of 270), each divided by its largest
        entry, which the softmax's normalisation cancels and which keeps far inputs finite.
        That is what lets the policy act for a million encounters; only the gradient needs
        :meth:`_logits`' (N, K, D) offsets."""
        x = self.scaled(observation)
        phi = np.ones((len(x), 1))
        for d, (axis, sigma) in enumerate(zip(self._axes, self.sigma, strict=True)):
            z = -0.5 * ((x[:, d : d + 1] - axis) / sigma) ** 2  # (N, n_d)
            if self.config.normalised:
                z -= z.max(axis=1, keepdims=True)
            phi = (phi[:, :, None] * np.exp(z)[:, None, :]).reshape(len(x), -1)
        if self.config.normalised:
            phi /= phi.sum(axis=1, keepdims=True)
        return phi

    def jacobian(self, observation: np.ndarray) -> np.ndarray:
        """``∂φ_k/∂x_d`` (N, K, D) with respect to the selected, unscaled columns."""
        phi = self(observation)
        dz = -self._logits(observation)[1] * self._scale  # ∂z_k/∂x_d
        if self.config.normalised:  # softmax: ∂φ_k = φ_k (∂z_k − Σ_j φ_j ∂z_j)
            dz = dz - np.einsum("nk,nkd->nd", phi, dz)[:, None, :]
        return phi[:, :, None] * dz


class RBFNetwork:
    """``f(x) = Wᵀ φ(x)``: an RBF network with ``outputs`` linear heads."""

    def __init__(
        self, features: RBFFeatures, outputs: int, weights: np.ndarray | None = None
    ) -> None:
        self.features = features
        shape = (features.size, outputs)
        self.weights = np.zeros(shape) if weights is None else np.asarray(weights, float)
        if self.weights.shape != shape:
            raise ValueError(f"weights have shape {self.weights.shape}, expected {shape}")

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.apply(self.features(observation))

    def apply(self, phi: np.ndarray) -> np.ndarray:
        """Outputs (N, outputs) from precomputed features (N, K): share ``φ`` between heads.

        One dot product a row and head (``vecdot``), never BLAS's matrix product, which
        rounds a row's last bit by the row's place in the batch (in 100 random batches, 24,507
        rows of a subset differed from the same rows of the whole; ``vecdot``: none, as fast):
        an encounter must fly the same in any batch, and the rollout shrinks its batch as it
        flies."""
        return np.vecdot(phi[:, None, :], np.ascontiguousarray(self.weights.T))

    def fit(self, phi: np.ndarray, targets: np.ndarray, ridge: float = 1e-3) -> None:
        """Least-squares weights for ``targets`` (N, outputs), with a small ridge so that
        centres the data never reach keep weight zero rather than anything at all."""
        gram = phi.T @ phi + ridge * np.eye(self.features.size)
        self.weights = np.linalg.solve(gram, phi.T @ np.asarray(targets, float))

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {
            f"{prefix}_rbf": np.array(self.features.config.model_dump_json()),
            f"{prefix}_weights": self.weights,
        }

    @classmethod
    def from_arrays(cls, arrays, prefix: str) -> Self:
        """The network stored by :meth:`to_arrays` (raises KeyError/ValueError if malformed)."""
        config = RBFConfig.model_validate_json(str(arrays[f"{prefix}_rbf"]))
        weights = arrays[f"{prefix}_weights"]
        return cls(RBFFeatures(config), weights.shape[1], weights)
