"""Why a detector scores what it scores: the diagnoses behind the figures of the model card
(``models/detector_cnn.md``) and ``docs/detector.md``, as ``skydodge detector diagnose`` runs
them.

Every diagnosis scores frames by ``detector eval``'s rules (``metrics.py``: the strongest
blob's centroid inside the target's box grown by 3 px), so its figures are comparable with the
evaluation's:

- :func:`max_f_bound` (``bound``): how far max-F can rise on a dataset's size mix. max-F is
  read off one precision–recall curve averaged over every frame with an obstacle
  (``standard.py``), so each frame weighs the same whatever its target's size, and a test set
  that holds targets from the first pixel is mostly frames of targets under 10 px. The
  detector's own maps are scored, then the same frames with the maps of one or two size bands
  replaced by their exact masks: what max-F would be if the detector were perfect there and as
  it is elsewhere, which bounds what improving one band can buy. Then exact maps everywhere
  except that those of targets under 10 px are one pixel too wide all round (the mask dilated
  by a 3×3 square), and the detector's own max-F over the frames of targets of ≥ 10 px.
- :func:`find_misses` (``misses``): the first targets of a size band and side of the horizon
  that the detector misses, whose box is clear of the margin, for a grid of enlarged crops
  (:func:`misses_figure`). A missed-target count says how often a detector fails, not why;
  seeing the misses does: a target invisible in the frame is beyond any detector, one that
  stands out is the detector's to find.
- :func:`camera_stress` (``camera-stress``): what each detector loses when the frames come
  through a worse camera than the renderer's: each frame scored as rendered and after one
  fixed degradation at a time (:data:`CAMERAS`: JPEG, sensor noise, low contrast, blur, and
  all of them together), at and past the edges of the standard training camera's ranges
  (``augment.py``). The noise is drawn from a generator seeded by the frame's index, so every
  detector sees the same frames.
- :func:`size_check` (``sizes``): how well a learned detector's blob sizes follow the targets'
  true sizes, raw and through its size calibration (``size.py``). The tracker reads the
  approach off the growth of the blob (``τ = 2 / (d ln O/dt)``), so what matters is how
  ``ln O`` grows with the log of the true area: slope 1 is what the calibration is for.
- :func:`confirmation_sweep` (``sweep``): what the blob confirmation level
  (``perception/obstacle.py``, 0.95) trades, Pd against false alarms. Two detectors compared at
  one level can differ only in where they sit on the same trade; scored over a range of levels,
  one that separates targets from clutter better (more hits at every false-alarm rate) is told
  from one that only fires more readily.
- :func:`context_probe` (``context``): are the misses a matter of context? Each target scored
  on the whole frame and on square crops centred on it (slid inside the frame near an edge). A
  target missed on the whole frame but found on a crop is talked out of by its surroundings; one
  the crop does not bring back is not seen even alone. The crop tells the network where to
  look, so this is a diagnosis, not a detector.

The comparisons (``camera-stress``, ``sweep``) report for each detector the three figures the
model card's selection rule weighs (:class:`Rates`): Pd on targets of ≥ 10 px, Pd on the
10–100 px targets below the horizon (where the detector fails) and false alarms per frame.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import cv2
import numpy as np
from rich.progress import track

from skydodge.perception import PerceptionError
from skydodge.perception.blobs import SIZE_BANDS, Truth, clear_of_margin, detecting_blob, find_blobs
from skydodge.perception.saliency import SaliencyMethod
from skydodge.perception.saliency.data import SaliencyDataset, Sample
from skydodge.perception.saliency.metrics import BANDS_FROM_10PX, FrameScore, score_frame

if TYPE_CHECKING:
    from skydodge.perception.saliency.size import SizeCalibration


# ------------------------------------------------------------------------------ shared helpers
def as_dataset(data: Path | str | SaliencyDataset) -> SaliencyDataset:
    """A dataset, or the one in the folder ``data``."""
    return data if isinstance(data, SaliencyDataset) else SaliencyDataset(data)


def frame_range(dataset: SaliencyDataset, limit: int | None = None) -> range:
    """The indices of the first ``limit`` frames (all without a limit)."""
    return range(min(len(dataset), limit or len(dataset)))


def check_band(band: str) -> str:
    """``band`` if it is one of :data:`SIZE_BANDS`, else a :class:`PerceptionError`."""
    if band not in SIZE_BANDS:
        raise PerceptionError(f"unknown size band {band!r}; choose one of {', '.join(SIZE_BANDS)}")
    return band


def band_targets(
    dataset: SaliencyDataset, band: str, limit: int | None = None, above: bool | None = None
) -> Iterator[tuple[Sample, Truth]]:
    """Each frame among the first ``limit`` whose target is of ``band`` and clear of the
    margin (a target cut by the frame's edge is a different question), with its truth, in the
    dataset's order; with ``above`` set, only targets on that side of the horizon (read from
    ``meta.jsonl`` before the frame is, so the others cost nothing)."""
    check_band(band)
    for index in frame_range(dataset, limit):
        if above is not None:
            meta = dataset.meta.get(dataset.stems[index])
            if meta is None:
                raise PerceptionError(
                    f"{dataset.root} has no meta.jsonl line to tell the horizon by"
                )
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


class Rates(NamedTuple):
    """What the comparisons report of one detector on a set of frames."""

    pd_from_10px: float  # Pd on targets of ≥ 10 px
    pd_ground: float  # Pd on targets of 10–100 px below the horizon
    false_alarms: float  # per frame

    def cell(self) -> str:
        return "{:.3f} / {:.3f} / {:.4f}".format(*self)


def tally(score: FrameScore, meta: dict | None) -> tuple[bool, bool, bool, int]:
    """One scored frame as (its target is of ≥ 10 px, it is of 10–100 px below the horizon,
    it was detected, false alarms): what :func:`rates` adds up."""
    ground = score.band == "10-100" and (meta or {}).get("above_horizon") is False
    return score.band in BANDS_FROM_10PX, ground, score.detected, score.false_alarms


def rates(tallies: np.ndarray) -> Rates:
    """The :class:`Rates` of (frames, 4) :func:`tally` rows."""
    big, ground, detected, alarms = np.asarray(tallies, float).reshape(-1, 4).T
    return Rates(
        float((detected * big).sum() / max(big.sum(), 1)),
        float((detected * ground).sum() / max(ground.sum(), 1)),
        float(alarms.mean()) if len(alarms) else float("nan"),
    )


def _f3(value: float | None) -> str:
    return "–" if value is None else f"{value:.3f}"


# ------------------------------------------------------------------------------------- bound
@dataclass
class MaxFBound:
    """:func:`max_f_bound`'s figures."""

    frames: dict[str, int]  # frames with an obstacle, per size band
    exact: dict[tuple[str, ...], float | None]  # the bands given exact maps → max-F; () none
    one_pixel_wide: float | None  # exact maps, those under 10 px one pixel too wide
    own_from_10px: float | None  # its own maps, the frames of ≥ 10 px only

    def lines(self, label: str) -> list[str]:
        """The figures as text, headed by ``label`` (the detector on the dataset)."""
        lines = [f"{label}: frames with an obstacle by band {self.frames}"]
        for bands, max_f in self.exact.items():
            made = ", ".join(bands) or "none"
            lines.append(f"  exact maps for {made:<14} max-F {_f3(max_f)}")
        wide = _f3(self.one_pixel_wide)
        lines.append(f"  exact maps, those under 10 px one pixel too wide: max-F {wide}")
        own = _f3(self.own_from_10px)
        lines.append(f"  its own maps, frames of >= 10 px only: max-F {own}")
        return lines


def max_f_bound(
    data: Path | str | SaliencyDataset,
    detector: SaliencyMethod,
    limit: int | None = None,
    progress: bool = False,
) -> MaxFBound:
    """The max-F of ``detector``'s maps on the first ``limit`` frames of ``data``, and with the
    maps of each one and two size bands made exact (module docstring)."""
    from skydodge.perception.saliency.standard import StandardMetrics

    dataset = as_dataset(data)
    perfect_sets = [(), *(c for k in (1, 2) for c in combinations(SIZE_BANDS, k))]
    scores = [StandardMetrics() for _ in perfect_sets]
    one_pixel_wide, from_10px = StandardMetrics(), StandardMetrics()
    frames = dict.fromkeys(SIZE_BANDS, 0)
    indices = frame_range(dataset, limit)
    for index in track(indices, "bound", disable=not progress, transient=True):
        sample = dataset[index]
        truth = Truth.of(sample.mask)
        if truth is None:
            continue  # max-F is averaged over the frames with an obstacle only
        frames[truth.band] += 1
        saliency = detector.predict(sample.image)
        exact = (sample.mask > 0).astype(saliency.dtype)
        for perfect, score in zip(perfect_sets, scores, strict=True):
            score.step(exact if truth.band in perfect else saliency, sample.mask)
        grown = cv2.dilate(exact, np.ones((3, 3), np.uint8)) if truth.band == "<10" else exact
        one_pixel_wide.step(grown, sample.mask)
        if truth.band in BANDS_FROM_10PX:
            from_10px.step(saliency, sample.mask)
    return MaxFBound(
        frames,
        {p: score.results()["maxF"] for p, score in zip(perfect_sets, scores, strict=True)},
        one_pixel_wide.results()["maxF"],
        from_10px.results()["maxF"],
    )


# ------------------------------------------------------------------------------------ misses
@dataclass
class Miss:
    """A target the detector misses: its frame, its truth and the map's highest saliency
    inside its mask."""

    sample: Sample
    truth: Truth
    peak: float

    @property
    def caption(self) -> str:
        """The frame's stem, the intruder, its range, the target's pixels and the peak."""
        meta = self.sample.meta
        kind = meta["intruder"] if meta else ""
        distance = f"{meta['range_m']:.0f} m" if meta else ""
        return f"{self.sample.stem} {kind} {distance} O={self.truth.pixels} peak {self.peak:.0e}"


@dataclass
class MissSearch:
    """:func:`find_misses`'s result: the misses found and how many targets were looked at."""

    misses: list[Miss]
    looked: int


def find_misses(
    data: Path | str | SaliencyDataset,
    detector: SaliencyMethod,
    band: str = "10-100",
    above: bool | None = False,
    limit: int | None = None,
    count: int = 12,
    progress: bool = False,
) -> MissSearch:
    """The first ``count`` targets of ``band`` clear of the margin among the first ``limit``
    frames of ``data`` that ``detector`` misses: below the horizon (``above`` False), above it
    (True) or either (None)."""
    dataset = as_dataset(data)
    misses, looked = [], 0
    targets = band_targets(dataset, band, limit, above)
    for sample, truth in track(targets, "misses", disable=not progress, transient=True):
        looked += 1
        saliency = detector.predict(sample.image)
        if detecting_blob(find_blobs(saliency), truth) is not None:
            continue
        misses.append(Miss(sample, truth, float(saliency[sample.mask].max())))
        if len(misses) == count:
            break
    return MissSearch(misses, looked)


def misses_figure(misses: Sequence[Miss], columns: int = 3) -> np.ndarray:
    """A grid (BGR) of the misses: each a 48×48 crop round the target, enlarged 4×, as it is
    and with the mask's outline in red, captioned (``Miss.caption``)."""
    from skydodge.viz.gallery import grid, target_tile

    if not misses:
        raise PerceptionError("no misses to draw")
    tiles = [
        target_tile(m.sample.image, m.sample.mask, (m.truth.x, m.truth.y), m.caption)
        for m in misses
    ]
    return grid(tiles, columns)


# ------------------------------------------------------------------------------ camera stress
Degradation = Callable[[np.ndarray, np.random.Generator], np.ndarray]


def jpeg(quality: int) -> Degradation:
    """JPEG compression at ``quality``."""

    def apply(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        _, encoded = cv2.imencode(".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
        return np.ascontiguousarray(cv2.imdecode(encoded, cv2.IMREAD_COLOR)[..., ::-1])

    return apply


def noise(sigma: float) -> Degradation:
    """Gaussian sensor noise of ``sigma`` (of the full scale)."""

    def apply(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        noisy = image / 255.0 + rng.normal(0.0, sigma, image.shape)
        return np.clip(noisy * 255.0 + 0.5, 0, 255).astype(np.uint8)

    return apply


def contrast(factor: float) -> Degradation:
    """Contrast scaled by ``factor`` round mid-grey."""

    def apply(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        flat = (image / 255.0 - 0.5) * factor + 0.5
        return np.clip(flat * 255.0 + 0.5, 0, 255).astype(np.uint8)

    return apply


def blur(sigma: float) -> Degradation:
    """Gaussian optical blur of ``sigma`` pixels."""

    def apply(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return cv2.GaussianBlur(image, (0, 0), sigma)

    return apply


def chain(*steps: Degradation) -> Degradation:
    """The degradations one after the other."""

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


@dataclass
class CameraStress:
    """:func:`camera_stress`'s figures: per camera, per detector."""

    frames: int
    rates: dict[str, dict[str, Rates]]

    def lines(self, data: str) -> list[str]:
        """The figures as text, a row per camera, a column per detector."""
        names = list(next(iter(self.rates.values()), {}))
        lines = [
            f"{data} ({self.frames} frames): Pd (>= 10 px) / Pd (10-100 px below the horizon)",
            "/ false alarms per frame, for each detector",
        ]
        lines += [f"  [{m}] {name}" for m, name in enumerate(names)]
        for camera, by_detector in self.rates.items():
            cells = [by_detector[name].cell() for name in names]
            lines.append(f"  {camera:<42} " + "   ".join(cells))
        return lines


def camera_stress(
    data: Path | str | SaliencyDataset,
    detectors: Mapping[str, SaliencyMethod],
    limit: int | None = None,
    cameras: Mapping[str, Degradation] = CAMERAS,
    progress: bool = False,
) -> CameraStress:
    """The :class:`Rates` of each detector (by name) on the first ``limit`` frames of
    ``data``, through each camera (module docstring)."""
    dataset = as_dataset(data)
    frames = frame_range(dataset, limit)
    tallies = np.zeros((len(cameras), len(detectors), len(frames), 4))  # ``tally`` rows
    for index in track(frames, "camera stress", disable=not progress, transient=True):
        sample = dataset[index]
        for c, degrade in enumerate(cameras.values()):
            image = degrade(sample.image, np.random.default_rng(index))
            for m, detector in enumerate(detectors.values()):
                score = score_frame(detector.predict(image), sample.mask)
                tallies[c, m, index] = tally(score, sample.meta)
    return CameraStress(
        len(frames),
        {
            camera: {name: rates(tallies[c, m]) for m, name in enumerate(detectors)}
            for c, camera in enumerate(cameras)
        },
    )


# ------------------------------------------------------------------------------------- sizes
SIZE_BANDS_FROM = (1, 2, 4, 8, 16)  # each band is [lower, 2 × lower) px of area


@dataclass
class SizeFit:
    """How one set of sizes follows the true areas."""

    slope: float  # of ln size against ln area, for areas under 15 px (nan: too few)
    medians: tuple[float, ...]  # median size at areas of 1–2, 2–4, 4–8, 8–16, 16–32 px
    error: float  # median |ln size − ln area|


@dataclass
class SizeCheck:
    """:func:`size_check`'s figures, raw and calibrated."""

    targets: int  # detected targets clear of the margin
    raw: SizeFit
    calibrated: SizeFit

    def lines(self, label: str) -> list[str]:
        """The figures as text, headed by ``label`` (the weights on the dataset)."""
        lines = [f"{label}: {self.targets} detected targets clear of the margin"]
        for name, fit in (("raw", self.raw), ("calibrated", self.calibrated)):
            lines.append(
                f"  {name:<10} slope {fit.slope:.2f}   median size at 1-2 .. 16-32 px: "
                f"{' / '.join(f'{m:.1f}' for m in fit.medians)}   median |ln O error| "
                f"{fit.error:.2f}"
            )
        return lines


def size_fit(sizes: np.ndarray, areas: np.ndarray) -> SizeFit:
    """The slope, band medians and median log error of ``sizes`` against true ``areas``."""
    small = areas < 15
    if len(np.unique(areas[small])) >= 2:
        slope = float(np.polyfit(np.log(areas[small]), np.log(sizes[small]), 1)[0])
    else:
        slope = float("nan")
    medians = []
    for low in SIZE_BANDS_FROM:
        inside = sizes[(areas >= low) & (areas < 2 * low)]
        medians.append(float(np.median(inside)) if len(inside) else float("nan"))
    error = float(np.median(np.abs(np.log(sizes) - np.log(areas)))) if len(sizes) else np.nan
    return SizeFit(slope, tuple(medians), error)


def size_check(
    data: Path | str | SaliencyDataset | Iterable[Sample],
    detector: SaliencyMethod,
    calibration: SizeCalibration,
) -> SizeCheck:
    """How ``detector``'s blob sizes (raw: give it uncalibrated) and the same through
    ``calibration`` follow the true areas of the targets it finds, clear of the margin
    (``size.size_pairs``: the simulator's projected area where known, else the mask's pixel
    count)."""
    from skydodge.perception.saliency.size import size_pairs

    samples = as_dataset(data) if isinstance(data, Path | str) else data
    blobs, areas = (np.array(v, float) for v in size_pairs(detector, iter(samples)))
    calibrated = np.asarray(calibration.target_pixels(blobs), float)
    return SizeCheck(len(blobs), size_fit(blobs, areas), size_fit(calibrated, areas))


# ------------------------------------------------------------------------------------- sweep
LEVELS = (0.5, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.998)


@dataclass
class ConfirmationSweep:
    """:func:`confirmation_sweep`'s figures: the :class:`Rates` at each confirmation level."""

    frames: int
    rates: dict[float, Rates]

    def lines(self, label: str) -> list[str]:
        """The figures as text, headed by ``label`` (the detector on the dataset)."""
        lines = [
            f"{label} ({self.frames} frames)",
            "  level  Pd (>= 10 px)  Pd (10-100 px below the horizon)  false alarms per frame",
        ]
        for level, (pd_big, pd_ground, alarms) in self.rates.items():
            lines.append(f"  {level:<6} {pd_big:13.3f}  {pd_ground:32.3f}  {alarms:22.4f}")
        return lines


def confirmation_sweep(
    data: Path | str | SaliencyDataset,
    detector: SaliencyMethod,
    levels: Sequence[float] = LEVELS,
    limit: int | None = None,
    progress: bool = False,
) -> ConfirmationSweep:
    """The :class:`Rates` of ``detector`` on the first ``limit`` frames of ``data`` with each
    blob confirmation level of ``levels`` in place of the runtime's."""
    dataset = as_dataset(data)
    frames = frame_range(dataset, limit)
    tallies = np.zeros((len(levels), len(frames), 4))  # per level and frame: ``tally``
    for index in track(frames, "sweep", disable=not progress, transient=True):
        sample = dataset[index]
        saliency = detector.predict(sample.image)
        for j, level in enumerate(levels):
            score = score_frame(saliency, sample.mask, confirm_peak=level)
            tallies[j, index] = tally(score, sample.meta)
    return ConfirmationSweep(
        len(frames), {level: rates(tallies[j]) for j, level in enumerate(levels)}
    )


# ----------------------------------------------------------------------------------- context
CROPS = (192, 128, 64)


def found_on_crop(detector: SaliencyMethod, image: np.ndarray, truth: Truth, size: int) -> bool:
    """Is the target detected on the ``size``×``size`` crop centred on it (slid inside the
    image near an edge)?"""
    height, width = image.shape[:2]
    if size > min(height, width):
        raise PerceptionError(f"a crop of {size} px does not fit in a {width}×{height} frame")
    x0 = int(np.clip(round(truth.x - size / 2), 0, width - size))
    y0 = int(np.clip(round(truth.y - size / 2), 0, height - size))
    bx0, by0, bx1, by1 = truth.box
    shifted = Truth(truth.pixels, (bx0 - x0, by0 - y0, bx1 - x0, by1 - y0), 0.0, 0.0)
    crop = image[y0 : y0 + size, x0 : x0 + size]
    return detecting_blob(find_blobs(detector.predict(crop)), shifted) is not None


@dataclass
class ContextSide:
    """The targets on one side of the horizon: how many, how many found on the whole frame, and
    of its misses how many each crop size brings back."""

    targets: int
    found: int
    recovered: dict[int, int]

    @property
    def misses(self) -> int:
        return self.targets - self.found


@dataclass
class ContextProbe:
    """:func:`context_probe`'s figures, above the horizon and below it."""

    band: str
    above: ContextSide
    below: ContextSide

    def lines(self, data: str) -> list[str]:
        """The figures as text, ``data`` naming the dataset."""
        lines = [
            f"{self.band} px targets of {data}, found on the whole frame and on crops round them"
        ]
        for name, side in (("above", self.above), ("below", self.below)):
            recovered = ", ".join(f"{size}: {n}" for size, n in side.recovered.items())
            lines.append(
                f"{name} the horizon: {side.targets} targets, {side.found} found on the whole "
                f"frame; of its {side.misses} misses, found on a crop of {recovered}"
            )
        return lines


def context_probe(
    data: Path | str | SaliencyDataset,
    detector: SaliencyMethod,
    band: str = "10-100",
    crops: Sequence[int] = CROPS,
    limit: int | None = None,
    progress: bool = False,
) -> ContextProbe:
    """Each target of ``band`` clear of the margin among the first ``limit`` frames of
    ``data``, above the horizon and below it apart, scored on the whole frame and on each crop
    of ``crops`` centred on it (module docstring)."""
    dataset = as_dataset(data)
    sides = {}
    for above in (True, False):
        rows = []
        targets = band_targets(dataset, band, limit, above=above)
        for sample, truth in track(targets, "context", disable=not progress, transient=True):
            whole = detecting_blob(find_blobs(detector.predict(sample.image)), truth) is not None
            rows.append([whole, *(found_on_crop(detector, sample.image, truth, s) for s in crops)])
        table = np.array(rows, bool).reshape(-1, 1 + len(crops))
        missed = ~table[:, 0]
        sides[above] = ContextSide(
            len(table),
            int(table[:, 0].sum()),
            {size: int((missed & table[:, 1 + i]).sum()) for i, size in enumerate(crops)},
        )
    return ContextProbe(band, sides[True], sides[False])
