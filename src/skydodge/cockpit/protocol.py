"""The messages between the cockpit page and the server, each validated on arrival.

Every message from the page is one JSON object with a ``type``; :func:`parse_message` turns it
into one of the models below or raises :class:`ProtocolError` with a line saying what is wrong,
which the server sends back as an ``error`` message (and logs) rather than acting on it.

Page → server
    ``fly``      start a flight: an encounter (a suite and index, or a random one of an intruder
                 class from a seed), who flies (``human`` or an agent) and the pilot's name
    ``command``  the pilot's action ``a = (a₀, a₁) ∈ [−1, 1]²`` (``envs/avoid.py``), numbered
    ``takeover`` the pilot takes the controls from the agent (for the rest of the flight)
    ``pause``, ``resume``, ``restart`` (the same encounter from its start), ``speed`` (×0.25–×1)
    ``replay``   fly a recorded flight's actions again, to watch it
    ``attach``   a page that lost its connection takes its paused flight back

Server → page: ``state``, ``frame`` (a JSON header followed by the JPEG as a binary message),
``ended`` (the outcome and the map), ``error``.
"""

from __future__ import annotations

import json
import re
from typing import Annotated, Literal

from pydantic import Field, TypeAdapter, ValidationError

from skydodge.config import StrictModel, describe_validation_error
from skydodge.errors import SkydodgeError
from skydodge.sim.intruders import IntruderKind

MAX_MESSAGE_BYTES = 4096  # no valid message is longer
# A recorded flight's name as the page may give it: the names the store makes, nothing else.
FLIGHT_NAME = r"[A-Za-z0-9][A-Za-z0-9_.-]{0,120}"
PILOTS = ("human", "vision", "oracle", "geometric", "pilot", "none", "policy", "sb3")


class ProtocolError(SkydodgeError, ValueError):
    """A message from the page that cannot be acted on."""


class SuiteEncounter(StrictModel):
    suite: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_-]+$")
    index: int = Field(ge=0)


class RandomEncounter(StrictModel):
    intruder: IntruderKind
    seed: int = Field(ge=0, lt=2**31)


class Fly(StrictModel):
    type: Literal["fly"]
    encounter: SuiteEncounter | RandomEncounter
    pilot: Literal[PILOTS] = "human"  # type: ignore[valid-type]
    policy: str | None = Field(None, pattern=f"^{FLIGHT_NAME}$", description="a listed file")
    name: str = Field("", max_length=40, description="who flies, for the file name and meta")
    speed: float = Field(1.0, ge=0.25, le=1.0)


class Command(StrictModel):
    type: Literal["command"]
    heading: float = Field(ge=-1, le=1, allow_inf_nan=False, description="a₀")
    bank: float = Field(ge=-1, le=1, allow_inf_nan=False, description="a₁")
    seq: int = Field(0, ge=0, description="the page's count, echoed in the frames it moved")


class Takeover(StrictModel):
    type: Literal["takeover"]


class Pause(StrictModel):
    type: Literal["pause"]


class Resume(StrictModel):
    type: Literal["resume"]


class Restart(StrictModel):
    type: Literal["restart"]


class Speed(StrictModel):
    type: Literal["speed"]
    value: float = Field(ge=0.25, le=1.0)


class Replay(StrictModel):
    type: Literal["replay"]
    name: str = Field(pattern=f"^{FLIGHT_NAME}$")
    speed: float = Field(1.0, ge=0.25, le=1.0)


class Attach(StrictModel):
    type: Literal["attach"]
    session: str = Field(pattern=r"^[0-9a-f]{16}$")


Message = Annotated[
    Fly | Command | Takeover | Pause | Resume | Restart | Speed | Replay | Attach,
    Field(discriminator="type"),
]
_MESSAGE = TypeAdapter(Message)


def parse_message(text: str | bytes) -> Message:
    """One message from the page, validated (module docstring), or :class:`ProtocolError`."""
    if isinstance(text, bytes):
        raise ProtocolError("messages are JSON text, not binary")
    if len(text) > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"message of {len(text)} characters; at most {MAX_MESSAGE_BYTES}")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as reason:
        raise ProtocolError(f"not JSON: {reason}") from None
    try:
        return _MESSAGE.validate_python(data)
    except ValidationError as invalid:
        raise ProtocolError(describe_validation_error(invalid, "message")) from None


def safe_name(text: str) -> str:
    """A pilot's name as it may appear in a file name: letters, digits, ``-`` only."""
    return re.sub(r"[^A-Za-z0-9-]+", "-", text).strip("-")[:40]
