"""The obstacle's image state from a saliency map: candidate blobs, and which one is the obstacle.

1. *Blobs*: the map's blobs by the one blob rule of ``blobs.py`` (the rule the detection
   metrics score by, so that what the evaluation calls a detection is what the runtime sees).
2. *Candidates* are those blobs, each with its
   saliency-weighted centre ``(u, v)`` (DESIGN.md: u right, v down, from the image centre), its
   pixel count, the target size ``O`` it stands for (the count, or through the detector's size
   calibration, ``saliency/size.py``: a CNN draws a small target larger, and a mid-sized one
   smaller, than it is), and its peak and mean saliency. They are ordered strongest first:
   highest peak, then largest saliency mass.
3. *The obstacle.* With a track, among the candidates inside its gate (``d² ≤ threshold`` of
   the centre, with the innovation covariance of the centre), so that a strong clutter blob
   far from the track cannot steal it, the one nearest to the track's predicted measurement
   ``(u, v, ln O)`` in the Mahalanobis sense. The size counts because a target breaks up at
   the threshold: a long, thin aircraft becomes its body and a few one-pixel fragments along
   its wings, and a fragment that happens to lie nearer the predicted centre is not the
   target, as its size says. Without a track, the strongest candidate.
4. *Blobs at the border are partial measurements.* A blob that touches the image's left or
   right margin is cut there: its pixel count ``O`` is the visible part's, which shrinks as the
   target leaves, and its centre ``u`` is the visible part's, up to about half the target's
   size inside the whole target's centre, while its ``v`` (along the margin) is still good.
   Such a blob does not measure ``ln O`` (:meth:`Candidate.measured`: NaN), and its ``u`` is
   taken with the extra variance ``Gate.cut_variance`` (the tracker sets it from the
   predicted size, ``tracker.py``); likewise ``v`` for the top or bottom margin. Read as the
   target's, the shrinking size would be a receding target, and the centre held at the
   margin a stopping one; dropped altogether, the centre would let the track run off beyond
   the margin while the target is still half in view, which the visible part rules out.
5. *Re-acquisition.* A confirmed track whose gate holds no candidate, while full (uncut)
   candidates lie within the gate's ``reacquire_px`` of the predicted centre, takes the one of
   them nearest to its predicted measurement, as in step 3, flagged ``reacquired``; the
   tracker restarts its state there (``tracker.py``). Near the closest approach a target's
   bearing and size change fastest, the prediction lags it by a good part of its own size, and
   the innovation gate, sized by the filter's confidence, can reject the very target it
   follows; the radius therefore scales with the predicted size of the blob
   (``TrackerConfig.reacquire_sizes``), so clutter spots of a few pixels rarely fall inside
   the radius of a small, distant target's track.

A map that is empty, wrongly shaped, not floating point, or holds NaN or infinite values is not
used: :func:`find_candidates` gives the reason instead of candidates, and :func:`extract` (one
map, start to end) flags it (``problem``) and returns no obstacle, so the tracker coasts and a
flight loop carries on; the caller decides whether a flag is fatal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from skydodge.perception.blobs import label_blobs

if TYPE_CHECKING:
    from skydodge.perception.saliency.size import SizeCalibration


@dataclass(frozen=True)
class Candidate:
    """One blob in the method's image coordinates: centre ``(u, v)`` px, its pixel count
    ``pixels`` and the target size ``O`` it measures, ``size`` (None: the count; module doc,
    step 2); ``cut_u`` (``cut_v``): it touches the left or right (top or bottom) margin (step 4).
    """

    u: float
    v: float
    pixels: int
    peak: float
    mean: float
    cut_u: bool = False
    cut_v: bool = False
    size: float | None = None

    @property
    def cut(self) -> bool:
        """The blob touches a margin, so it is a partial measurement."""
        return self.cut_u or self.cut_v

    def measured(self) -> np.ndarray:
        """``(u, v, ln O)`` with NaN for what the blob does not measure (module doc, step 4)."""
        size = self.pixels if self.size is None else self.size
        return np.array([self.u, self.v, np.nan if self.cut else np.log(size)])


@dataclass(frozen=True)
class Gate:
    """Where a track expects its obstacle: the predicted measurement, ``(u, v)`` or
    ``(u, v, ln O)``, and its innovation covariance (2×2 or 3×3); a candidate is inside if the
    ``d²`` of its centre ``(u, v)`` alone is at most ``threshold``. Distances are over what a
    candidate measures, with ``cut_variance`` (px²) added to a coordinate across a margin that
    cuts it (module doc, step 4). ``reacquire_px``: the radius around the predicted centre
    within which a full candidate re-acquires the track when none is inside (step 5; 0:
    never)."""

    centre: np.ndarray
    covariance: np.ndarray
    threshold: float
    reacquire_px: float = 0.0
    cut_variance: float = 0.0

    def distances(self, candidates: list[Candidate]) -> np.ndarray:
        """Squared Mahalanobis distance of each candidate from the gate's centre, over every
        dimension of the gate."""
        return self._distances(candidates, len(self.centre))

    def inside(self, candidates: list[Candidate]) -> np.ndarray:
        """Which candidates' centres ``(u, v)`` lie inside the gate."""
        return self._distances(candidates, 2) <= self.threshold

    def _distances(self, candidates: list[Candidate], dims: int) -> np.ndarray:
        """``d²`` over the first ``dims`` dimensions of the gate, each candidate over those it
        measures (the marginal), a cut coordinate with ``cut_variance`` added."""
        distances = np.zeros(len(candidates))
        for i, candidate in enumerate(candidates):
            offset = candidate.measured()[:dims] - self.centre[:dims]
            covariance = self.covariance[:dims, :dims].copy()
            covariance[[0, 1], [0, 1]] += self.cut_variance * np.array(
                [candidate.cut_u, candidate.cut_v]
            )
            known = np.isfinite(offset)
            inverse = np.linalg.inv(covariance[np.ix_(known, known)])
            distances[i] = offset[known] @ inverse @ offset[known]
        return distances


@dataclass(frozen=True)
class Extraction:
    """What one map gave: every candidate (strongest first), the one chosen as the obstacle
    (None: no obstacle found, or the map was not used), for a map that was not used, why, and
    whether the chosen one re-acquires its track from outside the gate (module doc, step 5)."""

    candidates: list[Candidate]
    chosen: Candidate | None
    problem: str | None = None
    reacquired: bool = False


def check_map(saliency: object, shape: tuple[int, int]) -> str | None:
    """Why a saliency map cannot be used, naming the value at fault; None if it can."""
    if not isinstance(saliency, np.ndarray):
        return f"saliency map is a {type(saliency).__name__}, not a NumPy array"
    if saliency.size == 0:
        return f"saliency map is empty (shape {saliency.shape})"
    if saliency.shape != shape:
        return f"saliency map has shape {saliency.shape}, expected {shape}"
    if saliency.dtype not in (np.float32, np.float64):
        return f"saliency map has dtype {saliency.dtype}, expected float32 or float64"
    bad = int(np.count_nonzero(~np.isfinite(saliency)))
    if bad:
        return f"saliency map has {bad} NaN or infinite values"
    return None


def candidates_of(
    saliency: np.ndarray, calibration: SizeCalibration | None = None
) -> list[Candidate]:
    """The candidate blobs of a valid map (module doc, steps 1–2), strongest first, their
    sizes through the detector's ``calibration`` if it has one."""
    blobs = label_blobs(np.clip(saliency, 0.0, 1.0))
    height, width = saliency.shape
    sizes = blobs.pixels if calibration is None else calibration.target_pixels(blobs.pixels)
    return [
        Candidate(
            float(x - width / 2),
            float(y - height / 2),
            int(n),
            float(p),
            float(m / n),
            bool(cx),
            bool(cy),
            float(o),
        )
        for x, y, n, p, m, cx, cy, o in zip(
            blobs.x,
            blobs.y,
            blobs.pixels,
            blobs.peak,
            blobs.mass,
            blobs.cut_x,
            blobs.cut_y,
            sizes,
            strict=True,
        )
    ]


def choose(candidates: list[Candidate], gate: Gate | None) -> Candidate | None:
    """The obstacle among the candidates (module doc, step 3)."""
    if not candidates:
        return None
    if gate is None:
        return candidates[0]
    distances = np.where(gate.inside(candidates), gate.distances(candidates), np.inf)
    nearest = int(np.argmin(distances))
    return candidates[nearest] if np.isfinite(distances[nearest]) else None


def reacquire(candidates: list[Candidate], gate: Gate) -> Candidate | None:
    """Among the full candidates within ``gate.reacquire_px`` of its centre, the one nearest to
    the predicted measurement, as :func:`choose` (module doc, step 5); call it when
    :func:`choose` found none inside the gate."""
    offsets = np.array([[c.u, c.v] for c in candidates]) - gate.centre[:2]
    near = np.hypot(*offsets.T) <= gate.reacquire_px
    near &= ~np.array([c.cut for c in candidates])
    distances = np.where(near, gate.distances(candidates), np.inf)
    nearest = int(np.argmin(distances))
    return candidates[nearest] if np.isfinite(distances[nearest]) else None


def select(found: list[Candidate] | str, gate: Gate | None) -> Extraction:
    """The extraction of a map's candidates (module doc, steps 3–5); ``found`` is
    :func:`find_candidates`' answer: the candidates, or why the map is not used."""
    if isinstance(found, str):
        return Extraction([], None, found)
    chosen = choose(found, gate)
    if chosen is None and gate is not None and found:
        chosen = reacquire(found, gate)
        return Extraction(found, chosen, reacquired=chosen is not None)
    return Extraction(found, chosen)


def find_candidates(
    saliency: object, shape: tuple[int, int], calibration: SizeCalibration | None = None
) -> list[Candidate] | str:
    """The candidates of one map of the given ``(height, width)``, blob sizes through the
    detector's size ``calibration`` if any; or, for a map that cannot be used, why: flagged,
    not raised (module doc)."""
    problem = check_map(saliency, shape)
    return problem if problem is not None else candidates_of(saliency, calibration)


def extract(
    saliency: object,
    shape: tuple[int, int],
    gate: Gate | None = None,
    calibration: SizeCalibration | None = None,
) -> Extraction:
    """Candidates and the obstacle of one map (:func:`find_candidates`, then :func:`select`)."""
    return select(find_candidates(saliency, shape, calibration), gate)
