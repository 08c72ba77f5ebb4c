"""What the RBF actor–critic is measured against, and every policy file behind one loader.

* **Unequipped** — no avoidance: ``a = (0, 0)``, straight on the mission heading.
* **Geometric rule** — the scripted pilot's rule flown perfectly on the true obstacle state: no
  reaction delay, no noise; on a collision course (steady bearing over 1 s, growing) a fixed 54°
  turn at full bank away from the obstacle's side of the image, or behind it if its bearing
  drifts inward, held to the end of the encounter; a drifting bearing is let pass
  (``pilots.py``). An oracle-like reference for what a hand-written rule achieves when it sees
  the truth.
* **Stable-Baselines3 SAC and PPO** — today's deep-RL algorithms, trained on the same
  :class:`~skydodge.envs.vector.AvoidVectorEnv`, observation and step budget (``train.py``).
  The SB3 side lives in ``sb3.py``, which loads Stable-Baselines3 (and torch) only when one
  of them is asked for.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skydodge.control import ControlError
from skydodge.control.actor_critic import RBFActorCritic
from skydodge.control.pilots import PilotConfig, ScriptedPilot
from skydodge.control.policy import Policy

# Held for 60 s: longer than any encounter, so the rule never turns back into the obstacle.
GEOMETRIC_RULE = PilotConfig(
    reaction_s=(0, 0), turn=(0.6, 0.6), bank=(1, 1), noise=0.0, hold_s=60.0
)
NAMED_POLICIES = ("unequipped", "geometric", "pilot")


class Unequipped:
    """No avoidance: fly straight on the mission heading."""

    def reset(self, num: int) -> None:
        pass

    def keep(self, rows: np.ndarray) -> None:
        """Memoryless: nothing to drop."""

    def act(self, observation: np.ndarray) -> np.ndarray:
        return np.zeros((len(observation), 2))


def geometric_rule(frame_rate_hz: float) -> ScriptedPilot:
    """The geometric rule (module docstring) at the env's frame rate."""
    return ScriptedPilot(GEOMETRIC_RULE, frame_rate_hz=frame_rate_hz)


def load_policy(name_or_path: str, frame_rate_hz: float) -> Policy:
    """``unequipped``, ``geometric``, ``pilot`` (the scripted human), an RBF actor–critic
    ``.npz`` or an SB3 ``.zip`` (SAC or PPO, read from the file), for an env flown at
    ``frame_rate_hz`` (the named pilots count their delays and judgement in frames)."""
    if name_or_path == "unequipped":
        return Unequipped()
    if name_or_path == "geometric":
        return geometric_rule(frame_rate_hz)
    if name_or_path == "pilot":
        return ScriptedPilot(frame_rate_hz=frame_rate_hz)
    path = Path(name_or_path)
    if path.suffix == ".npz":
        return RBFActorCritic.load(path)
    if path.suffix == ".zip":
        return sb3_module().load_sb3_policy(path)
    raise ControlError(
        f"unknown policy {name_or_path!r}: not one of {', '.join(NAMED_POLICIES)}, "
        "an RBF actor–critic .npz or a Stable-Baselines3 .zip"
    )


def sb3_module():
    """``control/sb3.py``, imported only when asked: torch takes seconds to load."""
    from skydodge.control import sb3

    return sb3
