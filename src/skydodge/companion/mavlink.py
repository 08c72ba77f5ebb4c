"""The MAVLink subset the avoider speaks with a fixed-wing autopilot, both ends of it.

The companion (:class:`AutopilotLink`) reads the vehicle's telemetry and sends it the action
``(ψ_ref, φ_ref)`` as ArduPlane documents a companion computer's heading command in GUIDED
mode; the simulated vehicle (:class:`VehicleLink`, ``sitl.py``) sends the same telemetry and
executes the same commands, so that a real ArduPlane (bench or SITL) can take its place. Every
message, from the MAVLink definitions (``common.xml``, ``ardupilotmega.xml``, as pymavlink
ships them) and the autopilot's documentation:

=========================  ========================================================================
``HEARTBEAT`` (#0)         both ways at 1 Hz: the vehicle's mode is ``custom_mode`` (ArduPlane's
                           ``PLANE_MODE``: AUTO 10, GUIDED 15 …) with
                           ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED``; the companion announces itself
                           as ``MAV_TYPE_ONBOARD_CONTROLLER``
                           (mavlink.io/en/services/heartbeat.html)
``ATTITUDE`` (#30)         roll, pitch, yaw (rad): the detector's stabilisation and the tracker
``GLOBAL_POSITION_INT``    lat/lon (degE7), altitude (mm), ground velocity (cm/s): logged
(#33)
``VFR_HUD`` (#74)          airspeed (m/s): logged
``COMMAND_LONG`` (#76)     ``MAV_CMD_GUIDED_CHANGE_HEADING`` (43002, ardupilotmega.xml): param1
                           ``HEADING_TYPE_HEADING`` (1), param2 the target heading (deg), param3
                           the maximum centripetal acceleration (m/s²), which ArduPlane handles in
                           GUIDED (ardupilot.org/dev/docs/plane-commands-in-guided-mode.html;
                           ArduPlane/mode_guided.cpp); the bank limit φ_ref is sent as the
                           acceleration of a coordinated turn at that bank, ``g·tan φ_ref``.
                           ``MAV_CMD_DO_SET_MODE`` (176): param1
                           ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED``, param2 the custom mode:
                           GUIDED to take the vehicle, AUTO to hand it back to its mission
``COMMAND_ACK`` (#77)      the vehicle's answer to each command
``STATUSTEXT`` (#253)      the simulated vehicle's end of its encounter, ``skydodge end OUTCOME
                           MIN_SEPARATION_M`` (a real autopilot never sends it)
=========================  ========================================================================

PX4 takes a companion's setpoints in OFFBOARD mode instead (a ``SET_ATTITUDE_TARGET`` stream
at > 2 Hz, docs.px4.io "Offboard Mode"); that dialect is not built here (``docs/companion.md``).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")  # MAVLink 2 framing, as both autopilots speak today

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from skydodge.errors import SkydodgeError
from skydodge.geometry import GRAVITY

AUTO, GUIDED = mav.PLANE_MODE_AUTO, mav.PLANE_MODE_GUIDED
MODE_NAMES: dict[int, str] = dict(mavutil.mode_mapping_apm)  # ArduPlane: number → name
END_PREFIX = "skydodge end"
COMPANION_COMPONENT = mav.MAV_COMP_ID_ONBOARD_COMPUTER
HEARTBEAT_PERIOD_S = 1.0


class LinkError(SkydodgeError):
    """A MAVLink endpoint that cannot be opened."""


def mode_name(mode: int | None) -> str:
    """ArduPlane's name of a custom mode ("none" before the first heartbeat)."""
    return "none" if mode is None else MODE_NAMES.get(mode, f"mode {mode}")


def open_link(url: str, source_component: int) -> mavutil.mavfile:
    """A pymavlink connection to ``url`` (``udpout:HOST:PORT``, ``udpin:…``, ``tcp:…``, a serial
    device), garbage counted as ``BAD_DATA`` rather than raised."""
    try:
        return mavutil.mavlink_connection(
            url,
            source_system=1,
            source_component=source_component,
            dialect="ardupilotmega",
            robust_parsing=True,
            autoreconnect=False,
        )
    except (OSError, ValueError) as error:
        raise LinkError(f"cannot open MAVLink endpoint {url!r}: {error}") from None


@dataclass
class Telemetry:
    """What the companion knows of the vehicle; each reading with its time
    (``time.monotonic()``: the heartbeat's arrival, the attitude's measurement as the
    :class:`VehicleClock` places it; None: never received)."""

    heartbeat_at: float | None = None
    mode: int | None = None
    system: int = 1
    attitude: tuple[float, float, float] | None = None  # roll, pitch, yaw (rad)
    attitude_at: float | None = None
    position: tuple[float, float, float] | None = None  # lat, lon (deg), altitude (m)
    airspeed: float | None = None
    bad_bytes: int = 0  # what would not parse as MAVLink
    ended: tuple[str, float] | None = None  # the simulated vehicle's outcome and miss (m)
    acks: list[tuple[int, int]] = field(default_factory=list)  # (command, result)


class VehicleClock:
    """When, on this computer's clock, the vehicle sent a message stamped ``time_boot_ms``.

    An attitude must be judged by when it was measured, not when it was read: a companion
    stalled for seconds (a slow frame, a busy CPU) reads the messages queued meanwhile all at
    once, and stamped on reading they would look fresh after the link had gone silent. The
    offset between the two clocks is taken as the smallest ``arrival − sent`` seen (the link's
    fastest delivery), so a message read late is seen as late. A vehicle clock that jumps back
    (a reboot) starts the estimate again."""

    def __init__(self) -> None:
        self._offset = math.inf
        self._last_sent = -math.inf

    def local(self, sent_s: float, arrived: float) -> float:
        if sent_s < self._last_sent - 1.0:
            self._offset = math.inf
        self._last_sent = sent_s
        self._offset = min(self._offset, arrived - sent_s)
        return sent_s + self._offset


class AutopilotLink:
    """The companion's end of the link (module docstring)."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.connection = open_link(url, COMPANION_COMPONENT)
        self.telemetry = Telemetry()
        self._heartbeat_sent = -math.inf
        self._vehicle_clock = VehicleClock()

    def poll(self) -> Telemetry:
        """Read every message waiting, without blocking; send our heartbeat when it is due."""
        now = time.monotonic()
        if now - self._heartbeat_sent >= HEARTBEAT_PERIOD_S:
            self._heartbeat_sent = now
            self.connection.mav.heartbeat_send(
                mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
        seen = self.telemetry
        while (message := self.connection.recv_match(blocking=False)) is not None:
            kind, now = message.get_type(), time.monotonic()
            if kind == "BAD_DATA":
                seen.bad_bytes += len(message.get_msgbuf())
            elif kind == "HEARTBEAT" and message.get_srcComponent() == mav.MAV_COMP_ID_AUTOPILOT1:
                seen.heartbeat_at, seen.system = now, message.get_srcSystem()
                custom = message.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                seen.mode = message.custom_mode if custom else None
            elif kind == "ATTITUDE":
                seen.attitude = (message.roll, message.pitch, message.yaw)
                seen.attitude_at = self._vehicle_clock.local(message.time_boot_ms / 1000, now)
            elif kind == "GLOBAL_POSITION_INT":
                seen.position = (message.lat * 1e-7, message.lon * 1e-7, message.alt * 1e-3)
            elif kind == "VFR_HUD":
                seen.airspeed = message.airspeed
            elif kind == "COMMAND_ACK":
                seen.acks.append((message.command, message.result))
            elif kind == "STATUSTEXT" and message.text.startswith(END_PREFIX):
                outcome, miss = message.text[len(END_PREFIX) :].split()
                seen.ended = (outcome, float(miss))
        return seen

    def set_mode(self, mode: int) -> None:
        """``MAV_CMD_DO_SET_MODE`` to ArduPlane's custom ``mode`` (GUIDED or AUTO)."""
        self._command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def change_heading(self, heading_rad: float, bank_rad: float) -> None:
        """``MAV_CMD_GUIDED_CHANGE_HEADING``: fly heading ``heading_rad`` turning at most as a
        coordinated turn at bank ``bank_rad`` does (module docstring)."""
        heading_deg = math.degrees(heading_rad) % 360.0
        acceleration = GRAVITY * math.tan(bank_rad)
        self._command(
            mav.MAV_CMD_GUIDED_CHANGE_HEADING, mav.HEADING_TYPE_HEADING, heading_deg, acceleration
        )

    def _command(self, command: int, *params: float) -> None:
        params = (list(params) + [0.0] * 7)[:7]
        self.connection.mav.command_long_send(
            self.telemetry.system, mav.MAV_COMP_ID_AUTOPILOT1, command, 0, *params
        )

    def close(self) -> None:
        self.connection.close()


@dataclass(frozen=True)
class Command:
    """One command the vehicle accepted: a mode change, or a heading and bank reference."""

    received_at: float  # time.monotonic()
    mode: int | None = None
    heading_rad: float | None = None
    bank_rad: float | None = None


class VehicleLink:
    """The simulated vehicle's end (module docstring): it listens on a free UDP port of
    127.0.0.1, answers whoever sends to it, and speaks as ArduPlane's autopilot component."""

    def __init__(self) -> None:
        self.connection = open_link("udpin:127.0.0.1:0", mav.MAV_COMP_ID_AUTOPILOT1)
        self.port = self.connection.port.getsockname()[1]
        self.silent = False  # True: the link is cut, nothing is sent (commands still counted)
        self.peer_heard = False  # a companion's heartbeat has come
        self.boot = time.monotonic()

    @property
    def endpoint(self) -> str:
        """The pymavlink connection string the companion takes as it is."""
        return f"udpout:127.0.0.1:{self.port}"

    def _ms(self) -> int:
        return int((time.monotonic() - self.boot) * 1000)

    def send_heartbeat(self, mode: int) -> None:
        if not self.silent:
            self.connection.mav.heartbeat_send(
                mav.MAV_TYPE_FIXED_WING,
                mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_SAFETY_ARMED,
                mode,
                mav.MAV_STATE_ACTIVE,
            )

    def send_attitude(self, roll: float, pitch: float, yaw: float) -> None:
        if not self.silent:
            self.connection.mav.attitude_send(self._ms(), roll, pitch, yaw, 0.0, 0.0, 0.0)

    def send_position(self, lat_deg: float, lon_deg: float, altitude_m: float, velocity) -> None:
        """Position and ground velocity (NED, m/s)."""
        if self.silent:
            return
        north, east, down = (round(v * 100) for v in velocity)
        heading = round(math.degrees(math.atan2(east, north)) % 360 * 100)
        self.connection.mav.global_position_int_send(
            self._ms(),
            round(lat_deg * 1e7),
            round(lon_deg * 1e7),
            round(altitude_m * 1000),
            round(altitude_m * 1000),
            north,
            east,
            down,
            heading,
        )

    def send_airspeed(self, airspeed: float, heading_deg: float, altitude_m: float) -> None:
        if not self.silent:
            self.connection.mav.vfr_hud_send(
                airspeed, airspeed, int(heading_deg) % 360, 0, altitude_m, 0.0
            )

    def send_end(self, outcome: str, min_separation_m: float) -> None:
        """The encounter's end (``STATUSTEXT``, module docstring)."""
        if not self.silent:
            text = f"{END_PREFIX} {outcome} {min_separation_m:.2f}".encode()
            self.connection.mav.statustext_send(mav.MAV_SEVERITY_INFO, text)

    def receive(self) -> list[Command]:
        """The commands waiting, each acknowledged (``COMMAND_ACK``): the two this vehicle
        executes are accepted, any other is refused as unsupported."""
        commands = []
        while (message := self.connection.recv_match(blocking=False)) is not None:
            self.peer_heard |= message.get_type() == "HEARTBEAT"
            if message.get_type() != "COMMAND_LONG":
                continue
            now, result = time.monotonic(), mav.MAV_RESULT_ACCEPTED
            if message.command == mav.MAV_CMD_DO_SET_MODE and message.param2 in MODE_NAMES:
                commands.append(Command(now, mode=int(message.param2)))
            elif message.command == mav.MAV_CMD_GUIDED_CHANGE_HEADING:
                bank = math.atan2(message.param3, GRAVITY)
                commands.append(
                    Command(now, heading_rad=math.radians(message.param2), bank_rad=bank)
                )
            else:
                result = mav.MAV_RESULT_UNSUPPORTED
            if not self.silent:
                self.connection.mav.command_ack_send(message.command, result)
        return commands

    def close(self) -> None:
        self.connection.close()
