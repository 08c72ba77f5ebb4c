"""How much each detector loses when the frames come through a worse camera than the renderer's.

Run as ``uv run python scripts/camera_stress.py --data data/sal-val2 --weights A.onnx --weights
B.onnx`` (the figures in ``models/detector_cnn.md``).

The detector is trained through a random camera (``augment.py``) so that it does not depend on
the renderer's clean frames. A milder training camera finds more faint targets on clean frames;
what it may give up is the frames of a worse camera. No dataset here holds real footage, but
the worse camera can be applied on purpose: each frame is scored as rendered and after one
fixed degradation at a time (JPEG compression, sensor noise, low contrast, blur, and all of
them together), at and past the edges of the standard training camera's ranges. Each frame is
scored by ``detector eval``'s rule (``perception/saliency/metrics.py``). The noise is drawn
from a generator seeded by the frame's index, so every detector sees the same frames.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np
from targets import parse_comparison, rates, tally  # scripts/, on the path when run

from skydodge.perception.saliency import make_method
from skydodge.perception.saliency.metrics import score_frame

Degradation = Callable[[np.ndarray, np.random.Generator], np.ndarray]


def jpeg(quality: int) -> Degradation:
    def apply(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        _, encoded = cv2.imencode(".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
        return np.ascontiguousarray(cv2.imdecode(encoded, cv2.IMREAD_COLOR)[..., ::-1])

    return apply


def noise(sigma: float) -> Degradation:
    def apply(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        noisy = image / 255.0 + rng.normal(0.0, sigma, image.shape)
        return np.clip(noisy * 255.0 + 0.5, 0, 255).astype(np.uint8)

    return apply


def contrast(factor: float) -> Degradation:
    def apply(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        flat = (image / 255.0 - 0.5) * factor + 0.5
        return np.clip(flat * 255.0 + 0.5, 0, 255).astype(np.uint8)

    return apply


def blur(sigma: float) -> Degradation:
    def apply(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return cv2.GaussianBlur(image, (0, 0), sigma)

    return apply


def chain(*steps: Degradation) -> Degradation:
    def apply(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        for step in steps:
            image = step(image, rng)
        return image

    return apply


CAMERAS: dict[str, Degradation] = {
    "as rendered": lambda image, rng: image,
    "JPEG 50": jpeg(50),
    "JPEG 30": jpeg(30),
    "JPEG 15": jpeg(15),
    "noise 0.025": noise(0.025),
    "noise 0.04": noise(0.04),
    "contrast 0.7": contrast(0.7),
    "contrast 0.5": contrast(0.5),
    "blur 1.2 px": blur(1.2),
    "all: contrast 0.7, noise 0.025, JPEG 30": chain(contrast(0.7), noise(0.025), jpeg(30)),
}


def main() -> None:
    args, dataset, frames = parse_comparison(__doc__.splitlines()[0])
    methods = {
        str(w or "shipped " + args.method): make_method(args.method, w)
        for w in args.weights or [None]
    }
    tallies = np.zeros((len(CAMERAS), len(methods), len(frames), 4))  # ``tally`` rows
    for index in frames:
        sample = dataset[index]
        for c, degrade in enumerate(CAMERAS.values()):
            image = degrade(sample.image, np.random.default_rng(index))
            for m, method in enumerate(methods.values()):
                score = score_frame(method.predict(image), sample.mask)
                tallies[c, m, index] = tally(score, sample.meta)

    print(f"{args.data} ({len(frames)} frames): Pd (>= 10 px) / Pd (10-100 px below the horizon)")
    print("/ false alarms per frame, for each detector")
    for m, name in enumerate(methods):
        print(f"  [{m}] {name}")
    for c, camera in enumerate(CAMERAS):
        cells = [
            "{:.3f} / {:.3f} / {:.4f}".format(*rates(tallies[c, m])) for m in range(len(methods))
        ]
        print(f"  {camera:<42} " + "   ".join(cells))


if __name__ == "__main__":
    main()
