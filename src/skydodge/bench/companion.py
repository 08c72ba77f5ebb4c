"""``skydodge bench companion``: the companion's latency, frame captured → command sent, with
``skydodge sitl`` and ``skydodge fly`` as two processes on 127.0.0.1, at each camera preset.

Each preset flies the demo encounter at the JSBSim Cessna's cruise (``sitl.demo_at_cruise``)
in real time, the companion recording its log. Figures per preset (JSON keys, ms):

* ``decision_ms_p50`` / ``_p95`` — from a frame's arrival to the action decided on it, over
  every frame the companion took: the latency a command has, whether or not one was due;
* ``command_ms_p50`` / ``_p95`` — from arrival to the command sent, over the frames it
  commanded on (those after it judged a collision course: fewer, later in the flight);
* ``stages_ms`` — the median of each stage on the same frames (``age``: from arrival to the
  loop taking the frame), and ``outside_stages_ms_p50`` / ``_p95`` — each frame's decision
  latency less its detector, tracker and policy time: the transport, the waiting and the
  drawing, read off the same run;
* ``frames``, ``frames_dropped`` — what it took and what it had no time for, of the
  ``vehicle_frames`` the vehicle served; ``vehicle_late`` — frames the vehicle itself served
  late (this machine's two cores are shared by both processes);
* ``goal_ms`` and ``meets_goal`` — the issue's bar for the median (50 at ``paper``, 150 at
  ``daa-half``); ``load_average_1min`` — the machine's load when the preset's run ended.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from skydodge.companion.sitl import demo_at_cruise

STAGES = ("detector", "tracker", "policy")
GOALS_MS = {"paper": 50.0, "daa-half": 150.0, "daa": 150.0}
COMMAND = [sys.executable, "-m", "skydodge.cli"]


def fly_loop(camera: str, folder: Path) -> tuple[dict, dict, list[dict]]:
    """One loop at ``camera``: the vehicle's and the companion's summaries and its log."""
    spec = folder / "demo.json"
    spec.write_text(demo_at_cruise().model_dump_json())
    camera_args = ["--camera", camera]
    sitl = subprocess.Popen(
        [*COMMAND, "sitl", "--spec", str(spec), *camera_args, "--json", str(folder / "sitl.json")],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        endpoints = dict(sitl.stdout.readline().strip().split(": ", 1) for _ in range(2))
        fly = [*COMMAND, "fly", "--video", endpoints["video"], "--mavlink", endpoints["mavlink"]]
        fly += [*camera_args, "--json", str(folder / "fly.json"), "--record", str(folder / "rec")]
        subprocess.run(fly, check=True, capture_output=True, timeout=600)
        sitl.wait(timeout=60)
    finally:
        sitl.kill()
    log = [json.loads(line) for line in (folder / "rec" / "log.jsonl").open()]
    vehicle = json.loads((folder / "sitl.json").read_text())
    return vehicle, json.loads((folder / "fly.json").read_text()), log


def figures(camera: str, vehicle: dict, companion: dict, log: list[dict]) -> dict:
    frames = [line for line in log if "decided_ms" in line]
    decided = np.array([line["decided_ms"] for line in frames])
    stages = {
        stage: float(np.median([line[f"{stage}_ms"] for line in frames]))
        for stage in ("age", *STAGES)
    }
    in_stages = np.array([sum(line[f"{s}_ms"] for s in STAGES) for line in frames])
    outside = decided - in_stages
    p50 = float(np.percentile(decided, 50))
    return {
        "decision_ms_p50": p50,
        "decision_ms_p95": float(np.percentile(decided, 95)),
        "outside_stages_ms_p50": float(np.percentile(outside, 50)),
        "outside_stages_ms_p95": float(np.percentile(outside, 95)),
        "command_ms_p50": companion["latency_ms_p50"],
        "command_ms_p95": companion["latency_ms_p95"],
        "commands": companion["commands_sent"],
        "stages_ms": stages,
        "frames": companion["frames"],
        "frames_dropped": companion["frames_dropped"],
        "vehicle_frames": vehicle["frames"],
        "vehicle_late": vehicle["frames_late"],
        "outcome": vehicle["outcome"],
        "goal_ms": GOALS_MS[camera],
        "meets_goal": p50 <= GOALS_MS[camera],
    }


def run_companion_benchmark(cameras: tuple[str, ...] = ("paper", "daa-half")) -> dict:
    """The figures of the module docstring at each of ``cameras``."""
    results = {}
    for camera in cameras:
        with tempfile.TemporaryDirectory() as folder:
            results[camera] = figures(camera, *fly_loop(camera, Path(folder)))
        results[camera]["load_average_1min"] = os.getloadavg()[0]  # what else ran meanwhile
    return results
