"""Where each class of intruder is met: the altitude bands of the encounters drawn against it.

The ownship is a small UAV; the classes it meets do not share its sky evenly, so a Monte Carlo
suite draws each encounter's altitude (above ground, the ownship's; the intruder's follows from
the vertical miss) from the band of its intruder's class:

* ``fixed_wing`` 150–600 m. Manned aircraft fly at least 500 ft (152 m) above the surface away
  from congested areas (14 CFR 91.119(c)), and light aircraft cruise low: the band is the
  500–2000 ft layer where beyond-visual-line-of-sight small UAS and general aviation share the
  air, and where AOT's planned encounters were flown.
* ``multirotor`` 30–120 m. Small drones fly below 400 ft (122 m) above ground (14 CFR
  107.51(b); EU 2019/947 UAS.OPEN.010: 120 m).
* ``bird`` 30–150 m. Birds fly low: of the bird strikes with civil aircraft whose height was
  reported, about three quarters occurred below 500 ft (152 m) above ground (Dolbeer, "Height
  distribution of birds recorded by collisions with civil aircraft", Journal of Wildlife
  Management 70(5), 2006).

The lower bound of 30 m keeps the pair above trees and masts. The speeds are the catalogue's
(``intruders.py``): light aircraft from the stall of a Cessna 172 (about 24 m/s) to its cruise
(about 62 m/s); small multirotors at 5–18 m/s (consumer quadcopters' normal-mode top speed is
about 15 m/s); large birds at 8–18 m/s, the range of most of the 138 species measured by
Alerstam et al., "Flight speeds among bird species: allometric and phylogenetic effects", PLoS
Biology 5(8), 2007. Every class is drawn in every geometry: birds and drones fly any heading,
and a slow one ahead is overtaken as a slow aircraft is.
"""

from __future__ import annotations

from types import MappingProxyType

from skydodge.sim.intruders import IntruderKind

ENCOUNTER_ALTITUDE_M: MappingProxyType[IntruderKind, tuple[float, float]] = MappingProxyType(
    {
        IntruderKind.FIXED_WING: (150.0, 600.0),
        IntruderKind.MULTIROTOR: (30.0, 120.0),
        IntruderKind.BIRD: (30.0, 150.0),
    }
)
