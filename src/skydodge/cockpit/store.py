"""The cockpit's recorded flights: one demonstration file each, in one folder.

Files are named by the store, never by the page: ``<time>_<session>_<flight>[_<pilot>].npz``
(UTC time, the session id, the flight's number in it, the pilot's name reduced to letters,
digits and ``-``). The page refers to a flight by that name; a name that is not of that form,
or not in the folder, is refused before any path is made of it, so no name from the page can
reach a file elsewhere.

A flight cut short (its connection dropped, the server stopped) is kept as far as it was
flown: its last step is marked truncated and its meta says why (``settings.ended``), so it is
a well-formed demonstration of a shorter episode (``control/demos.py``).
"""

from __future__ import annotations

import logging
import re
import time
from dataclasses import dataclass
from pathlib import Path

from skydodge.cockpit.protocol import FLIGHT_NAME, ProtocolError, safe_name
from skydodge.control import ControlError
from skydodge.control.demos import Demo, DemoRecorder, load_demo, save_demo

log = logging.getLogger("skydodge.cockpit")
_NAME = re.compile(f"^{FLIGHT_NAME}$")


@dataclass(frozen=True)
class Recorded:
    """One recorded flight, as the page lists it."""

    name: str
    pilot: str
    kind: str  # "manual", "mixed" (an agent flew, then the pilot took over)
    encounter: str
    intruder: str
    steps: int
    outcome: str  # goal, nmac, clear, or how it was cut short
    min_separation_m: float | None


class FlightStore:
    """The folder of recorded flights (module docstring)."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)

    def new_name(self, session: str, flight: int, pilot: str) -> str:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        pilot = safe_name(pilot)
        return f"{stamp}_{session}_{flight:03d}" + (f"_{pilot}" if pilot else "")

    def path(self, name: str) -> Path:
        """The file of a flight named by the page; ProtocolError for any other name."""
        if not _NAME.match(name) or name.endswith(".npz"):
            raise ProtocolError(f"not a recorded flight's name: {name!r}")
        path = self.folder / f"{name}.npz"
        if not path.is_file():
            raise ProtocolError(f"no recorded flight named {name!r}")
        return path

    def save(self, name: str, recorder: DemoRecorder, ended: str | None = None) -> Demo:
        """Write the flight so far; ``ended`` says why one that has not ended was cut short."""
        demo = recorder.demo() if recorder.done else _cut_short(recorder, ended or "stopped")
        save_demo(demo, self.folder / f"{name}.npz")
        return demo

    def load(self, name: str) -> Demo:
        try:
            return load_demo(self.path(name))
        except ControlError as error:
            raise ProtocolError(str(error)) from None

    def delete(self, name: str) -> None:
        self.path(name).unlink()

    def list(self) -> list[Recorded]:
        """Every flight in the folder, newest first; unreadable files are skipped."""
        flights = []
        for path in sorted(self.folder.glob("*.npz"), reverse=True):
            try:
                demo = load_demo(path)
            except (ControlError, OSError) as unreadable:
                log.warning("skipped %s: %s", path.name, unreadable)
                continue
            meta, settings = demo.meta, demo.meta.pilot.settings
            outcome = "nmac" if meta.outcome.nmac else "goal" if meta.outcome.goal else "clear"
            flights.append(
                Recorded(
                    name=path.stem,
                    pilot=meta.pilot.name,
                    kind=settings.get("mode", meta.pilot.kind),
                    encounter=meta.encounter.name,
                    intruder=meta.encounter.intruder.kind.value,
                    steps=len(demo),
                    outcome=settings.get("ended", outcome),
                    min_separation_m=meta.outcome.min_separation_m,
                )
            )
        return flights


def _cut_short(recorder: DemoRecorder, why: str) -> Demo:
    """The recorder's episode so far, its last step marked truncated (module docstring)."""
    if not recorder.actions:
        raise ProtocolError("nothing was flown yet")
    settings = recorder.pilot.settings | {"ended": why}
    partial = DemoRecorder(
        recorder.pilot.model_copy(update={"settings": settings}),
        recorder.encounter,
        recorder.observations[0],
        recorder.frame_rate_hz,
    )
    steps = zip(
        recorder.actions,
        recorder.observations[1:],
        recorder.rewards,
        recorder.terminated,
        strict=True,
    )
    last = len(recorder.actions) - 1
    for index, (action, observation, reward, terminated) in enumerate(steps):
        partial.step(action, observation, reward, terminated, index == last, recorder.info)
    return partial.demo()
