"""Show the targets a detector misses: a grid of enlarged crops, each beside its exact mask.

Run as ``uv run python scripts/detector_misses.py --data data/sal-train --limit 2000 --out
docs/detector_misses.png`` (the figure in ``models/detector_cnn.md``).

A missed-target count says how often a detector fails, not why. Seeing the misses does: a
target that is invisible in the frame is beyond any detector, one that stands out is the
detector's to find. The script walks a dataset in order and takes the first ``--count``
targets of the chosen size band and side of the horizon that the detection rule misses
(``perception/saliency/metrics.py``: the strongest blob's centroid inside the target's box
grown by 3 px), whose box is clear of the margin. Each tile is a 48×48 crop round the target,
enlarged 4×, left as it is and right with the mask's outline in red, captioned with the frame's
stem, the intruder, its range and the map's highest saliency inside the mask.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
from gallery import draw_caption, write_grid  # scripts/, on the path when run as a script
from targets import add_detector_arguments, band_targets

from skydodge.perception.saliency import make_method
from skydodge.perception.saliency.data import SaliencyDataset
from skydodge.perception.saliency.metrics import Truth, detecting_blob, find_blobs

HALF = 24  # half the crop's side, px
ZOOM = 4


def tile(image: np.ndarray, mask: np.ndarray, truth: Truth, caption: str) -> np.ndarray:
    """The crop round the target, enlarged, as it is and with the mask's outline (BGR)."""
    pad = [(HALF, HALF), (HALF, HALF)]
    image = np.pad(image, [*pad, (0, 0)])
    mask = np.pad(mask.astype(np.uint8), pad)
    cx, cy = int(truth.x), int(truth.y)  # the padding moves the crop's corner by HALF
    crop = image[cy : cy + 2 * HALF, cx : cx + 2 * HALF]
    crop_mask = mask[cy : cy + 2 * HALF, cx : cx + 2 * HALF]

    def zoom(a):
        return cv2.resize(a, None, fx=ZOOM, fy=ZOOM, interpolation=cv2.INTER_NEAREST)

    plain = cv2.cvtColor(zoom(crop), cv2.COLOR_RGB2BGR)
    outlined = plain.copy()
    contours, _ = cv2.findContours(zoom(crop_mask), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(outlined, contours, -1, (0, 0, 255), 1)
    pair = np.hstack([plain, outlined])
    draw_caption(pair, caption)
    return pair


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_detector_arguments(parser)
    parser.add_argument("--horizon", default="below", choices=["below", "above", "any"])
    parser.add_argument("--limit", type=int, default=None, help="look at the first N frames")
    parser.add_argument("--count", type=int, default=12)
    parser.add_argument("--columns", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("docs/detector_misses.png"))
    args = parser.parse_args()

    dataset = SaliencyDataset(args.data)
    method = make_method(args.method, args.weights)
    above = None if args.horizon == "any" else args.horizon == "above"
    tiles, looked = [], 0
    for sample, truth in band_targets(dataset, args.band, args.limit, above):
        looked += 1
        saliency = method.predict(sample.image)
        if detecting_blob(find_blobs(saliency), truth) is not None:
            continue
        meta = sample.meta
        kind = meta["intruder"] if meta else ""
        distance = f"{meta['range_m']:.0f} m" if meta else ""
        peak = float(saliency[sample.mask].max())
        caption = f"{sample.stem} {kind} {distance} O={truth.pixels} peak {peak:.0e}"
        tiles.append(tile(sample.image, sample.mask, truth, caption))
        if len(tiles) == args.count:
            break
    if not tiles:
        raise SystemExit(f"no missed {args.band} px target in the {looked} looked at")
    write_grid(tiles, args.columns, args.out)
    print(f"wrote {args.out}: the first {len(tiles)} misses, among {looked} targets")


if __name__ == "__main__":
    main()
