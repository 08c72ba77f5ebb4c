"""What the detector diagnosis scripts share: their common arguments, the targets they walk, and
the figures they print.

``detector_misses.py`` and ``context_probe.py`` both look at a dataset's targets of one size
band whose box is clear of the margin (a target cut by the frame's edge is a different
question), in the dataset's order. ``confirmation_sweep.py`` and ``camera_stress.py`` score
several detectors frame by frame and print, for each, the three figures the model card's
selection rule weighs: Pd on targets of ≥ 10 px, Pd on the 10–100 px targets below the horizon
(where the detector fails), and false alarms per frame.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from skydodge.perception.saliency.data import SaliencyDataset, Sample
from skydodge.perception.saliency.metrics import (
    BANDS_FROM_10PX,
    SIZE_BANDS,
    FrameScore,
    Truth,
    clear_of_margin,
)


def add_detector_arguments(parser: argparse.ArgumentParser) -> None:
    """The dataset, the detector and the size band to look at."""
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--method", default="cnn")
    parser.add_argument("--weights", type=Path, default=None, help="default: the shipped ones")
    parser.add_argument("--band", default="10-100", choices=list(SIZE_BANDS))


def band_targets(
    dataset: SaliencyDataset, band: str, limit: int | None = None, above: bool | None = None
) -> Iterator[tuple[Sample, Truth]]:
    """Each frame among the first ``limit`` whose target is of ``band`` and clear of the
    margin, with its truth; with ``above`` set, only targets on that side of the horizon (read
    from ``meta.jsonl`` before the frame is, so the others cost nothing)."""
    for index in range(min(len(dataset), limit or len(dataset))):
        if above is not None:
            meta = dataset.meta.get(dataset.stems[index])
            if meta is None:
                raise SystemExit(f"{dataset.root} has no meta.jsonl line to tell the horizon by")
            if meta["above_horizon"] != above:
                continue
        sample = dataset[index]
        truth = Truth.of(sample.mask)
        if (
            truth is not None
            and truth.band == band
            and clear_of_margin(truth.box, sample.mask.shape)
        ):
            yield sample, truth


def parse_comparison(description: str) -> tuple[argparse.Namespace, SaliencyDataset, range]:
    """The comparison scripts' arguments (the dataset and the detectors to score on it, one
    ``--weights`` each), their dataset, and the indices of the frames to score (the first
    ``--limit``)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--method", default="cnn")
    parser.add_argument("--weights", type=Path, action="append", help="repeat (default: shipped)")
    parser.add_argument("--limit", type=int, default=None, help="only the first N frames")
    args = parser.parse_args()
    dataset = SaliencyDataset(args.data)
    return args, dataset, range(min(len(dataset), args.limit or len(dataset)))


def tally(score: FrameScore, meta: dict | None) -> tuple[bool, bool, bool, int]:
    """One scored frame as (its target is of ≥ 10 px, it is of 10–100 px below the horizon,
    it was detected, false alarms): what ``rates`` adds up."""
    ground = score.band == "10-100" and (meta or {}).get("above_horizon") is False
    return score.band in BANDS_FROM_10PX, ground, score.detected, score.false_alarms


def rates(tallies: np.ndarray) -> tuple[float, float, float]:
    """Pd on targets of ≥ 10 px, Pd on 10–100 px below the horizon and false alarms per frame
    of (frames, 4) ``tally`` rows."""
    big, ground, detected, alarms = np.asarray(tallies, float).T
    return (
        (detected * big).sum() / max(big.sum(), 1),
        (detected * ground).sum() / max(ground.sum(), 1),
        alarms.mean(),
    )
