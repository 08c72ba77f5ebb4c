"""Are a detector's misses a matter of context? Score each target on the whole frame and on
square crops centred on it.

Run as ``uv run python scripts/context_probe.py --data data/sal-val2`` (the figures in
``models/detector_cnn.md``).

A fully convolutional detector judges each pixel by what it sees around it. If a target it
misses on the whole frame is found on a crop round it, the surroundings (ground, haze, the
horizon) talk the network out of it, and the remedy lies in context: training crops closer to
the frames it runs on, or more capacity where context is read. If the crop does not bring it
back, the network does not see the target even alone, and the remedy lies at the target's own
scale. The crop centred on the target tells the network where to look, so this is a diagnosis,
not a detector.

For each target of the chosen size band whose box is clear of the margin, above and below
the horizon apart, the detection rule (``perception/saliency/metrics.py``: the strongest
blob's centroid inside the target's box grown by 3 px) is applied to the whole frame and to
each crop, the crop slid inside the frame where the target is near an edge.
"""

from __future__ import annotations

import argparse

import numpy as np
from targets import add_detector_arguments, band_targets  # scripts/, on the path when run

from skydodge.perception.saliency import make_method
from skydodge.perception.saliency.data import SaliencyDataset
from skydodge.perception.saliency.metrics import Truth, detecting_blob, find_blobs


def found_on_crop(method, image: np.ndarray, truth: Truth, size: int) -> bool:
    """Is the target detected on the ``size``×``size`` crop centred on it?"""
    height, width = image.shape[:2]
    x0 = int(np.clip(round(truth.x - size / 2), 0, width - size))
    y0 = int(np.clip(round(truth.y - size / 2), 0, height - size))
    bx0, by0, bx1, by1 = truth.box
    shifted = Truth(truth.pixels, (bx0 - x0, by0 - y0, bx1 - x0, by1 - y0), 0.0, 0.0)
    crop = image[y0 : y0 + size, x0 : x0 + size]
    return detecting_blob(find_blobs(method.predict(crop)), shifted) is not None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_detector_arguments(parser)
    parser.add_argument("--crop", type=int, action="append", help="crop sides (default 192 128 64)")
    args = parser.parse_args()
    crops = args.crop or [192, 128, 64]

    dataset = SaliencyDataset(args.data)
    method = make_method(args.method, args.weights)
    found: dict[bool, list[list[bool]]] = {True: [], False: []}  # above the horizon → rows
    for above in found:
        for sample, truth in band_targets(dataset, args.band, above=above):
            whole = detecting_blob(find_blobs(method.predict(sample.image)), truth) is not None
            crop_found = [found_on_crop(method, sample.image, truth, size) for size in crops]
            found[above].append([whole, *crop_found])

    print(
        f"{args.band} px targets of {args.data}, found on the whole frame and on crops round them"
    )
    for above, rows in found.items():
        table = np.array(rows, bool).reshape(-1, 1 + len(crops))
        missed = ~table[:, 0]
        recovered = ", ".join(
            f"{size}: {int((missed & table[:, 1 + i]).sum())}" for i, size in enumerate(crops)
        )
        print(
            f"{'above' if above else 'below'} the horizon: {len(table)} targets, "
            f"{int(table[:, 0].sum())} found on the whole frame; "
            f"of its {int(missed.sum())} misses, found on a crop of {recovered}"
        )


if __name__ == "__main__":
    main()
