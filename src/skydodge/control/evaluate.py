"""A policy flown over an encounter suite, every encounter at once: what a training run
measures at each of its evaluations.

The suite is flown in one batch of the rollout (``rollout.py``) with the policy on the true
state, from the first frame as it was trained. The episode does not stop at an NMAC
(``terminate_on_nmac=False``) so that the true miss distance is measured. *Success* is the
goal (the obstacle has left the image at its margin and the range is opening) with no NMAC;
the *miss distance* is the smallest 3-D separation over the encounter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skydodge.control.policy import Policy
from skydodge.envs.avoid import EnvConfig
from skydodge.pipeline import StateAgent
from skydodge.rollout import fly
from skydodge.sim.encounters import EncounterSuite


@dataclass
class Evaluation:
    """Per-encounter outcomes of one policy on one suite (arrays over the encounters)."""

    names: list[str]
    kinds: list[str]
    goal: np.ndarray
    nmac: np.ndarray
    collision: np.ndarray
    min_separation_m: np.ndarray
    min_horizontal_m: np.ndarray
    episode_return: np.ndarray

    @property
    def success(self) -> np.ndarray:
        return self.goal & ~self.nmac

    def summary(self) -> dict:
        """The figures a training run logs at each evaluation (JSON-ready)."""
        kinds = np.array(self.kinds)
        return {
            "encounters": len(self.names),
            "success_rate": float(self.success.mean()),
            "nmac_rate": float(self.nmac.mean()),
            "collision_rate": float(self.collision.mean()),
            "miss_median_m": float(np.median(self.min_separation_m)),
            "miss_horizontal_median_m": float(np.median(self.min_horizontal_m)),
            "mean_return": float(self.episode_return.mean()),
            "success_rate_by_intruder": {
                kind: float(self.success[kinds == kind].mean()) for kind in sorted(set(self.kinds))
            },
            "failed": [name for name, ok in zip(self.names, self.success, strict=True) if not ok],
        }


def evaluate(policy: Policy, suite: EncounterSuite, config: EnvConfig | None = None) -> Evaluation:
    """Fly ``policy`` over every encounter of ``suite`` (module docstring)."""
    config = (config or EnvConfig()).model_copy(update={"terminate_on_nmac": False})
    seeds = [(0, 0)] * len(suite)  # a policy's own randomness, if any, is its own stream
    flight = fly(StateAgent(policy), suite.encounters, seeds, config)
    return Evaluation(
        names=[spec.name for spec in suite.encounters],
        kinds=[spec.intruder.kind.value for spec in suite.encounters],
        goal=flight.goal,
        nmac=flight.nmac,
        collision=flight.collision,
        min_separation_m=flight.min_separation,
        min_horizontal_m=flight.min_horizontal,
        episode_return=flight.episode_return,
    )
