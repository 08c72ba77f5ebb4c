"""Why the track is not held: the detector gave nothing on the target, or the tracker lost it.

Run as ``uv run python scripts/track_misses.py data/recordings/validation_cnn4.npz`` on a
recording of ``skydodge track eval --record`` (the figures in
``docs/results/tracking/NOTES.md``).

``track held`` counts the frames in which the target covers at least 4 pixels and a confirmed
track's centre lies on it (``perception/track_eval.py``). Replaying the recording with the
default tracker, each frame that is not held falls in one of three classes: no candidate blob
on the target at all (the detector's miss, which no tracker can hold), a candidate on it but
no confirmed track yet (initiation), or a candidate on it while the confirmed track is
elsewhere (the tracker followed something else, or its centre lags the target). The first
class bounds what any tracker could hold on these detections. Counted per target size band
(``<10`` holds the targets of 4–9 px here) and per intruder kind.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np

from skydodge.config import validate
from skydodge.envs.avoid import EnvConfig
from skydodge.perception.recording import Recording
from skydodge.perception.saliency.metrics import SIZE_BANDS, size_band
from skydodge.perception.track_eval import MIN_PIXELS, make_observer, on_target
from skydodge.perception.tracker import TrackerConfig

CLASSES = (
    "held",
    "no candidate on the target",
    "on it, no confirmed track",
    "on it, track elsewhere",
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path)
    args = parser.parse_args()

    recording = Recording.load(args.recording)
    config = validate(EnvConfig, recording.meta["env_config"], f"{args.recording} (env_config)")
    counts: Counter = Counter()
    for encounter in recording.encounters:
        observer = make_observer(config, TrackerConfig())  # sizes are recorded calibrated
        shape = (observer.height, observer.width)
        for truth, found in encounter.detections:
            attitude = ([truth.roll], [truth.heading_offset], [truth.pitch])
            observer.observe_candidates([found], *attitude)
            if truth.pixels < MIN_PIXELS:
                continue
            tracker = observer.tracker
            confirmed = bool(tracker.confirmed[0])
            centre = tracker.image_state()[0][0, :2]
            candidates = found if isinstance(found, list) else []
            if confirmed and on_target(centre, truth.bbox, shape):
                kind = CLASSES[0]
            elif not any(on_target(np.array([c.u, c.v]), truth.bbox, shape) for c in candidates):
                kind = CLASSES[1]
            else:
                kind = CLASSES[3] if confirmed else CLASSES[2]
            counts[kind, size_band(truth.pixels), encounter.kind] += 1

    total = sum(counts.values())
    print(f"{args.recording}: {total} frames with a target of >= {MIN_PIXELS} px")
    print(f"  {'':28}{'all':>8}" + "".join(f"{b:>9}" for b in SIZE_BANDS) + "  by intruder kind")
    kinds = sorted({kind for _, _, kind in counts})
    for name in CLASSES:
        share = sum(v for (c, _, _), v in counts.items() if c == name) / total
        per_band = [
            sum(v for (c, b, _), v in counts.items() if (c, b) == (name, x)) for x in SIZE_BANDS
        ]
        per_kind = [sum(v for (c, _, k), v in counts.items() if (c, k) == (name, x)) for x in kinds]
        print(
            f"  {name:<28}{share:8.3f}"
            + "".join(f"{n:9d}" for n in per_band)
            + "  "
            + ", ".join(f"{k} {n}" for k, n in zip(kinds, per_kind, strict=True))
        )


if __name__ == "__main__":
    main()
