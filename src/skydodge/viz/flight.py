"""An encounter flown unequipped and drawn with its ground truth: what ``skydodge sim render``
writes. Every frame is the camera view with the overlay of ``overlay.py`` (the truth's box and
centre, the status text, the inset map of both flights), handed on as it is drawn (to a video
writer), so that no flight holds its frames."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skydodge.envs.avoid import EnvConfig
from skydodge.perception.track_eval import fly_unequipped
from skydodge.rollout import Frame
from skydodge.sim.camera import PinholeCamera
from skydodge.sim.encounters import EncounterSpec
from skydodge.sim.render import Renderer
from skydodge.viz.overlay import draw_overlay


@dataclass
class DrawnFlight:
    """What the simulator knew at each frame of one flight, and how many were drawn."""

    spec: EncounterSpec
    frames: int = 0
    infos: list[dict[str, Any]] = field(default_factory=list)
    wall_seconds: float = 0.0  # flying, rendering and drawing

    def summary(self) -> dict[str, Any]:
        """What happened, in the units a reader expects."""
        last = self.infos[-1]
        seen = [info for info in self.infos if info["mask_pixels"] > 0]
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
            "first_visible_s": seen[0]["time_s"] if seen else None,
            "first_visible_range_m": seen[0]["range_m"] if seen else None,
            "frames": self.frames,
            "duration_s": last["time_s"],
            "frames_per_s": self.frames / self.wall_seconds if self.wall_seconds else None,
        }


def draw_flight(
    spec: EncounterSpec,
    config: EnvConfig,
    on_drawn: Callable[[np.ndarray], None],
    seed: int = 0,
) -> DrawnFlight:
    """Fly ``spec`` straight on to its end (the rollout; camera noise from ``seed``), draw
    every frame with its ground truth and hand it to ``on_drawn``."""
    renderer = Renderer(PinholeCamera(config.camera), config.render, config.scenery_seed)
    flight, path = DrawnFlight(spec), []
    started = time.perf_counter()

    def draw(frame: Frame) -> None:
        path.append(frame.positions)
        on_drawn(draw_overlay(frame.image, frame.truth, frame.info, path))
        flight.frames += 1
        flight.infos.append(frame.info | {"mask_pixels": int(frame.truth.pixels)})

    fly_unequipped(spec, config, seed, renderer, draw)
    flight.wall_seconds = time.perf_counter() - started
    return flight
