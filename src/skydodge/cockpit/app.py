"""The cockpit's web server: the page, its WebSocket, the recorded flights.

``GET /`` is the page (``static/``: plain HTML and JavaScript, nothing to build), ``GET /health``
answers ``{"status": "ok"}``, ``GET /api/options`` lists what the page may choose from (suites,
intruder classes, pilots, policy files), ``GET /api/flights`` the recorded flights and
``DELETE /api/flights/{name}`` deletes one. ``/ws`` carries the flight (``protocol.py``).

One connection is one session with at most one flight at a time, and the server flies at most
``max_flights`` at once, each in its own simulator (``flight.py``). Every message is validated;
a bad one is answered with an ``error`` message and logged, and the connection lives on. A
connection that drops pauses its flight and saves what was flown; the page may take the flight
back (``attach``) for ``reattach_s``, after which it is ended. A WebSocket is not bound by
the browser's same-origin rule, so the server refuses one opened by another site's page (its
``Origin`` is not this server), which could otherwise fly and record from any page the user
visits.
"""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
from collections import deque
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from fastapi import FastAPI, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from pydantic import Field, ValidationError

from skydodge.cockpit import protocol
from skydodge.cockpit.flight import CockpitFlight, FlightPlan, RendererPool, Replayed
from skydodge.cockpit.protocol import ProtocolError, parse_message
from skydodge.cockpit.store import FlightStore
from skydodge.config import StrictModel, describe_validation_error
from skydodge.control.train import training_env
from skydodge.envs.avoid import CameraPresetName
from skydodge.errors import SkydodgeError
from skydodge.pipeline import AgentSpec, make_agent
from skydodge.sim.encounters import (
    EncounterSpec,
    EncounterSuite,
    GeneratorConfig,
    generate_suite,
    named_suites,
    resolve_suite,
)
from skydodge.sim.intruders import IntruderKind

log = logging.getLogger("skydodge.cockpit")
STATIC = Path(__file__).parent / "static"
QUEUED_FRAMES = 3  # frames waiting for a slow page beyond this are dropped, never the rest


class CockpitSettings(StrictModel):
    """How the server runs (``skydodge cockpit --help``)."""

    camera: CameraPresetName = "paper"
    suite: str | None = Field(None, description="a suite (name or file) offered beside the shipped")
    demos: Path = Path("out/cockpit")
    policies: Path = Path("models")
    max_flights: int = Field(4, ge=1)
    reattach_s: float = Field(60.0, ge=0)
    threads: int = Field(1, ge=0, description="threads of an agent's networks (0: their default)")
    frame_rate_hz: float | None = Field(None, gt=0, le=100, description="None: the camera's")


class Cockpit:
    """What the sessions share: the env, the suites, the renderers, the store, the flights."""

    def __init__(self, settings: CockpitSettings) -> None:
        self.settings = settings
        # The env demonstrations are recorded in (control/train.py), through the chosen camera.
        config = training_env().with_camera(settings.camera)
        if settings.frame_rate_hz is not None:
            config = config.model_validate(
                config.model_dump() | {"frame_rate_hz": settings.frame_rate_hz}
            )
        self.config = config
        # The suites offered, each read when first flown.
        self.suites: dict[str, EncounterSuite | None] = dict.fromkeys(named_suites())
        if settings.suite is not None:
            suite = resolve_suite(settings.suite)
            self.suites[suite.name] = suite
        self.store = FlightStore(settings.demos)
        self.renderers = RendererPool(self.config)
        self.flights: set[CockpitFlight] = set()
        self.detached: dict[str, tuple[CockpitFlight, asyncio.TimerHandle]] = {}

    def suite(self, name: str) -> EncounterSuite:
        if name not in self.suites:
            raise ProtocolError(f"unknown suite {name!r}; the suites: {', '.join(self.suites)}")
        if self.suites[name] is None:
            self.suites[name] = resolve_suite(name)
        return self.suites[name]

    def policy_files(self) -> list[str]:
        folder = self.settings.policies
        return sorted(p.name for p in folder.glob("*") if p.suffix in (".npz", ".zip"))

    def flying(self) -> int:
        """Flights flying or paused; one told to stop no longer counts."""
        self.flights = {flight for flight in self.flights if flight.alive}
        return sum(not flight.controls.stopped for flight in self.flights)

    def options(self) -> dict[str, Any]:
        return {
            "camera": self.settings.camera,
            "frame_rate_hz": self.config.frame_rate_hz,
            "suites": list(self.suites),
            "intruders": [kind.value for kind in IntruderKind],
            "pilots": list(protocol.PILOTS),
            "policies": self.policy_files(),
        }

    def close(self) -> None:
        """The server stops: every flight ends, keeping what was flown."""
        for flight in self.flights:
            flight.stop(save="server stopped")
        for flight in self.flights:
            flight.join(timeout=5)


class Session:
    """One connection (module docstring)."""

    def __init__(self, websocket: WebSocket, cockpit: Cockpit) -> None:
        self.websocket, self.cockpit = websocket, cockpit
        self.id = secrets.token_hex(8)
        self.flight: CockpitFlight | None = None
        self.last_fly: protocol.Fly | None = None
        self.count = 0
        self.loop = asyncio.get_running_loop()
        self.outbox: deque[tuple[dict, bytes | None]] = deque()
        self.ready = asyncio.Event()
        self.closed = False

    # ---------------------------------------------------------------- sending
    def send(self, header: dict[str, Any], binary: bytes | None = None) -> None:
        """Queue a message (from any thread): a frame may be dropped for a slow page, and
        everything once the connection has closed."""
        if self.closed:
            return
        try:
            self.loop.call_soon_threadsafe(self._queue, header, binary)
        except RuntimeError:  # the event loop has closed under a flight: the server stops
            self.closed = True

    def _queue(self, header: dict[str, Any], binary: bytes | None) -> None:
        if header["type"] == "frame":
            frames = sum(queued["type"] == "frame" for queued, _ in self.outbox)
            if frames >= QUEUED_FRAMES:
                return
        self.outbox.append((header, binary))
        self.ready.set()

    async def send_loop(self) -> None:
        while True:
            await self.ready.wait()
            self.ready.clear()
            while self.outbox:
                header, binary = self.outbox.popleft()
                await self.websocket.send_text(json.dumps(header))
                if binary is not None:
                    await self.websocket.send_bytes(binary)

    def error(self, message: str) -> None:
        self.send({"type": "error", "message": message})

    # ---------------------------------------------------------------- receiving
    async def handle(self, message: protocol.Message) -> None:
        flight = self.flight
        if isinstance(message, protocol.Fly):
            await self.fly(message)
        elif isinstance(message, protocol.Replay):
            await self.replay(message)
        elif isinstance(message, protocol.Attach):
            self.attach(message.session)
        elif isinstance(message, protocol.Restart):
            if self.last_fly is None:
                raise ProtocolError("nothing to restart: no flight yet")
            await self.fly(self.last_fly)
        elif flight is None or not flight.alive:
            raise ProtocolError(f"{message.type!r} needs a flight in progress")
        elif isinstance(message, protocol.Command):
            flight.controls.command = (message.heading, message.bank)
            flight.controls.seq = message.seq
        elif isinstance(message, protocol.Takeover):
            if flight.plan.record_as is None:
                raise ProtocolError("a replay cannot be taken over")
            flight.controls.human = True
        elif isinstance(message, protocol.Pause):
            flight.pause()
        elif isinstance(message, protocol.Resume):
            flight.resume()
            self.send({"type": "state", "paused": False})
        elif isinstance(message, protocol.Speed):
            flight.controls.speed = message.value

    async def fly(self, message: protocol.Fly) -> None:
        cockpit = self.cockpit
        spec = self.encounter(message.encounter)
        agent = None
        if message.pilot != "human":
            agent = await asyncio.to_thread(self.make_agent, message)
        self.count += 1
        record_as = cockpit.store.new_name(self.id, self.count, message.name)
        plan = FlightPlan(spec, spec.seed, message.pilot, message.name, record_as)
        self.last_fly = message
        self.start(plan, agent, message.speed)

    async def replay(self, message: protocol.Replay) -> None:
        demo = self.cockpit.store.load(message.name)
        plan = FlightPlan(demo.meta.encounter, 0, "replay", demo.meta.pilot.name, None)
        self.start(plan, Replayed(demo.actions), message.speed)

    def start(self, plan: FlightPlan, agent, speed: float) -> None:
        cockpit = self.cockpit
        self.end_flight()
        if cockpit.flying() >= cockpit.settings.max_flights:
            raise ProtocolError(
                f"{cockpit.settings.max_flights} flights are flying, the most this server "
                "flies at once (--max-flights); try again when one has ended"
            )
        flight = CockpitFlight(
            plan, agent, cockpit.config, cockpit.renderers, cockpit.store, self.send
        )
        flight.controls.speed = speed
        cockpit.flights.add(flight)
        self.flight = flight
        flight.start()
        self.send(
            {
                "type": "state",
                "paused": False,
                "flight": plan.record_as,
                "encounter": plan.spec.name,
                "intruder": plan.spec.intruder.kind.value,
                "pilot": plan.pilot,
            }
        )

    def encounter(self, choice) -> EncounterSpec:
        if isinstance(choice, protocol.SuiteEncounter):
            encounters = self.cockpit.suite(choice.suite).encounters
            if choice.index >= len(encounters):
                raise ProtocolError(
                    f"suite {choice.suite!r} has {len(encounters)} encounters; "
                    f"index {choice.index} is past its end"
                )
            return encounters[choice.index]
        generator = GeneratorConfig(colliding_fraction=1.0, intruders=[choice.intruder])
        return generate_suite(f"cockpit-{choice.intruder.value}", 1, choice.seed, generator)[0]

    def make_agent(self, message: protocol.Fly):
        cockpit = self.cockpit
        policy = None
        if message.policy is not None:
            if message.policy not in cockpit.policy_files():
                raise ProtocolError(f"no policy file {message.policy!r} to fly")
            policy = str(cockpit.settings.policies / message.policy)
        try:
            spec = AgentSpec(name=message.pilot, policy=policy)
        except ValidationError as invalid:
            raise ProtocolError(describe_validation_error(invalid, "fly message")) from None
        return make_agent(spec, cockpit.config, threads=cockpit.settings.threads)

    def attach(self, session: str) -> None:
        taken = self.cockpit.detached.pop(session, None)
        if taken is None:
            raise ProtocolError("no paused flight of that session to take back")
        self.end_flight()
        flight, expiry = taken
        expiry.cancel()
        self.id, self.flight = session, flight
        flight.send = self.send
        plan = flight.plan
        self.send(
            {
                "type": "state",
                "paused": True,
                "attached": True,
                "session": session,
                "encounter": plan.spec.name,
                "pilot": "human" if flight.controls.human else plan.pilot,
                "frames": flight.frames,
            }
        )

    def end_flight(self) -> None:
        """A new flight replaces this one: the one in progress ends, unsaved (a restart)."""
        if self.flight is not None and self.flight.alive:
            self.flight.stop()  # it ends within a frame: its place is free now
        self.flight = None

    def detach(self) -> None:
        """The connection dropped: pause the flight and keep it (module docstring)."""
        flight = self.flight
        if flight is None or not flight.alive:
            return
        flight.pause(save="disconnected")
        cockpit = self.cockpit

        def expire() -> None:
            if cockpit.detached.pop(self.id, (None,))[0] is flight:
                flight.stop()

        expiry = self.loop.call_later(cockpit.settings.reattach_s, expire)
        cockpit.detached[self.id] = (flight, expiry)


def create_app(settings: CockpitSettings | None = None) -> FastAPI:
    """The cockpit's app (module docstring)."""
    cockpit = Cockpit(settings or CockpitSettings())

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        yield
        cockpit.close()

    app = FastAPI(title="skydodge cockpit", lifespan=lifespan)
    app.state.cockpit = cockpit
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/")
    def page() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    @app.get("/health")
    def health() -> dict[str, str]:
        return {"status": "ok"}

    @app.get("/api/options")
    def options() -> dict[str, Any]:
        return cockpit.options()

    @app.get("/api/flights")
    def flights() -> list[dict[str, Any]]:
        return [vars(recorded) for recorded in cockpit.store.list()]

    @app.delete("/api/flights/{name}")
    def delete(name: str) -> JSONResponse:
        try:
            cockpit.store.delete(name)
        except ProtocolError as error:
            log.warning("refused to delete %r: %s", name, error)
            return JSONResponse({"error": str(error)}, status_code=404)
        return JSONResponse({"deleted": name})

    @app.websocket("/ws")
    async def connection(websocket: WebSocket) -> None:
        origin = websocket.headers.get("origin")
        if origin is not None and urlsplit(origin).netloc != websocket.headers.get("host"):
            log.warning("refused a connection from the page of another site: %s", origin)
            await websocket.close(code=1008)  # policy violation
            return
        await websocket.accept()
        session = Session(websocket, cockpit)
        sender = asyncio.create_task(session.send_loop())
        session.send({"type": "state", "session": session.id, "paused": False})
        try:
            while True:
                received = await websocket.receive()
                if received["type"] == "websocket.disconnect":
                    break
                text = received.get("text")
                try:
                    await session.handle(parse_message(text if text is not None else b""))
                except SkydodgeError as error:  # ProtocolError and the simulator's own
                    log.warning("session %s: %s", session.id, error)
                    session.error(str(error))
                except Exception:
                    log.exception("session %s: a message failed", session.id)
                    session.error("the server could not act on that message; see its log")
        except WebSocketDisconnect:
            pass
        finally:
            session.closed = True
            session.detach()
            sender.cancel()

    return app
