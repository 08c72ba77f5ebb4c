"""The ``skydodge`` command.

Every sub-command validates its input at the edge and reports a :class:`SkydodgeError` as one
clear message without a traceback. Angles are degrees here and radians inside the code.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from skydodge.cockpit.cli import cockpit_command
from skydodge.companion.cli import bench_companion_command, fly_command, sitl_command
from skydodge.control.cli import demos_app, policy_app
from skydodge.errors import SkydodgeError
from skydodge.eval.cli import eval_command
from skydodge.exit_cli import debug_option, run
from skydodge.files import atomic_write_text
from skydodge.perception.saliency.cli import data_app, detector_app
from skydodge.perception.sensor_model.cli import sensor_app
from skydodge.perception.track_cli import track_app
from skydodge.sim.dynamics import DYNAMICS_HELP, DynamicsName
from skydodge.sim.presets import CAMERA_CONFIG_HELP, CAMERA_HELP, CameraName

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    help="See a flying obstacle through one forward camera, track it, avoid it.",
)
sim_app = typer.Typer(no_args_is_help=True, help="Encounter suites and rendered encounters.")
bench_app = typer.Typer(no_args_is_help=True, help="Performance measurements.")
app.add_typer(sim_app, name="sim")
app.add_typer(bench_app, name="bench")
app.add_typer(policy_app, name="policy")
app.add_typer(demos_app, name="demos")
app.add_typer(data_app, name="data")
app.add_typer(detector_app, name="detector")
app.add_typer(track_app, name="track")
app.add_typer(sensor_app, name="sensor")
app.command("eval")(eval_command)
app.command("cockpit")(cockpit_command)
app.command("fly")(fly_command)
app.command("sitl")(sitl_command)
bench_app.command("companion")(bench_companion_command)
app.callback()(debug_option)
console = Console()

ConfigOption = Annotated[
    Path | None,
    typer.Option(
        "--config", help="TOML file with an [EnvConfig] (camera, airframe, render, reward …)."
    ),
]
CameraOption = Annotated[CameraName | None, typer.Option(help=CAMERA_CONFIG_HELP)]
DynamicsOption = Annotated[DynamicsName | None, typer.Option(help=DYNAMICS_HELP)]


def camera_name(camera: CameraName | None) -> str | None:
    """The preset name of a ``--camera`` option (None: not given)."""
    return camera.value if camera is not None else None


def print_summary(summary: dict, title: str) -> None:
    table = Table(title=title, show_header=False)
    for key, value in summary.items():
        table.add_row(key, f"{value:.2f}" if isinstance(value, float) else str(value))
    console.print(table)


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("out/demo"),
    seed: Annotated[int, typer.Option(help="Seed of the encounter and the renderer.")] = 0,
    config: ConfigOption = None,
    camera: CameraOption = None,
    dynamics: DynamicsOption = None,
) -> None:
    """Fly one colliding encounter with the vision agent and unequipped: video, still, summary.

    The vision agent sees only the camera (shipped CNN detector → Kalman tracker → shipped
    RBF actor–critic); the same encounter flown straight on is the reference.
    """
    from skydodge.envs.avoid import load_env_config
    from skydodge.eval.demo import run_demo

    settings = load_env_config(config, camera_name(camera), dynamics and dynamics.value)
    summary = run_demo(out, seed, settings)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    table = Table(title=f"skydodge demo — {summary['encounter']} ({summary['intruder']})")
    for column in ("agent", "outcome", "min separation", "first track", "avoiding from"):
        table.add_column(column, justify="left" if column in ("agent", "outcome") else "right")

    def when(flight: dict, event: str) -> str:
        time_s = flight[f"{event}_s"]
        return "–" if time_s is None else f"{time_s:.1f} s at {flight[f'{event}_range_m']:.0f} m"

    for flight in summary["flights"]:
        separation = f"{flight['min_separation_m']:.0f} m"
        table.add_row(
            flight["agent"],
            flight["outcome"],
            separation,
            when(flight, "first_track"),
            when(flight, "avoiding"),
        )
    console.print(table)
    console.print(f"wrote {out / 'demo.mp4'}, {out / 'frame.png'} and {out / 'summary.json'}")


@app.command()
def report(
    results: Annotated[
        Path, typer.Option(help="Results folder: detector/, tracking/, learning/, safety/, bench/.")
    ],
    out: Annotated[Path, typer.Option(help="Folder for report.md, report.html and the figures.")],
    refresh: Annotated[
        bool,
        typer.Option(help="First recompute each safety summary's figures from its records."),
    ] = False,
) -> None:
    """Gather the results the other commands wrote into one report (Markdown and HTML).

    Nothing is re-run; a part missing from the results folder says which command produces it.
    """
    from skydodge.eval.report import refresh_figures, write_report

    if refresh:
        for path in refresh_figures(results):
            console.print(f"refreshed {path}")
    written = write_report(results, out)
    console.print(f"wrote {' and '.join(map(str, written))} (figures beside them)")


@sim_app.command("suite")
def sim_suite(
    out: Annotated[Path, typer.Option(help="Suite file to write (.json).")],
    count: Annotated[int, typer.Option(min=1, help="Number of encounters.")] = 100,
    seed: Annotated[int, typer.Option(help="Generator seed.")] = 0,
    colliding_fraction: Annotated[float, typer.Option(min=0.0, max=1.0)] = 0.5,
    intruders: Annotated[
        list[str] | None,
        typer.Option(help="Intruder kinds to draw (repeat): fixed_wing, multirotor, bird."),
    ] = None,
    name: Annotated[str | None, typer.Option(help="Suite name (default: the file stem).")] = None,
    dynamics: Annotated[
        DynamicsName | None,
        typer.Option(help="Draw the ownship at the speed these dynamics fly. " + DYNAMICS_HELP),
    ] = None,
) -> None:
    """Write a Monte Carlo encounter suite drawn from CPA geometry."""
    from skydodge.config import validate
    from skydodge.envs.avoid import EnvConfig
    from skydodge.sim.encounters import GeneratorConfig, generate_suite, save_suite

    fields: dict = {"colliding_fraction": colliding_fraction}
    if intruders:
        fields["intruders"] = intruders
    if dynamics:
        flown = EnvConfig().with_dynamics(dynamics.value)
        fields["ownship_airspeed"] = flown.generator.ownship_airspeed
    generator = validate(GeneratorConfig, fields, "command-line options")
    suite = generate_suite(name or out.stem, count, seed, generator, progress=True)
    save_suite(suite, out)
    colliding = sum(spec.nmac_unequipped for spec in suite.encounters)
    console.print(f"wrote {out}: {count} encounters, {colliding} colliding unequipped")


@sim_app.command("sight")
def sim_sight(
    suite: Annotated[str, typer.Option(help="Shipped suite, suite file, or mc:N[:SEED].")],
    json_out: Annotated[Path, typer.Option("--json", help="Figures to write (.json).")],
    config: ConfigOption = None,
    camera: CameraOption = None,
) -> None:
    """When the camera first sees each intruder kind, against when it enters the NMAC cylinder.

    A target that covers no pixel before the NMAC is out of reach of any detector: the bound
    the camera puts on the vision agent (``sim/sight.py``).
    """
    from skydodge.envs.avoid import load_env_config
    from skydodge.eval.runner import resolve_eval_suite
    from skydodge.sim.sight import sight_lines, table

    settings = load_env_config(config, camera_name(camera))
    figures = sight_lines(resolve_eval_suite(suite), settings.camera)
    header, rows = table(figures)
    title = f"what the camera sees before an NMAC, {suite} (median range · before it · lead)"
    shown = Table(title=title)
    for column in header:
        shown.add_column(column)
    for row in rows:
        shown.add_row(*row)
    console.print(shown)
    atomic_write_text(json_out, json.dumps(figures, indent=2))
    console.print(f"wrote {json_out}")


@sim_app.command("parallax")
def sim_parallax(
    json_out: Annotated[Path | None, typer.Option("--json", help="Figures to write.")] = None,
    altitude: Annotated[
        list[float] | None, typer.Option(help="Altitudes above flat ground, m (repeat).")
    ] = None,
    speed: Annotated[float, typer.Option(min=0.0, help="Ownship speed, m/s.")] = 25.0,
    config: ConfigOption = None,
    camera: CameraOption = None,
) -> None:
    """How far flat ground still moves between two frames once they are aligned for the
    ownship's rotation (``perception/stabilise.py``): the parallax of its translation."""
    from skydodge.envs.avoid import load_env_config
    from skydodge.perception.stabilise import parallax_figures

    settings = load_env_config(config, camera_name(camera))
    altitudes = altitude or [30.0, 60.0, 120.0, 300.0, 600.0]
    interval = 1.0 / settings.frame_rate_hz
    figures = parallax_figures(settings.camera, interval, speed, altitudes)
    title = (
        f"ground parallax after stabilisation, {settings.camera_preset} camera, "
        f"{speed:g} m/s, {interval:g} s a frame (pixels that see ground)"
    )
    shown = Table(title=title)
    for column in ("altitude", "median px", "p95 px", "max px", "share ≥ 1 px"):
        shown.add_column(column)
    for name, row in figures.items():
        shown.add_row(
            name,
            f"{row['median_px']:.2f}",
            f"{row['p95_px']:.2f}",
            f"{row['max_px']:.2f}",
            f"{row['share_over_1px']:.0%}",
        )
    console.print(shown)
    if json_out:
        record = {"camera": settings.camera_preset, "speed": speed, "interval_s": interval}
        atomic_write_text(json_out, json.dumps(record | {"by_altitude": figures}, indent=2))
        console.print(f"wrote {json_out}")


@sim_app.command("render")
def sim_render(
    out: Annotated[Path, typer.Option(help="Video to write (.mp4 or .gif).")],
    suite: Annotated[str | None, typer.Option(help="Shipped suite name or suite file.")] = None,
    index: Annotated[int, typer.Option(help="Encounter index in the suite.")] = 0,
    spec: Annotated[Path | None, typer.Option(help="A single encounter spec (.json).")] = None,
    seed: Annotated[int, typer.Option(help="Renderer seed.")] = 0,
    config: ConfigOption = None,
    camera: CameraOption = None,
    dynamics: DynamicsOption = None,
) -> None:
    """Render one encounter, flown unequipped, with the ground-truth overlay."""
    from skydodge.envs.avoid import load_env_config, refuse_unflyable
    from skydodge.eval.video import VIDEO_SUFFIXES, VideoWriter
    from skydodge.outputs import check_output_file
    from skydodge.sim.encounters import load_spec, resolve_suite
    from skydodge.viz.flight import draw_flight

    if (suite is None) == (spec is None):
        raise SkydodgeError("give exactly one of --suite or --spec")
    check_output_file(out, VIDEO_SUFFIXES, [suite, spec, config], "--out")
    encounter = load_spec(spec) if spec else resolve_suite(suite)[index]
    settings = load_env_config(config, camera_name(camera), dynamics and dynamics.value)
    refuse_unflyable([encounter], settings, str(spec or suite))
    with VideoWriter(out, fps=settings.frame_rate_hz) as video:
        flight = draw_flight(encounter, settings, video.append, seed=seed)
    print_summary(flight.summary(), encounter.name)
    console.print(f"wrote {out}")


@sim_app.command("gallery")
def sim_gallery(
    out: Annotated[Path, typer.Option(help="PNG to write.")] = Path("docs/gallery.png"),
    columns: Annotated[int, typer.Option(min=1, help="Tiles per row.")] = 4,
) -> None:
    """A captioned grid of typical rendered frames, far targets with a 4× inset of their box."""
    from skydodge.viz.gallery import render_gallery

    render_gallery(out, columns)
    console.print(f"wrote {out}")


@sim_app.command("silhouettes")
def sim_silhouettes() -> None:
    """Measure the intruders' silhouette tables again and write them into the package
    (``skydodge/data/silhouettes.npz``): after changing an intruder's shape."""
    from importlib import resources

    from skydodge.outputs import check_output_file
    from skydodge.sim.intruders import SILHOUETTES, write_silhouettes

    target = Path(str(resources.files("skydodge.data").joinpath(SILHOUETTES)))
    check_output_file(target, [".npz"], what="the silhouette tables")  # an installed, read-only
    write_silhouettes(target)  # package is refused before the minutes of measuring
    console.print(f"wrote {target}")


def report_figures(results: dict, title: str, json_out: Path | None) -> None:
    """A benchmark's figures: as a table, and as JSON when asked."""
    print_summary(results, title)
    if json_out:
        atomic_write_text(json_out, json.dumps(results, indent=2))
        console.print(f"wrote {json_out}")


@bench_app.command("sim")
def bench_sim(
    json_out: Annotated[Path | None, typer.Option("--json", help="Write the figures here.")] = None,
    seconds: Annotated[float, typer.Option(min=0.2, help="Time spent on each measurement.")] = 3.0,
    camera: Annotated[
        list[CameraName] | None,
        typer.Option(
            help="Presets whose render frames/s to measure (repeat; default all); paper, the "
            "reference of the ratios, always. " + CAMERA_HELP
        ),
    ] = None,
) -> None:
    """Env steps/s, rendered frames/s (at each camera preset, and as a ratio to paper's), and
    PyBullet's tiny renderer, measured in the same run."""
    from skydodge.bench.sim import run_sim_benchmark

    cameras = [c.value for c in camera] if camera else None
    results = run_sim_benchmark(seconds, progress=True, cameras=cameras)
    report_figures(results, "skydodge bench sim", json_out)


@bench_app.command("detector")
def bench_detector(
    json_out: Annotated[Path | None, typer.Option("--json", help="Write the figures here.")] = None,
    seconds: Annotated[float, typer.Option(min=0.2, help="Time spent on each method.")] = 3.0,
    camera: Annotated[
        list[CameraName] | None,
        typer.Option(
            help="Presets whose whole frames the CNN (and, on the daa presets, the motion "
            "detector with the tracker) is timed on (repeat; default all); paper, the reference "
            "of the ratios, always. " + CAMERA_HELP
        ),
    ] = None,
) -> None:
    """Frames/s at 320×240 of the CNN (ONNX Runtime, PyTorch), U²-NetP and the baselines, of
    the CNN on each camera preset's whole frames, and of the default detector with the tracker
    (fps_pipeline) on the daa presets."""
    from skydodge.bench.detector import run_detector_benchmark

    cameras = [c.value for c in camera] if camera else None
    results = run_detector_benchmark(seconds, progress=True, cameras=cameras)
    report_figures(results, "skydodge bench detector", json_out)


@bench_app.command("cockpit")
def bench_cockpit(
    json_out: Annotated[Path | None, typer.Option("--json", help="Write the figures here.")] = None,
    seconds: Annotated[float, typer.Option(min=1.0, help="Length of each flight.")] = 20.0,
) -> None:
    """Frames/s drawn in a headless browser and key-to-frame latency of the cockpit, 640×480."""
    from skydodge.bench.cockpit import run_cockpit_benchmark

    report_figures(run_cockpit_benchmark(seconds), "skydodge bench cockpit", json_out)


@bench_app.command("safety")
def bench_safety(
    json_out: Annotated[Path | None, typer.Option("--json", help="Write the figures here.")] = None,
    camera: Annotated[
        CameraName | None, typer.Option(help="Camera preset (default daa-half). " + CAMERA_HELP)
    ] = None,
    encounters: Annotated[
        int, typer.Option(min=100, help="Monte Carlo encounters for the sensor model's runs.")
    ] = 16000,
    chunk: Annotated[int, typer.Option(min=1, help="Encounters flown together in a batch.")] = 1000,
    pixel_encounters: Annotated[
        int, typer.Option(min=1, help="Encounters flown pixel by pixel (the peer).")
    ] = 2,
    ray: Annotated[bool, typer.Option(help="Also on a local Ray instance.")] = False,
) -> None:
    """Encounters/s of the safety evaluation: the vision agent on the sensor model (1 and all
    workers, and Ray), pixel by pixel, and the oracle, in one run."""
    from skydodge.bench.safety import run_safety_benchmark

    preset = camera.value if camera else "daa-half"
    results = run_safety_benchmark(preset, encounters, chunk, pixel_encounters, ray)
    report_figures(results, "skydodge bench safety", json_out)


@bench_app.command("pipeline")
def bench_pipeline(
    json_out: Annotated[Path | None, typer.Option("--json", help="Write the figures here.")] = None,
    agent: Annotated[
        str, typer.Option(help="Agent to measure (as in `skydodge eval`).")
    ] = "oracle",
    policy: Annotated[str | None, typer.Option(help="Its policy file, if it takes one.")] = None,
    encounters: Annotated[
        int, typer.Option(min=0, help="Suite size for the runner (0: skip the runner).")
    ] = 400,
    loop_encounters: Annotated[
        int, typer.Option(min=1, help="Encounters flown one at a time for the control loop.")
    ] = 5,
    camera: CameraOption = None,
) -> None:
    """Control-loop rate of an agent (without and with rendering), its time per stage, and the
    runner's encounters/s."""
    from skydodge.bench.pipeline import run_pipeline_benchmark
    from skydodge.config import validate
    from skydodge.envs.avoid import EnvConfig
    from skydodge.pipeline import AgentSpec

    spec = validate(AgentSpec, {"name": agent, "policy": policy}, "command-line options")
    config = EnvConfig().with_camera(camera.value) if camera else EnvConfig()
    results = run_pipeline_benchmark(
        spec, loop_encounters, encounters, config=config, progress=True
    )
    report_figures(results, f"skydodge bench pipeline — {agent}", json_out)


@bench_app.command("cli")
def bench_cli(
    json_out: Annotated[Path | None, typer.Option("--json", help="Write the figures here.")] = None,
    repeats: Annotated[int, typer.Option(min=1, help="Timed runs of each command.")] = 9,
) -> None:
    """Seconds for `skydodge --help` to answer, against a bare Typer app in the same run."""
    from skydodge.bench.cli import run_cli_benchmark

    report_figures(run_cli_benchmark(repeats), "skydodge bench cli", json_out)


def main() -> None:
    """Entry point: run the app, every error one line with its exit code (``exit_cli.py``)."""
    run(app)


if __name__ == "__main__":
    main()
