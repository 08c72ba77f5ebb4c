"""``skydodge demo``: one colliding encounter, flown by the vision agent and unequipped.

The vision agent sees only the camera: each frame goes through the shipped CNN detector, the
obstacle state is extracted and tracked by the Kalman filter, and the shipped RBF actor–critic
turns the tracked state into ``(ψ_ref, φ_ref)``. The same encounter is flown again unequipped
(straight on), which is what makes the outcome meaningful: the encounter is an NMAC without
avoidance. The video shows, side by side, the camera view (saliency overlay, candidate blobs,
the track with its 2-σ ellipse, predicted path and τ, the commanded angles) and a top-down map
of both flights; ``frame.png`` is one still of it (the camera when the agent judged its track
to be on a collision course and began to avoid or, if it never did, when its first track was
confirmed, beside the map of both whole flights: the picture for a README); ``summary.json``
holds the outcome of each flight.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from skydodge.control.baselines import load_policy
from skydodge.envs.avoid import EnvConfig
from skydodge.envs.overlay import INTRUDER, OWNSHIP, TEXT
from skydodge.perception.saliency import make_method
from skydodge.perception.track_cli import draw_tracking
from skydodge.perception.track_eval import Frame, fly_rendered
from skydodge.perception.tracked import TrackedObserver
from skydodge.pipeline import CameraObserver, Sensed, VisionAgent
from skydodge.shipped import POLICY, shipped
from skydodge.sim.encounters import EncounterSpec, GeneratorConfig, generate_suite

UNEQUIPPED = (150, 150, 150)
MAP_SIZE = 480


@dataclass
class DemoFlight:
    """One flight of the demo: what happened at each frame."""

    label: str
    infos: list[dict[str, Any]] = field(default_factory=list)
    positions: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    first_track_s: float | None = None
    first_track_range_m: float | None = None
    avoiding_s: float | None = None  # when the policy took over (control/engage.py)
    avoiding_range_m: float | None = None

    def summary(self) -> dict[str, Any]:
        last = self.infos[-1]
        return {
            "agent": self.label,
            "outcome": "collision" if last["collision"] else "NMAC" if last["nmac"] else "clear",
            "min_separation_m": last["min_separation_m"],
            "min_horizontal_m": last["min_horizontal_m"],
            "min_vertical_m": last["min_vertical_m"],
            "first_track_s": self.first_track_s,
            "first_track_range_m": self.first_track_range_m,
            "avoiding_s": self.avoiding_s,
            "avoiding_range_m": self.avoiding_range_m,
        }


def demo_encounter(seed: int) -> EncounterSpec:
    """The demo's encounter: a fixed-wing intruder on a collision course, drawn from ``seed``."""
    config = GeneratorConfig(colliding_fraction=1.0, intruders=["fixed_wing"])
    return generate_suite("demo", 1, seed, config)[0]


def run_demo(
    out: Path,
    seed: int = 0,
    config: EnvConfig | None = None,
    spec: EncounterSpec | None = None,
) -> dict[str, Any]:
    """Fly the demo (module docstring) on ``spec`` (default: :func:`demo_encounter` of
    ``seed``); write ``out/demo.mp4`` and ``out/frame.png``, and return the summary."""
    from skydodge.eval.video import write_video
    from skydodge.perception.saliency.data import write_png

    config = (config or EnvConfig()).model_copy(update={"terminate_on_nmac": False})
    spec = spec or demo_encounter(seed)
    started = time.perf_counter()
    unequipped = DemoFlight("none")
    for frame in fly_rendered(spec, config, seed):
        unequipped.infos.append(frame.info)
        unequipped.positions.append(frame.positions)

    pilot = VisionPilot(config)
    vision, views, still = DemoFlight("vision"), [], None
    for frame in fly_rendered(spec, config, seed, pilot.decide):
        vision.infos.append(frame.info)
        vision.positions.append(frame.positions)
        camera = draw_tracking(frame, pilot.saliency, pilot.observer, vision.positions)
        draw_command(camera, pilot.action, config)
        if vision.first_track_s is None and pilot.observer.tracker.confirmed[0]:
            vision.first_track_s = frame.info["time_s"]
            vision.first_track_range_m = frame.info["range_m"]
            still = camera
        if vision.avoiding_s is None and pilot.agent.engaged[0]:
            vision.avoiding_s = frame.info["time_s"]
            vision.avoiding_range_m = frame.info["range_m"]
            still = camera
        map_view = draw_flights(vision.positions, unequipped.positions[: len(vision.positions)])
        views.append(np.hstack([camera, map_view]))
    write_video(out / "demo.mp4", views, fps=config.frame_rate_hz)
    if still is None:  # never tracked: the middle of the flight
        still = views[len(views) // 2][:, : views[0].shape[1] - MAP_SIZE]
    whole = draw_flights(vision.positions, unequipped.positions)
    write_png(out / "frame.png", np.hstack([still, whole]))
    return {
        "encounter": spec.name,
        "intruder": spec.intruder.kind.value,
        "geometry": spec.cpa.geometry.value,
        "seed": seed,
        "flights": [vision.summary(), unequipped.summary()],
        "wall_s": time.perf_counter() - started,
    }


class VisionPilot:
    """The vision agent (``pipeline.py``) flying one encounter, keeping what the video shows:
    the saliency map, the tracks and the action."""

    def __init__(self, config: EnvConfig) -> None:
        self.camera = CameraObserver(make_method("cnn"), config)
        self.agent = VisionAgent(self.camera, load_policy(str(shipped(POLICY))))
        self.agent.reset([0])
        self.action = np.zeros(2)

    @property
    def saliency(self) -> np.ndarray:
        return self.camera.maps[0]

    @property
    def observer(self) -> TrackedObserver:
        return self.camera.tracked

    def decide(self, frame: Frame) -> np.ndarray:
        attitude = np.array([[frame.roll, frame.pitch, frame.heading_offset]])
        self.action = self.agent.act(Sensed(attitude, frames=frame.image[None])).action[0]
        return self.action


def draw_command(canvas: np.ndarray, action: np.ndarray, config: EnvConfig) -> None:
    """The commanded reference heading offset and bank limit, top right (degrees)."""
    heading = np.degrees(action[0] * np.radians(config.max_heading_change_deg))
    bank = np.degrees(0.5 * (action[1] + 1.0) * config.airframe.max_bank)
    text = f"psi_ref {heading:+5.0f} deg  phi_ref {bank:4.0f} deg"
    x = canvas.shape[1] - 8 - 7 * len(text)
    cv2.putText(canvas, text, (x, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.42, TEXT, 1, cv2.LINE_AA)


def draw_flights(
    vision: list[tuple[np.ndarray, np.ndarray]],
    unequipped: list[tuple[np.ndarray, np.ndarray]],
    size: int = MAP_SIZE,
) -> np.ndarray:
    """Top-down map (north up) of both flights so far: ownship equipped, unequipped, intruder."""
    canvas = np.full((size, size, 3), 24, np.uint8)
    own = np.array([p[0][:2] for p in vision])
    straight = np.array([p[0][:2] for p in unequipped])
    intruder = np.array([p[1][:2] for p in vision])
    points = np.vstack([own, straight, intruder])
    centre = 0.5 * (points.min(0) + points.max(0))
    span = max(float(np.ptp(points, axis=0).max()), 200.0) * 1.1

    def to_pixels(ne: np.ndarray) -> np.ndarray:
        east = (ne[:, 1] - centre[1]) / span + 0.5
        north = 0.5 - (ne[:, 0] - centre[0]) / span
        return np.round(np.column_stack([east, north]) * size).astype(np.int32)

    for path, colour, label in (
        (straight, UNEQUIPPED, "unequipped"),
        (own, OWNSHIP, "vision agent"),
        (intruder, INTRUDER, "intruder"),
    ):
        pixels = to_pixels(path)
        cv2.polylines(canvas, [pixels], False, colour, 2, cv2.LINE_AA)
        cv2.circle(canvas, tuple(int(c) for c in pixels[-1]), 5, colour, -1, cv2.LINE_AA)
        y = 20 + 18 * ("unequipped", "vision agent", "intruder").index(label)
        cv2.putText(canvas, label, (10, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    cv2.putText(
        canvas, f"{span:.0f} m across", (10, size - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, TEXT, 1
    )
    return canvas
