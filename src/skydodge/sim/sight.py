"""What the camera can see before a near mid-air collision: the bound a sensor puts on any
detector.

A detector finds what covers pixels. This module flies a suite's encounters unequipped and
records, for each colliding one (an NMAC in that flight, as the evaluation counts them), when
and at what range the intruder's projected area ``O`` (``world.ObstacleState.pixels``, exact,
before any rendering) first reaches a few pixel counts, and how long that is before the
ownship enters the intruder class's NMAC cylinder (``volumes.py``: 500 ft by 100 ft against
aircraft, the small NMAC against drones and birds). An intruder that
covers less than one pixel until it is inside the cylinder is, until then, at most a faint
change in one pixel's colour, which no detector that must also reject sensor noise and clutter
can rely on: that is a requirement on the camera (resolution, field of view), not on the
detector. Since ``O`` grows as the focal length squared, the range at which a target reaches
a given pixel count grows linearly with the focal length in pixels.

Figures per intruder class (``by_class``), for each pixel count ``k`` (JSON keys ``px_K``):
``range_median_m`` (median range at which ``O`` first reaches ``k``, over the encounters where
it does), ``before_nmac`` (share of the colliding encounters in which that happens before the
NMAC) and ``lead_median_s`` (median time from then to the NMAC, counting 0 where it comes too
late); and in short, ``first_Kpx_m`` (the median ranges) and ``s_before_nmac_4px`` (the lead of
4 px).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from skydodge.sim.camera import CameraConfig, PinholeCamera
from skydodge.sim.encounters import EncounterSuite
from skydodge.sim.volumes import PROTECTION, ProtectionVolumes
from skydodge.sim.world import EncounterWorld

PIXEL_COUNTS = (1, 4, 10)


def sight_lines(
    suite: EncounterSuite,
    camera: CameraConfig | None = None,
    pixel_counts: tuple[int, ...] = PIXEL_COUNTS,
    volumes: ProtectionVolumes = PROTECTION,
) -> dict[str, Any]:
    """The module docstring's figures for the colliding encounters of ``suite``, each judged
    by its class's ``volumes``."""
    camera = camera or CameraConfig()
    specs = suite.encounters
    world = EncounterWorld(PinholeCamera(camera), volumes=volumes)
    world.reset(specs)
    count = len(specs)
    reached_range = np.full((len(pixel_counts), count), np.nan)
    reached_time = np.full((len(pixel_counts), count), np.nan)
    nmac_time = np.full(count, np.nan)
    while not world.finished.all():
        flying, obstacle = ~world.finished, world.obstacle  # (an ended encounter flies on, unseen)
        for level, pixels in enumerate(pixel_counts):
            new = flying & np.isnan(reached_time[level]) & obstacle.visible
            new &= obstacle.pixels >= pixels
            reached_range[level, new] = obstacle.range_m[new]
            reached_time[level, new] = world.time[new]
        world.step(world.mission_heading, np.zeros(count))
        entered = flying & np.isnan(nmac_time) & world.nmac
        nmac_time[entered] = world.time[entered]
    kinds = np.array([spec.intruder.kind for spec in specs])
    colliding = np.isfinite(nmac_time)  # as the evaluation counts them: the flight's NMAC
    by_class = {}
    for kind in sorted(set(kinds[colliding])):
        rows = colliding & (kinds == kind)
        figures: dict[str, Any] = {"colliding": int(rows.sum())}
        for level, pixels in enumerate(pixel_counts):
            lead = nmac_time[rows] - reached_time[level, rows]
            in_time = np.isfinite(lead) & (lead > 0)
            ranges = reached_range[level, rows]
            figures[f"px_{pixels}"] = {
                "range_median_m": _median(ranges[np.isfinite(ranges)]),
                "before_nmac": float(in_time.mean()),
                "lead_median_s": float(np.median(np.where(in_time, lead, 0.0))),
            }
        figures |= {f"first_{k}px_m": figures[f"px_{k}"]["range_median_m"] for k in pixel_counts}
        if 4 in pixel_counts:
            figures["s_before_nmac_4px"] = figures["px_4"]["lead_median_s"]
        by_class[str(kind)] = figures
    return {"suite": suite.name, "camera": camera.model_dump(), "by_class": by_class}


def _median(values: np.ndarray) -> float | None:
    return float(np.median(values)) if len(values) else None


def table(figures: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """The header and rows (one per intruder kind) of :func:`sight_lines`' figures, as text:
    each pixel count's cell is its median range, its share before the NMAC and its lead time
    (the one layout of the command's table and the report's)."""
    by_class = figures["by_class"]
    levels = sorted(
        {key for row in by_class.values() for key in row if key.startswith("px_")},
        key=lambda key: int(key[3:]),
    )
    header = ["intruder", "colliding", *(f"O ≥ {key[3:]} px" for key in levels)]
    rows = [
        [kind, str(row["colliding"]), *(_cell(row[key]) for key in levels)]
        for kind, row in by_class.items()
    ]
    return header, rows


def _cell(level: dict[str, Any]) -> str:
    reach = level["range_median_m"]
    where = "never" if reach is None else f"{reach:.0f} m"
    return f"{where} · {level['before_nmac']:.1%} · {level['lead_median_s']:.2f} s"
