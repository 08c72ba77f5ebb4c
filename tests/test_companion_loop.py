"""The loop on 127.0.0.1: ``skydodge sitl`` and ``skydodge fly`` as two processes fly the demo
encounter (at the JSBSim Cessna's cruise) and clear it as the in-process vision agent does;
cut mid-flight, the video stops the commands within the stale age and MAVLink within the
heartbeat timeout.

Both run in real time, or half of it for the outcome (``--speed 0.5``): the loop's outcome is
the in-process one only while every command reaches the vehicle within its frame interval, and
this machine's cores are shared (a command later than that is flown a frame late, and a frame
the companion had no time for is dropped). The MJPEG frames themselves (JPEG quality 100,
4:4:4) move the in-process miss by 1.1 m on this encounter.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from skydodge.companion.sitl import demo_at_cruise
from skydodge.envs.avoid import EnvConfig
from skydodge.pipeline import AgentSpec, make_agent
from skydodge.rollout import fly
from skydodge.sim.camera import PinholeCamera
from skydodge.sim.render import Renderer

CRUISE = 50.0  # m/s: the JSBSim c172x's
MISS_TOLERANCE_M = 5.0  # "within a few metres": 0.4 m measured (2026-12-19, load 14)
STALE_AGE_S, HEARTBEAT_TIMEOUT_S = 0.25, 2.0
DELIVERY_S = 0.05  # a command sent just before the cut may still be on its way
COMMAND = [sys.executable, "-m", "skydodge.cli"]


def demo_spec(tmp_path):
    """The demo's encounter at the JSBSim Cessna's cruise, as a spec file."""
    spec = demo_at_cruise()
    path = tmp_path / "demo.json"
    path.write_text(spec.model_dump_json())
    return spec, path


def fly_the_loop(tmp_path, spec_file, *sitl_args: str) -> tuple[dict, dict, list[dict]]:
    """Both processes, as a user starts them; their two summaries and the companion's log."""
    vehicle_json, companion_json = tmp_path / "sitl.json", tmp_path / "fly.json"
    sitl = subprocess.Popen(
        [*COMMAND, "sitl", "--spec", str(spec_file), "--json", str(vehicle_json), *sitl_args],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        endpoints = dict(sitl.stdout.readline().strip().split(": ", 1) for _ in range(2))
        flown = subprocess.run(
            [
                *COMMAND,
                "fly",
                "--video",
                endpoints["video"],
                "--mavlink",
                endpoints["mavlink"],
                "--json",
                str(companion_json),
                "--record",
                str(tmp_path / "record"),
                "--stale-age",
                str(STALE_AGE_S),
                "--heartbeat-timeout",
                str(HEARTBEAT_TIMEOUT_S),
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert flown.returncode == 0, flown.stdout + flown.stderr
        assert sitl.wait(timeout=60) == 0
    finally:
        sitl.kill()
    log = [json.loads(line) for line in (tmp_path / "record" / "log.jsonl").open()]
    return json.loads(vehicle_json.read_text()), json.loads(companion_json.read_text()), log


def in_process(spec):
    config = EnvConfig(
        backend="jsbsim", terminate_on_nmac=False, generator={"ownship_airspeed": CRUISE}
    )
    renderer = Renderer(PinholeCamera(config.camera), config.render, config.scenery_seed)
    return fly(make_agent(AgentSpec(name="vision"), config), [spec], [(0, 0)], config, renderer)


@pytest.mark.slow
def test_the_loop_clears_the_demo_encounter_as_the_in_process_agent_does(tmp_path):
    spec, spec_file = demo_spec(tmp_path)
    vehicle, companion, log = fly_the_loop(tmp_path, spec_file, "--speed", "0.5")
    alone = in_process(spec)
    assert alone.outcome == ["goal"]  # cleared, as unequipped it collides (test_demo's kind)
    assert vehicle["outcome"] == alone.outcome[0] and companion["outcome"] == "clear"
    assert companion["min_separation_m"] == pytest.approx(vehicle["min_separation_m"], abs=0.01)
    assert abs(vehicle["min_separation_m"] - alone.min_separation[0]) <= MISS_TOLERANCE_M
    assert abs(vehicle["guided_from_s"] - alone.engaged[0]) <= 1.0
    assert companion["commands_sent"] > 50 and vehicle["commands_received"] >= 50
    frames = [line for line in log if "engaged" in line]
    assert len(frames) == companion["frames"] > 0.9 * vehicle["frames"]
    for stage in ("age_ms", "detector_ms", "tracker_ms", "policy_ms"):
        assert all(stage in line for line in frames), stage
    sent = [line["latency_ms"] for line in frames if "latency_ms" in line]
    assert len(sent) == companion["commands_sent"]
    assert companion["latency_ms_p50"] == pytest.approx(np.percentile(sent, 50), abs=0.01)


@pytest.mark.slow
def test_cut_video_and_mavlink_stop_the_commands_in_time(tmp_path):
    _, spec_file = demo_spec(tmp_path)
    cuts = ["--cut", "video@20-22", "--cut", "mavlink@25"]
    vehicle, companion, log = fly_the_loop(tmp_path, spec_file, *cuts)
    video_cut, link_cut = vehicle["cuts"]
    assert video_cut["happened"] and link_cut["happened"]
    assert vehicle["guided_from_s"] < 20, "the companion must be commanding when cut"
    assert video_cut["last_command_after_cut_s"] <= STALE_AGE_S + DELIVERY_S
    assert link_cut["last_command_after_cut_s"] <= HEARTBEAT_TIMEOUT_S + DELIVERY_S
    events = iter((line["event"], line.get("reason")) for line in log if "event" in line)
    # Taken, handed back when the video went, taken again when it came back (in this order).
    expected = [("took the vehicle", None), ("handed back", "no video"), ("video back", None)]
    assert all(event in events for event in [*expected, ("took the vehicle", None)])
    assert companion["outcome"] == "aborted"  # the vehicle's end never reached it
