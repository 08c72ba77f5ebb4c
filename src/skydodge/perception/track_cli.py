"""``skydodge track``: watch the tracker on one encounter (``run``), score it on a suite (``eval``),
score a suite's recorded detections again under other tracker settings (``replay``).

``--method truth-noise`` is the ground truth + noise saliency source of ``track_eval.py`` (a
benchmark aid, not a detector); every other name is a detector of ``make_method``. Encounter
``I`` of a suite is rendered with ``--seed`` + I by both ``run`` and ``eval``, so that ``run``
shows the very flight that ``eval`` scored.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np
import typer
from rich.console import Console

from skydodge.config import atomic_write_text

if TYPE_CHECKING:
    from skydodge.perception.tracker import TrackerConfig

CANDIDATE, CHOSEN, TRACK = (120, 255, 120), (0, 255, 255), (255, 255, 0)

track_app = typer.Typer(no_args_is_help=True, help="Obstacle tracking: videos and evaluation.")
console = Console()

MethodOption = Annotated[
    str, typer.Option(help="Detector name, or truth-noise (ground truth + noise).")
]
WeightsOption = Annotated[Path | None, typer.Option(help="Weights of a learned detector.")]
ConfigOption = Annotated[Path | None, typer.Option("--config", help="TOML [EnvConfig].")]
TrackerOption = Annotated[
    Path | None, typer.Option(help="TOML of tracker settings (TrackerConfig's fields).")
]
DropOption = Annotated[
    float, typer.Option(min=0.0, max=0.95, help="Share of frames the lossy observer loses.")
]


def tracker_config(path: Path | None) -> TrackerConfig:
    """The tracker settings of a TOML file, the defaults without one."""
    from skydodge.config import load_toml
    from skydodge.perception.tracker import TrackerConfig

    return load_toml(TrackerConfig, path) if path else TrackerConfig()


def provenance(method: str, tracker: TrackerConfig) -> dict:
    """The head of a results file: the method and, where they are not the defaults, the
    tracker settings that made the figures."""
    changed = tracker.model_dump(exclude_defaults=True)
    return {"method": method} | ({"tracker": changed} if changed else {})


@track_app.command("run")
def track_run(
    out: Annotated[Path, typer.Option(help="Video to write (.mp4 or .gif).")],
    suite: Annotated[str, typer.Option(help="Shipped suite name or suite file.")] = "tracking",
    index: Annotated[int, typer.Option(help="Encounter index in the suite.")] = 0,
    method: MethodOption = "cnn",
    weights: WeightsOption = None,
    seed: Annotated[
        int,
        typer.Option(help="Encounter I is rendered (truth noise too) with seed + I, as in eval."),
    ] = 0,
    config: ConfigOption = None,
    tracker: TrackerOption = None,
) -> None:
    """Fly one encounter unequipped and write its video: saliency overlay, candidate blobs,
    chosen blob, track with its 2-σ ellipse, predicted path and τ."""
    from skydodge.cli import env_config
    from skydodge.eval.video import write_video
    from skydodge.perception.track_eval import (
        EncounterDetector,
        SourceSpec,
        fly_rendered,
        make_observer,
    )
    from skydodge.sim.encounters import resolve_suite

    spec = resolve_suite(suite)[index]
    settings, tracking = env_config(config), tracker_config(tracker)
    detecting = EncounterDetector(SourceSpec(method, weights), settings, tracking, seed)
    source = detecting.saliency_source(index)
    observer = make_observer(settings, tracking, detecting.size_calibration)
    frames, path = [], []
    for frame in fly_rendered(spec, settings, seed + index):
        saliency = source(frame.image, frame.truth)
        observer.observe_maps([saliency], [frame.roll], [frame.heading_offset], [frame.pitch])
        path.append(frame.positions)
        frames.append(draw_tracking(frame, saliency, observer, path))
    write_video(out, frames, fps=settings.frame_rate_hz)
    console.print(f"wrote {out}: {len(frames)} frames of {spec.name}")


@track_app.command("eval")
def track_eval(
    json_out: Annotated[Path, typer.Option("--json", help="Write the figures here.")],
    suite: Annotated[str, typer.Option(help="Shipped suite name or suite file.")] = "tracking",
    method: MethodOption = "cnn",
    weights: WeightsOption = None,
    count: Annotated[int | None, typer.Option(min=1, help="First N encounters only.")] = None,
    drop_fraction: DropOption = 0.3,
    seed: Annotated[int, typer.Option(help="Seed of renderer noise and frame drops.")] = 0,
    config: ConfigOption = None,
    tracker: TrackerOption = None,
    record: Annotated[
        Path | None,
        typer.Option(help="Also keep every frame's detections here (.npz), for `track replay`."),
    ] = None,
    workers: Annotated[
        int | None, typer.Option(min=1, help="Processes that render and detect; default: all.")
    ] = None,
) -> None:
    """Track every encounter of a suite (flown unequipped) and write the tracking figures.
    They are the same whatever the number of workers."""
    from skydodge.cli import env_config
    from skydodge.perception.recording import Recording
    from skydodge.perception.track_eval import SourceSpec, evaluate_tracking
    from skydodge.sim.encounters import resolve_suite

    encounters = resolve_suite(suite)
    settings = env_config(config)
    meta = {"suite": encounters.name, "method": method, "weights": weights and str(weights)}
    meta |= {"seed": seed, "env_config": settings.model_dump(mode="json")}
    recording = Recording(meta) if record else None
    tracking = tracker_config(tracker)
    results = provenance(method, tracking) | evaluate_tracking(
        encounters,
        SourceSpec(method, weights),
        settings,
        tracking,
        count,
        drop_fraction,
        seed,
        progress=True,
        recording=recording,
        workers=workers or os.cpu_count() or 1,
    )
    atomic_write_text(json_out, json.dumps(results, indent=2))
    print_tracking(results, f"skydodge track eval — {encounters.name}, {method}")
    console.print(f"wrote {json_out}")
    if recording is not None:
        recording.save(record)
        console.print(f"wrote {record}")


@track_app.command("replay")
def track_replay(
    detections: Annotated[
        Path,
        typer.Argument(exists=True, dir_okay=False, help="A recording of `track eval --record`."),
    ],
    json_out: Annotated[Path, typer.Option("--json", help="Write the figures here.")],
    drop_fraction: DropOption = 0.3,
    tracker: TrackerOption = None,
) -> None:
    """Track a recording's detections again, with other tracker settings: the figures of
    `track eval` in a minute or two, without rendering or detecting."""
    from skydodge.perception.recording import Recording
    from skydodge.perception.track_eval import replay_tracking

    recording = Recording.load(detections)
    method, tracking = recording.meta["method"], tracker_config(tracker)
    results = provenance(method, tracking) | replay_tracking(
        recording, tracking, drop_fraction, progress=True
    )
    atomic_write_text(json_out, json.dumps(results, indent=2))
    print_tracking(results, f"skydodge track replay — {results['suite']}, {method}")
    console.print(f"wrote {json_out}")


def print_tracking(results: dict, title: str) -> None:
    """The figures of every intruder kind beside the overall ones, a row per figure."""
    from rich.table import Table

    by_kind = results.get("by_kind", {})
    table = Table("", "all", *by_kind, title=title)
    columns = [results, *by_kind.values()]
    for key, value in results.items():
        if not isinstance(value, dict | str):
            table.add_row(key, *(_cell(column.get(key)) for column in columns))
    console.print(table)


def _cell(value: float | int | None) -> str:
    return "-" if value is None else f"{value:.3f}" if isinstance(value, float) else str(value)


def draw_tracking(frame, saliency: np.ndarray, observer, path: list) -> np.ndarray:
    """The 2× overlay view (``envs/overlay.py``) of a frame (a ``track_eval.Frame``) with the
    observer's (a ``TrackedObserver``) candidates, chosen blob and track drawn on it."""
    import cv2

    from skydodge.envs.overlay import draw_overlay
    from skydodge.geometry import uv_to_pixel
    from skydodge.perception.track_eval import HORIZON_S

    scale = 2
    saliency = np.clip(saliency, 0, 1)
    heat = cv2.applyColorMap((saliency * 255).astype(np.uint8), cv2.COLORMAP_HOT)
    weight = 0.7 * np.clip((saliency - 0.2) / 0.8, 0, 1)[..., None]  # faint response untinted
    tinted = (frame.image * (1 - weight) + heat[..., ::-1] * weight).astype(np.uint8)
    canvas = draw_overlay(tinted, frame.truth, frame.info, path, scale)
    width, height = observer.width, observer.height

    def at(uv) -> tuple[int, int]:
        column, row = (uv_to_pixel(np.asarray(uv), width, height) + 0.5) * scale
        return int(column), int(row)

    extraction = observer.extractions[0]
    for candidate in extraction.candidates:
        cv2.circle(canvas, at((candidate.u, candidate.v)), 6, CANDIDATE, 1, cv2.LINE_AA)
    if extraction.chosen is not None:
        centre = at((extraction.chosen.u, extraction.chosen.v))
        cv2.drawMarker(canvas, centre, CHOSEN, cv2.MARKER_SQUARE, 14, 1, cv2.LINE_AA)
    tracker = observer.tracker
    lines = [extraction.problem] if extraction.problem else []
    if tracker.confirmed[0]:
        mean, covariance = tracker.image_state()
        x, covariance = mean[0], covariance[0, :2, :2]
        values, vectors = np.linalg.eigh(covariance)
        axes = tuple(int(2 * scale * np.sqrt(max(value, 0.0))) + 1 for value in values)
        angle = float(np.degrees(np.arctan2(vectors[1, 0], vectors[0, 0])))
        cv2.ellipse(canvas, at(x[:2]), axes, angle, 0, 360, TRACK, 1, cv2.LINE_AA)
        points = np.array([at(x[:2])] + [at(uv) for uv in observer.trajectory(HORIZON_S)[0]])
        cv2.polylines(canvas, [points.astype(np.int32)], False, TRACK, 1, cv2.LINE_AA)
        ttc = tracker.time_to_collision()
        state = "closing" if ttc.closing[0] else "receding" if ttc.receding[0] else "steady"
        tau = f"{ttc.tau[0]:.1f} +- {ttc.tau_std[0]:.1f} s" if np.isfinite(ttc.tau[0]) else "-"
        coast = f"   coasting {tracker.misses[0]}" if tracker.misses[0] else ""
        lines.append(f"track {tracker.track_id[0]}  tau {tau}  {state}{coast}")
        true_tau = f"{frame.ttc_true_s:.1f} s" if np.isfinite(frame.ttc_true_s) else "-"
        lines.append(f"true tau {true_tau}")
    else:
        lines.append("no track")
    for i, line in enumerate(lines):
        y = canvas.shape[0] - 10 - 16 * (len(lines) - 1 - i)
        cv2.putText(canvas, line, (6, y), cv2.FONT_HERSHEY_SIMPLEX, 0.42, TRACK, 1, cv2.LINE_AA)
    return canvas
