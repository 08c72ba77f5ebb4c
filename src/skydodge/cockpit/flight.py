"""One flight in the cockpit: an encounter flown in real time through the rollout, by the pilot
at the page, by an agent the pilot may take the controls from, or by a recording replayed.

The flight is the rollout (``rollout.py``) in a thread of its own, with its own simulator and
renderer, so that what the cockpit measures is what every evaluation measures. The rollout asks
its agent for an action at each frame: here that agent is a :class:`CockpitAgent`, which answers
with the pilot's latest command (or the agent's own decision, until the pilot takes over). The
rollout's per-frame hook draws the view (``viz``), sends it to the page, records the step and
keeps the pace: each frame is sent as soon as it is drawn, then the flight waits until the
frame's time has come (the sim's rate × the chosen speed), and while it is paused.

What is recorded: every step, as the demonstrations' recorder records the scripted pilot's
(``control/demos.py``, ``control/record.py``). A flight is saved when the pilot flew some of it:
a manual flight (``settings.mode = "manual"``) or one taken over from an agent (``"mixed"``,
with the agent's name and the step at which the pilot took the controls). An agent's flight
that the pilot never touched, and a replay, are not demonstrations and are not saved.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from skydodge.cockpit.store import FlightStore
from skydodge.control.demos import DemoRecorder, PilotInfo
from skydodge.envs.avoid import STATE_FEATURES, EnvConfig
from skydodge.perception.track_eval import fly_unequipped
from skydodge.pipeline import Agent, Decision, Sensed, VisionAgent
from skydodge.rollout import Flight, Frame, fly
from skydodge.sim.camera import PinholeCamera
from skydodge.sim.encounters import EncounterSpec
from skydodge.sim.render import Renderer
from skydodge.viz.demo import draw_command, draw_flights
from skydodge.viz.overlay import draw_overlay
from skydodge.viz.tracking import draw_tracking

log = logging.getLogger("skydodge.cockpit")
VIEW_WIDTH = 640  # the view the page shows: the camera drawn at this width
JPEG_QUALITY = 80
VISIBLE = STATE_FEATURES.index("visible")
Send = Callable[[dict[str, Any], bytes | None], None]  # a JSON header, and a binary to follow


class Stopped(Exception):
    """Raised inside the flight's thread to end the rollout early."""


@dataclass
class Controls:
    """What the page sets and the flight's thread reads: plain attributes, each replaced whole
    (an assignment is atomic in Python), so no lock is needed."""

    command: tuple[float, float] = (0.0, 0.6)  # a = (a₀, a₁); a₀ = 0 flies the mission heading
    seq: int = 0  # the page's number of the last command
    speed: float = 1.0
    human: bool = True  # the pilot flies (False: the agent, until the pilot takes over)
    running: threading.Event = field(default_factory=threading.Event)  # cleared: paused
    stopped: bool = False
    save_when_paused: str | None = None  # why to save the flight so far when it next pauses

    def __post_init__(self) -> None:
        self.running.set()


class CockpitAgent:
    """The rollout's agent for a cockpit flight: the pilot's command, or ``agent``'s decision
    while the pilot has not taken over (``agent`` None: the pilot flies from the start)."""

    def __init__(self, controls: Controls, agent: Agent | None) -> None:
        self.controls, self.agent = controls, agent
        self.needs_frames = agent is not None and agent.needs_frames
        self.seq = 0  # the page's command number the last action carried
        self.took_over_at: int | None = None if agent is not None else 0
        self.steps = 0

    def reset(self, seeds) -> None:
        if self.agent is not None:
            self.agent.reset(seeds)

    def act(self, sensed: Sensed) -> Decision:
        controls = self.controls
        if self.agent is not None:
            decision = self.agent.act(sensed)  # it sees on, so that its drawing stays live
        else:
            decision = Decision(np.zeros((1, 2)), sensed.state[:, VISIBLE] > 0.5)
        if controls.human:
            if self.took_over_at is None:
                self.took_over_at = self.steps
            self.seq = controls.seq
            action = np.array([controls.command], float)
            decision = Decision(action, decision.detected, decision.uv, decision.engaged)
        self.steps += 1
        return decision

    def timings(self) -> dict[str, float]:
        return self.agent.timings() if self.agent is not None else {}


class Replayed:
    """A recorded flight's actions, flown again in order (an agent of ``pipeline.py``)."""

    needs_frames = False

    def __init__(self, actions: np.ndarray) -> None:
        self.actions, self.step = actions, 0

    def reset(self, seeds) -> None:
        self.step = 0

    def act(self, sensed: Sensed) -> Decision:
        action = self.actions[min(self.step, len(self.actions) - 1)]
        self.step += 1
        return Decision(np.array([action], float), sensed.state[:, VISIBLE] > 0.5)

    def timings(self) -> dict[str, float]:
        return {}


class RendererPool:
    """Renderers kept between flights: building one draws its textures (about 2 s), and a
    renderer carries no state from one flight to the next (the rollout reseeds its noise)."""

    def __init__(self, config: EnvConfig) -> None:
        self.config = config
        self._free: queue.SimpleQueue[Renderer] = queue.SimpleQueue()

    def take(self) -> Renderer:
        try:
            return self._free.get_nowait()
        except queue.Empty:
            config = self.config
            return Renderer(PinholeCamera(config.camera), config.render, config.scenery_seed)

    def give(self, renderer: Renderer) -> None:
        self._free.put(renderer)


@dataclass(frozen=True)
class FlightPlan:
    """What to fly and how it is recorded."""

    spec: EncounterSpec
    seed: int  # the camera noise's
    pilot: str  # "human", or the agent flying it first
    pilot_name: str
    record_as: str | None  # the file name, None: not recorded (a replay)


class CockpitFlight:
    """One flight (module docstring): :meth:`start` it; the page's messages set its
    :attr:`controls`; ``send`` gets every frame and the outcome."""

    def __init__(
        self,
        plan: FlightPlan,
        agent: Agent | None,
        config: EnvConfig,
        renderers: RendererPool,
        store: FlightStore,
        send: Send,
    ) -> None:
        self.plan, self.config, self.renderers, self.store = plan, config, renderers, store
        self.send = send
        self.controls = Controls(human=agent is None)
        self.agent = CockpitAgent(self.controls, agent)
        self.inner = agent
        self.recorder: DemoRecorder | None = None
        self.path: list[tuple[np.ndarray, np.ndarray]] = []
        self.frames = 0  # sent so far
        self.saved: str | None = None
        self._thread = threading.Thread(target=self._run, daemon=True, name="cockpit-flight")
        self._flown: np.ndarray | None = None  # the action into the next frame (recorded)
        self._last_action = np.zeros(2)  # shown in the frame the flight ended in
        self._deadline = 0.0

    def start(self) -> None:
        self._thread.start()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def pause(self, save: str | None = None) -> None:
        """Pause at the next frame; ``save``: then save the flight so far, saying why."""
        self.controls.save_when_paused = save
        self.controls.running.clear()

    def resume(self) -> None:
        self.controls.running.set()

    def stop(self, save: str | None = None) -> None:
        """End the flight; ``save``: keep what was flown, saying why it ended early."""
        self.controls.save_when_paused = save
        self.controls.stopped = True
        self.controls.running.set()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    # -------------------------------------------------------------- the flight's thread
    def _run(self) -> None:
        renderer = self.renderers.take()
        try:
            self._deadline = time.perf_counter()
            plan = self.plan
            flight = fly(
                self.agent, [plan.spec], [(0, plan.seed)], self.config, renderer, self._on_frame
            )
            self._ended(flight)
        except Stopped:
            self._save_if_asked()
        except Exception:  # a flight must not take the server with it: log it, tell the page
            log.exception("flight of %s failed", self.plan.spec.name)
            self.send({"type": "error", "message": "the flight failed; see the server's log"}, None)
        finally:
            self.renderers.give(renderer)

    def _on_frame(self, frame: Frame) -> None:
        self._record(frame)
        self.path.append(frame.positions)
        vision = self.inner if isinstance(self.inner, VisionAgent) else None
        view = draw_view(frame, self.path, self.config, vision)
        self.send(self._header(frame), encode_jpeg(view))
        if frame.action is not None:
            self._last_action = frame.action
        self.frames += 1
        if frame.action is not None:
            self._keep_pace()

    def _record(self, frame: Frame) -> None:
        if self.plan.record_as is None:
            return
        if self.recorder is None:
            info = PilotInfo(kind="human", name=self.plan.pilot_name or "anonymous")
            self.recorder = DemoRecorder(
                info, self.plan.spec, frame.observation, self.config.frame_rate_hz
            )
        else:
            step_info = frame.info | {"goal": frame.goal}
            self.recorder.step(
                self._flown,
                frame.observation,
                frame.reward,
                frame.terminated,
                frame.truncated,
                step_info,
            )
        self._flown = frame.action

    def _keep_pace(self) -> None:
        """Wait until the next frame is due, and while paused (module docstring)."""
        controls = self.controls
        self._deadline += self.config.dt / controls.speed
        wait = self._deadline - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        else:
            self._deadline = time.perf_counter()  # late (a slow frame): do not rush to catch up
        if not controls.running.is_set():
            self._save_if_asked()
            self.send({"type": "state", "paused": True}, None)
            while not controls.running.wait(0.05):  # a pause may ask to save at any time
                self._save_if_asked()
            self._deadline = time.perf_counter()
        if controls.stopped:
            raise Stopped

    def _save_if_asked(self) -> None:
        why, self.controls.save_when_paused = self.controls.save_when_paused, None
        if why is not None and self._pilot_flew():
            self.saved = self.plan.record_as
            self.store.save(self.plan.record_as, self._recorder_meta(), ended=why)
            log.info("kept %d steps of %s (%s)", len(self.recorder.actions), self.saved, why)

    def _pilot_flew(self) -> bool:
        return (
            self.recorder is not None
            and bool(self.recorder.actions)
            and self.agent.took_over_at is not None
        )

    def _recorder_meta(self) -> DemoRecorder:
        """The recorder, its pilot's settings saying how the flight was flown."""
        settings: dict[str, Any] = {"mode": "manual", "camera": self.config.camera_preset}
        if self.inner is not None:
            settings |= {"mode": "mixed", "agent": self.plan.pilot}
            settings["took_over_at_step"] = self.agent.took_over_at
        recorder = self.recorder
        recorder.pilot = recorder.pilot.model_copy(update={"settings": settings})
        return recorder

    def _ended(self, flight: Flight) -> None:
        spec = self.plan.spec
        if self.plan.record_as is not None and self._pilot_flew():
            self.store.save(self.plan.record_as, self._recorder_meta())
            self.saved = self.plan.record_as
        straight: list = []
        unequipped = fly_unequipped(
            spec, self.config, 0, None, lambda frame: straight.append(frame.positions)
        )
        nmac = self.config.volumes.of(spec.intruder.kind).nmac
        outcome = {
            "type": "ended",
            "outcome": flight.outcome[0],
            "nmac": bool(flight.nmac[0]),
            "min_horizontal_m": float(flight.min_horizontal[0]),
            "min_vertical_m": float(flight.min_vertical[0]),
            "min_separation_m": float(flight.min_separation[0]),
            "unequipped_min_separation_m": float(unequipped.min_separation[0]),
            "unequipped_nmac": bool(unequipped.nmac[0]),
            "nmac_volume": {"horizontal_m": nmac.horizontal_m, "vertical_m": nmac.vertical_m},
            "intruder": spec.intruder.kind.value,
            "duration_s": float(flight.duration[0]),
            "saved": self.saved,
        }
        label = "you" if self.agent.took_over_at is not None else self.plan.pilot
        flown = self.path[: len(straight)]
        picture = draw_flights(flown, straight[: len(flown)], label=label)
        _, png = cv2.imencode(".png", picture[..., ::-1])
        self.send(outcome, png.tobytes())

    # -------------------------------------------------------------- what the page sees
    def _header(self, frame: Frame) -> dict[str, Any]:
        config, info = self.config, frame.info
        roll, _, heading = frame.attitude
        action = frame.action if frame.action is not None else self._last_action
        speed = self.plan.spec.ownship.airspeed
        if len(self.path) > 1:
            speed = float(np.linalg.norm(self.path[-1][0] - self.path[-2][0])) / config.dt
        return {
            "type": "frame",
            "index": self.frames,
            "time_s": info["time_s"],
            "heading_deg": float(np.degrees(heading)),
            "bank_deg": float(np.degrees(roll)),
            "psi_ref_deg": float(action[0] * config.max_heading_change_deg),
            "phi_ref_deg": float(np.degrees(0.5 * (action[1] + 1) * config.airframe.max_bank)),
            "action": [float(a) for a in action],
            "airspeed_ms": speed,
            "range_m": info["range_m"],
            "visible": info["visible"],
            "nmac": info["nmac"],
            "flying": "pilot" if self.controls.human else self.plan.pilot,
            "engaged": frame.engaged,
            "seq": self.agent.seq,
            "speed": self.controls.speed,
            "ended": frame.action is None,
        }


def draw_view(
    frame: Frame, path: list, config: EnvConfig, vision: VisionAgent | None = None
) -> np.ndarray:
    """What the page shows of a frame: the camera with the truth's overlay, or with the vision
    agent's tracking drawn on it, and the command; scaled to :data:`VIEW_WIDTH`."""
    if vision is not None and frame.action is not None:
        observer = vision.observer
        view = draw_tracking(frame, observer.maps[0], observer.tracked, path)
    else:
        scale = max(1, VIEW_WIDTH // frame.image.shape[1])
        view = draw_overlay(frame.image, frame.truth, frame.info, path, scale)
    if frame.action is not None:
        draw_command(view, frame.action, config)
    if view.shape[1] != VIEW_WIDTH:
        height = round(view.shape[0] * VIEW_WIDTH / view.shape[1])
        view = cv2.resize(view, (VIEW_WIDTH, height), interpolation=cv2.INTER_AREA)
    return view


def encode_jpeg(view: np.ndarray) -> bytes:
    """An RGB view as the JPEG the page decodes."""
    _, jpeg = cv2.imencode(".jpg", view[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    return jpeg.tobytes()
