"""Gymnasium environments for learning to avoid a flying obstacle.

``skydodge/Avoid-v0`` observes the true obstacle state; ``skydodge/AvoidVision-v0`` observes the
camera frame. Both fly one encounter per episode (drawn from a suite or from the Monte Carlo
generator) and share the reward, termination and action of :class:`AvoidTask`, the batched core
that the vector env (``vector.py``) runs for many encounters at once.

Action
    ``a ∈ [−1, 1]²`` mapped to the method's ``(ψ_ref, φ_ref)``:
    ``ψ_ref = ψ_mission + a₀ · Δψ_max`` (the heading reference, relative to the heading the
    encounter started on) and ``φ_ref = ½ (a₁ + 1) · φ_max`` (the bank the autopilot may use to
    get there; see ``sim/ownship.py``). ``a = (0, ·)`` flies straight on: the unequipped aircraft.

Observation of ``Avoid-v0`` (float32, 9 values)
    ``ū = u / (w/2)``, ``v̄ = v / (h/2)``, ``Õ = ln(1 + O) / ln(1 + w·h)``: the obstacle state
    normalised to [−1, 1], [−1, 1], [0, 1]; their rates ``dū/dt``, ``dv̄/dt`` (per second), the
    looming rate ``d ln(1+O)/dt`` (per second, the monocular cue for closing speed, ≈ 2/τ), a
    visibility flag, the ownship's bank ``φ/φ_max`` and heading offset ``(ψ − ψ_mission)/π``.
    Rates are differences over one frame, clipped to ±3. When the obstacle is out of view its
    state is the method's goal state: ``(ū, v̄)`` at the image margin where it was last seen,
    ``Õ = 0``, rates zero.

Reward (per frame), from the obstacle's image state as the method does
    ``r = k_m (m_t − m_{t−1}) − k_O (Õ_t − Õ_{t−1}) − k_e (φ/φ_max)² + R_goal·goal − R_nmac·nmac``
    where ``m = max(|ū|, |v̄|)`` is how close the obstacle is to the image margin (1 at the margin):
    moving it toward the margin and shrinking it are rewarded, bank costs a little, reaching the
    goal earns ``R_goal`` and a near mid-air collision (or a collision) costs ``R_nmac``.

Termination
    *goal*: the obstacle has been seen, is out of view, and the range is opening (it left the
    image at the margin and is receding), with no NMAC so far; *NMAC or collision* (unless
    ``terminate_on_nmac`` is off, for evaluation); truncation when the encounter's scheduled
    time is over. The NMAC penalty is paid once, on the frame of the NMAC.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Iterable
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pydantic import Field, model_validator

from skydodge.config import StrictModel, load_validated, validate
from skydodge.errors import ConfigError, EnvError
from skydodge.geometry import wrap_angle
from skydodge.sim.camera import (
    CAMERA_PRESETS,
    DEFAULT_CAMERA,
    CameraConfig,
    PinholeCamera,
    camera_preset,
)
from skydodge.sim.encounters import (
    EncounterSpec,
    EncounterSuite,
    GeneratorConfig,
    draw_encounter,
    resolve_suite,
)
from skydodge.sim.ownship import AirframeConfig, KinematicOwnship, OwnshipModel
from skydodge.sim.render import RenderConfig, Renderer
from skydodge.sim.volumes import ProtectionVolumes
from skydodge.sim.world import EncounterWorld

RATE_LIMIT = 3.0
CameraPresetName = Literal[tuple(CAMERA_PRESETS)]  # type: ignore[valid-type]
# The speeds a config flown on JSBSim must put inside the Cessna's envelope (sim/dynamics.py).
JSBSIM_SPEEDS = (("airframe", "airspeed"), ("generator", "ownship_airspeed"))
# The columns of the Avoid-v0 observation, in order (module docstring).
STATE_FEATURES = ("u", "v", "size", "u_rate", "v_rate", "looming", "visible", "bank", "heading")


class RewardConfig(StrictModel):
    """The weights of the reward (module docstring)."""

    margin_gain: float = Field(1.0, ge=0, description="k_m")
    size_gain: float = Field(1.0, ge=0, description="k_O")
    effort_gain: float = Field(0.01, ge=0, description="k_e, per frame")
    goal_reward: float = Field(1.0, ge=0, description="R_goal")
    nmac_penalty: float = Field(10.0, ge=0, description="R_nmac")


class EnvConfig(StrictModel):
    """Everything an avoidance environment needs; validated at the edge.

    ``camera_preset`` names the camera (``sim/presets.py``: ``paper``, ``daa``, ``daa-half``); it
    fills the camera's size, field of view and colour, ``frame_rate_hz`` and the render's
    ``blur_sigma_px`` and ``noise_std`` wherever they are not given explicitly, so
    ``EnvConfig(camera_preset="daa", camera={"hfov_deg": 40})`` is the AOT sensor behind a
    narrower lens (as ``RenderConfig``'s lighting ``preset`` does for the weather)."""

    camera_preset: CameraPresetName = Field(
        DEFAULT_CAMERA,
        description="the camera preset the camera, frame rate and sensor fields start from",
    )
    frame_rate_hz: float = Field(10.0, gt=0, le=100)
    max_heading_change_deg: float = Field(90.0, gt=0, le=180, description="Δψ_max")
    backend: Literal["kinematic", "jsbsim"] = "kinematic"
    suite: str | None = Field(None, description="named suite or suite file; None: random draws")
    scenery_seed: int = Field(
        0,
        ge=0,
        description="seed of the rendered world: terrain and "
        "clouds (an episode's seed draws the encounter and sensor noise)",
    )
    terminate_on_nmac: bool = Field(
        True,
        description="end the episode at an NMAC; False flies "
        "on to measure the true miss distance (evaluation, videos)",
    )
    camera: CameraConfig = Field(default_factory=CameraConfig)
    airframe: AirframeConfig = Field(default_factory=AirframeConfig)
    render: RenderConfig = Field(default_factory=RenderConfig)
    reward: RewardConfig = Field(default_factory=RewardConfig)
    generator: GeneratorConfig = Field(default_factory=GeneratorConfig)
    volumes: ProtectionVolumes = Field(
        default_factory=ProtectionVolumes,
        description="what an NMAC, a loss of well clear and a collision are, per intruder class",
    )

    @property
    def dt(self) -> float:
        return 1.0 / self.frame_rate_hz

    @model_validator(mode="before")
    @classmethod
    def _apply_camera_preset(cls, data: Any) -> Any:
        """Fill the camera, frame-rate and sensor fields not given from ``camera_preset``."""
        name = data.get("camera_preset", DEFAULT_CAMERA) if isinstance(data, dict) else None
        if not isinstance(name, str) or name not in CAMERA_PRESETS:
            return data  # an unknown preset (or a list …) is then reported by the Literal check
        preset = CAMERA_PRESETS[name]
        data = dict(data)
        for key, fields in (("camera", preset.camera()), ("render", preset.sensor())):
            given = _given(data.get(key))
            if given is not None:  # anything else is left to the field's own check
                data[key] = fields | given
        data.setdefault("frame_rate_hz", preset.frame_rate_hz)
        return data

    @model_validator(mode="before")
    @classmethod
    def _jsbsim_at_cruise(cls, data: Any) -> Any:
        """A config naming ``backend = "jsbsim"`` flies the Cessna at its cruise wherever it
        gives no speed of its own (``sim/dynamics.py``): the one field is the switch."""
        if not isinstance(data, dict) or data.get("backend") != "jsbsim":
            return data
        from skydodge.sim.jsbsim_ownship import CESSNA

        data = dict(data)
        for section, field in JSBSIM_SPEEDS:
            given = _given(data.get(section))
            if given is not None and field not in given:
                data[section] = given | {field: CESSNA.cruise}
        return data

    def with_camera(self, name: str) -> EnvConfig:
        """This config with the camera preset ``name``: its size, field of view, colour, frame
        rate, blur and noise replace these; the mount, lighting and all else stay."""
        preset = camera_preset(name)
        data = self.model_dump()
        data["camera"] |= preset.camera()
        data["render"] |= preset.sensor()
        data |= {"camera_preset": name, "frame_rate_hz": preset.frame_rate_hz}
        return type(self).model_validate(data)

    def with_dynamics(self, dynamics: str) -> EnvConfig:
        """This config flown on ``dynamics`` (``sim/dynamics.py``). For JSBSim, the airframe's
        reference airspeed and the generator's ownship speed move to the Cessna's cruise unless
        they already lie in its envelope: the one switch that makes a config fly on it."""
        data = self.model_dump() | {"backend": dynamics}
        if dynamics == "jsbsim":
            from skydodge.sim.jsbsim_ownship import CESSNA

            for section, field in JSBSIM_SPEEDS:
                if not CESSNA.holds(data[section][field]):
                    data[section][field] = CESSNA.cruise
        return validate(type(self), data, f"--dynamics {dynamics}")

    @model_validator(mode="after")
    def _airspeed_in_envelope(self) -> EnvConfig:
        """The JSBSim Cessna cannot fly the small UAV's 25 m/s: say so before any episode."""
        if self.backend == "jsbsim":
            from skydodge.sim.jsbsim_ownship import CESSNA

            for section, field in JSBSIM_SPEEDS:
                speed = getattr(getattr(self, section), field)
                if not CESSNA.holds(speed):
                    raise ValueError(
                        f"{section}.{field} {speed:g} m/s is outside the JSBSim c172x envelope "
                        f"{CESSNA}; leave it out (JSBSim then flies its {CESSNA.cruise:g} m/s "
                        "cruise) or set it inside"
                    )
        return self


def _given(section: Any) -> dict | None:
    """The fields given explicitly in a config section (a model's set fields, a table's
    keys; none when absent), or None for what is neither."""
    if isinstance(section, StrictModel):
        return section.model_dump(include=section.model_fields_set)
    if section is None or isinstance(section, dict):
        return dict(section or {})
    return None


def load_env_config(
    path: str | os.PathLike | None = None, camera: str | None = None, dynamics: str | None = None
) -> EnvConfig:
    """The :class:`EnvConfig` of a TOML file (validated, errors naming the file and field);
    the defaults without one. ``dynamics`` (a command's ``--dynamics``) applies last
    (:meth:`EnvConfig.with_dynamics`).

    ``camera`` (a command's ``--camera``) names the camera preset: it applies first, and the
    file's own ``[camera]``, ``frame_rate_hz`` and ``[render]`` fields win over it, as over the
    file's own ``camera_preset``. A file that names a different ``camera_preset`` is refused
    rather than silently overridden."""
    if camera is not None:
        camera_preset(camera)  # an unknown name: one error listing the presets
    if not path:
        config = EnvConfig(camera_preset=camera) if camera else EnvConfig()
        return config.with_dynamics(dynamics) if dynamics else config
    named: list[Any] = []

    def parse(text: str) -> Any:
        data = tomllib.loads(text)
        named.append(data.get("camera_preset"))
        if camera is not None and "camera_preset" not in data:
            data["camera_preset"] = camera
        return data

    config = load_validated(EnvConfig, path, parse)
    if camera is not None and named[0] != camera and named[0] is not None:
        raise ConfigError(
            f"{path} sets camera_preset = {named[0]!r} and the command line --camera {camera}: "
            "give the camera once (drop one of them)"
        )
    return config.with_dynamics(dynamics) if dynamics else config


def refuse_unflyable(specs: Iterable[EncounterSpec], config: EnvConfig, source: str) -> None:
    """JSBSim's Cessna cannot start below its envelope: refuse, before any work, a suite whose
    ownship starts outside it, naming the first such encounter and the way out."""
    if config.backend != "jsbsim":
        return
    from skydodge.sim.jsbsim_ownship import CESSNA

    for spec in specs:
        speed = spec.ownship.airspeed
        if not CESSNA.holds(speed):
            raise EnvError(
                f"{source}: encounter {spec.name!r} starts the ownship at {speed:g} m/s, outside "
                f"the JSBSim c172x envelope {CESSNA}; fly an mc:N suite (drawn at its cruise "
                "under --dynamics jsbsim) or draw one with `skydodge sim suite --dynamics jsbsim`"
            )


def as_env_config(config: EnvConfig | dict | str | os.PathLike | None) -> EnvConfig:
    """An env's config however given (``gym.make(..., config=...)`` passes it as it is): an
    :class:`EnvConfig`, a dict of its fields or a TOML file's path, validated; None: defaults."""
    if config is None or isinstance(config, EnvConfig):
        return config or EnvConfig()
    if isinstance(config, dict):
        return validate(EnvConfig, config, "the env's config")
    if isinstance(config, str | os.PathLike):
        return load_env_config(config)
    raise EnvError(
        f"config must be an EnvConfig, a dict of its fields or a TOML file, got {type(config)}"
    )


def make_ownship(config: EnvConfig) -> OwnshipModel:
    if config.backend == "jsbsim":
        from skydodge.sim.jsbsim_ownship import JSBSimOwnship  # JSBSim loads only when asked

        return JSBSimOwnship(config.airframe)
    return KinematicOwnship(config.airframe)


def action_references(
    action: np.ndarray, mission_heading: np.ndarray, config: EnvConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised actions (N, 2) → ``(ψ_ref, φ_ref)`` (rad, module docstring), for the task and
    for anything that sends the action to an autopilot (``companion/``)."""
    if not np.all(np.isfinite(action)):
        raise EnvError(f"actions must be finite, got {np.asarray(action).tolist()}")
    action = np.clip(action, -1.0, 1.0)
    # Not wrapped: the autopilot takes the heading error the short way round.
    heading_ref = mission_heading + action[:, 0] * np.radians(config.max_heading_change_deg)
    bank_ref = 0.5 * (action[:, 1] + 1.0) * config.airframe.max_bank
    return heading_ref, bank_ref


def action_for_references(heading_ref, bank_ref, mission_heading, config: EnvConfig) -> np.ndarray:
    """The normalised action that :func:`action_references` maps to ``(ψ_ref, φ_ref)``: its
    inverse (the heading offset the short way round), for a vehicle that is sent the references
    and flies them as the simulator's action (``companion/autopilot.py``). Outside [−1, 1] where
    the references are outside the action's range, which ``action_references`` clips."""
    offset = wrap_angle(np.asarray(heading_ref, dtype=float) - mission_heading)
    return np.stack(
        [
            offset / np.radians(config.max_heading_change_deg),
            2.0 * np.asarray(bank_ref, dtype=float) / config.airframe.max_bank - 1.0,
        ],
        axis=-1,
    )


class AvoidTask:
    """The batched task: actions → references, reward, termination, state observation."""

    def __init__(self, config: EnvConfig, num: int = 1) -> None:
        if config.backend == "jsbsim" and num != 1:
            raise EnvError("the JSBSim backend flies one encounter per env; use num=1")
        self.config = config
        self.num = num
        self.camera = PinholeCamera(config.camera)
        self.world = EncounterWorld(self.camera, make_ownship(config), config.dt, config.volumes)
        self.suite: EncounterSuite | None = resolve_suite(config.suite) if config.suite else None
        self._log_image_size = np.log1p(config.camera.width * config.camera.height)
        self._inverse_half_size = 2.0 / np.array([config.camera.width, config.camera.height])
        self.observation_space = spaces.Box(
            low=np.array([-1, -1, 0, -RATE_LIMIT, -RATE_LIMIT, -RATE_LIMIT, 0, -1, -1], np.float32),
            high=np.array([1, 1, 1, RATE_LIMIT, RATE_LIMIT, RATE_LIMIT, 1, 1, 1], np.float32),
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    # ----------------------------------------------------------- encounters
    def draw(self, rng: np.random.Generator, index: int | None = None) -> EncounterSpec:
        """The next encounter: a suite entry (given or random index) or a fresh random draw."""
        if self.suite is not None:
            return self.suite[int(rng.integers(len(self.suite))) if index is None else index]
        if index is not None:
            raise EnvError("options['index'] needs an env configured with a suite")
        return draw_encounter(int(rng.integers(1 << 30)), rng, self.config.generator, "train")

    # ------------------------------------------------------------- episodes
    def reset(self, specs: list[EncounterSpec], rows: np.ndarray | None = None) -> np.ndarray:
        """Start ``specs``: all encounters, or only those at ``rows`` (whose observations,
        one per row, are returned)."""
        if rows is None:
            self.world.reset(specs)
            self._exit_uv = np.zeros((self.num, 2))
            self._failed = np.zeros(self.num, bool)
            self._previous = self._image_state()
            return self._observation(self._previous, self._previous)
        self.world.reset_rows(rows, specs)
        self._exit_uv[rows] = 0.0
        self._failed[rows] = False
        fresh = self._image_state(rows)
        for name, value in fresh.items():
            self._previous[name][rows] = value
        return self._observation(fresh, fresh, rows)

    def keep(self, rows: np.ndarray) -> None:
        """Fly on with the encounters at ``rows`` only (``EncounterWorld.keep``)."""
        self.world.keep(rows)
        self.num = len(rows)
        self._exit_uv, self._failed = self._exit_uv[rows], self._failed[rows]
        self._previous = {name: value[rows] for name, value in self._previous.items()}

    def references(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map normalised actions (N, 2) to ``(ψ_ref, φ_ref)`` (module docstring)."""
        try:
            action = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise EnvError(f"an action is numbers (ψ_ref, φ_ref), got {action!r}") from None
        if action.size != 2 * self.num:
            raise EnvError(
                f"an action is {self.num} × 2 numbers (ψ_ref, φ_ref in [-1, 1]), "
                f"got shape {action.shape}"
            )
        action = action.reshape(self.num, 2)
        return action_references(action, self.world.mission_heading, self.config)

    def step(self, action: np.ndarray):
        """Advance every encounter one frame; returns obs, reward, terminated, truncated, goal."""
        self.world.step(*self.references(action))
        current = self._image_state()
        previous, self._previous = self._previous, current
        cfg = self.config.reward
        world = self.world
        failed = world.nmac | world.collision
        newly_failed = failed & ~self._failed
        self._failed = failed.copy()
        goal = world.seen & ~world.obstacle.visible & (world.range_rate > 0) & ~failed
        bank = world.ownship.state.roll / self.config.airframe.max_bank
        reward = (
            cfg.margin_gain * (current["margin"] - previous["margin"])
            - cfg.size_gain * (current["size"] - previous["size"])
            - cfg.effort_gain * bank**2
            + cfg.goal_reward * goal
            - cfg.nmac_penalty * newly_failed
        )
        terminated = goal | (failed & self.config.terminate_on_nmac)
        truncated = world.finished & ~terminated
        return self._observation(current, previous), reward, terminated, truncated, goal

    # ---------------------------------------------------------- observation
    def _image_state(self, rows=slice(None)) -> dict[str, np.ndarray]:
        """Normalised image state; out of view, the obstacle sits where it left the margin."""
        obstacle = self.world.obstacle
        uv = np.column_stack([obstacle.u[rows], obstacle.v[rows]]) * self._inverse_half_size
        seen = obstacle.visible[rows]
        reach = np.abs(uv).max(axis=1)
        exit_uv = self._exit_uv[rows]
        np.copyto(exit_uv, uv / np.maximum(reach, 1e-12)[:, None], where=seen[:, None])
        self._exit_uv[rows] = exit_uv
        uv = np.where(seen[:, None], uv, exit_uv)
        log_pixels = np.log1p(obstacle.pixels[rows])
        return {
            "uv": uv,
            "size": log_pixels / self._log_image_size,
            "margin": np.where(seen, reach, np.abs(uv).max(axis=1)),
            "log_pixels": log_pixels,
            "visible": seen,
        }

    def _observation(self, current: dict, previous: dict, rows=slice(None)) -> np.ndarray:
        both = current["visible"] & previous["visible"]
        dt = self.config.dt
        rates = np.where(both[:, None], (current["uv"] - previous["uv"]) / dt, 0.0)
        looming = np.where(both, (current["log_pixels"] - previous["log_pixels"]) / dt, 0.0)
        own = self.world.ownship.state
        heading = wrap_angle(own.yaw[rows] - self.world.mission_heading[rows]) / np.pi
        bank = np.clip(own.roll[rows] / self.config.airframe.max_bank, -1, 1)
        observation = np.empty((len(heading), len(STATE_FEATURES)), np.float32)
        observation[:, 0:2] = current["uv"]
        observation[:, 2] = current["size"]
        observation[:, 3:5] = np.clip(rates, -RATE_LIMIT, RATE_LIMIT)
        observation[:, 5] = np.clip(looming, -RATE_LIMIT, RATE_LIMIT)
        observation[:, 6] = current["visible"]
        observation[:, 7] = bank
        observation[:, 8] = heading
        return observation

    def info(self, row: int) -> dict[str, Any]:
        """Ground truth and separations of one encounter, for ``info`` dicts."""
        world, obstacle = self.world, self.world.obstacle
        return {
            "encounter": world.specs[row].name,
            "time_s": float(world.time[row]),
            "u": float(obstacle.u[row]),
            "v": float(obstacle.v[row]),
            "pixels": float(obstacle.pixels[row]),
            "visible": bool(obstacle.visible[row]),
            "range_m": float(obstacle.range_m[row]),
            "horizontal_separation_m": float(np.linalg.norm(world.relative[row, :2])),
            "vertical_separation_m": float(abs(world.relative[row, 2])),
            "min_horizontal_m": float(world.min_horizontal[row]),
            "min_vertical_m": float(world.min_vertical[row]),
            "min_separation_m": float(world.min_separation[row]),
            "nmac": bool(world.nmac[row]),
            "collision": bool(world.collision[row]),
        }


class AvoidEnv(gym.Env):
    """``skydodge/Avoid-v0``: one encounter, observing the true obstacle state."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self, config: EnvConfig | dict | str | None = None, render_mode: str | None = None
    ) -> None:
        self.config = as_env_config(config)
        if render_mode not in (None, "rgb_array"):
            raise EnvError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.task = AvoidTask(self.config, num=1)
        self.observation_space = self.task.observation_space
        self.action_space = self.task.action_space
        self.metadata = {**self.metadata, "render_fps": self.config.frame_rate_hz}
        self._renderer: Renderer | None = None
        self._ended = True  # no episode yet: reset() first

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # Each episode's sensor noise comes from the episode's own random stream.
        self._noise_seed = int(self.np_random.integers(1 << 62))
        if self._renderer is not None:
            self._renderer.reseed(self._noise_seed)
        options = options or {}
        spec = options.get("spec")
        if spec is None:
            spec = self.task.draw(self.np_random, options.get("index"))
        elif not isinstance(spec, EncounterSpec):
            spec = EncounterSpec.model_validate(spec)
        self._trajectory = []
        observation = self.task.reset([spec])
        self._ended = False
        self._record()
        return self._observe(observation), self._info()

    def step(self, action):
        if self._ended:  # as Gymnasium's OrderEnforcing does for a step before any reset
            raise EnvError("the episode has ended (or not begun): call reset() before step()")
        observation, reward, terminated, truncated, goal = self.task.step(action)
        self._ended = bool(terminated[0] or truncated[0])
        self._record()
        info = self._info() | {"goal": bool(goal[0])}
        return (
            self._observe(observation),
            float(reward[0]),
            bool(terminated[0]),
            bool(truncated[0]),
            info,
        )

    def _observe(self, state_observation: np.ndarray):
        return state_observation[0]

    def _info(self) -> dict[str, Any]:
        return self.task.info(0)

    def _record(self) -> None:
        world = self.task.world
        self._trajectory.append(
            (world.ownship.state.position[0].copy(), world.intruder_position[0].copy())
        )

    @property
    def renderer(self) -> Renderer:
        """Made on first use, with the scenery seed; its noise stream follows the episodes'."""
        if self._renderer is None:
            self._renderer = Renderer(
                self.task.camera, self.config.render, self.config.scenery_seed
            )
            self._renderer.reseed(self._noise_seed)
        return self._renderer

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from skydodge.viz.overlay import draw_overlay

        image, truth = self.renderer.render(self.task.world.scenes()[0])
        return draw_overlay(image, truth, self.task.info(0), self._trajectory)


class AvoidVisionEnv(AvoidEnv):
    """``skydodge/AvoidVision-v0``: one encounter, observing the rendered camera frame.

    The reward and termination are those of ``Avoid-v0`` (the simulator knows the truth); the
    frame's exact ground truth (mask pixel count, centre, box) is added to ``info``.
    """

    def __init__(
        self, config: EnvConfig | dict | str | None = None, render_mode: str | None = None
    ) -> None:
        super().__init__(config, render_mode)
        camera = self.config.camera
        self.observation_space = spaces.Box(0, 255, (camera.height, camera.width, 3), np.uint8)
        self._frame: tuple[np.ndarray, Any] | None = None

    def _observe(self, state_observation: np.ndarray) -> np.ndarray:
        self._frame = self.renderer.render(self.task.world.scenes()[0])
        return self._frame[0]

    def _info(self) -> dict[str, Any]:
        info = self.task.info(0)
        if self._frame is not None:
            truth = self._frame[1]
            info |= {
                "mask_pixels": int(truth.pixels),
                "mask_centre_uv": tuple(truth.centre_uv),
                "bbox": truth.bbox,
                "above_horizon": bool(truth.above_horizon),
            }
        return info

    def render(self):
        if self.render_mode != "rgb_array" or self._frame is None:
            return None
        from skydodge.viz.overlay import draw_overlay

        image, truth = self._frame
        return draw_overlay(image, truth, self.task.info(0), self._trajectory)
