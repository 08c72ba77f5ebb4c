"""``AvoidVectorEnv``: many ``Avoid-v0`` encounters stepped together in NumPy.

The batch is split into a few *shards*, each one :class:`~skydodge.envs.avoid.AvoidTask`, so a
step costs a few dozen array operations per shard however many encounters there are; the shards
step in parallel threads (NumPy releases the GIL inside its array loops), which is how a 2-core
machine reaches its second core. Everything random happens in the calling thread, in shard
order, so a seed fixes every episode whatever the thread timing. The split is part of the
configuration: NumPy's SIMD ``log``/``exp`` may round an element's last bit differently for its
position in an array, so a different number of ``threads`` gives the same episodes to rounding,
not bit for bit (the default does not depend on the machine).

Episodes that end are reset in the same step (Gymnasium's ``SAME_STEP`` autoreset): the returned
observation is the new episode's first, and the final observation and info of the old one are in
``infos["final_obs"]`` and ``infos["final_info"]`` (with the usual ``_key`` masks).

Random encounters come from a pool drawn at reset (``pool_size`` draws from the seed): drawing a
visible encounter takes a fraction of a millisecond, far more than a step, so the pool keeps
autoresets cheap while the seed still fixes every episode.

A :class:`Sensor` (the sensor model's observer, ``perception/sensor_model/``) may stand between
the true state and the learner: then every observation, the final ones included, is what the
camera chain would have given, drawn from a seed per episode, while the reward stays the true
state's (the method's reward is built from the obstacle's image state, which the simulator
knows). A new episode's first observation is the chain's before any track: nothing seen.
"""

from __future__ import annotations

import itertools
from concurrent.futures import ThreadPoolExecutor
from dataclasses import fields
from typing import Protocol

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from skydodge.envs.avoid import AvoidTask, EnvConfig
from skydodge.errors import EnvError
from skydodge.sim.encounters import EncounterSpec
from skydodge.sim.world import Truth

MIN_SHARD = 1024  # below this a thread costs more than it saves
DEFAULT_THREADS = 2


class Sensor(Protocol):
    """The true observations in, what a sensor would give out (module docstring)."""

    def reset(self, seeds) -> None: ...

    def restart(self, rows: np.ndarray, seeds) -> None:
        """New episodes at ``rows``, each drawing from its seed."""

    def observe_truth(self, state: np.ndarray, truth: Truth, active: np.ndarray) -> np.ndarray:
        """One frame of every episode: the true observations (N, 9) → the sensed ones."""

    def unseen(self, state: np.ndarray) -> np.ndarray:
        """The sensed observation of episodes that have seen nothing yet (their first)."""


class AvoidVectorEnv(VectorEnv):
    """``num_envs`` true-state avoidance encounters in lockstep (kinematic backend)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int,
        config: EnvConfig | None = None,
        pool_size: int = 512,
        threads: int | None = None,
        sensor: Sensor | None = None,
    ) -> None:
        if num_envs < 1:
            raise EnvError(f"num_envs must be at least 1, got {num_envs}")
        self.config = config or EnvConfig()
        if self.config.backend != "kinematic":
            raise EnvError("the vector env runs the kinematic backend only")
        if threads is None:  # not from os.cpu_count(): the split must not depend on the machine
            threads = max(1, min(DEFAULT_THREADS, num_envs // MIN_SHARD))
        self.num_envs = num_envs
        self.pool_size = pool_size
        bounds = np.linspace(0, num_envs, threads + 1).round().astype(int)
        self._slices = [slice(a, b) for a, b in itertools.pairwise(bounds)]
        self.tasks = [AvoidTask(self.config, num=s.stop - s.start) for s in self._slices]
        self._executor = ThreadPoolExecutor(threads) if threads > 1 else None
        self.single_observation_space = self.tasks[0].observation_space
        self.single_action_space = self.tasks[0].action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._pool: list[EncounterSpec] = []
        self.sensor = sensor

    def _map(self, function, *per_shard):
        """Run ``function(task, *args)`` on every shard, in threads when there are several."""
        jobs = list(zip(self.tasks, *per_shard, strict=True))
        if self._executor is None:
            return [function(*job) for job in jobs]
        return list(self._executor.map(lambda job: function(*job), jobs))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        suite = self.tasks[0].suite
        if seed is not None or (not self._pool and suite is None):
            draws = self.pool_size if suite is None else 0
            self._pool = [self.tasks[0].draw(self.np_random) for _ in range(draws)]
        specs = [self._draw(s.stop - s.start) for s in self._slices]
        observation = np.concatenate(self._map(AvoidTask.reset, specs))
        self.episode_return = np.zeros(self.num_envs)
        self.episode_length = np.zeros(self.num_envs, dtype=np.int64)
        if self.sensor is not None:
            self.sensor.reset(self._sensor_seeds(self.num_envs))
            observation = self.sensor.unseen(observation)
        return observation, {}

    def _sensor_seeds(self, count: int) -> list[int]:
        return [int(seed) for seed in self.np_random.integers(1 << 62, size=count)]

    def _truth(self) -> Truth:
        """The obstacles' truth of every shard's encounters, in row order."""
        truths = [task.world.truth() for task in self.tasks]
        return Truth(
            **{f.name: np.concatenate([getattr(t, f.name) for t in truths]) for f in fields(Truth)}
        )

    def _draw(self, count: int) -> list[EncounterSpec]:
        if self.tasks[0].suite is not None:
            return [self.tasks[0].draw(self.np_random) for _ in range(count)]
        return [self._pool[i] for i in self.np_random.integers(len(self._pool), size=count)]

    def step(self, actions):
        actions = np.asarray(actions).reshape(self.num_envs, 2)
        results = self._map(AvoidTask.step, [actions[s] for s in self._slices])
        observation, reward, terminated, truncated, goal = (
            np.concatenate(r) for r in zip(*results, strict=True)
        )
        if self.sensor is not None:
            every = np.ones(self.num_envs, bool)
            observation = self.sensor.observe_truth(observation, self._truth(), every)
        self.episode_return += reward
        self.episode_length += 1
        ended = terminated | truncated
        infos: dict = {}
        if ended.any():
            infos = self._final_infos(observation, goal, ended)
            observation = observation.copy()
            for task, rows in zip(self.tasks, self._slices, strict=True):
                local = np.flatnonzero(ended[rows])
                if local.size:
                    observation[rows][local] = task.reset(self._draw(local.size), rows=local)
            if self.sensor is not None:
                restarted = np.flatnonzero(ended)
                self.sensor.restart(restarted, self._sensor_seeds(len(restarted)))
                observation[restarted] = self.sensor.unseen(observation[restarted])
            self.episode_return[ended] = 0.0
            self.episode_length[ended] = 0
        return observation, reward, terminated, truncated, infos

    def _final_infos(self, observation: np.ndarray, goal: np.ndarray, ended: np.ndarray) -> dict:
        """What Gymnasium's vector API expects of episodes that just ended."""

        def gather(name: str) -> np.ndarray:
            return np.concatenate([getattr(task.world, name) for task in self.tasks])

        final_obs = np.full(self.num_envs, None, dtype=object)
        for row in np.flatnonzero(ended):
            final_obs[row] = observation[row]
        final_info = {
            "goal": goal,
            "nmac": gather("nmac"),
            "collision": gather("collision"),
            "min_separation_m": gather("min_separation"),
            "min_horizontal_m": gather("min_horizontal"),
            "min_vertical_m": gather("min_vertical"),
            "episode_return": self.episode_return.copy(),
            "episode_length": self.episode_length.copy(),
        }
        final_info |= {f"_{key}": ended for key in list(final_info)}
        return {
            "final_obs": final_obs,
            "_final_obs": ended,
            "final_info": final_info,
            "_final_info": ended,
        }

    def __getstate__(self) -> dict:
        """Everything but the thread pool, so a training checkpoint can pickle the whole env
        (encounters in flight, random state) and resume it exactly."""
        return {key: value for key, value in vars(self).items() if key != "_executor"}

    def __setstate__(self, state: dict) -> None:
        vars(self).update(state)
        threads = len(self.tasks)
        self._executor = ThreadPoolExecutor(threads) if threads > 1 else None

    def close_extras(self, **kwargs) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True)
