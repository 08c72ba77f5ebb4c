"""``skydodge eval``: an agent over an encounter suite, with the detect-and-avoid figures.

Heavy imports (the envs, the agents, Ray) happen inside the command, so that ``skydodge --help``
stays fast.
"""

from __future__ import annotations

import json
import os
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from skydodge.files import atomic_write_text
from skydodge.sim.dynamics import DYNAMICS_HELP, DynamicsName
from skydodge.sim.presets import CAMERA_CONFIG_HELP, CameraName

console = Console()


class AgentChoice(StrEnum):
    VISION = "vision"
    ORACLE = "oracle"
    SB3 = "sb3"
    POLICY = "policy"
    GEOMETRIC = "geometric"
    PILOT = "pilot"
    NONE = "none"


class ObserverChoice(StrEnum):
    PIXELS = "pixels"
    SENSOR_MODEL = "sensor-model"


class BackendChoice(StrEnum):
    LOCAL = "local"
    RAY = "ray"


def eval_command(
    suite: Annotated[
        str,
        typer.Option(
            help="Shipped suite, suite file, or mc:N[:SEED] (N Monte Carlo encounters, half "
            "colliding, every intruder type; seed 9001 unless given; drawn by the --config's "
            "[generator], so a JSBSim run's ownship flies its airframe's speed), or mcb:N:SEED "
            "(the same drawn in blocks of 10,000 by the workers, for runs of up to 10 million: "
            "records in a folder beside --json, block by block)."
        ),
    ],
    agent: Annotated[AgentChoice, typer.Option(help="Who flies.")],
    json_out: Annotated[
        Path,
        typer.Option(
            "--json", help="Figures (.json); the per-encounter records go beside it (.jsonl)."
        ),
    ],
    policy: Annotated[
        str | None,
        typer.Option(
            help="Policy file for vision, oracle (default: the shipped one), sb3 or policy; "
            "for vision also 'geometric' (the geometric rule on what the camera sees)."
        ),
    ] = None,
    detector: Annotated[
        str | None,
        typer.Option(
            help="Detector weights for vision (.pt or .onnx, a motion detector's or a CNN's); "
            "default: the shipped motion detector on the daa cameras, the CNN on paper."
        ),
    ] = None,
    observer: Annotated[
        ObserverChoice,
        typer.Option(
            help="Vision: how it sees. pixels: render every frame and detect; sensor-model: "
            "the detector and tracker replaced by the model fitted to them "
            "(perception/sensor_model/), thousands of encounters a second."
        ),
    ] = ObserverChoice.PIXELS,
    sensor_model: Annotated[
        Path | None,
        typer.Option(help="Vision on the sensor model: its file (default: the camera's own)."),
    ] = None,
    imu_noise_mrad: Annotated[
        float, typer.Option(min=0.0, max=100.0, help="Vision: σ of the attitude's error, mrad.")
    ] = 0.0,
    imu_latency_frames: Annotated[
        int, typer.Option(min=0, max=20, help="Vision: frames the attitude lags the frame.")
    ] = 0,
    backend: Annotated[BackendChoice, typer.Option(help="Where the encounters fly.")] = (
        BackendChoice.LOCAL
    ),
    workers: Annotated[
        int | None, typer.Option(min=1, help="Processes (local) or CPUs (Ray); default: all.")
    ] = None,
    address: Annotated[
        str | None,
        typer.Option(
            help="Ray: the address of a running cluster to join (ray start --head prints it); "
            "default RAY_ADDRESS, else a local Ray instance of --workers CPUs."
        ),
    ] = None,
    chunk: Annotated[
        int,
        typer.Option(
            min=1,
            help="Encounters flown together in a batch (JSBSim: 1). The sensor model and the "
            "state agents fly fastest at about 1000; the vision agent holds a frame per "
            "encounter of the batch.",
        ),
    ] = 100,
    count: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="The suite's first N encounters only (each flies exactly as in the whole suite).",
        ),
    ] = None,
    config: Annotated[
        Path | None, typer.Option(help="TOML file with an [EnvConfig] (camera, airframe …).")
    ] = None,
    camera: Annotated[CameraName | None, typer.Option(help=CAMERA_CONFIG_HELP)] = None,
    dynamics: Annotated[DynamicsName | None, typer.Option(help=DYNAMICS_HELP)] = None,
    tracker: Annotated[
        Path | None,
        typer.Option(help="TOML of the vision agent's tracker settings (TrackerConfig's fields)."),
    ] = None,
    fresh: Annotated[
        bool, typer.Option(help="Start over instead of resuming the records beside --json.")
    ] = False,
) -> None:
    """Fly an agent over a suite: NMAC rate, risk ratio, induced NMACs, success, miss distance.

    The records are saved as they come; Ctrl-C ends the chunks in flight at their next frame and
    keeps every encounter that had ended, and the same command, with any --chunk, resumes. The
    results are the same, bit for bit, whatever the backend and the number of workers.
    """
    from skydodge.config import load_toml, validate
    from skydodge.envs.avoid import load_env_config, refuse_unflyable
    from skydodge.eval import EvalError, blocks
    from skydodge.eval.runner import RunConfig, first_encounters, resolve_eval_suite, run_suite
    from skydodge.eval.runner import summary as eval_summary
    from skydodge.outputs import check_output_file, check_output_folder
    from skydodge.perception.tracker import TrackerConfig

    inputs = [suite, config, tracker, policy, detector, sensor_model]
    check_output_file(json_out, [".json"], inputs, "--json")
    check_output_file(json_out.with_suffix(".jsonl"), [".jsonl"], inputs, "the records file")
    env = load_env_config(config, camera and camera.value, dynamics and dynamics.value)
    run = validate(
        RunConfig,
        {
            "agent": {
                "name": agent.value,
                "policy": policy,
                "detector": detector,
                "observer": observer.value,
                "sensor_model": str(sensor_model) if sensor_model else None,
            },
            "env": env,
            "tracker": load_toml(TrackerConfig, tracker) if tracker else TrackerConfig(),
            "imu": {"noise_mrad": imu_noise_mrad, "latency_frames": imu_latency_frames},
            "chunk": 1 if env.backend == "jsbsim" else chunk,  # one JSBSim flies one aircraft
        },
        "command-line options",
    )
    if address and backend != BackendChoice.RAY:
        raise EvalError("--address names a Ray cluster: pass --backend ray with it")
    if (block_suite := blocks.parse(suite)) is not None:
        if count is not None:
            raise EvalError("--count is for suites drawn whole; an mcb suite is its N")
        folder = check_output_folder(json_out.with_suffix(".blocks"), inputs, "the records")
        if fresh:
            raise EvalError(f"an mcb run resumes {folder}, block by block: delete it to start over")
        done = blocks.run_blocks(
            *block_suite,
            run,
            folder,
            backend=backend.value,
            workers=workers or os.cpu_count() or 1,
            address=address,
            progress=True,
        )
        _report(eval_summary(done, suite, run, folder), f"{agent.value} on {suite}", json_out)
        return
    whole = resolve_eval_suite(suite, run.env.generator)
    encounters = first_encounters(whole, count)
    refuse_unflyable(encounters.encounters, env, suite)
    if len(encounters) < len(whole):
        suite = f"{suite} (first {count})"
    records = json_out.with_suffix(".jsonl")
    done = run_suite(
        encounters,
        run,
        results=records,
        backend=backend.value,
        workers=workers or os.cpu_count() or 1,
        fresh=fresh,
        progress=True,
        address=address,
    )
    for notice in done.notices:
        console.print(f"[yellow]note:[/] {notice}")
    _report(eval_summary(done, suite, run, records), f"{agent.value} on {suite}", json_out)


def _report(figures: dict, title: str, json_out: Path) -> None:
    """The figures as a table, and into ``json_out``."""
    table = Table(title=title, show_header=False)
    for key, value in figures.items():
        if not isinstance(value, dict):
            table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    console.print(table)
    atomic_write_text(json_out, json.dumps(figures, indent=2))
    console.print(f"wrote {json_out} and {figures['results']}")
