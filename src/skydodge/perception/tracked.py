"""What the camera gives the policy: frames → detector → obstacle extractor → tracker → the
``Avoid-v0`` state observation, so every policy can be trained and flown on the true state or
on the tracked one, unchanged.

:class:`TrackedObserver` is the core, outside Gymnasium (the vision agent of ``pipeline.py``
calls it too): saliency maps (or frames, through a detector) and the ownship's attitude in, the
nine features of ``Avoid-v0`` out (``envs/avoid.py``), for N encounters at once. From a confirmed
track: ``ū = u/(w/2)``, ``v̄ = v/(h/2)``, ``Õ = ln(1+O)/ln(1+w·h)`` with ``O = exp(s)``, the rates
``u̇/(w/2)``, ``v̇/(h/2)`` and the looming rate ``d ln(1+O)/dt = ṡ·O/(1+O)`` (``s = ln O``) from
the filter's image state (``tracker.py``; not frame differences: the filter is what smooths
them), clipped to ±3. Without a confirmed track,
or with its centre predicted outside the image (the obstacle has left it), the obstacle is out
of view and the observation is the method's goal state, as in ``Avoid-v0``: ``(ū, v̄)`` at the
image margin where the track was last inside, ``Õ = 0``, rates zero, visible 0. Bank and
heading come from the ownship's own attitude, which a real UAV knows from its INS; so does the
camera's rotation between frames (from roll, pitch and heading, the camera looking along body
x), which the tracker takes out of the image motion.

*Which blob is the obstacle.* The tracker follows one obstacle per encounter, and the first
strong blob it confirms may be a patch of ground: a clutter track, held by its gate, would then
keep the real intruder, small and faint at first, from ever being tracked. So a second tracker,
the *challenger*, follows the strongest of the other blobs, and takes over the obstacle's track
when it is confirmed and closing while the obstacle's track is not confirmed, or is closing at
less than ``1/switch_ratio`` its rate (``TrackerConfig.switch_ratio``: τ below that share of the
track's τ; a track not flagged closing counts as τ = ∞). Looming is the cue: an intruder on a
collision course grows in the image as ``1/τ`` (τ of a few to a few tens of seconds), a patch of
ground ahead grows as the ownship's ground speed over its range (τ of a minute and more). The
two swap whole tracks, identity included.

:class:`TrackedObservationEnv` wraps ``AvoidVision-v0`` with it: same reward, termination and
info (plus the track's τ), the ``Avoid-v0`` observation space.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from skydodge.envs.avoid import RATE_LIMIT, STATE_FEATURES, AvoidVisionEnv, EnvConfig
from skydodge.geometry import body_to_world, focal_length_px, wrap_angle
from skydodge.perception.obstacle import Candidate, Extraction, find_candidates, select
from skydodge.perception.saliency import SaliencyMethod
from skydodge.perception.saliency.size import SizeCalibration
from skydodge.perception.tracker import Tracker, TrackerConfig, camera_rotation, measurement

FRAME_LOST = "frame lost"


class TrackedObserver:
    """Saliency maps (or frames) and ownship attitude → ``Avoid-v0`` observations (module doc).

    ``camera_size`` is ``(width, height)`` and ``hfov`` (rad) its horizontal field of view:
    both must be the renderer's, or the tracker reads the frames with the wrong geometry
    (:meth:`for_env` takes them from the env's config); ``max_bank`` (rad) normalises the
    bank feature.
    After each call, :attr:`extractions` holds every encounter's candidates and chosen blob,
    and :attr:`tracker` the obstacle's tracks (their state, covariance, predictions and τ);
    :attr:`challenger` the tracks of the strongest other blobs (module docstring).
    """

    def __init__(
        self,
        camera_size: tuple[int, int],
        max_bank: float,
        dt: float,
        config: TrackerConfig | None = None,
        detector: SaliencyMethod | None = None,
        num: int = 1,
        *,
        hfov: float,
        size_calibration: SizeCalibration | None = None,
    ) -> None:
        """``size_calibration``: what the detector's blob sizes mean (``saliency/size.py``); by
        default the ``detector``'s own."""
        self.width, self.height = camera_size
        self.max_bank = max_bank
        self.detector = detector
        if size_calibration is None and detector is not None:
            size_calibration = detector.size_calibration
        self.size_calibration = size_calibration
        focal_px = focal_length_px(self.width, hfov)
        ids = itertools.count()
        self.tracker = Tracker(config or TrackerConfig(), dt, num, focal_px, ids)
        self.challenger = Tracker(self.tracker.config, dt, num, focal_px, ids)
        self.num = num
        self._half = np.array([self.width / 2, self.height / 2])
        self._log_image_size = np.log1p(self.width * self.height)
        self.extractions: list[Extraction] = []
        self.reset()

    @classmethod
    def for_env(
        cls,
        env: EnvConfig,
        tracker: TrackerConfig,
        num: int = 1,
        detector: SaliencyMethod | None = None,
        size_calibration: SizeCalibration | None = None,
    ) -> TrackedObserver:
        """The observer of ``num`` encounters flown in ``env``: its camera's size and field of
        view, its frame interval and its airframe's bank limit. Every caller builds its
        observer here, so that the tracker's geometry is always the renderer's."""
        camera = env.camera
        return cls(
            (camera.width, camera.height),
            env.airframe.max_bank,
            env.dt,
            tracker,
            detector,
            num,
            hfov=camera.hfov,
            size_calibration=size_calibration,
        )

    def reset(self, rows: np.ndarray | slice = slice(None)) -> None:
        """New encounters at ``rows``: no track, nothing seen yet (the obstacle at the centre)."""
        self.tracker.reset(rows)
        self.challenger.reset(rows)
        if isinstance(rows, slice):
            self._exit_uv = np.zeros((self.num, 2))
            self._camera = np.full((self.num, 3, 3), np.nan)  # camera→world at the last frame
        else:
            self._exit_uv[rows] = 0.0
            self._camera[rows] = np.nan

    def observe(
        self,
        frames: Sequence[np.ndarray],
        roll: np.ndarray,
        heading_offset: np.ndarray,
        pitch: np.ndarray | None = None,
    ) -> np.ndarray:
        """One frame per encounter through the detector, then :meth:`observe_maps`."""
        if self.detector is None:
            raise TypeError("TrackedObserver.observe needs a detector; use observe_maps")
        maps = self.detector.predict_batch(frames)
        return self.observe_maps(maps, roll, heading_offset, pitch)

    def observe_maps(
        self,
        maps: Sequence[np.ndarray | None],
        roll: np.ndarray,
        heading_offset: np.ndarray,
        pitch: np.ndarray | None = None,
    ) -> np.ndarray:
        """One saliency map per encounter (None: the frame was lost) → observations (N, 9):
        each map's candidate blobs (``obstacle.py``), then :meth:`observe_candidates`."""
        return self.observe_candidates(
            [self.candidates(saliency) for saliency in maps], roll, heading_offset, pitch
        )

    def candidates(self, saliency: np.ndarray | None) -> list[Candidate] | str:
        """The candidate blobs of one map, their sizes through the size calibration; or why the
        map is not used (a lost frame, or a map ``obstacle.check_map`` rejects)."""
        if saliency is None:
            return FRAME_LOST
        return find_candidates(saliency, (self.height, self.width), self.size_calibration)

    def observe_candidates(
        self,
        found: Sequence[list[Candidate] | str],
        roll: np.ndarray,
        heading_offset: np.ndarray,
        pitch: np.ndarray | None = None,
    ) -> np.ndarray:
        """Each encounter's candidates (:meth:`candidates`: strongest first, or why there are
        none) → observations (N, 9). Kept apart from the maps so that recorded detections can
        be tracked again under other tracker settings (``track_eval.py``).

        ``roll`` is the ownship's bank (rad), ``heading_offset`` its heading minus the mission
        heading (rad), ``pitch`` its pitch (rad; None: level), each (N,). Together they give
        the camera's rotation since the last frame, which :meth:`Tracker.predict` takes out.
        """
        roll, heading_offset = np.asarray(roll, float), np.asarray(heading_offset, float)
        pitch = np.zeros_like(roll) if pitch is None else np.asarray(pitch, float)
        camera = np.broadcast_to(body_to_world(roll, pitch, heading_offset), self._camera.shape)
        known = np.isfinite(self._camera)
        rotation = camera_rotation(np.where(known, self._camera, camera), camera)
        self._camera = camera.copy()
        self.tracker.predict(rotation)
        self.challenger.predict(rotation)
        self.extractions = [
            select(blobs, self.tracker.gate(row)) for row, blobs in enumerate(found)
        ]
        rivals = [
            select([c for c in e.candidates if c is not e.chosen], self.challenger.gate(row))
            for row, e in enumerate(self.extractions)
        ]
        _update(self.tracker, self.extractions)
        _update(self.challenger, rivals)
        self._promote()
        return self._observation(roll, heading_offset)

    def _promote(self) -> None:
        """Hand the obstacle's track to the challenger where it looms faster (module doc)."""
        track, rival = self.tracker.time_to_collision(), self.challenger.time_to_collision()
        track_tau = np.where(track.closing, track.tau, np.inf)  # not surely closing: no contest
        faster = rival.tau < self.tracker.config.switch_ratio * track_tau
        wins = self.challenger.confirmed & rival.closing & (~self.tracker.confirmed | faster)
        if wins.any():
            self.tracker.exchange(self.challenger, wins)

    def trajectory(self, horizon_s: float) -> np.ndarray:
        """Where the camera will see each track's target at each of the next frames (N, K, 2):
        :meth:`Tracker.trajectory` held inside the image, since what the camera sees of a target
        that straddles or passes the margin lies at the margin, never beyond it. A point beyond
        it is taken back to where the path from the track's centre to it crosses the margin:
        the target leaves the image there (clipping each coordinate alone would send a target
        predicted to pass beside the camera, far off in both, to a corner)."""
        start = self.tracker.image_state()[0][:, None, :2]
        offset = self.tracker.trajectory(horizon_s) - start
        margin = np.where(offset > 0, self._half, -self._half) - start
        room = np.divide(margin, offset, out=np.full_like(offset, np.inf), where=offset != 0)
        reach = np.clip(room.min(axis=-1, keepdims=True), 0.0, 1.0)
        return np.clip(start + reach * offset, -self._half, self._half)

    @property
    def in_view(self) -> np.ndarray:
        """Encounters with a confirmed track whose centre is inside the image (N,)."""
        uv = self.tracker.image_state()[0][:, :2] / self._half
        return self.tracker.confirmed & (np.abs(uv).max(axis=1) <= 1.0)

    def _observation(self, roll: np.ndarray, heading_offset: np.ndarray) -> np.ndarray:
        x = self.tracker.image_state()[0]
        seen = self.in_view
        uv = x[:, :2] / self._half
        reach = np.maximum(np.abs(uv).max(axis=1), 1e-12)
        np.copyto(self._exit_uv, uv / reach[:, None], where=seen[:, None])
        pixels = np.exp(np.where(seen, x[:, 2], 0.0))
        looming = x[:, 5] * pixels / (1.0 + pixels)
        observation = np.zeros((self.num, len(STATE_FEATURES)), np.float32)
        observation[:, 0:2] = np.where(seen[:, None], uv, self._exit_uv)
        observation[:, 2] = np.where(seen, np.log1p(pixels) / self._log_image_size, 0.0)
        observation[:, 3:5] = np.where(seen[:, None], x[:, 3:5] / self._half, 0.0)
        observation[:, 5] = np.where(seen, looming, 0.0)
        observation[:, 3:6] = np.clip(observation[:, 3:6], -RATE_LIMIT, RATE_LIMIT)
        observation[:, 6] = seen
        observation[:, 7] = np.clip(roll / self.max_bank, -1.0, 1.0)
        observation[:, 8] = wrap_angle(heading_offset) / np.pi
        return observation


def _update(tracker: Tracker, extractions: list[Extraction]) -> None:
    """One frame's chosen blobs into ``tracker``."""
    tracker.update(
        np.array([measurement(e.chosen) for e in extractions]),
        np.array([e.reacquired for e in extractions]),
        np.array([(e.chosen.cut_u, e.chosen.cut_v) if e.chosen else (0, 0) for e in extractions]),
    )


class TrackedObservationEnv(gym.Wrapper):
    """``AvoidVision-v0`` observed through detector + tracker: the ``Avoid-v0`` observation
    (module doc); ``info`` adds the track's ``ttc_s``, ``ttc_std_s``, ``ttc_closing`` (the
    approach is significant, ``tracker.py``) and ``tracked``."""

    def __init__(
        self,
        env: gym.Env,
        detector: SaliencyMethod,
        config: TrackerConfig | None = None,
    ) -> None:
        super().__init__(env)
        vision = env.unwrapped
        if not isinstance(vision, AvoidVisionEnv):
            raise TypeError(f"TrackedObservationEnv wraps AvoidVision-v0, got {type(vision)}")
        self.observer = TrackedObserver.for_env(
            vision.config, config or TrackerConfig(), detector=detector
        )
        self.observation_space = vision.task.observation_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        frame, info = self.env.reset(seed=seed, options=options)
        self.observer.reset()
        return self._observe(frame, info)

    def step(self, action):
        frame, reward, terminated, truncated, info = self.env.step(action)
        observation, info = self._observe(frame, info)
        return observation, reward, terminated, truncated, info

    def _observe(self, frame: np.ndarray, info: dict[str, Any]) -> tuple[np.ndarray, dict]:
        world = self.env.unwrapped.task.world
        own = world.ownship.state
        heading = own.yaw - world.mission_heading
        observation = self.observer.observe([frame], own.roll, heading, own.pitch)[0]
        ttc = self.observer.tracker.time_to_collision()
        info = info | {
            "tracked": bool(self.observer.in_view[0]),
            "ttc_s": float(ttc.tau[0]),
            "ttc_std_s": float(ttc.tau_std[0]),
            "ttc_closing": bool(ttc.closing[0]),
        }
        return observation, info
