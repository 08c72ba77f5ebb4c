"""The agents that fly an encounter, and the one interface they share.

An agent flies a batch of encounters and answers every camera frame with an action
``a ∈ [−1, 1]²`` per encounter (``envs/avoid.py`` maps it to ``(ψ_ref, φ_ref)``). What it is
given each frame is a :class:`Sensed`, and what it is given depends on what it is:

* an agent that ``needs_frames`` (the vision agent) gets the rendered camera frames and the
  ownship's attitude — what the UAV's camera and its IMU tell it — and never the truth;
* every other agent gets the true ``Avoid-v0`` observation (9 features) of each encounter.

It answers with a :class:`Decision`: the actions, whether it sees an obstacle in this frame and,
for an agent that sees through the camera, where (the rollout checks that against the truth:
a track on a patch of ground is not a detection of the obstacle), and for an agent that waits
for a collision course, whether its policy has taken over. The agents:

=============  ===============================================================================
``vision``     camera frame → CNN detector → obstacle state → Kalman tracker → shipped policy
``oracle``     the true obstacle state → the shipped policy (``models/rbf_ac_policy.npz``):
               what the vision agent would fly with perfect perception
``sb3``        the true obstacle state → a trained Stable-Baselines3 policy (``.zip``)
``policy``     the true obstacle state → any policy file (an RBF actor–critic ``.npz`` or an
               SB3 ``.zip``) from the first frame, as it was trained: what a training run's
               evaluations measure (``control/evaluate.py``)
``geometric``  the geometric rule on the true state (``control/baselines.py``)
``pilot``      the scripted careful pilot: reaction delay, shaking hands (``control/pilots.py``)
``none``       unequipped: straight on, sees nothing
=============  ===============================================================================

``oracle`` and ``vision`` take any policy file in place of the shipped one, and both fly their
mission until the obstacle they observe is on a collision course, then hand over to the policy
(``control/engage.py``): the policy knows how to avoid, the airman's rule of constant bearing
and decreasing range tells when. ``vision`` also takes ``policy = "geometric"``: the geometric
rule flown on what the camera sees, judging the collision course itself (it passes behind a
crossing obstacle where the shipped policy turns away from it). ``sb3`` flies its policy from
the first frame, as it was trained, and so does ``policy``.

An agent is built for the env it flies in (:func:`make_agent` takes the run's
:class:`~skydodge.envs.avoid.EnvConfig`): the vision agent's tracker reads the frames with the
renderer's camera, and the collision-course judgement and the scripted pilots count their
windows and delays in the env's frames.

Two rules keep an evaluation reproducible whatever machine or batch flies an encounter. An
agent's randomness (the pilot's draws) comes from the seed that :meth:`Agent.reset` gives each
encounter, never from a stream shared by the batch; and the rows of a batch never mix (row ``i``
of the action depends only on row ``i`` of what was sensed, now and before).

Each agent accounts the time spent in each of its stages since its last reset
(:meth:`Agent.timings`: the detector, the tracker and the policy for the vision agent, the policy
for the others), so that the runner can report where a control loop's time goes.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol, get_args

import numpy as np
from pydantic import Field, model_validator

from skydodge.config import StrictModel
from skydodge.control.baselines import Unequipped, geometric_rule, load_policy
from skydodge.control.engage import EngagedPolicy
from skydodge.control.pilots import PilotConfig, ScriptedPilot
from skydodge.control.policy import Policy, keeps_rows
from skydodge.envs.avoid import STATE_FEATURES, EnvConfig
from skydodge.perception.motion.detector import MotionDetector
from skydodge.perception.saliency import SaliencyMethod, make_method
from skydodge.perception.tracked import FRAME_LOST, TrackedObserver
from skydodge.perception.tracker import TrackerConfig
from skydodge.shipped import POLICY, shipped
from skydodge.sim.world import Truth

VISIBLE = STATE_FEATURES.index("visible")
HINT_MAX_PIXELS = 400  # tracks of smaller targets show the motion detector where to look
MOTION_DETECTOR = "detector_motion.onnx"  # the daa cameras' default detector (perception/motion/)
AgentName = Literal["vision", "oracle", "sb3", "policy", "geometric", "pilot", "none"]
ObserverName = Literal["pixels", "sensor-model"]
AGENTS: tuple[str, ...] = get_args(AgentName)


@dataclass(frozen=True)
class Sensed:
    """What the agents of N encounters are given at one frame."""

    attitude: np.ndarray  # (N, 3) ownship roll, pitch, heading − mission heading (rad): the IMU
    state: np.ndarray | None = None  # (N, 9) true Avoid-v0 observation; None for vision agents
    truth: Truth | None = None  # with the state: the rest of the truth
    frames: np.ndarray | None = None  # (N, H, W, 3) uint8 camera frames; only for vision agents
    active: np.ndarray | None = None  # (N,) bool: encounters still flying (None: all); the
    # others' frames are stale and their actions unused, so a vision agent skips their detector


@dataclass(frozen=True)
class Decision:
    """What the agents of N encounters do at one frame."""

    action: np.ndarray  # (N, 2) in [−1, 1]²
    detected: np.ndarray  # (N,) bool: the agent sees an obstacle in this frame
    uv: np.ndarray | None = None  # (N, 2) where, as (ū, v̄) of Avoid-v0; None: the true one
    engaged: np.ndarray | None = None  # (N,) bool: its policy flies (control/engage.py);
    # None: an agent that does not wait for a collision course
    track_id: np.ndarray | None = None  # (N,) int: its confirmed obstacle track, −1 for none;
    # None: an agent that sees the truth and has no tracks


class Agent(Protocol):
    """Anything that flies a batch of encounters (module docstring)."""

    needs_frames: bool  # True: act() gets camera frames and attitude, never the true state

    def reset(self, seeds: Sequence[int]) -> None:
        """Start ``len(seeds)`` encounters; row ``i``'s randomness comes from ``seeds[i]``."""

    def act(self, sensed: Sensed) -> Decision:
        """The decisions for one frame of every encounter of the batch."""

    def timings(self) -> dict[str, float]:
        """Seconds spent in each stage (``"policy"``, ``"detector"`` …) since :meth:`reset`."""

    # An agent may also offer ``keeps_rows`` (True) and ``keep(rows)``: go on with the
    # encounters at ``rows`` only, so that a rollout stops flying those that have ended
    # (``rollout.py``). One without them is flown on the whole batch to its end.


class StateAgent:
    """A control policy on the true ``Avoid-v0`` observation.

    ``sees=False`` is the unequipped aircraft: it has no sensor, so it never detects.
    """

    needs_frames = False

    def __init__(self, policy: Policy, sees: bool = True) -> None:
        self.policy = policy
        self.sees = sees
        self._policy_s = 0.0

    def reset(self, seeds: Sequence[int]) -> None:
        self.policy.reset(len(seeds))
        self._policy_s = 0.0

    @property
    def keeps_rows(self) -> bool:
        return keeps_rows(self.policy)

    def keep(self, rows: np.ndarray) -> None:
        self.policy.keep(rows)

    def act(self, sensed: Sensed) -> Decision:
        start = time.perf_counter()
        action = np.asarray(self.policy.act(sensed.state), dtype=float)
        self._policy_s += time.perf_counter() - start
        detected = sensed.state[:, VISIBLE] > 0.5 if self.sees else np.zeros(len(action), bool)
        engaged = self.policy.engaged.copy() if isinstance(self.policy, EngagedPolicy) else None
        return Decision(action, detected, engaged=engaged)

    def timings(self) -> dict[str, float]:
        return {"policy": self._policy_s}


class PilotBatch:
    """Scripted pilots flying one encounter each, behind the batched :class:`Policy` interface."""

    def __init__(self, pilots: list[ScriptedPilot]) -> None:
        self.pilots = pilots

    def reset(self, num: int) -> None:
        pass  # the pilots are made fresh for each batch (PilotAgent.reset)

    def keep(self, rows: np.ndarray) -> None:
        self.pilots = [self.pilots[row] for row in rows]

    def act(self, observation: np.ndarray) -> np.ndarray:
        rows = zip(self.pilots, observation, strict=True)
        return np.concatenate([pilot.act(row[None]) for pilot, row in rows])


class PilotAgent(StateAgent):
    """The scripted pilot, each encounter with its own reaction delay, choices and hand noise.

    :class:`ScriptedPilot` draws all of these from one generator shared by its batch, which
    would make an encounter's flight depend on which encounters share its batch; here each
    encounter has a pilot of its own, seeded by the encounter.
    """

    def __init__(self, frame_rate_hz: float, config: PilotConfig | None = None) -> None:
        self.config = config or PilotConfig()
        self.frame_rate_hz = frame_rate_hz
        super().__init__(PilotBatch([]))

    def reset(self, seeds: Sequence[int]) -> None:
        self.policy = PilotBatch(
            [ScriptedPilot(self.config, frame_rate_hz=self.frame_rate_hz, seed=s) for s in seeds]
        )
        super().reset(seeds)


class Observer(Protocol):
    """Camera frames and ownship attitude in, the ``Avoid-v0`` observation out: the detector
    and the tracker of N encounters (``perception/``). (The sensor model, which stands in for
    them, reads the truth instead: ``reads_frames`` False and ``observe_truth``.)"""

    reads_frames: bool

    def reset(self, seeds: Sequence[int]) -> None: ...

    def observe(self, frames: np.ndarray, attitude: np.ndarray, active: np.ndarray) -> np.ndarray:
        """(N, H, W, 3) uint8 frames and (N, 3) attitudes (:class:`Sensed`) → (N, 9); rows not
        ``active`` need no answer."""

    def timings(self) -> dict[str, float]:
        """Seconds per stage (``"detector"``, ``"tracker"``) since :meth:`reset`."""

    def track_ids(self) -> np.ndarray:
        """(N,) int: the confirmed obstacle track of each encounter now, −1 for none."""


class VisionAgent:
    """The closed loop through the camera: an :class:`Observer` (detector + tracker) estimates
    the obstacle state from the frames, and a policy trained on the true state flies on it.

    The agent flies its mission until the tracked obstacle is on a collision course
    (``control/engage.py``), then the policy flies. The judgement matters more here than on the
    true state: a track on a patch of ground or a cloud's edge streams across the image as the
    aircraft flies, so it never engages the policy, where turning for the first confirmed track
    would turn for clutter. It also keeps the policy from the observation of "nothing seen
    yet" (no obstacle, at the image centre), a state no policy met in training."""

    def __init__(
        self, observer: Observer, policy: Policy, frame_rate_hz: float, judged: bool = True
    ) -> None:
        """``judged=False``: ``policy`` judges the collision course itself (the geometric
        rule) and flies from the first frame."""
        self.observer = observer
        self.needs_frames = observer.reads_frames  # False: the sensor model, reading the truth
        self.policy = StateAgent(EngagedPolicy(policy, frame_rate_hz) if judged else policy)
        self.estimate: np.ndarray | None = None  # the last frame's observation (N, 9): what
        # the policy was shown, kept for the recordings the sensor model is fitted to

    def reset(self, seeds: Sequence[int]) -> None:
        self.observer.reset(seeds)
        self.policy.reset(seeds)
        self.estimate = None

    @property
    def keeps_rows(self) -> bool:
        return keeps_rows(self.observer) and keeps_rows(self.policy)

    def keep(self, rows: np.ndarray) -> None:
        self.observer.keep(rows)
        self.policy.keep(rows)
        self.estimate = None if self.estimate is None else self.estimate[rows]

    def act(self, sensed: Sensed) -> Decision:
        active = np.ones(len(sensed.attitude), bool) if sensed.active is None else sensed.active
        if self.needs_frames:
            estimate = self.observer.observe(sensed.frames, sensed.attitude, active)
        else:
            estimate = self.observer.observe_truth(sensed.state, sensed.truth, active)
        self.estimate = estimate
        decision = self.policy.act(Sensed(sensed.attitude, state=estimate))
        return Decision(
            decision.action,
            decision.detected,
            uv=estimate[:, :2],
            engaged=decision.engaged,
            track_id=self.observer.track_ids(),
        )

    def timings(self) -> dict[str, float]:
        return self.observer.timings() | self.policy.timings()


class ImuConfig(StrictModel):
    """The attitude the vision agent's detector stabilises its frames with: the true one, as
    it was ``latency_frames`` frames before, plus a normal error of ``noise_mrad`` on each of
    roll, pitch and heading, drawn per frame from the encounter's seed. The defaults are a
    perfect IMU; a real one's error can then be flown and its cost measured. (The policy's
    bank and heading features are coarse enough that this error never matters to them.)"""

    noise_mrad: float = Field(0.0, ge=0.0, le=100.0, description="σ per axis, mrad")
    latency_frames: int = Field(0, ge=0, le=20, description="frames the attitude lags")


class CameraObserver:
    """The vision agent's :class:`Observer`: a detector, then the Kalman tracker
    (``perception/tracked.py``) turning its candidates and the attitude into the observation,
    with the geometry of the camera of ``env`` (which must be the renderer's).

    The detector is either a saliency method (``perception/saliency/``: one frame in, a map
    out, whose blobs are the candidates) or the motion detector (``perception/motion/``: the
    frames and the attitude in, candidates out, each encounter's past frames kept). Either way
    the tracker sees candidates, and the time to find them counts as the detector's."""

    reads_frames = True

    def __init__(
        self,
        detector: SaliencyMethod | MotionDetector,
        env: EnvConfig,
        tracker: TrackerConfig,
        imu: ImuConfig | None = None,
    ) -> None:
        self.detector = detector
        self.env, self.tracker, self.imu = env, tracker, imu or ImuConfig()
        self._attitudes: deque[np.ndarray] = deque(maxlen=self.imu.latency_frames + 1)
        self._last_told: np.ndarray | None = None  # the attitude told at the last frame
        self._imu_noise: list[np.random.Generator] = []
        self.tracked: TrackedObserver | None = None  # the tracks, after reset
        self._maps: list[np.ndarray | None] = []  # the last saliency maps (None: skipped)
        self._seconds = {"detector": 0.0, "tracker": 0.0}

    def reset(self, seeds: Sequence[int]) -> None:
        self.tracked = TrackedObserver.for_env(
            self.env,
            self.tracker,
            num=len(seeds),
            size_calibration=self.detector.size_calibration,
        )
        if isinstance(self.detector, MotionDetector):
            self.detector.reset(len(seeds))
        self._attitudes.clear()
        self._last_told: np.ndarray | None = None
        self._imu_noise = [np.random.default_rng([seed, 0x1A7]) for seed in seeds]
        self._seconds = {"detector": 0.0, "tracker": 0.0}

    def _hints(self, told: np.ndarray) -> list[np.ndarray]:
        """Where each encounter's confirmed obstacle track expects its target in this frame, for
        the motion detector to look at: its image state a frame on, turned by the camera's
        rotation since (the told attitudes'). Tracks of targets over :data:`HINT_MAX_PIXELS`
        need none: they are seen. Tentative tracks and the challenger's give none, so that a
        hint never keeps a clutter spot alive long enough to be confirmed."""
        from skydodge.perception.stabilise import camera_to_world, rotation_homography

        camera, dt = self.env.camera, self.env.dt
        centre = np.array([camera.width / 2 - 0.5, camera.height / 2 - 0.5])
        hints = [np.zeros((0, 2)) for _ in range(len(told))]
        if self._last_told is None:
            return hints
        tracker = self.tracked.tracker
        state = tracker.image_state()[0]
        small = tracker.confirmed & (np.exp(state[:, 2]) <= HINT_MAX_PIXELS)
        for row in np.flatnonzero(small):
            before = camera_to_world(camera, *self._last_told[row])
            now = camera_to_world(camera, *told[row])
            point = np.append(state[row, :2] + dt * state[row, 3:5] + centre, 1.0)
            moved = rotation_homography(camera, before, now) @ point
            hints[row] = moved[None, :2] / moved[2] - centre
        return hints

    def _told(self, attitude: np.ndarray) -> np.ndarray:
        """The attitude the IMU tells the detector now (:class:`ImuConfig`)."""
        self._attitudes.append(np.array(attitude, float))
        told = self._attitudes[0].copy()  # the oldest kept: latency_frames ago, once filled
        if self.imu.noise_mrad > 0:
            sigma = 1e-3 * self.imu.noise_mrad
            told += np.array([rng.normal(0.0, sigma, 3) for rng in self._imu_noise])
        return told

    def observe(self, frames: np.ndarray, attitude: np.ndarray, active: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        shown = [frame if on else None for frame, on in zip(frames, active, strict=True)]
        if isinstance(self.detector, MotionDetector):
            told = self._told(attitude)
            found = self.detector.detect(shown, told, self._hints(told))
            self._last_told = told
        else:
            rows = np.flatnonzero(active)
            self._maps = [None] * len(frames)
            if len(rows):
                for row, saliency in zip(
                    rows, self.detector.predict_batch([frames[row] for row in rows]), strict=True
                ):
                    self._maps[row] = saliency
            found = [None if m is None else self.tracked.candidates(m) for m in self._maps]
        found = [FRAME_LOST if f is None else f for f in found]  # the tracker coasts
        middle = time.perf_counter()
        roll, pitch, heading = attitude.T
        observation = self.tracked.observe_candidates(found, roll, heading, pitch)
        self._seconds["detector"] += middle - start
        self._seconds["tracker"] += time.perf_counter() - middle
        return observation

    def warm_up(self) -> None:
        """Run the detector once on a frame of noise (which gives the motion detector's network
        patches to look at): the first call builds its buffers, tens of ms that must not fall
        on a first real frame. The next :meth:`reset` clears what it saw."""
        camera = self.env.camera
        noise = np.random.default_rng(0).integers(0, 256, (camera.height, camera.width, 3))
        frame = noise.astype(np.uint8)
        if isinstance(self.detector, MotionDetector):
            self.detector.reset(1)
            self.detector.detect([frame], np.zeros((1, 3)))
        else:
            self.detector.predict_batch([frame])

    @property
    def maps(self) -> list[np.ndarray | None]:
        """The last frame's detection maps, for drawing: the saliency maps, or the motion
        detector's patch probabilities pasted into the frame."""
        if isinstance(self.detector, MotionDetector):
            return [self.detector.last_map(row) for row in range(len(self.detector.histories))]
        return self._maps

    def timings(self) -> dict[str, float]:
        return dict(self._seconds)

    def track_ids(self) -> np.ndarray:
        tracker = self.tracked.tracker
        return np.where(tracker.confirmed, tracker.track_id, -1)


class AgentSpec(StrictModel):
    """Which agent to fly: a name and, for the agents that take one, a policy file. It is data
    (picklable, hashable into a run's fingerprint), so each worker builds its own agent."""

    name: AgentName
    policy: str | None = None
    detector: str | None = None  # the vision agent's detector weights; None: the camera's
    observer: ObserverName = "pixels"  # the vision agent's: render and detect, or the model
    sensor_model: str | None = None  # its sensor model file; None: the camera's shipped one

    @model_validator(mode="after")
    def _policy_fits(self) -> AgentSpec:
        if self.name == "sb3" and (self.policy is None or Path(self.policy).suffix != ".zip"):
            raise ValueError("agent 'sb3' needs policy = a Stable-Baselines3 .zip file")
        if self.name == "policy" and (
            self.policy is None or Path(self.policy).suffix not in (".npz", ".zip")
        ):
            raise ValueError(
                "agent 'policy' needs policy = an RBF actor–critic .npz or an SB3 .zip"
            )
        if self.detector is not None and self.name != "vision":
            raise ValueError(f"only agent 'vision' has a detector (got {self.detector!r})")
        if self.name != "vision" and (self.observer != "pixels" or self.sensor_model):
            raise ValueError("only agent 'vision' has an observer to choose")
        if self.observer == "sensor-model" and self.detector is not None:
            raise ValueError(
                "the sensor model stands in for the detector: give --detector with "
                "--observer pixels, or the model fitted to that detector with --sensor-model"
            )
        if self.sensor_model is not None and self.observer != "sensor-model":
            raise ValueError("a sensor model file is for --observer sensor-model")
        if self.name in ("geometric", "pilot", "none") and self.policy is not None:
            raise ValueError(f"agent {self.name!r} flies no policy file (got {self.policy!r})")
        if self.policy == "geometric" and self.name != "vision":
            raise ValueError("policy 'geometric' is for agent 'vision'; agent 'geometric' is it")
        return self

    @property
    def policy_path(self) -> Path | None:
        """The policy file this agent flies: the given one, or the shipped RBF actor–critic
        (None for the geometric rule, which is code)."""
        if self.policy == "geometric":
            return None
        if self.policy is not None:
            return Path(self.policy)
        return shipped(POLICY) if self.name in ("vision", "oracle") else None


def make_agent(
    spec: AgentSpec,
    env: EnvConfig,
    tracker: TrackerConfig | None = None,
    threads: int = 0,
    imu: ImuConfig | None = None,
) -> Agent:
    """Build the agent ``spec`` names (module docstring) for encounters flown in ``env``; the
    vision agent tracks with ``tracker``'s settings (default: ``TrackerConfig()``) and its
    detector stabilises with ``imu``'s attitude (default: perfect).
    ``threads`` > 0 caps the threads of its networks (the detector's ONNX Runtime session,
    PyTorch for an SB3 policy), for a worker that shares the machine with others."""
    rate = env.frame_rate_hz
    if spec.name == "none":
        return StateAgent(Unequipped(), sees=False)
    if spec.name == "geometric":
        return StateAgent(geometric_rule(rate))
    if spec.name == "pilot":
        return PilotAgent(rate)
    if spec.name == "vision" and spec.policy == "geometric":
        policy, judged = geometric_rule(rate), False
    else:
        policy, judged = load_policy(str(spec.policy_path), rate), True
    if threads and "torch" in sys.modules:  # an SB3 policy (or a PyTorch detector) loaded it
        sys.modules["torch"].set_num_threads(threads)
    if spec.name == "vision" and spec.observer == "sensor-model":
        from skydodge.perception.sensor_model.model import SensorObserver, load_for_env

        observer = SensorObserver(load_for_env(spec.sensor_model, env), rate)
        return VisionAgent(observer, policy, rate, judged)
    if spec.name == "vision":
        observer = CameraObserver(
            make_detector(spec.detector, env, threads), env, tracker or TrackerConfig(), imu
        )
        return VisionAgent(observer, policy, rate, judged)
    return StateAgent(EngagedPolicy(policy, rate) if spec.name == "oracle" else policy)


def default_detector(env: EnvConfig) -> Path:
    """The shipped detector the vision agent sees ``env``'s camera with: the motion detector
    (``models/detector_motion.onnx``, ``perception/motion/``) on the detect-and-avoid cameras
    it was made for, the single-frame CNN on the ``paper`` camera, where every shipped result
    was measured with it."""
    from skydodge.perception.saliency import default_weights

    if env.camera_preset.startswith("daa"):
        return shipped(MOTION_DETECTOR)
    return default_weights("cnn")


def make_detector(
    weights: str | None, env: EnvConfig, threads: int = 0
) -> SaliencyMethod | MotionDetector:
    """The vision agent's detector for the camera of ``env``: the weights file's (a motion
    detector's or a saliency CNN's, told apart by their contents), by default
    :func:`default_detector`'s."""
    from skydodge.perception.motion.network import is_motion_weights

    path = Path(weights) if weights is not None else default_detector(env)
    if is_motion_weights(path):
        return MotionDetector(env.camera, path, threads=threads)
    return make_method("cnn", path, threads=threads)
