"""What the detector diagnosis scripts share: their common arguments and the targets they walk.

``detector_misses.py`` and ``context_probe.py`` both look at a dataset's targets of one size
band whose box is clear of the margin (a target cut by the frame's edge is a different
question), in the dataset's order.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

from skydodge.perception.saliency.data import SaliencyDataset, Sample
from skydodge.perception.saliency.metrics import SIZE_BANDS, Truth, clear_of_margin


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
