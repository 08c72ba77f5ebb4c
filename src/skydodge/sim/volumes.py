"""Protection volumes per intruder class: what counts as a near mid-air collision, a loss of well
clear and a collision against each kind of intruder, in one place.

The 500 ft × 100 ft NMAC cylinder (horizontal separation under 152.4 m while the vertical is under
30.48 m) was defined for encounters between manned aircraft. Against a quadcopter or a bird the
same cylinder counts a pass at 100 m as a near collision between bodies a metre across, so every
metric reads the camera and the volume rather than the avoider. This module gives each class its
own volumes (:data:`PROTECTION`, overridable through :class:`ProtectionVolumes`):

=============  ==========================  ========================  ===========  ===========
class          NMAC (horizontal, vertical)  well clear                collision    alert range
=============  ==========================  ========================  ===========  ===========
``fixed_wing`` 152.4 m, 30.48 m (500, 100  609.6 m, 76.2 m (2000 ft,  10 m (body)  300 m
               ft: the manned NMAC)         250 ft: the FAA's draft
                                            well clear for small UAS)
``multirotor`` 13.7 m, 1.52 m (45, 5 ft:     none defined              2 m (body)   150 m
               the sNMAC below)
``bird``       10.7 m, 3.05 m (35, 10 ft:    none defined              1.5 m (body) 100 m
               the sNMAC below)
=============  ==========================  ========================  ===========  ===========

*The small NMAC (sNMAC).* Following MIT Lincoln Laboratory's method (Weinert, Alvarez, Owen,
Zintak, "Near Midair Collision Analog for Drones Based on Unmitigated Collision Risk", Journal of
Air Transportation, 2022; code ``mit-ll/sNMAC-Initial``), the volume is sized from the two
bodies and a bound on P(collision | inside it). :func:`collision_given_inside` is the
first-order collision model: the two bodies are vertical cylinders of their span and height,
drawn uniformly from the class's size ranges; the miss at the closest approach is uniform over
the candidate cylinder (uniform over the disc horizontally, over the height vertically); the
encounter is a collision when the bodies overlap (horizontal miss under the mean of the spans,
vertical under the mean of the heights). The bound is the same model's P(collision | NMAC) for
manned aircraft inside the manned NMAC (:func:`manned_bound`), so that the small volume measures
a small UAS's encounters as strictly as the NMAC measures manned ones. :func:`derive_small_nmac`
searches cylinders whose sides are multiples of 5 ft (the sNMAC work's convention) and no
taller than they are wide (every NMAC analogue is; without it the smallest volume degenerates
into a needle 10 ft across and 100 ft tall), and keeps the smallest one whose P(collision |
inside) is at most the bound. The shipped figures are its
output with :data:`DERIVATION_SEED` (a test keeps them equal): the model's bound is
P(collision | NMAC) = 0.0041 for manned aircraft, and the sNMACs bound it by 0.0041
(multirotor) and 0.0038 (bird). Position error is not considered, as in the sNMAC work's
initial criteria. The size ranges are:

* the ownship (the small fixed-wing UAV flying the mission): span 2.0–3.5 m, height 0.3–0.6 m;
* multirotor intruders: span 0.3–1.2 m (a small quadcopter to a large hexacopter), height
  0.1–0.5 m;
* birds: span 0.5–2.0 m (a gull to a goose), height 0.1–0.3 m;
* manned aircraft (the bound): span 10–36 m, height 2.5–8 m, for both aircraft.

*The alert range*, at which the field's encounter detection rate (EDR) asks for a track held
for 3 s: 300 m against aircraft, as the Airborne Object Tracking challenge scores it. Against a
drone or a bird, the range a turn away needs when it starts there, at the class's highest
closing speed: ``R + v_close · t`` with ``t = sqrt(2 (R + b) / a)`` the time a coordinated turn
at 35° of bank (``a = g tan 35°``) takes to move the ownship sideways by the sNMAC radius ``R``
plus the bodies' half spans ``b``, rounded up to 50 m (:func:`alert_range`).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from skydodge.config import StrictModel
from skydodge.geometry import GRAVITY

FT = 0.3048
DERIVATION_SEED = 2022
BANK_DEG = 35.0  # the ownship's bank limit (sim/ownship.py AirframeConfig.max_bank)
OWNSHIP_AIRSPEED = 25.0  # m/s, the mission's (sim/encounters.py GeneratorConfig)

Range = tuple[float, float]
OWNSHIP_SIZE: tuple[Range, Range] = ((2.0, 3.5), (0.3, 0.6))  # span, height (m)
INTRUDER_SIZES: dict[str, tuple[Range, Range]] = {
    "multirotor": ((0.3, 1.2), (0.1, 0.5)),
    "bird": ((0.5, 2.0), (0.1, 0.3)),
}
MANNED_SIZE: tuple[Range, Range] = ((10.0, 36.0), (2.5, 8.0))


class Cylinder(StrictModel):
    """A protection cylinder about the ownship: entered while the horizontal separation is
    under ``horizontal_m`` and, at the same time, the vertical under ``vertical_m``."""

    horizontal_m: float = Field(gt=0, le=10_000)
    vertical_m: float = Field(gt=0, le=10_000)

    def contains(self, horizontal: np.ndarray, vertical: np.ndarray) -> np.ndarray:
        return (np.asarray(horizontal) < self.horizontal_m) & (
            np.abs(np.asarray(vertical)) < self.vertical_m
        )


class ClassVolumes(StrictModel):
    """The volumes one intruder class is judged by (module docstring)."""

    nmac: Cylinder
    well_clear: Cylinder | None = Field(None, description="None: no well clear is defined")
    alert_range_m: float = Field(gt=0, le=10_000, description="the EDR's alert range")


MANNED_NMAC = Cylinder(horizontal_m=500 * FT, vertical_m=100 * FT)
MANNED_WELL_CLEAR = Cylinder(horizontal_m=2000 * FT, vertical_m=250 * FT)
# derive_small_nmac's output with DERIVATION_SEED (tests/test_volumes.py keeps them equal)
SMALL_NMAC = {
    "multirotor": Cylinder(horizontal_m=45 * FT, vertical_m=5 * FT),
    "bird": Cylinder(horizontal_m=35 * FT, vertical_m=10 * FT),
}


class ProtectionVolumes(StrictModel):
    """The volumes of every intruder class (module docstring's table)."""

    fixed_wing: ClassVolumes = ClassVolumes(
        nmac=MANNED_NMAC, well_clear=MANNED_WELL_CLEAR, alert_range_m=300.0
    )
    multirotor: ClassVolumes = ClassVolumes(nmac=SMALL_NMAC["multirotor"], alert_range_m=150.0)
    bird: ClassVolumes = ClassVolumes(nmac=SMALL_NMAC["bird"], alert_range_m=100.0)

    def of(self, kind: str) -> ClassVolumes:
        return getattr(self, str(kind))


PROTECTION = ProtectionVolumes()


def collision_given_inside(
    volume: Cylinder,
    sizes: tuple[tuple[Range, Range], tuple[Range, Range]],
    samples: int = 200_000,
    seed: int = DERIVATION_SEED,
) -> float:
    """P(collision | the miss lies inside ``volume``) by the first-order model of the module
    docstring, for two bodies of the given (span, height) ranges. The miss being uniform over
    the cylinder, the probability given the bodies is closed-form (the overlap's share of the
    disc times its share of the height), so only the bodies are sampled."""
    rng = np.random.default_rng(seed)
    (span_a, height_a), (span_b, height_b) = sizes
    span = 0.5 * (rng.uniform(*span_a, samples) + rng.uniform(*span_b, samples))
    height = 0.5 * (rng.uniform(*height_a, samples) + rng.uniform(*height_b, samples))
    horizontal = np.minimum(span / volume.horizontal_m, 1.0) ** 2
    vertical = np.minimum(height / volume.vertical_m, 1.0)
    return float(np.mean(horizontal * vertical))


def manned_bound() -> float:
    """P(collision | NMAC) of two manned aircraft in the manned NMAC, by the same model."""
    return collision_given_inside(MANNED_NMAC, (MANNED_SIZE, MANNED_SIZE))


def derive_small_nmac(kind: str, bound: float | None = None, max_ft: int = 200) -> Cylinder:
    """The smallest cylinder (sides in multiples of 5 ft, up to ``max_ft``) whose P(collision |
    inside) against a ``kind`` intruder is at most ``bound`` (default: :func:`manned_bound`)."""
    bound = manned_bound() if bound is None else bound
    sizes = (OWNSHIP_SIZE, INTRUDER_SIZES[kind])
    best: tuple[float, Cylinder] | None = None
    for horizontal_ft in range(5, max_ft + 1, 5):
        for vertical_ft in range(5, horizontal_ft + 1, 5):  # no taller than it is wide
            volume = Cylinder(horizontal_m=horizontal_ft * FT, vertical_m=vertical_ft * FT)
            size = horizontal_ft**2 * vertical_ft
            if best is not None and size >= best[0]:
                continue
            if collision_given_inside(volume, sizes, samples=20_000) <= bound:
                best = (size, volume)
    if best is None:
        raise ValueError(f"no cylinder up to {max_ft} ft bounds P(collision) by {bound}")
    return best[1]


def alert_range(kind: str, volume: Cylinder, closing_speed: float) -> float:
    """The alert range of a small intruder class (module docstring), rounded up to 50 m."""
    span = 0.5 * (OWNSHIP_SIZE[0][1] + INTRUDER_SIZES[kind][0][1])  # the larger bodies
    sideways = volume.horizontal_m + span
    turning_s = math.sqrt(2.0 * sideways / (GRAVITY * math.tan(math.radians(BANK_DEG))))
    needed = volume.horizontal_m + closing_speed * turning_s
    return 50.0 * math.ceil(needed / 50.0)
