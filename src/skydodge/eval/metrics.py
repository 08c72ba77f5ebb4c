"""What one encounter's flight came to, and the detect-and-avoid figures over a suite.

Every encounter is flown twice by the runner: by the agent, and unequipped (straight on) as the
reference, in the same batch. An encounter is *colliding* when its unequipped flight has an NMAC
and *safe* otherwise, so both sets come from the flights themselves, manoeuvring intruders
included, not from the geometry the encounter was drawn from.

Every encounter is judged against its own intruder class's volumes (``sim/volumes.py``): the
manned NMAC and well clear against aircraft, the small NMAC against drones and birds.

Figures (:func:`summarise`, JSON keys), over all encounters and for each class (``by_class``)

``nmac_rate``
    NMACs (collisions included) over the colliding encounters.
``risk_ratio``, ``risk_ratio_ci95``
    ``P(NMAC | equipped) / P(NMAC | unequipped)`` over the same encounters, all of them: the
    field's figure, in which an NMAC the agent causes in a safe encounter counts against it;
    with its 95% interval, the percentile bootstrap over encounters (:func:`bootstrap_ratio`:
    the encounters are drawn again with replacement, equipped and unequipped flights together,
    so the interval carries their correlation, which a ratio-of-binomials formula would
    ignore; :data:`BOOTSTRAP_RESAMPLES` resamples from a fixed seed, so it is reproducible).
    With no equipped NMAC at all every resample's ratio is 0, and the bootstrap's interval
    would be [0, 0], a certainty no finite sample gives: its upper end is then the exact
    (Clopper–Pearson) 97.5% bound of the equipped NMAC probability with none in ``n``
    encounters, ``1 − 0.025^(1/n)``, over the unequipped one observed.
``lowc_ratio``
    The same ratio for a loss of well clear, where the class has a well clear (aircraft).
``induced_nmac_rate``
    NMACs over the safe encounters: the ones the agent caused.
``edr``
    The encounter detection rate of the Airborne Object Tracking challenge: of the encounters
    that start beyond the class's alert range and come within 1.1 times it, the share in which
    the agent saw the obstacle without a break for at least :data:`EDR_TRACK_S` before the
    range first fell to the alert range (300 m against aircraft; ``volumes.py`` for drones and
    birds). In the closed loop a turn that takes the obstacle out of the field of view ends
    the sight of it, so an agent that turns away early and is later closed on out of view
    counts as undetected: the figure reads the manoeuvre as well as the perception.
``false_tracks_per_hour``
    Confirmed tracks that were not on the obstacle when confirmed, per hour flown (agents
    that see the truth have none).
``success_rate``
    The goal reached (the obstacle has left the image at its margin and the range is opening)
    with no NMAC, over all encounters.
``miss_p05_m``, ``miss_median_m``
    5th percentile and median of the smallest 3-D separation, over the colliding encounters
    (where the agent's manoeuvre makes the miss; a safe encounter's miss is mostly its geometry).
``deviation_mean_m``
    The deviation cost: the largest cross-track distance from the mission track, averaged over
    all encounters (what avoiding cost in flight path, 0 for the unequipped aircraft).

``convergence`` (runs of :data:`CONVERGENCE_FROM` encounters or more)
    The risk ratio and its interval, overall and per class, over the suite's first ``n``
    encounters for ``n`` = 1000, 2000, 5000, 10,000 … up to all of them: a Monte Carlo
    suite's first ``n`` are a sample of ``n`` of their own, so this shows how the estimate
    settles and its interval narrows as the encounters grow.

A rate whose denominator is empty is ``None`` (JSON ``null``), never a made-up 0.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np

from skydodge.config import StrictModel
from skydodge.eval import EvalError

EDR_TRACK_S = 3.0  # how long an encounter must be tracked before the alert range
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 95
MULTINOMIAL_ABOVE = 20_000  # encounters above which the bootstrap resamples counts
CONVERGENCE_FROM = 10_000  # runs this large get the risk ratio's convergence

Outcome = Literal["goal", "clear", "nmac", "collision"]


class EncounterResult(StrictModel):
    """One encounter flown by one agent: a frozen record, the same bytes on every backend.

    ``outcome``: ``collision`` (within the intruder's collision radius), else ``nmac``, else
    ``goal`` (success), else ``clear`` (no NMAC, but the obstacle was still in view or closing
    when the encounter ended). Separations are continuous-time minima (``sim/world.py``).
    """

    index: int
    name: str
    intruder: str
    geometry: str
    outcome: Outcome
    nmac: bool  # against its class's NMAC (sim/volumes.py)
    lowc: bool  # a loss of its class's well clear (False where the class has none)
    collision: bool
    min_horizontal_m: float
    min_vertical_m: float
    min_separation_m: float
    first_detection_s: float | None  # the first frame the agent saw the obstacle
    first_detection_range_m: float | None  # the true range then
    manoeuvre_onset_s: float | None  # first command ≥ 5° off the mission heading
    path_deviation_m: float  # largest cross-track distance from the mission track
    duration_s: float  # when the encounter ended (goal, or its scheduled end)
    tracked_before_alert_s: float  # longest unbroken sight of the obstacle before alert range
    reaches_alert: bool  # the range fell to 1.1 × the class's alert range
    false_tracks: int  # confirmed tracks not on the obstacle when confirmed
    nmac_unequipped: bool  # the reference flight, straight on, in the same batch
    lowc_unequipped: bool
    min_separation_unequipped_m: float

    @property
    def success(self) -> bool:
        return self.outcome == "goal"


def rate(hits: np.ndarray) -> float | None:
    return float(hits.mean()) if len(hits) else None


def percentile(values: np.ndarray, q: float) -> float | None:
    return float(np.percentile(values, q)) if len(values) else None


def ratio(equipped: np.ndarray, unequipped: np.ndarray) -> float | None:
    """``P(event | equipped) / P(event | unequipped)`` over the same encounters."""
    return float(equipped.sum() / unequipped.sum()) if unequipped.sum() else None


def wilson(successes: int, trials: int) -> list[float] | None:
    """The 95% Wilson score interval of a share of ``successes`` in ``trials`` (None for none):
    unlike the normal approximation, it stays inside [0, 1] and is honest at a few trials."""
    if trials == 0:
        return None
    p, z = successes / trials, 1.96
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * np.sqrt(p * (1 - p) / trials + z * z / (4 * trials**2)) / (1 + z * z / trials)
    return [float(centre - half), float(centre + half)]


def bootstrap_ratio(
    equipped: np.ndarray,
    unequipped: np.ndarray,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> list[float] | None:
    """The 95% percentile-bootstrap interval of :func:`ratio` (module docstring); None without
    an unequipped event to divide by. A resample's ratio depends only on how many of each kind
    of encounter it drew (NMAC or not, equipped and unequipped), so above
    :data:`MULTINOMIAL_ABOVE` encounters the resamples are drawn as those four counts, from
    the multinomial that drawing encounters with replacement is: the same distribution, without
    a million indices a resample."""
    count = len(equipped)
    if not count or not unequipped.sum():
        return None
    if not equipped.sum():  # the bootstrap cannot see above zero (module docstring)
        return [0.0, float((1.0 - 0.025 ** (1.0 / count)) / unequipped.mean())]
    rng = np.random.default_rng(seed)
    if count <= MULTINOMIAL_ABOVE:
        draws = rng.integers(0, count, size=(resamples, count))
        above, below = equipped[draws].sum(axis=1), unequipped[draws].sum(axis=1)
    else:  # the same resampling, by the counts of its four kinds of encounter (docstring)
        cells = np.bincount(2 * equipped.astype(int) + unequipped.astype(int), minlength=4)
        drawn = rng.multinomial(count, cells / count, size=resamples)
        above, below = drawn[:, 2] + drawn[:, 3], drawn[:, 1] + drawn[:, 3]
    ratios = above / np.maximum(below, 1)
    ratios = ratios[below > 0]  # a resample without a colliding encounter has no ratio
    return [float(np.percentile(ratios, 2.5)), float(np.percentile(ratios, 97.5))]


def safety(results: Sequence[EncounterResult]) -> dict:
    """The field's figures (module docstring) of ``results``. A class without a well clear
    never loses it, so its LoWC ratio has nothing to divide by and is None."""
    nmac = np.array([r.nmac for r in results], bool)
    reference = np.array([r.nmac_unequipped for r in results], bool)
    lowc = np.array([r.lowc for r in results], bool)
    lowc_reference = np.array([r.lowc_unequipped for r in results], bool)
    counted = np.array([r.reaches_alert for r in results], bool)
    detected = np.array([r.tracked_before_alert_s >= EDR_TRACK_S - 1e-9 for r in results], bool)
    hours = sum(r.duration_s for r in results) / 3600.0
    return {
        "encounters": len(results),
        "colliding": int(reference.sum()),
        "nmac_rate": rate(nmac[reference]),
        "risk_ratio": ratio(nmac, reference),
        "risk_ratio_ci95": bootstrap_ratio(nmac, reference),
        "lowc_ratio": ratio(lowc, lowc_reference),
        "induced_nmac_rate": rate(nmac[~reference]),
        "edr": rate(detected[counted]),
        "edr_encounters": int(counted.sum()),
        "false_tracks_per_hour": sum(r.false_tracks for r in results) / hours if hours else None,
    }


def convergence(results: Sequence[EncounterResult]) -> list[dict]:
    """The risk ratio over the first ``n`` encounters, for growing ``n`` (module docstring)."""
    nmac = np.array([r.nmac for r in results], bool)
    reference = np.array([r.nmac_unequipped for r in results], bool)
    kinds = np.array([r.intruder for r in results])
    sizes = [
        base * 10**power
        for power in range(3, 8)
        for base in (1, 2, 5)
        if base * 10**power < len(results)
    ] + [len(results)]
    rows = []
    for n in sizes:
        row = {"encounters": n, "all": _ratio_figures(nmac[:n], reference[:n])}
        for kind in sorted(set(kinds)):
            mine = kinds[:n] == kind
            row[str(kind)] = _ratio_figures(nmac[:n][mine], reference[:n][mine])
        rows.append(row)
    return rows


def _ratio_figures(nmac: np.ndarray, reference: np.ndarray) -> dict:
    return {
        "risk_ratio": ratio(nmac, reference),
        "risk_ratio_ci95": bootstrap_ratio(nmac, reference),
    }


def summarise(results: Sequence[EncounterResult]) -> dict:
    """The figures of the module docstring, with the counts behind them, over all encounters
    and for each intruder class."""
    nmac = np.array([r.nmac for r in results], bool)
    reference = np.array([r.nmac_unequipped for r in results], bool)
    miss = np.array([r.min_separation_m for r in results], float)
    kinds = sorted({r.intruder for r in results})
    unequipped_nmacs = int(reference.sum())
    ranges = [r.first_detection_range_m for r in results if r.first_detection_range_m is not None]
    return {
        **safety(results),
        "safe": len(results) - unequipped_nmacs,
        "nmacs": int(nmac.sum()),
        "success_rate": rate(np.array([r.success for r in results], bool)),
        "miss_p05_m": percentile(miss[reference], 5),
        "miss_median_m": percentile(miss[reference], 50),
        "deviation_mean_m": float(np.mean([r.path_deviation_m for r in results]))
        if results
        else None,
        "detection_range_median_m": percentile(np.array(ranges), 50),
        "by_class": {kind: safety([r for r in results if r.intruder == kind]) for kind in kinds},
        **({"convergence": convergence(results)} if len(results) >= CONVERGENCE_FROM else {}),
    }


def load_records(path: Path) -> list[EncounterResult]:
    """The per-encounter records of ``skydodge eval``: its header line is skipped, each result
    line unwrapped; a last line without its newline (a write cut off) is left out, as the runner
    does."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise EvalError(f"cannot read records file {path}: {error}") from None
    records = []
    for number, raw in enumerate(text[: text.rfind("\n") + 1].splitlines(), start=1):
        if not raw.strip():
            continue
        try:
            line = json.loads(raw)
            if "skydodge_eval" not in line:  # not the header line
                records.append(EncounterResult.model_validate(line.get("result", line)))
        except (ValueError, TypeError, AttributeError) as error:
            raise EvalError(f"{path}, line {number}: not an encounter record ({error})") from None
    return records
