"""The cockpit's server without a browser: its messages, its files and its robustness (a bad
message, a name that tries to leave the folder, a dropped connection, too many flights)."""

import json
import logging
import socket
import subprocess
import sys
import time

import cv2
import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import given
from hypothesis import settings as run_with
from hypothesis import strategies as st
from starlette.websockets import WebSocketDisconnect

from skydodge.cockpit.app import CockpitSettings, create_app
from skydodge.cockpit.protocol import ProtocolError, parse_message
from skydodge.cockpit.store import FlightStore
from skydodge.control.demos import DemoRecorder, PilotInfo, load_demo
from skydodge.sim.encounters import resolve_suite

FLY = {"type": "fly", "encounter": {"suite": "smoke", "index": 0}, "name": "tester"}


@pytest.fixture
def cockpit(tmp_path):
    settings = CockpitSettings(demos=tmp_path / "flights", max_flights=1, reattach_s=30)
    with TestClient(create_app(settings)) as client:
        yield client, tmp_path / "flights"


def next_of(ws, kind: str) -> dict:
    """The next message of ``kind`` (skipping frames and their images)."""
    while True:
        message = ws.receive_json()
        if message["type"] in ("frame", "ended"):
            ws.receive_bytes()
        if message["type"] == kind:
            return message


def fly(ws, message: dict) -> dict:
    """Start a flight: the state that says what flies."""
    ws.send_text(json.dumps(message))
    while "encounter" not in (state := next_of(ws, "state")):
        pass
    return state


def frames(ws, count: int) -> list[dict]:
    got = []
    while len(got) < count:
        message = ws.receive_json()
        if message["type"] in ("frame", "ended"):
            ws.receive_bytes()
        if message["type"] == "frame":
            got.append(message)
    return got


def test_health_page_and_options(cockpit):
    client, _ = cockpit
    assert client.get("/health").json() == {"status": "ok"}
    assert "skydodge cockpit" in client.get("/").text
    options = client.get("/api/options").json()
    assert "smoke" in options["suites"] and options["frame_rate_hz"] == 10.0
    assert {"human", "vision", "oracle", "geometric"} <= set(options["pilots"])


@pytest.mark.parametrize(
    "text, says",
    [
        ("not json", "not JSON"),
        ('{"type": "launch"}', "does not match"),
        ('{"type": "command", "heading": 2, "bank": 0}', "heading"),
        ('{"type": "command", "heading": NaN, "bank": 0}', "heading"),
        ('{"type": "fly", "encounter": {"suite": "../../etc", "index": 0}}', "suite"),
        ('{"type": "fly", "encounter": {"intruder": "dragon", "seed": 1}}', "intruder"),
        ('{"type": "pause", "extra": 1}', "extra"),
        ('{"type": "replay", "name": "../secrets"}', "name"),
        ('{"type": "pause"}' + " " * 5000, "at most"),
    ],
)
def test_malformed_messages_are_refused_with_a_reason(text, says):
    with pytest.raises(ProtocolError, match=says):
        parse_message(text)


JSON = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=10), inner),
    max_leaves=12,
)
TYPES = st.sampled_from(["fly", "command", "replay", "attach", "speed", "pause", "x"])


@given(
    st.text(max_size=200)
    | JSON.map(json.dumps)
    | st.dictionaries(st.just("type"), TYPES).flatmap(
        lambda head: st.dictionaries(st.text(max_size=10), JSON).map(
            lambda rest: json.dumps(rest | head)
        )
    )
)
@run_with(max_examples=300, deadline=None)
def test_any_text_is_a_message_or_one_protocol_error(text):
    try:
        parse_message(text)
    except ProtocolError as error:
        assert str(error)


def test_a_bad_message_is_answered_logged_and_the_connection_lives_on(cockpit, caplog):
    client, _ = cockpit
    with (
        caplog.at_level(logging.WARNING, "skydodge.cockpit"),
        client.websocket_connect("/ws") as ws,
    ):
        next_of(ws, "state")
        ws.send_text("{oops")
        assert "not JSON" in next_of(ws, "error")["message"]
        ws.send_bytes(b"\x00\x01")
        assert "binary" in next_of(ws, "error")["message"]
        ws.send_text(json.dumps({"type": "pause"}))
        assert "needs a flight" in next_of(ws, "error")["message"]
        ws.send_text(json.dumps(FLY | {"encounter": {"suite": "smoke", "index": 99}}))
        assert "past its end" in next_of(ws, "error")["message"]
        assert fly(ws, FLY)["encounter"] == "smoke-00000"  # and a good one still flies
        assert frames(ws, 2)[1]["index"] == 1
    assert sum("not JSON" in record.message for record in caplog.records) == 1


def test_names_from_the_page_never_become_paths(cockpit, tmp_path):
    client, folder = cockpit
    outside = tmp_path / "precious.npz"
    outside.write_bytes(b"keep me")
    for name in ("..%2Fprecious", "../precious", "%2E%2E%2Fprecious", "precious.npz", "a%2Fb"):
        response = client.delete(f"/api/flights/{name}")
        assert response.status_code == 404, name
    assert outside.read_bytes() == b"keep me"
    store = FlightStore(folder)
    for name in ("../precious", "/etc/passwd", "..", "a/b", "x\\y", ""):
        with pytest.raises(ProtocolError):
            store.path(name)
    with client.websocket_connect("/ws") as ws:
        ws.send_text(json.dumps(FLY | {"pilot": "policy", "policy": "../precious.npz"}))
        assert "fly.policy" in next_of(ws, "error")["message"]
        ws.send_text(json.dumps(FLY | {"pilot": "policy", "policy": "precious.npz"}))
        assert "no policy file" in next_of(ws, "error")["message"]  # only those listed


def test_another_sites_page_cannot_open_the_flight_socket(cockpit):
    client, _ = cockpit
    evil = {"origin": "http://evil.example"}
    with (
        pytest.raises(WebSocketDisconnect) as refused,
        client.websocket_connect("/ws", headers=evil),
    ):
        pass
    assert refused.value.code == 1008
    with client.websocket_connect("/ws", headers={"origin": "http://testserver"}) as ws:
        assert next_of(ws, "state")["session"]


def test_a_dropped_connection_pauses_the_flight_and_keeps_what_was_flown(cockpit):
    client, folder = cockpit
    app_cockpit = client.app.state.cockpit
    with client.websocket_connect("/ws") as ws:
        session = next_of(ws, "state")["session"]
        name = fly(ws, FLY)["flight"]
        ws.send_text(json.dumps({"type": "command", "heading": -0.5, "bank": 1.0, "seq": 1}))
        flown = frames(ws, 12)
    assert flown[-1]["seq"] == 1  # the command was flown before the drop
    path = folder / f"{name}.npz"
    for _ in range(100):  # the flight's thread saves when it pauses, at its next frame
        if path.exists():
            break
        time.sleep(0.05)
    demo = load_demo(path)
    assert demo.truncated[-1] and not demo.terminated.any()
    assert demo.meta.pilot.settings["ended"] == "disconnected"
    assert len(demo) >= len(flown) - 1
    assert np.allclose(demo.actions[-1], [-0.5, 1.0])
    flight, _ = app_cockpit.detached[session]
    paused_at = flight.frames
    time.sleep(0.5)
    assert flight.alive and flight.frames == paused_at  # paused, not flying on unseen

    with client.websocket_connect("/ws") as ws:  # the page comes back and takes it over
        assert next_of(ws, "state")["session"] != session
        ws.send_text(json.dumps({"type": "attach", "session": session}))
        assert next_of(ws, "state")["attached"]
        ws.send_text(json.dumps({"type": "resume"}))
        assert frames(ws, 3)[0]["index"] == paused_at


def test_at_most_max_flights_fly_at_once(cockpit):
    client, _ = cockpit
    with client.websocket_connect("/ws") as first, client.websocket_connect("/ws") as second:
        fly(first, FLY)
        second.send_text(json.dumps(FLY))
        assert "the most this server flies" in next_of(second, "error")["message"]
        first.send_text(json.dumps({"type": "restart"}))  # a restart takes its own place
        assert next_of(first, "state")["encounter"] == "smoke-00000"


def test_a_flight_taken_over_from_an_agent_is_recorded_as_mixed(cockpit):
    client, folder = cockpit
    with client.websocket_connect("/ws") as ws:
        name = fly(ws, FLY | {"pilot": "geometric"})["flight"]
        assert {message["flying"] for message in frames(ws, 5)} == {"geometric"}
        ws.send_text(json.dumps({"type": "takeover"}))
        ws.send_text(json.dumps({"type": "command", "heading": 0.4, "bank": 0.0, "seq": 7}))
        while (message := frames(ws, 1)[0])["seq"] != 7:
            pass
        assert message["flying"] == "pilot" and message["psi_ref_deg"] == pytest.approx(36.0)
    path = folder / f"{name}.npz"
    for _ in range(100):
        if path.exists():
            break
        time.sleep(0.05)
    settings = load_demo(path).meta.pilot.settings
    assert settings["mode"] == "mixed" and settings["agent"] == "geometric"
    assert settings["took_over_at_step"] >= 5


def test_a_flight_cut_short_is_a_well_formed_shorter_episode(tmp_path):
    spec = resolve_suite("smoke").encounters[0]
    recorder = DemoRecorder(PilotInfo(kind="human", name="x"), spec, np.zeros(9), 10.0)
    for _ in range(4):
        recorder.step([0.1, 0.2], np.ones(9), 0.5, False, False, {"min_separation_m": 300.0})
    store = FlightStore(tmp_path)
    store.save("cut", recorder, ended="server stopped")
    demo = store.load("cut")
    assert len(demo) == 4 and demo.truncated.tolist() == [False, False, False, True]
    assert demo.meta.pilot.settings["ended"] == "server stopped"
    assert [flight.outcome for flight in store.list()] == ["server stopped"]
    store.delete("cut")
    assert store.list() == []


def test_the_vision_agent_flies_live_with_its_tracking_drawn(cockpit):
    client, _ = cockpit
    with client.websocket_connect("/ws") as ws:
        fly(ws, FLY | {"pilot": "vision"})
        while (header := ws.receive_json())["type"] != "frame":
            pass
        jpeg = ws.receive_bytes()
        assert header["flying"] == "vision" and header["psi_ref_deg"] == 0.0
    view = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert view.shape == (480, 640, 3)
    corner = view[-40:, :240].reshape(-1, 3).astype(int)  # BGR
    yellow = (corner[:, 0] < 100) & (corner[:, 1] > 180) & (corner[:, 2] > 180)
    assert yellow.sum() > 20  # the tracking panel's status line ("no track" …), in its yellow


def test_a_recorded_flight_replays_its_actions(tmp_path):
    folder = tmp_path / "flights"
    settings = CockpitSettings(demos=folder, max_flights=2)  # the first, detached, keeps one
    with TestClient(create_app(settings)) as client:
        replay_a_dropped_flight(client, folder)


def replay_a_dropped_flight(client, folder):
    with client.websocket_connect("/ws") as ws:
        name = fly(ws, FLY)["flight"]
        frames(ws, 3)
        ws.send_text(json.dumps({"type": "command", "heading": 0.3, "bank": -0.2, "seq": 1}))
        while frames(ws, 1)[0]["seq"] != 1:
            pass
        frames(ws, 3)
    path = folder / f"{name}.npz"
    for _ in range(100):
        if path.exists():
            break
        time.sleep(0.05)
    recorded = load_demo(path).actions
    listed = client.get("/api/flights").json()
    assert [flight["name"] for flight in listed] == [name]
    with client.websocket_connect("/ws") as ws:
        assert fly(ws, {"type": "replay", "name": name})["pilot"] == "replay"
        replayed = [header["action"] for header in frames(ws, len(recorded))]
    assert np.allclose(replayed, recorded, atol=1e-6)
    assert client.delete(f"/api/flights/{name}").status_code == 200
    assert client.get("/api/flights").json() == []


def this_machines_other_address() -> str | None:
    """An address of this machine that is not the loopback, if it has one (no packet sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
        try:
            udp.connect(("10.255.255.255", 1))
        except OSError:
            return None
        address = udp.getsockname()[0]
    return None if address.startswith("127.") else address


def test_the_command_serves_health_on_localhost_only(tmp_path):
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    command = [sys.executable, "-m", "skydodge.cli", "cockpit", "--port", str(port)]
    server = subprocess.Popen(
        [*command, "--demos", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    try:
        for _ in range(200):
            try:
                answer = httpx.get(f"http://127.0.0.1:{port}/health", timeout=1)
                break
            except httpx.TransportError:
                time.sleep(0.1)
        assert answer.json() == {"status": "ok"}
        other = this_machines_other_address()
        if other is not None:  # not listening there
            with pytest.raises(OSError), socket.create_connection((other, port), timeout=1):
                pass
    finally:
        server.terminate()
        printed = server.communicate(timeout=10)[0].decode()
    assert f"http://127.0.0.1:{port}/" in printed and "warning" not in printed
