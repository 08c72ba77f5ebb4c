"""The RBF actor–critic: the method's learner, small enough to read and to plot.

Both the actor and the critic are RBF networks over the same features ``φ(s)`` of the obstacle
state (``rbf.py``): the critic ``V(s) = wᵀφ(s)``, the actor's mean action
``μ(s) = clip(θᵀφ(s), −1, 1)`` (bounded to the env's action box). Exploration is Gaussian
about the unclipped output, ``a = θᵀφ(s) + σ ε`` with ``ε`` a stationary Gaussian AR(1) process
in each parallel env (correlation ``ρ`` from frame to frame; the env clips ``a`` to the box).
The noise is correlated because the autopilot filters white noise on the heading reference
away: only sustained deviations explore turns.

Update rules, one batched step over ``N`` parallel episodes (averaged over the rows, so the step
sizes do not depend on ``N``):

Critic — semi-gradient TD(λ) with accumulating eligibility traces (Sutton & Barto,
*Reinforcement Learning: An Introduction*, 2nd ed., §12.2)::

    δ = r + γ V(s') − V(s)            (V(s') = 0 when the episode terminated; a time limit
                                        bootstraps from the final observation)
    e ← γ λ e + φ(s)                   (one trace per episode, zeroed when it ends)
    w ← w + α_c δ e

Actor — CACLA (van Hasselt & Wiering, "Reinforcement Learning in Continuous Action Spaces",
ADPRL 2007): when an action turned out better than expected (``δ > 0``) move the actor's
output toward it; otherwise leave the actor alone::

    θ ← θ + α_a [δ > 0] φ(s) (a − θᵀφ(s))ᵀ

The update is toward the unclipped action: toward the clipped one, every noisy step taken near
the bound would pull the actor back into the box whatever its outcome — a bias, not learning,
and it is strongest for the bank reference, whose best value is at the bound.

CACLA updates along the sign of the TD error rather than its size, which makes it insensitive
to the reward's scale, and its update is the same least-squares step as fitting the actor to a
pilot's actions, so learning from demonstrations and learning online are one kind of update.

Learning from demonstrations (:meth:`RBFActorCritic.fit_demos`): ridge regression of the actor
on the demonstrated actions and of the critic on their discounted returns; online learning then
starts from there.

Mirrored (``mirrored``): the encounter seen in a mirror — the obstacle on the other side, its
bearing drifting the other way, the ownship banked and headed the other way — is the same
problem with the turn reversed. A mirrored agent sees every state from the obstacle's side of
the image (:func:`mirror`: the state of an obstacle left of centre is reflected, so that
``ū ≥ 0``, and with it ``dū/dt``, the bank and the heading offset), and its heading action is
reflected back. So a left and a right encounter teach it the same thing, and a drift of the
bearing toward the centre has one sign whichever side the obstacle is on.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Self

import numpy as np
from pydantic import Field

from skydodge.config import StrictModel
from skydodge.control import ControlError, read_npz
from skydodge.control.rbf import RBFConfig, RBFFeatures, RBFNetwork
from skydodge.envs.avoid import STATE_FEATURES
from skydodge.files import atomic_write_npz

if TYPE_CHECKING:
    from skydodge.control.demos import Demo

ACTIONS = 2
POLICY_KIND = "rbf-ac"
U = STATE_FEATURES.index("u")
# The observation's columns a mirror reverses (module docstring); the action's: the heading.
MIRRORED = [STATE_FEATURES.index(name) for name in ("u", "u_rate", "bank", "heading")]


class ActorCriticConfig(StrictModel):
    """Hyperparameters of the RBF actor–critic (module docstring for the symbols)."""

    rbf: RBFConfig = Field(default_factory=RBFConfig)
    gamma: float = Field(0.98, gt=0, le=1, description="γ per frame (0.98: a 5 s horizon at 10 Hz)")
    trace_decay: float = Field(0.9, ge=0, le=1, description="λ")
    critic_lr: float = Field(0.03, gt=0, description="α_c")
    actor_lr: float = Field(0.1, gt=0, description="α_a")
    exploration: float = Field(0.5, ge=0, description="σ of the Gaussian action noise")
    exploration_correlation: float = Field(
        0.9, ge=0, lt=1, description="ρ: frame-to-frame correlation of the noise"
    )
    ridge: float = Field(0.1, ge=0, description="ridge of the fits to demonstrations")
    mirrored: bool = Field(
        False, description="see each state from the obstacle's side of the image (docstring)"
    )


def td_lambda_update(
    weights: np.ndarray,
    traces: np.ndarray,
    phi: np.ndarray,
    reward: np.ndarray,
    next_value: np.ndarray,
    terminated: np.ndarray,
    ended: np.ndarray,
    gamma: float,
    trace_decay: float,
    lr: float,
) -> np.ndarray:
    """One batched TD(λ) step on a linear critic, in place; returns the TD errors δ (N,).

    ``weights`` (K,), ``traces`` (N, K), ``phi`` (N, K) the features of the states the rewards
    followed, ``next_value`` (N,) the critic's values of the next states (of the final
    observation where an episode ended), ``terminated``/``ended`` (N,) bool.
    """
    value = phi @ weights
    delta = reward + gamma * np.where(terminated, 0.0, next_value) - value
    traces *= gamma * trace_decay
    traces += phi
    weights += lr / len(phi) * (delta @ traces)
    traces[ended] = 0.0
    return delta


def cacla_update(
    weights: np.ndarray, phi: np.ndarray, action: np.ndarray, delta: np.ndarray, lr: float
) -> None:
    """One batched CACLA step on a linear actor (K, A), in place (module docstring)."""
    better = delta > 0
    if better.any():
        error = action[better] - phi[better] @ weights
        weights += lr / len(phi) * (phi[better].T @ error)


def obstacle_side(observation: np.ndarray) -> np.ndarray:
    """(N,): +1 where the obstacle is right of the image centre or on it (``ū ≥ 0``), −1 left."""
    return np.where(np.asarray(observation)[:, U] < 0.0, -1.0, 1.0)


def mirror(observation: np.ndarray) -> np.ndarray:
    """Observations (N, 9) seen from the obstacle's side (module docstring)."""
    seen = np.array(observation, dtype=float)
    seen[:, MIRRORED] *= obstacle_side(seen)[:, None]
    return seen


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """``G_t = Σ_k γ^k r_{t+k}`` to the end of one episode."""
    returns = np.empty(len(rewards))
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        returns[t] = running
    return returns


class RBFActorCritic:
    """The agent: actor and critic RBF networks on shared features, plus eligibility traces."""

    def __init__(self, config: ActorCriticConfig | None = None) -> None:
        self.config = config or ActorCriticConfig()
        self.features = RBFFeatures(self.config.rbf)
        self.actor = RBFNetwork(self.features, ACTIONS)
        self.critic = RBFNetwork(self.features, 1)
        self.reset_traces(0)

    # ------------------------------------------------------------ acting
    def reset(self, num: int) -> None:
        """The policy is memoryless (the learner's traces are :meth:`reset_traces`)."""

    def keep(self, rows: np.ndarray) -> None:
        """Memoryless: nothing to drop."""

    def reset_traces(self, num: int) -> None:
        """Empty eligibility traces (and fresh exploration noise) for ``num`` parallel episodes."""
        self.traces = np.zeros((num, self.features.size))
        self.noise = None

    def phi(self, observation: np.ndarray) -> np.ndarray:
        """The features (N, K) of observations (N, 9), seen from the obstacle's side when
        mirrored: what both networks read."""
        if self.config.mirrored:
            observation = mirror(observation)
        return self.features(observation)

    def oriented(self, action: np.ndarray, observation: np.ndarray) -> np.ndarray:
        """The actions (N, 2) the networks gave for these observations, as flown: a mirrored
        agent's heading turned back to the obstacle's side (module docstring)."""
        if not self.config.mirrored:
            return action
        flown = np.array(action, dtype=float)
        flown[:, 0] *= obstacle_side(observation)
        return flown

    def mean(self, phi: np.ndarray) -> np.ndarray:
        return np.clip(self.actor.apply(phi), -1.0, 1.0)

    def act(self, observation: np.ndarray) -> np.ndarray:
        """The deterministic policy ``μ(s)`` (N, 2): what evaluation and the shipped policy fly."""
        return self.oriented(self.mean(self.phi(observation)), observation)

    def explore(self, phi: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``θᵀφ(s) + σ ε``, unclipped (module docstring); ε is white when ρ = 0."""
        rho = self.config.exploration_correlation
        fresh = rng.standard_normal((len(phi), ACTIONS))
        self.noise = fresh if self.noise is None else rho * self.noise + np.sqrt(1 - rho**2) * fresh
        return self.actor.apply(phi) + self.config.exploration * self.noise

    def value(self, observation: np.ndarray) -> np.ndarray:
        return self.critic.apply(self.phi(observation))[:, 0]

    # ---------------------------------------------------------- learning
    def learn(
        self,
        phi: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_phi: np.ndarray,
        terminated: np.ndarray,
        ended: np.ndarray,
    ) -> np.ndarray:
        """One online step over N parallel transitions: TD(λ) critic, then CACLA actor."""
        cfg = self.config
        next_value = self.critic.apply(next_phi)[:, 0]
        delta = td_lambda_update(
            self.critic.weights[:, 0],
            self.traces,
            phi,
            reward,
            next_value,
            terminated,
            ended,
            cfg.gamma,
            cfg.trace_decay,
            cfg.critic_lr,
        )
        cacla_update(self.actor.weights, phi, action, delta, cfg.actor_lr)
        return delta

    def fit_demos(self, demos: Sequence[Demo]) -> None:
        """Actor to the demonstrated actions, critic to their discounted returns (ridge)."""
        if not demos:
            raise ControlError("fit_demos needs at least one demonstration")
        observations = np.concatenate([demo.observations[:-1] for demo in demos])
        actions = np.clip(np.concatenate([demo.actions for demo in demos]), -1.0, 1.0)
        returns = np.concatenate(
            [discounted_returns(demo.rewards, self.config.gamma) for demo in demos]
        )
        if self.config.mirrored:  # the pilot's actions as the networks give them
            actions = actions * np.column_stack(
                [obstacle_side(observations), np.ones(len(actions))]
            )
        phi = self.phi(observations)
        self.actor.fit(phi, actions, self.config.ridge)
        self.critic.fit(phi, returns[:, None], self.config.ridge)

    # -------------------------------------------------------------- files
    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "kind": np.array(POLICY_KIND),
            "agent": np.array(self.config.model_dump_json()),
            **self.actor.to_arrays("actor"),
            **self.critic.to_arrays("critic"),
        }

    def save(self, path: str | os.PathLike) -> None:
        """A small ``.npz``: both networks and the config, written atomically."""
        atomic_write_npz(path, self.to_arrays(), compressed=False)

    @classmethod
    def from_arrays(cls, arrays, source: str) -> Self:
        try:
            if str(arrays["kind"]) != POLICY_KIND:
                raise ValueError(f"kind is {str(arrays['kind'])!r}, not {POLICY_KIND!r}")
            agent = cls(ActorCriticConfig.model_validate_json(str(arrays["agent"])))
            agent.actor = RBFNetwork.from_arrays(arrays, "actor")
            agent.critic = RBFNetwork.from_arrays(arrays, "critic")
        except (KeyError, ValueError) as reason:
            raise ControlError(f"{source} is not an RBF actor–critic policy: {reason}") from None
        agent.features = agent.actor.features
        agent.critic.features = agent.features
        return agent

    @classmethod
    def load(cls, path: str | os.PathLike) -> Self:
        return cls.from_arrays(read_npz(path), str(path))
