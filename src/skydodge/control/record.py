"""Demonstrations flown and saved: a pilot flies encounters through the rollout
(``rollout.py``), and each flight becomes a demo file (``demos.py``)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from rich.progress import track

from skydodge.control.demos import Demo, DemoRecorder, PilotInfo
from skydodge.control.policy import Policy
from skydodge.envs.avoid import EnvConfig
from skydodge.pipeline import StateAgent
from skydodge.rollout import Frame, fly
from skydodge.sim.encounters import EncounterSpec


def fly_demo(
    pilot: Policy, info: PilotInfo, spec: EncounterSpec, config: EnvConfig
) -> DemoRecorder:
    """Fly one encounter with ``pilot`` in ``config``'s env (the rollout, ``rollout.py``),
    recording every step."""
    recorder: DemoRecorder | None = None
    flown: np.ndarray | None = None  # the action that led to the next frame

    def record(frame: Frame) -> None:
        nonlocal recorder, flown
        if recorder is None:
            recorder = DemoRecorder(info, spec, frame.observation, config.frame_rate_hz)
        else:
            step_info = frame.info | {"goal": frame.goal}
            recorder.step(
                flown, frame.observation, frame.reward, frame.terminated, frame.truncated, step_info
            )
        flown = frame.action

    fly(StateAgent(pilot), [spec], [(0, 0)], config, on_frame=record)
    return recorder


def record_demos(
    pilot: Policy,
    info: PilotInfo,
    specs: list[EncounterSpec],
    out: str | os.PathLike,
    config: EnvConfig | None = None,
    progress: bool = False,
) -> list[Demo]:
    """Fly and save one demo per encounter as ``out/NAME.npz``; ``pilot`` flies them one after
    the other (its randomness runs on from one to the next)."""
    config = config or EnvConfig()
    demos = []
    for spec in track(specs, description="recording demos", disable=not progress):
        demos.append(fly_demo(pilot, info, spec, config).save(Path(out) / f"{spec.name}.npz"))
    return demos
