"""A policy flown over an encounter suite, every encounter at once, with the safety metrics.

All encounters of the suite start together in one batched :class:`~skydodge.envs.avoid.AvoidTask`
and are flown until each has ended; an encounter's outcome is taken at the step it ended. The
episode does not stop at an NMAC (``terminate_on_nmac=False``) so that the true miss distance is
measured. *Success* is the goal (the obstacle has left the image at its margin and the range is
opening) with no NMAC; the *miss distance* is the smallest 3-D separation over the encounter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skydodge.control.pilots import Policy
from skydodge.envs.avoid import AvoidTask, EnvConfig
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
        """The figures ``skydodge policy eval`` reports (JSON-ready)."""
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
    config = (config or EnvConfig()).model_copy(update={"terminate_on_nmac": False, "suite": None})
    num = len(suite)
    task = AvoidTask(config, num)
    observation = task.reset(suite.encounters)
    policy.reset(num)
    done = np.zeros(num, bool)
    goal, nmac, collision = np.zeros((3, num), bool)
    separation, horizontal, returns = np.zeros((3, num))
    while not done.all():
        observation, reward, terminated, truncated, reached = task.step(policy.act(observation))
        returns += np.where(done, 0.0, reward)
        ended = (terminated | truncated) & ~done
        goal[ended], nmac[ended] = reached[ended], task.world.nmac[ended]
        collision[ended] = task.world.collision[ended]
        separation[ended] = task.world.min_separation[ended]
        horizontal[ended] = task.world.min_horizontal[ended]
        done |= ended
    return Evaluation(
        names=[spec.name for spec in suite.encounters],
        kinds=[spec.intruder.kind.value for spec in suite.encounters],
        goal=goal,
        nmac=nmac,
        collision=collision,
        min_separation_m=separation,
        min_horizontal_m=horizontal,
        episode_return=returns,
    )
