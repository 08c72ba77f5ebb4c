"""The loop on 127.0.0.1: ``skydodge sitl`` and ``skydodge fly`` as two processes fly the demo
encounter (at the JSBSim Cessna's cruise) and clear it as the in-process vision agent does, in
ArduPlane's dialect and in PX4's; cut mid-flight, the video stops the commands within the stale
age and MAVLink within the heartbeat timeout, and a PX4 vehicle is handed back its mission
before its offboard-loss failsafe, which only the MAVLink cut brings.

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

from skydodge.companion.dialect import OFFBOARD_LEAD_S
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


def demo_spec(tmp_path, duration_s: float | None = None):
    """The demo's encounter at the JSBSim Cessna's cruise, as a spec file; ``duration_s`` cuts
    it short (for the cuts' tests, which the vehicle's end does not concern)."""
    spec = demo_at_cruise()
    if duration_s is not None:
        spec = spec.model_copy(update={"duration_s": duration_s})
    path = tmp_path / "demo.json"
    path.write_text(spec.model_dump_json())
    return spec, path


def fly_the_loop(
    tmp_path, spec_file, *sitl_args: str, autopilot: str = "ardupilot"
) -> tuple[dict, dict, list[dict]]:
    """Both processes, as a user starts them, speaking ``autopilot``'s dialect; their two
    summaries and the companion's log."""
    vehicle_json, companion_json = tmp_path / "sitl.json", tmp_path / "fly.json"
    dialect = ["--autopilot", autopilot]
    vehicle_args = ["--spec", str(spec_file), "--json", str(vehicle_json), *dialect, *sitl_args]
    sitl = subprocess.Popen(
        [*COMMAND, "sitl", *vehicle_args],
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
                *dialect,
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


@pytest.fixture(scope="module")
def alone():
    """The demo encounter flown by the in-process vision agent, once for both dialects."""
    config = EnvConfig(
        backend="jsbsim", terminate_on_nmac=False, generator={"ownship_airspeed": CRUISE}
    )
    renderer = Renderer(PinholeCamera(config.camera), config.render, config.scenery_seed)
    agent = make_agent(AgentSpec(name="vision"), config)
    return fly(agent, [demo_at_cruise()], [(0, 0)], config, renderer)


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_the_loop_clears_the_demo_encounter_as_the_in_process_agent_does(
    tmp_path, autopilot, alone
):
    _, spec_file = demo_spec(tmp_path)
    vehicle, companion, log = fly_the_loop(
        tmp_path, spec_file, "--speed", "0.5", autopilot=autopilot
    )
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
    _, spec_file = demo_spec(tmp_path, duration_s=28.0)  # cut short after the cuts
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


@pytest.mark.slow
def test_px4_cut_video_stops_the_setpoints_and_hands_back_the_mission(tmp_path):
    """The PX4 vehicle: the stream stops within the stale age of the video cut and the mission
    is asked for before ``COM_OF_LOSS_T`` (1 s) ends it in the failsafe; once the video is back
    the stream runs for the lead before OFFBOARD is asked for again; the MAVLink cut, which
    the mission request cannot cross, ends it in the failsafe. The encounter is cut short after
    the cuts: its outcome is not what this test measures."""
    _, short = demo_spec(tmp_path, duration_s=28.0)
    cuts = ["--cut", "video@20-22", "--cut", "mavlink@25"]
    vehicle, companion, log = fly_the_loop(tmp_path, short, *cuts, autopilot="px4")
    video_cut, link_cut = vehicle["cuts"]
    assert video_cut["happened"] and link_cut["happened"]
    assert vehicle["guided_from_s"] < 20, "the companion must be commanding when cut"
    assert video_cut["last_command_after_cut_s"] <= STALE_AGE_S + DELIVERY_S
    assert link_cut["last_command_after_cut_s"] <= HEARTBEAT_TIMEOUT_S + DELIVERY_S
    modes = [(entry["time_s"], entry["mode"], entry["cause"]) for entry in vehicle["modes"]]
    # The video cut: handed back the mission within the stale age and a frame or two, long
    # before COM_OF_LOSS_T's failsafe would have come.
    after_video_cut = [(mode, cause) for time_s, mode, cause in modes if time_s >= 20.0]
    assert after_video_cut[0] == ("MISSION", "commanded")
    handed_back = next(time_s for time_s, mode, _ in modes if time_s >= 20.0)
    assert handed_back <= 20.0 + STALE_AGE_S + 0.2
    # Taken again once the video is back and the stream has run for the lead.
    retaken = [time_s for time_s, mode, _ in modes if mode == "OFFBOARD" and time_s > 22.0]
    assert retaken and 22.0 + OFFBOARD_LEAD_S <= retaken[0] <= 25.0
    # The MAVLink cut: no setpoint arrives, and PX4's own failsafe ends OFFBOARD.
    after_link_cut = [(time_s, mode, cause) for time_s, mode, cause in modes if time_s >= 25.0]
    assert after_link_cut == [(after_link_cut[0][0], "POSCTL", "offboard loss")]
    assert 25.0 + 0.9 <= after_link_cut[0][0] <= 25.0 + 1.5  # COM_OF_LOSS_T after the last one
    assert vehicle["final_mode"] == "POSCTL"
    events = iter((line["event"], line.get("reason")) for line in log if "event" in line)
    expected = [("took the vehicle", None), ("handed back", "no video"), ("video back", None)]
    assert all(event in events for event in [*expected, ("took the vehicle", None)])
    assert companion["outcome"] == "aborted"  # the vehicle's end never reached it
