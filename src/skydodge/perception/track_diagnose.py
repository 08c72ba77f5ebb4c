"""Why the track is not held: the detector gave nothing on the target, or the tracker lost it
(``skydodge track misses``).

``track held`` counts the frames in which the target covers at least 4 pixels and a confirmed
track's centre lies on it (``track_eval.py``). :func:`track_misses` replays a recording of
``skydodge track eval --record`` with a tracker (the default one unless told), as ``track
replay`` does, and puts each such frame in one of four classes (:data:`CLASSES`): held; no
candidate blob on the target at all (the detector's miss, which no tracker can hold); a
candidate on it but no confirmed track yet (initiation); or a candidate on it while the
confirmed track is elsewhere (the tracker followed something else, or its centre lags the
target). The second class bounds what any tracker could hold on these detections. The frames
are counted per target size band (``<10`` holds the targets of 4–9 px here) and per intruder
kind. No frame is dropped: this is the tracker on every detection.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from skydodge.config import validate
from skydodge.envs.avoid import EnvConfig
from skydodge.perception.blobs import SIZE_BANDS, size_band
from skydodge.perception.recording import Recording
from skydodge.perception.track_eval import MIN_PIXELS, on_target
from skydodge.perception.tracked import TrackedObserver
from skydodge.perception.tracker import TrackerConfig

CLASSES = (
    "held",
    "no candidate on the target",
    "on it, no confirmed track",
    "on it, track elsewhere",
)


@dataclass
class TrackMisses:
    """:func:`track_misses`'s counts: frames by (class, size band, intruder kind)."""

    counts: Counter = field(default_factory=Counter)

    @property
    def total(self) -> int:
        """Frames with a target of at least :data:`MIN_PIXELS` px."""
        return sum(self.counts.values())

    def frames(self, kind: str, band: str | None = None, intruder: str | None = None) -> int:
        """Frames of class ``kind`` (one of :data:`CLASSES`), of ``band`` and ``intruder`` if
        given."""
        return sum(
            n
            for (c, b, k), n in self.counts.items()
            if c == kind and band in (None, b) and intruder in (None, k)
        )

    def share(self, kind: str) -> float | None:
        """The share of the frames in class ``kind``; None without frames."""
        return self.frames(kind) / self.total if self.total else None

    def lines(self, label: str) -> list[str]:
        """The counts as text: a row per class, its share of all frames, its frames per size
        band and per intruder kind; ``label`` names the recording."""
        lines = [f"{label}: {self.total} frames with a target of >= {MIN_PIXELS} px"]
        lines.append(
            f"  {'':28}{'all':>8}" + "".join(f"{b:>9}" for b in SIZE_BANDS) + "  by intruder kind"
        )
        kinds = sorted({kind for _, _, kind in self.counts})
        for name in CLASSES:
            share = self.share(name)
            per_band = [self.frames(name, band=b) for b in SIZE_BANDS]
            per_kind = [self.frames(name, intruder=k) for k in kinds]
            lines.append(
                f"  {name:<28}"
                + (f"{share:8.3f}" if share is not None else f"{'–':>8}")
                + "".join(f"{n:9d}" for n in per_band)
                + "  "
                + ", ".join(f"{k} {n}" for k, n in zip(kinds, per_kind, strict=True))
            )
        return lines


def track_misses(recording: Recording, tracker: TrackerConfig | None = None) -> TrackMisses:
    """Every frame of a target of at least :data:`MIN_PIXELS` px in ``recording``, put in its
    class of :data:`CLASSES` by replaying the detections with ``tracker`` (default settings
    without one; the recorded sizes are already calibrated) (module docstring)."""
    config = validate(EnvConfig, recording.meta["env_config"], f"{recording.source} (env_config)")
    counts: Counter = Counter()
    for encounter in recording.encounters:
        observer = TrackedObserver.for_env(config, tracker or TrackerConfig())
        shape = (observer.height, observer.width)
        for truth, found in encounter.detections:
            attitude = ([truth.roll], [truth.heading_offset], [truth.pitch])
            observer.observe_candidates([found], *attitude)
            if truth.pixels < MIN_PIXELS:
                continue
            tracked = observer.tracker
            confirmed = bool(tracked.confirmed[0])
            centre = tracked.image_state()[0][0, :2]
            candidates = found if isinstance(found, list) else []
            if confirmed and on_target(centre, truth.bbox, shape):
                kind = CLASSES[0]
            elif not any(on_target(np.array([c.u, c.v]), truth.bbox, shape) for c in candidates):
                kind = CLASSES[1]
            else:
                kind = CLASSES[3] if confirmed else CLASSES[2]
            counts[kind, size_band(truth.pixels), encounter.kind] += 1
    return TrackMisses(counts)
