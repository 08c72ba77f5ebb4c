"""``AvoidVectorEnv``: many ``Avoid-v0`` encounters stepped together in NumPy.

The whole batch is one :class:`~skydodge.envs.avoid.AvoidTask`, so a step costs a few dozen
array operations however many encounters there are. Episodes that end are reset in the same
step (Gymnasium's ``SAME_STEP`` autoreset): the returned observation is the new episode's first,
and the final observation and info of the old one are in ``infos["final_obs"]`` and
``infos["final_info"]``.

Random encounters are drawn from a pool made at reset (``pool_size`` draws from the seed), since
drawing a visible encounter takes a fraction of a millisecond, far more than a step: the pool
keeps autoresets cheap while the seed still fixes every episode.
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from skydodge.envs.avoid import AvoidTask, EnvConfig
from skydodge.errors import EnvError


class AvoidVectorEnv(VectorEnv):
    """``num_envs`` true-state avoidance encounters in lockstep (kinematic backend)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self, num_envs: int, config: EnvConfig | None = None, pool_size: int = 512
    ) -> None:
        if num_envs < 1:
            raise EnvError(f"num_envs must be at least 1, got {num_envs}")
        self.config = config or EnvConfig()
        if self.config.backend != "kinematic":
            raise EnvError("the vector env runs the kinematic backend only")
        self.num_envs = num_envs
        self.pool_size = pool_size
        self.task = AvoidTask(self.config, num=num_envs)
        self.single_observation_space = self.task.observation_space
        self.single_action_space = self.task.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._pool = []

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or not self._pool:
            draws = self.pool_size if self.task.suite is None else 0
            self._pool = [self.task.draw(self.np_random) for _ in range(draws)]
        observation = self.task.reset(self._draw(self.num_envs))
        self.episode_return = np.zeros(self.num_envs)
        self.episode_length = np.zeros(self.num_envs, dtype=np.int64)
        return observation, {}

    def _draw(self, count: int):
        if self.task.suite is not None:
            return [self.task.draw(self.np_random) for _ in range(count)]
        picks = self.np_random.integers(len(self._pool), size=count)
        return [self._pool[i] for i in picks]

    def step(self, actions):
        observation, reward, terminated, truncated, goal = self.task.step(actions)
        self.episode_return += reward
        self.episode_length += 1
        infos: dict = {}
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            world = self.task.world
            final_obs = np.full(self.num_envs, None, dtype=object)
            final_obs[done] = list(observation[done])
            ended = terminated | truncated
            final_info = {
                "goal": goal,
                "nmac": world.nmac.copy(),
                "collision": world.collision.copy(),
                "min_separation_m": world.min_separation.copy(),
                "episode_return": self.episode_return.copy(),
                "episode_length": self.episode_length.copy(),
            }
            final_info |= {f"_{key}": ended for key in list(final_info)}
            infos = {
                "final_obs": final_obs,
                "_final_obs": ended,
                "final_info": final_info,
                "_final_info": ended,
            }
            observation = observation.copy()
            observation[done] = self.task.reset(self._draw(done.size), rows=done)[done]
            self.episode_return[done] = 0.0
            self.episode_length[done] = 0
        return observation, reward, terminated, truncated, infos
