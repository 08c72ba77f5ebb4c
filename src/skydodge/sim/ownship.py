"""The ownship: the camera-carrying UAV, its autopilot and two interchangeable dynamics backends.

How the action is used
----------------------
The action is ``a = (ψ_ref, φ_ref)``: a reference heading ψ_ref (world yaw, radians) and a
reference bank angle φ_ref (radians). The autopilot *turns toward ψ_ref using at most the bank
φ_ref*:

    Δψ      = wrap(ψ_ref − ψ)                                  heading error, short way round
    φ_lim   = min(|φ_ref|, φ_max)                              the bank the action allows
    φ_cmd   = clip(k_ψ · Δψ, −φ_lim, +φ_lim)                   proportional, saturated at φ_lim

so a large heading change is flown as a coordinated turn at bank φ_lim, and the bank is tapered
as the heading error closes (no overshoot). Only the magnitude of φ_ref matters: the turn's
direction comes from the heading error. With φ_ref = 0 the aircraft holds wings level.

Kinematic fixed-wing model (this module), batched over N aircraft:

    φ̇ = (φ_cmd − φ) / τ_φ,  |φ̇| ≤ p_max,  |φ| ≤ φ_max              first-order roll, rate limited
    ψ̇ = g · tan φ / V                                               coordinated turn
    V̇ = clip((V_ref − V) / τ_V, −a_max, a_max)                      airspeed hold
    ḣ = clip(k_h · (h_ref − h), −ḣ_max, ḣ_max),   γ = asin(ḣ / V)   altitude hold
    ṗ = V · (cos γ cos ψ, cos γ sin ψ, −sin γ)                      NED position (still air)

Pitch attitude is γ + α_trim. The JSBSim backend (``jsbsim_ownship.py``) flies the same
references through the same :class:`OwnshipModel` interface with 6-DOF dynamics.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np
from pydantic import Field, model_validator

from skydodge.config import StrictModel
from skydodge.geometry import GRAVITY, wrap_angle


class AirframeConfig(StrictModel):
    """Limits and time constants of the ownship and its autopilot (degrees at the edge)."""

    airspeed: float = Field(25.0, gt=0, description="cruise (reference) airspeed, m/s")
    max_bank_deg: float = Field(35.0, gt=0, lt=80, description="bank angle limit φ_max")
    max_roll_rate_deg: float = Field(60.0, gt=0, description="roll-rate limit p_max, deg/s")
    roll_time_constant: float = Field(0.4, gt=0, description="roll response τ_φ, s")
    heading_gain: float = Field(2.0, gt=0, description="k_ψ: bank commanded per unit heading error")
    airspeed_time_constant: float = Field(3.0, gt=0, description="τ_V, s")
    max_acceleration: float = Field(2.0, gt=0, description="a_max, m/s²")
    altitude_gain: float = Field(0.3, gt=0, description="k_h, 1/s")
    max_climb_rate: float = Field(4.0, gt=0, description="ḣ_max, m/s")
    trim_pitch_deg: float = Field(2.0, ge=-10, le=15, description="α_trim: pitch in level flight")
    substep: float = Field(0.05, gt=0, le=0.1, description="integration step, s")

    @model_validator(mode="after")
    def _climb_below_airspeed(self) -> AirframeConfig:
        if self.max_climb_rate >= self.airspeed:
            raise ValueError("max_climb_rate must be smaller than the airspeed")
        return self

    @property
    def max_bank(self) -> float:
        return np.radians(self.max_bank_deg)

    @property
    def max_roll_rate(self) -> float:
        return np.radians(self.max_roll_rate_deg)

    @property
    def trim_pitch(self) -> float:
        return np.radians(self.trim_pitch_deg)


@dataclass
class OwnshipState:
    """Batched ownship state; every array has a leading axis of length N."""

    position: np.ndarray  # (N, 3) NED, m
    velocity: np.ndarray  # (N, 3) NED, m/s
    roll: np.ndarray  # (N,) rad
    pitch: np.ndarray  # (N,) rad
    yaw: np.ndarray  # (N,) rad, heading
    airspeed: np.ndarray  # (N,) m/s

    def copy(self) -> OwnshipState:
        return OwnshipState(*(np.array(value, copy=True) for value in vars(self).values()))

    def take(self, rows: np.ndarray) -> OwnshipState:
        """The aircraft at ``rows`` only."""
        return OwnshipState(*(value[rows] for value in vars(self).values()))


def bank_command(
    heading: np.ndarray, heading_ref: np.ndarray, bank_ref: np.ndarray, gain: float, max_bank: float
) -> np.ndarray:
    """The autopilot's bank command: turn toward ``heading_ref`` at up to ``|bank_ref|``."""
    limit = np.minimum(np.abs(bank_ref), max_bank)
    return np.clip(gain * wrap_angle(heading_ref - heading), -limit, limit)


def bank_hold_references(heading, bank) -> tuple[np.ndarray, np.ndarray]:
    """References ``(ψ_ref, φ_ref)`` under which :func:`bank_command` holds the bank ``bank``
    (up to φ_max) from ``heading``: the heading a quarter turn ahead on the side of the bank,
    so that the proportional law stays saturated, and ``|bank|`` as its limit. This is how an
    aircraft whose autopilot takes only the action flies a bank setpoint (PX4's attitude
    setpoints in ``companion/autopilot.py``). It holds while ``k_ψ·(π/2 − Δψ) ≥ |bank|``, Δψ
    the turn flown since: with the default gain, through any turn of less than 70°."""
    bank = np.asarray(bank, dtype=float)
    return np.asarray(heading, dtype=float) + np.sign(bank) * np.pi / 2, np.abs(bank)


class OwnshipModel(abc.ABC):
    """One interface for every dynamics backend: reset to initial conditions, then step with the
    action ``(ψ_ref, φ_ref)``; altitude and airspeed are held at their reset values."""

    config: AirframeConfig
    _state: OwnshipState | None = None

    @property
    def state(self) -> OwnshipState:
        """The current state (a view the caller must not modify)."""
        if self._state is None:
            raise RuntimeError("call reset() before reading the ownship state")
        return self._state

    @property
    def num(self) -> int:
        return len(self.state.yaw)

    @abc.abstractmethod
    def reset(self, position: np.ndarray, heading: np.ndarray, airspeed: np.ndarray) -> None:
        """Start N aircraft in steady, wings-level flight at the given positions (N, 3)."""

    @abc.abstractmethod
    def step(self, heading_ref: np.ndarray, bank_ref: np.ndarray, duration: float) -> None:
        """Fly the references for ``duration`` seconds."""


def initial_conditions(position, heading, airspeed) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (N, 3) and headings and airspeeds broadcast to (N,), as fresh float arrays."""
    position = np.array(np.atleast_2d(position), dtype=float)
    n = len(position)
    heading = np.array(np.broadcast_to(np.asarray(heading, dtype=float), (n,)))
    airspeed = np.array(np.broadcast_to(np.asarray(airspeed, dtype=float), (n,)))
    return position, heading, airspeed


class KinematicOwnship(OwnshipModel):
    """Point-mass fixed-wing aircraft in coordinated flight, batched in NumPy (equations above)."""

    def __init__(self, config: AirframeConfig | None = None) -> None:
        self.config = config or AirframeConfig()
        self._altitude_ref = np.zeros(0)
        self._airspeed_ref = np.zeros(0)

    def reset(self, position: np.ndarray, heading: np.ndarray, airspeed: np.ndarray) -> None:
        position, heading, airspeed = initial_conditions(position, heading, airspeed)
        n = len(position)
        self._altitude_ref = -position[:, 2].copy()
        self._airspeed_ref = airspeed.copy()
        zeros = np.zeros(n)
        self._state = OwnshipState(
            position=position,
            velocity=np.stack([airspeed * np.cos(heading), airspeed * np.sin(heading), zeros], 1),
            roll=zeros.copy(),
            pitch=np.full(n, self.config.trim_pitch),
            yaw=wrap_angle(heading),
            airspeed=airspeed,
        )

    def reset_rows(
        self, rows: np.ndarray, position: np.ndarray, heading: np.ndarray, airspeed: np.ndarray
    ) -> None:
        """Restart only the aircraft at ``rows`` (the vector env's autoreset), keeping the rest."""
        fresh = KinematicOwnship(self.config)
        fresh.reset(position, heading, airspeed)
        for name, value in vars(fresh.state).items():
            getattr(self.state, name)[rows] = value
        self._altitude_ref[rows] = fresh._altitude_ref
        self._airspeed_ref[rows] = fresh._airspeed_ref

    def keep(self, rows: np.ndarray) -> None:
        """Fly on with the aircraft at ``rows`` only (a rollout's compaction, ``rollout.py``)."""
        self._state = self.state.take(rows)
        self._altitude_ref, self._airspeed_ref = self._altitude_ref[rows], self._airspeed_ref[rows]

    def step(self, heading_ref: np.ndarray, bank_ref: np.ndarray, duration: float) -> None:
        substeps = max(1, round(duration / self.config.substep))
        dt = duration / substeps
        for _ in range(substeps):
            self._integrate(heading_ref, bank_ref, dt)
        self.state.yaw = wrap_angle(self.state.yaw)

    def _integrate(self, heading_ref: np.ndarray, bank_ref: np.ndarray, dt: float) -> None:
        """One step. The roll's first-order response is integrated exactly (the step response is
        right at any ``dt``), then rate-limited; the turn uses the new bank."""
        cfg, s = self.config, self.state
        bank_cmd = bank_command(s.yaw, heading_ref, bank_ref, cfg.heading_gain, cfg.max_bank)
        settle = 1.0 - np.exp(-dt / cfg.roll_time_constant)
        max_change = cfg.max_roll_rate * dt
        s.roll = np.clip(
            s.roll + np.clip((bank_cmd - s.roll) * settle, -max_change, max_change),
            -cfg.max_bank,
            cfg.max_bank,
        )

        accel = np.clip(
            (self._airspeed_ref - s.airspeed) / cfg.airspeed_time_constant,
            -cfg.max_acceleration,
            cfg.max_acceleration,
        )
        s.airspeed = s.airspeed + accel * dt
        s.yaw = s.yaw + GRAVITY * np.tan(s.roll) / s.airspeed * dt  # wrapped once per step()

        altitude_error = self._altitude_ref + s.position[:, 2]  # h_ref − h, with h = −z
        climb = np.clip(cfg.altitude_gain * altitude_error, -cfg.max_climb_rate, cfg.max_climb_rate)
        gamma = np.arcsin(climb / s.airspeed)
        horizontal = s.airspeed * np.cos(gamma)
        s.velocity = np.stack([horizontal * np.cos(s.yaw), horizontal * np.sin(s.yaw), -climb], 1)
        s.position = s.position + s.velocity * dt
        s.pitch = gamma + cfg.trim_pitch
