"""Fly one encounter through ``AvoidVision-v0`` and keep everything a person wants to see.

This is what ``skydodge sim render`` and (until the closed-loop pipeline lands) ``skydodge demo``
run: the encounter is flown with a given constant action — by default ``(0, 0)``, straight on,
the unequipped aircraft — and every frame's overlay view and ground truth are kept.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rich.progress import Progress

from skydodge.envs.avoid import AvoidVisionEnv, EnvConfig
from skydodge.sim.encounters import EncounterSpec


@dataclass
class Flight:
    spec: EncounterSpec
    frames: list[np.ndarray] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)
    wall_seconds: float = 0.0  # flying, rendering and drawing the overlays

    def summary(self) -> dict[str, Any]:
        """What happened, in the units a reader expects."""
        last = self.infos[-1]
        detected = [info for info in self.infos if info.get("mask_pixels", 0) > 0]
        return {
            "encounter": self.spec.name,
            "intruder": self.spec.intruder.kind.value,
            "geometry": self.spec.cpa.geometry.value,
            "designed_horizontal_miss_m": self.spec.cpa.horizontal_miss_m,
            "designed_vertical_miss_m": self.spec.cpa.vertical_miss_m,
            "outcome": "NMAC" if last["nmac"] else "clear",
            "collision": last["collision"],
            "min_horizontal_m": last["min_horizontal_m"],
            "min_vertical_m": last["min_vertical_m"],
            "min_separation_m": last["min_separation_m"],
            "first_visible_s": detected[0]["time_s"] if detected else None,
            "first_visible_range_m": detected[0]["range_m"] if detected else None,
            "frames": len(self.frames),
            "duration_s": last["time_s"],
            "frames_per_s": len(self.frames) / self.wall_seconds if self.wall_seconds else None,
        }


def fly(
    spec: EncounterSpec,
    config: EnvConfig | None = None,
    seed: int = 0,
    action: tuple[float, float] = (0.0, 0.0),
    progress: bool = True,
) -> Flight:
    """Fly ``spec`` to its end (or NMAC) holding ``action``; keep overlay frames and infos."""
    config = (config or EnvConfig()).model_copy(update={"terminate_on_nmac": False})
    env = AvoidVisionEnv(config, render_mode="rgb_array")
    flight = Flight(spec)
    steps = int(np.ceil(spec.duration_s * env.config.frame_rate_hz))
    with Progress(transient=True, disable=not progress) as bar:
        task = bar.add_task(f"flying {spec.name}", total=steps)
        start = time.perf_counter()
        _, info = env.reset(seed=seed, options={"spec": spec})
        flight.infos.append(info)
        flight.frames.append(env.render())
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(np.asarray(action, np.float32))
            flight.infos.append(info)
            flight.frames.append(env.render())
            done = terminated or truncated
            bar.advance(task)
        flight.wall_seconds = time.perf_counter() - start
    env.close()
    return flight
