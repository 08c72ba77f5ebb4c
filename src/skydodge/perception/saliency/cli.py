"""``skydodge data`` (render datasets) and ``skydodge detector`` (evaluate, predict).

Heavy imports (the simulator, OpenCV, pysodmetrics, matplotlib) happen inside the commands, so
that ``skydodge --help`` stays fast.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import track
from rich.table import Table

from skydodge.config import atomic_write_bytes, atomic_write_text
from skydodge.perception import PerceptionError

data_app = typer.Typer(no_args_is_help=True, help="Saliency datasets: render them from encounters.")
detector_app = typer.Typer(no_args_is_help=True, help="Obstacle detectors: evaluate and run them.")
console = Console()

MethodOption = Annotated[
    list[str],
    typer.Option("--method", help="cnn, u2netp, sr, fg, ft or tophat (repeat to compare)."),
]
WeightsOption = Annotated[
    Path | None,
    typer.Option(help="Weights (.pt or .onnx) of a learned detector; default: the shipped ones."),
]
ManyWeightsOption = Annotated[
    list[Path] | None,
    typer.Option(
        "--weights",
        help="Weights of the learned methods, in the order of their --method (default: shipped).",
    ),
]


@data_app.command("generate")
def data_generate(
    out: Annotated[
        Path, typer.Option(help="Dataset folder to create (Image/, Mask/, meta.jsonl).")
    ],
    count: Annotated[int, typer.Option(min=1, help="Number of frames.")] = 1000,
    seed: Annotated[int, typer.Option(min=0, help="The same seed, the same dataset.")] = 0,
    preset: Annotated[
        list[str] | None,
        typer.Option(
            help="Lighting presets to draw from (repeat; default all): clear, hazy, "
            "overcast, low_sun, dusk."
        ),
    ] = None,
    looks: Annotated[
        int, typer.Option(min=1, help="Renderers (preset, weather, sensor), each ~1 s to build.")
    ] = 12,
    sceneries: Annotated[
        int,
        typer.Option(min=1, help="Distinct ground and cloud textures, shared out over the looks."),
    ] = 4,
    empty_fraction: Annotated[
        float, typer.Option(min=0.0, max=1.0, help="Share of frames without an obstacle.")
    ] = 0.15,
) -> None:
    """Render random encounter frames with exact masks into the salient-object layout."""
    from skydodge.perception.saliency.data import generate_dataset

    generate_dataset(
        out, count, seed, preset, looks, empty_fraction, progress=True, sceneries=sceneries
    )
    console.print(f"wrote {count} frames to {out}")


@detector_app.command("eval")
def detector_eval(
    data: Annotated[Path, typer.Option(help="Dataset folder (Image/ and Mask/, any SOD layout).")],
    method: MethodOption,
    json_out: Annotated[Path, typer.Option("--json", help="Write the results here.")],
    weights: ManyWeightsOption = None,
    plot: Annotated[
        Path | None, typer.Option(help="Precision–recall and F-measure curves (.png).")
    ] = None,
    limit: Annotated[int | None, typer.Option(min=1, help="Only the first N frames.")] = None,
    markdown: Annotated[
        Path | None, typer.Option(help="Also write the table of every method here (.md).")
    ] = None,
) -> None:
    """Score detectors on a dataset: SOD metrics and detection metrics, overall and by size.

    The JSON holds one object per method (a list of them for several methods). With several,
    each after the first also holds ``paired_with_first``: which targets it and the first find
    (``metrics.paired_detections``), the comparison that tells two close models apart.
    """
    from skydodge.perception.saliency.data import SaliencyDataset
    from skydodge.perception.saliency.metrics import SaliencyEvaluator, paired_detections

    dataset = SaliencyDataset(data)
    detectors = _detectors(method, weights or [])
    frames = range(min(limit or len(dataset), len(dataset)))
    evaluators = [SaliencyEvaluator(d.size_calibration) for d in detectors]
    for index in track(frames, description=f"evaluating on {data}", transient=True):
        sample = dataset[index]
        for detector, evaluator in zip(detectors, evaluators, strict=True):
            above = (sample.meta or {}).get("above_horizon")
            evaluator.step(detector.predict(sample.image), sample.mask, above)
    results = [e.results(d.name) for d, e in zip(detectors, evaluators, strict=True)]
    for evaluator, result in zip(evaluators[1:], results[1:], strict=True):
        result["paired_with_first"] = paired_detections(evaluators[0].scores, evaluator.scores)
    payload = results[0] if len(results) == 1 else results
    atomic_write_text(json_out, json.dumps(payload, indent=1))
    print_results(results, f"{data} ({len(frames)} frames)")
    print_paired(results)
    write_comparison(results, plot, markdown)
    console.print(f"wrote {json_out}")


@detector_app.command("predict")
def detector_predict(
    input: Annotated[Path, typer.Option("--input", help="An image file or a folder of images.")],
    out: Annotated[Path, typer.Option(help="Folder for the saliency maps (8-bit PNG, same stem).")],
    method: Annotated[str, typer.Option(help="cnn, u2netp, sr, fg, ft or tophat.")] = "tophat",
    weights: WeightsOption = None,
) -> None:
    """Run a detector on your own images (any size, RGB or greyscale)."""
    import numpy as np

    from skydodge.perception.saliency import make_method
    from skydodge.perception.saliency.data import IMAGE_SUFFIXES, read_image, write_png

    detector = make_method(method, weights)
    if input.is_dir():
        paths = sorted(p for p in input.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    elif input.is_file():
        paths = [input]
    else:
        raise PerceptionError(f"input not found: {input}")
    if not paths:
        raise PerceptionError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in {input}")
    for path in track(paths, description=f"{method} saliency", transient=True):
        saliency = detector.predict(read_image(path))
        write_png(out / f"{path.stem}.png", np.round(saliency * 255).astype(np.uint8))
    console.print(f"wrote {len(paths)} saliency maps to {out}")


@detector_app.command("compare")
def detector_compare(
    results: Annotated[
        list[Path], typer.Option("--results", help="JSON files of `detector eval` (repeat).")
    ],
    plot: Annotated[Path | None, typer.Option(help="Precision–recall and F curves (.png).")] = None,
    markdown: Annotated[Path | None, typer.Option(help="The table of every method (.md).")] = None,
) -> None:
    """One table and one figure from several `detector eval` runs on the same dataset."""
    methods = []
    for path in results:
        try:
            payload = json.loads(path.read_text())
        except (OSError, ValueError) as error:
            raise PerceptionError(f"cannot read results {path}: {error}") from None
        methods += payload if isinstance(payload, list) else [payload]
    counts = {json.dumps({b: g["frames"] for b, g in m["by_size"].items()}) for m in methods}
    if len(counts) > 1:
        raise PerceptionError("these results come from different datasets (frame counts differ)")
    print_results(methods, "the same dataset")
    write_comparison(methods, plot, markdown)


def write_comparison(results: list[dict], plot: Path | None, markdown: Path | None) -> None:
    """The PR/F figure and the Markdown table of several methods' results, where asked."""
    if plot:
        plot_curves(results, plot)
        console.print(f"wrote {plot}")
    if markdown:
        atomic_write_text(markdown, markdown_table(results))
        console.print(f"wrote {markdown}")


def _detectors(methods: list[str], weights: list[Path]):
    """Each method, the learned ones taking ``weights`` in order (the shipped ones after)."""
    from skydodge.perception.saliency import LEARNED, make_method

    learned = [name for name in methods if name in LEARNED]
    if len(weights) > len(learned):
        raise PerceptionError(
            f"{len(weights)} --weights for {len(learned)} learned methods ({', '.join(learned)})"
        )
    queue = list(weights)
    return [make_method(n, queue.pop(0) if n in LEARNED and queue else None) for n in methods]


@detector_app.command("train")
def detector_train(
    data: Annotated[Path, typer.Option(help="Training dataset (any SOD layout).")],
    out: Annotated[
        Path, typer.Option(help="Weights file to write (.pt); OUT.ckpt, OUT.csv beside.")
    ],
    val: Annotated[
        Path | None, typer.Option(help="Validation dataset (default: frames held out of --data).")
    ] = None,
    architecture: Annotated[str, typer.Option(help="cnn or u2netp.")] = "cnn",
    epochs: Annotated[int, typer.Option(min=1)] = 10,
    steps_per_epoch: Annotated[int, typer.Option(min=1)] = 100,
    batch_size: Annotated[int, typer.Option(min=1)] = 16,
    crop_size: Annotated[int, typer.Option(min=32, help="Square crops, a multiple of 32.")] = 128,
    learning_rate: Annotated[float, typer.Option(min=0.0)] = 2e-3,
    hard_negatives: Annotated[
        float,
        typer.Option(min=0.0, help="Share of each crop's background mined as hard negatives."),
    ] = 0.005,
    hard_negatives_from: Annotated[
        float, typer.Option(min=0.0, max=1.0, help="Share of the run before hard negatives start.")
    ] = 0.3,
    hard_frames: Annotated[
        float,
        typer.Option(
            min=0.0, max=1.0, help="Share of each batch drawn in proportion to its frame's loss."
        ),
    ] = 0.0,
    camera: Annotated[
        str, typer.Option(help="The random camera's ranges: standard or mild (augment.py).")
    ] = "standard",
    seed: Annotated[int, typer.Option(min=0)] = 0,
    init: Annotated[
        Path | None,
        typer.Option(help="Start from these weights (.pt) instead of random ones: fine-tuning."),
    ] = None,
    resume: Annotated[bool, typer.Option(help="Continue from OUT.ckpt.")] = False,
    threads: Annotated[
        int, typer.Option(min=0, help="CPU threads for PyTorch (0: its default, all cores).")
    ] = 0,
    config: Annotated[
        Path | None, typer.Option(help="A TOML training configuration (overrides the options).")
    ] = None,
) -> None:
    """Train a saliency network (uses a CUDA GPU when there is one); resumable."""
    from skydodge.config import load_toml, validate
    from skydodge.perception.saliency.train import TrainConfig, train

    if config is not None:
        settings = load_toml(TrainConfig, config)
    else:
        settings = validate(
            TrainConfig,
            {
                "architecture": architecture,
                "epochs": epochs,
                "steps_per_epoch": steps_per_epoch,
                "batch_size": batch_size,
                "crop_size": crop_size,
                "learning_rate": learning_rate,
                "hard_negatives": hard_negatives,
                "hard_negatives_from": hard_negatives_from,
                "hard_frames": hard_frames,
                "camera": camera,
                "seed": seed,
            },
            "detector train options",
        )
    history = train(data, out, settings, val, resume, threads=threads, init=init)
    console.print(f"wrote {out} after {len(history)} epochs (log {out}.csv)")
    from skydodge.perception.saliency.size import calibration_path

    if calibration_path(out).is_file():  # fitted for the weights this run replaced
        console.print(
            f"[yellow]{calibration_path(out)} is now stale: refit it with `skydodge detector "
            f"calibrate --data {data} --weights {out}`[/yellow]"
        )


@detector_app.command("calibrate")
def detector_calibrate(
    data: Annotated[Path, typer.Option(help="The detector's training dataset (never a test set).")],
    method: Annotated[str, typer.Option(help="cnn or u2netp.")] = "cnn",
    weights: Annotated[
        Path | None, typer.Option(help="Weights (.pt) to calibrate; default: the shipped ones.")
    ] = None,
    limit: Annotated[int | None, typer.Option(min=1, help="Only the first N frames.")] = None,
) -> None:
    """Fit what a learned detector's blob sizes mean (``saliency/size.py``) and write it
    beside its weights (NAME.size.json), where every use of the detector finds it."""
    import numpy as np

    from skydodge.config import file_sha256
    from skydodge.perception.saliency import LEARNED
    from skydodge.perception.saliency.data import SaliencyDataset
    from skydodge.perception.saliency.infer import LearnedSaliency
    from skydodge.perception.saliency.size import (
        calibration_path,
        fit_size_calibration,
        size_pairs,
    )
    from skydodge.shipped import shipped

    if method not in LEARNED:
        raise PerceptionError(f"only learned detectors ({', '.join(LEARNED)}) are calibrated")
    weights = weights or shipped(f"detector_{method}.pt")
    if weights.suffix != ".pt" or not weights.is_file():
        raise PerceptionError(f"--weights must be an existing .pt file, got {weights}")
    dataset = SaliencyDataset(data)
    frames = range(min(limit or len(dataset), len(dataset)))
    detector = LearnedSaliency(method, weights, calibrated=False)
    samples = (dataset[i] for i in track(frames, description="measuring sizes", transient=True))
    blobs, targets = size_pairs(detector, samples)
    calibration = fit_size_calibration(blobs, targets, file_sha256(weights))
    out = calibration_path(weights)
    calibration.save(out)
    table = Table("blob pixels", "target pixels", title=f"{method}: size calibration")
    knots = zip(calibration.blob_log_pixels, calibration.target_log_pixels, strict=True)
    for blob, target in knots:
        table.add_row(f"{np.exp(blob):.1f}", f"{np.exp(target):.1f}")
    console.print(table)
    console.print(f"wrote {out} ({calibration.pairs} detected targets of {len(frames)} frames)")


@detector_app.command("export")
def detector_export(
    weights: Annotated[Path, typer.Option(help="Weights file (.pt) to export.")],
    out: Annotated[Path | None, typer.Option(help="ONNX file (default: beside, .onnx).")] = None,
) -> None:
    """Export a trained network to ONNX (what ONNX Runtime runs by default on a CPU)."""
    from skydodge.perception.saliency.infer import export_onnx

    out = out or weights.with_suffix(".onnx")
    export_onnx(weights, out)
    console.print(f"wrote {out}")


METRICS = ("maxF", "meanF", "adpF", "MAE", "Sm", "Em", "Pd", "FA_per_image")
METRICS += ("centroid_err_px", "O_rel_err")


def markdown_table(results: list[dict]) -> str:
    """Every method (rows) by every metric overall, then max-F and Pd per size band and the
    false alarms on frames without an obstacle."""
    from skydodge.perception.saliency.metrics import SIZE_BANDS

    banded = [(key, band) for key in ("maxF", "Pd") for band in SIZE_BANDS]
    banded.append(("FA_per_image", "none"))
    header = ["method", *METRICS, *(f"{key} ({band})" for key, band in banded)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for result in results:
        cells = [_cell(result.get(key)) for key in METRICS]
        cells += [_cell(result["by_size"][band].get(key)) for key, band in banded]
        lines.append(f"| {result['method']} | " + " | ".join(cells) + " |")
    counts = ", ".join(f"{b}: {g['frames']}" for b, g in results[0]["by_size"].items())
    return "\n".join(lines) + f"\n\nFrames per size band (target pixels): {counts}.\n"


def print_results(results: list[dict], title: str) -> None:
    """One table per method: the metrics down, overall and each size band across."""
    keys = METRICS
    for result in results:
        groups = {"all": result, **result["by_size"]}
        table = Table(title=f"{result['method']} on {title}")
        table.add_column("metric")
        for name, group in groups.items():
            table.add_column(f"{name} ({group['frames']})", justify="right")
        for key in keys:
            cells = [_cell(group.get(key)) for group in groups.values()]
            table.add_row(key, *cells)
        console.print(table)


def print_paired(results: list[dict]) -> None:
    """Each method after the first against the first, target by target."""
    if len(results) < 2:
        return
    first = f"1 ({results[0]['method']})"
    table = Table(title=f"targets found, each method against method {first}")
    for column in ("method", "targets", "both", f"only {first}", "only this", "neither", "p"):
        table.add_column(column, justify="left" if column == "method" else "right")
    for number, result in enumerate(results[1:], start=2):
        for group, counts in result["paired_with_first"].items():
            table.add_row(
                f"{number} ({result['method']}), {group}",
                *(str(counts[key]) for key in ("targets", "both", "only_first", "only_other")),
                str(counts["neither"]),
                f"{counts['p_value']:.3g}",
            )
    console.print(table)


def _cell(value: float | None) -> str:
    return "–" if value is None else f"{value:.3f}"


def plot_curves(results: list[dict], path: Path) -> None:
    """Precision–recall curves and F-measure against threshold, every method on one figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (pr, fm) = plt.subplots(1, 2, figsize=(10, 4.2))
    for result in results:
        curves = result["curves"]
        pr.plot(curves["recall"], curves["precision"], label=result["method"])
        thresholds = [i / 255 for i in range(len(curves["F"]))]
        best = f" (max {result['maxF']:.3f})" if result["maxF"] is not None else ""
        fm.plot(thresholds, curves["F"], label=result["method"] + best)
    pr.set(xlabel="recall", ylabel="precision", xlim=(0, 1), ylim=(0, 1), title="precision–recall")
    fm.set(xlabel="threshold", ylabel="F (β² = 0.3)", xlim=(0, 1), ylim=(0, 1), title="F-measure")
    for axes in (pr, fm):
        axes.grid(alpha=0.3)
        axes.legend()
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=120)
    plt.close(figure)
    atomic_write_bytes(path, buffer.getvalue())
