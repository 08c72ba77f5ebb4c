"""The Stable-Baselines3 baselines: SAC and PPO on the avoidance vector env.

Imported only when an SB3 algorithm is trained or loaded (SB3 and torch are heavy, and SB3 is a
development dependency). The hyperparameters are SB3's defaults except where the task asks
otherwise: the discount is the RBF actor–critic's (``γ = 0.98`` per frame), PPO collects short
rollouts so that a small step budget still gives it many updates, and SAC starts learning after
1 000 steps and takes one gradient step per environment step (``gradient_steps=-1``: as many as
the parallel envs collected), its usual update-to-data ratio.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from skydodge.control import ControlError
from skydodge.envs.vector import AvoidVectorEnv

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"sac": SAC, "ppo": PPO}
HYPERPARAMETERS: dict[str, dict[str, Any]] = {
    "sac": {"gamma": 0.98, "learning_starts": 1_000, "buffer_size": 200_000, "gradient_steps": -1},
    "ppo": {"gamma": 0.98, "n_steps": 256, "batch_size": 256},
}


class SB3VecEnv(VecEnv):
    """An :class:`AvoidVectorEnv` behind SB3's ``VecEnv`` interface.

    Both auto-reset in the same step; SB3 wants the final observation of each ended episode in
    its info as ``terminal_observation``, with ``TimeLimit.truncated`` for time limits, so that
    it bootstraps from them. ``on_step`` sees every step's Gymnasium infos (the training log).
    """

    def __init__(self, env: AvoidVectorEnv, on_step: Callable[[dict], None]) -> None:
        self.env, self.on_step = env, on_step  # before VecEnv's init, which asks for attributes
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

    def reset(self) -> np.ndarray:
        observation, _ = self.env.reset(seed=self._seeds[0])
        self._reset_seeds()
        return observation

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        observation, reward, terminated, truncated, infos = self.env.step(self._actions)
        dones = terminated | truncated
        episode_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for row in np.flatnonzero(dones):
            episode_infos[row] = {
                "terminal_observation": infos["final_obs"][row],
                "TimeLimit.truncated": bool(truncated[row] and not terminated[row]),
            }
        self.on_step(infos)
        return observation, reward.astype(np.float32), dones, episode_infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self.env, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        raise NotImplementedError("the avoidance vector env has no per-env methods")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))


class SB3Policy:
    """A trained SB3 model's deterministic action, as a skydodge policy."""

    def __init__(self, model: BaseAlgorithm) -> None:
        self.model = model

    def reset(self, num: int) -> None:
        pass

    # No keep(): PyTorch's batched products round a row's last bit by the batch's size, so an
    # encounter flies the same in any batch only if the batch is never shrunk (rollout.py).

    def act(self, observation: np.ndarray) -> np.ndarray:
        return self.model.predict(np.asarray(observation, np.float32), deterministic=True)[0]


def make_model(
    algo: str, env: SB3VecEnv, seed: int, tensorboard_log: Path | None = None
) -> BaseAlgorithm:
    """A new SB3 model; ``tensorboard_log``: where SB3 writes its own TensorBoard logs."""
    torch.set_num_threads(1)  # small networks: threads cost more than they give on 2 cores
    return ALGORITHMS[algo](
        "MlpPolicy",
        env,
        seed=seed,
        device="cpu",
        tensorboard_log=str(tensorboard_log) if tensorboard_log else None,
        **HYPERPARAMETERS[algo],
    )


def algo_of(path: Path) -> str:
    """Which SB3 algorithm saved ``path``, from a hyperparameter only it has in the ``data``."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except FileNotFoundError:
        raise ControlError(f"policy file not found: {path}") from None
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as reason:
        raise ControlError(f"{path} is not a Stable-Baselines3 model: {reason}") from None
    for algo, marker in (("sac", "target_entropy"), ("ppo", "clip_range")):
        if marker in data:
            return algo
    raise ControlError(f"{path}: a Stable-Baselines3 model, but neither SAC nor PPO")


def load_sb3_policy(path: Path) -> SB3Policy:
    return SB3Policy(ALGORITHMS[algo_of(path)].load(path, device="cpu"))
