"""What one encounter's flight came to, and the detect-and-avoid figures over a suite.

Every encounter is flown twice by the runner: by the agent, and unequipped (straight on) as the
reference, in the same batch. An encounter is *colliding* when its unequipped flight has an NMAC
and *safe* otherwise, so both sets come from the flights themselves, manoeuvring intruders
included, not from the geometry the encounter was drawn from.

Figures (:func:`summarise`, JSON keys)

``nmac_rate``
    NMACs (collisions included) over the colliding encounters.
``risk_ratio``
    ``P(NMAC | equipped) / P(NMAC | unequipped)`` over the same encounters, all of them: the
    field's figure, in which an NMAC the agent causes in a safe encounter counts against it.
``induced_nmac_rate``
    NMACs over the safe encounters: the ones the agent caused.
``success_rate``
    The goal reached (the obstacle has left the image at its margin and the range is opening)
    with no NMAC, over all encounters.
``miss_p05_m``, ``miss_median_m``
    5th percentile and median of the smallest 3-D separation, over the colliding encounters
    (where the agent's manoeuvre makes the miss; a safe encounter's miss is mostly its geometry).
``deviation_mean_m``
    The deviation cost: the largest cross-track distance from the mission track, averaged over
    all encounters (what avoiding cost in flight path, 0 for the unequipped aircraft).

A rate whose denominator is empty is ``None`` (JSON ``null``), never a made-up 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from skydodge.config import StrictModel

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
    nmac: bool
    collision: bool
    min_horizontal_m: float
    min_vertical_m: float
    min_separation_m: float
    first_detection_s: float | None  # the first frame the agent saw the obstacle
    first_detection_range_m: float | None  # the true range then
    manoeuvre_onset_s: float | None  # first command ≥ 5° off the mission heading
    path_deviation_m: float  # largest cross-track distance from the mission track
    duration_s: float  # when the encounter ended (goal, or its scheduled end)
    nmac_unequipped: bool  # the reference flight, straight on, in the same batch
    min_separation_unequipped_m: float

    @property
    def success(self) -> bool:
        return self.outcome == "goal"


def rate(hits: np.ndarray) -> float | None:
    return float(hits.mean()) if len(hits) else None


def percentile(values: np.ndarray, q: float) -> float | None:
    return float(np.percentile(values, q)) if len(values) else None


def summarise(results: Sequence[EncounterResult]) -> dict:
    """The figures of the module docstring, with the counts behind them and a breakdown by
    intruder type."""
    nmac = np.array([r.nmac for r in results], bool)
    reference = np.array([r.nmac_unequipped for r in results], bool)
    miss = np.array([r.min_separation_m for r in results], float)
    kinds = np.array([r.intruder for r in results])
    unequipped_nmacs = int(reference.sum())
    ranges = [r.first_detection_range_m for r in results if r.first_detection_range_m is not None]
    return {
        "encounters": len(results),
        "colliding": unequipped_nmacs,
        "safe": len(results) - unequipped_nmacs,
        "nmacs": int(nmac.sum()),
        "nmac_rate": rate(nmac[reference]),
        "risk_ratio": float(nmac.sum() / unequipped_nmacs) if unequipped_nmacs else None,
        "induced_nmac_rate": rate(nmac[~reference]),
        "success_rate": rate(np.array([r.success for r in results], bool)),
        "miss_p05_m": percentile(miss[reference], 5),
        "miss_median_m": percentile(miss[reference], 50),
        "deviation_mean_m": float(np.mean([r.path_deviation_m for r in results]))
        if results
        else None,
        "detection_range_median_m": percentile(np.array(ranges), 50),
        "by_intruder": {
            kind: {
                "encounters": int((kinds == kind).sum()),
                "nmac_rate": rate(nmac[reference & (kinds == kind)]),
                "induced_nmac_rate": rate(nmac[~reference & (kinds == kind)]),
            }
            for kind in sorted(set(kinds.tolist()))
        },
    }
