"""Protection volumes per intruder class: the shipped figures are their derivation's, and every
encounter is judged against its own class's volume."""

import math

import numpy as np
import pytest

from skydodge.sim.camera import PinholeCamera
from skydodge.sim.encounters import CPA, GeneratorConfig, OwnshipInit, generate_suite, spec_from_cpa
from skydodge.sim.intruders import CATALOGUE, IntruderKind
from skydodge.sim.volumes import (
    FT,
    INTRUDER_SIZES,
    MANNED_NMAC,
    OWNSHIP_AIRSPEED,
    OWNSHIP_SIZE,
    PROTECTION,
    SMALL_NMAC,
    Cylinder,
    alert_range,
    collision_given_inside,
    derive_small_nmac,
    manned_bound,
)
from skydodge.sim.world import EncounterWorld


def fly(kind: IntruderKind, horizontal: float, vertical: float = 0.0):
    """The unequipped flight past one intruder at the designed miss; the world at its end."""
    speed = {IntruderKind.FIXED_WING: 40.0}.get(kind, 12.0)
    cpa = CPA(time_s=8.0, horizontal_miss_m=horizontal, vertical_miss_m=vertical,
              relative_heading_deg=180.0)  # fmt: skip
    spec = spec_from_cpa("pass", OwnshipInit(), kind, speed, cpa, 2.0)
    world = EncounterWorld(PinholeCamera(), dt=0.1)
    world.reset([spec])
    while not world.finished.all():
        world.step(world.mission_heading, np.zeros(1))
    return spec, world


@pytest.mark.parametrize("kind", ["multirotor", "bird"])
def test_the_shipped_small_nmacs_are_their_derivation(kind):
    volume = derive_small_nmac(kind)
    assert volume == SMALL_NMAC[kind] == PROTECTION.of(kind).nmac
    sides_ft = (volume.horizontal_m / FT, volume.vertical_m / FT)
    assert all(side == pytest.approx(round(side / 5) * 5) for side in sides_ft)  # 5-ft steps
    inside = collision_given_inside(volume, (OWNSHIP_SIZE, INTRUDER_SIZES[kind]))
    assert inside <= manned_bound()
    narrower = Cylinder(horizontal_m=volume.horizontal_m - 5 * FT, vertical_m=volume.vertical_m)
    assert collision_given_inside(narrower, (OWNSHIP_SIZE, INTRUDER_SIZES[kind])) > inside


def test_the_first_order_model_is_closed_form_for_fixed_bodies():
    """Bodies of fixed size (span 2 m, height 1 m on average): P = (1/R)² · (0.5/V)."""
    fixed = ((2.0, 2.0), (1.0, 1.0))
    volume = Cylinder(horizontal_m=4.0, vertical_m=2.0)
    assert collision_given_inside(volume, (fixed, fixed)) == pytest.approx((2 / 4) ** 2 * 0.5)
    assert collision_given_inside(Cylinder(horizontal_m=1.0, vertical_m=0.5), (fixed, fixed)) == 1


@pytest.mark.parametrize(
    ("kind", "edge"),
    [(IntruderKind.FIXED_WING, MANNED_NMAC), (IntruderKind.MULTIROTOR, SMALL_NMAC["multirotor"])],
)
def test_a_pass_at_the_edge_of_the_class_volume_is_not_an_nmac_and_inside_it_is(kind, edge):
    spec, world = fly(kind, edge.horizontal_m + 0.05)
    assert not world.nmac[0] and not spec.nmac_unequipped
    spec, world = fly(kind, edge.horizontal_m - 0.5)
    assert world.nmac[0] and spec.nmac_unequipped
    spec, world = fly(kind, 0.0, edge.vertical_m + 0.05)  # straight over it, just too high
    assert not world.nmac[0] and not spec.nmac_unequipped


def test_a_pass_outside_the_nmac_but_inside_well_clear_loses_well_clear_only():
    _, world = fly(IntruderKind.FIXED_WING, 400.0)
    assert world.lowc[0] and not world.nmac[0]
    _, world = fly(IntruderKind.FIXED_WING, 700.0)
    assert not world.lowc[0]
    _, world = fly(IntruderKind.BIRD, 0.0)  # a bird has no well clear, only its small NMAC
    assert world.nmac[0] and not world.lowc[0]


def test_a_drone_that_passes_100_m_away_is_no_longer_an_nmac():
    """The manned NMAC counted such a pass as a near collision; its own volume does not."""
    spec, world = fly(IntruderKind.MULTIROTOR, 100.0)
    assert not world.nmac[0] and not spec.nmac_unequipped


def test_colliding_encounters_are_drawn_inside_their_own_class_volume():
    config = GeneratorConfig(colliding_fraction=1.0, manoeuvre_probability=0.0)
    suite = generate_suite("colliding", 60, 7, config)
    for spec in suite.encounters:
        nmac = PROTECTION.of(spec.intruder.kind).nmac
        assert spec.cpa.horizontal_miss_m <= 40.0 / 152.4 * nmac.horizontal_m + 1e-9
        assert abs(spec.cpa.vertical_miss_m) <= 12.0 / 30.48 * nmac.vertical_m + 1e-9
        assert spec.nmac_unequipped
    assert {spec.intruder.kind for spec in suite.encounters} == set(IntruderKind)


def test_the_alert_range_is_where_a_turn_started_still_clears_the_volume():
    volume = SMALL_NMAC["multirotor"]
    closing = OWNSHIP_AIRSPEED + CATALOGUE[IntruderKind.MULTIROTOR].speed_range[1]
    sideways = volume.horizontal_m + 0.5 * (3.5 + 1.2)
    turning = math.sqrt(2 * sideways / (9.80665 * math.tan(math.radians(35.0))))
    needed = volume.horizontal_m + closing * turning
    assert alert_range("multirotor", volume, closing) == 50 * math.ceil(needed / 50)
    assert PROTECTION.multirotor.alert_range_m == alert_range("multirotor", volume, closing)
    bird = SMALL_NMAC["bird"]
    closing = OWNSHIP_AIRSPEED + CATALOGUE[IntruderKind.BIRD].speed_range[1]
    assert PROTECTION.bird.alert_range_m == alert_range("bird", bird, closing)
    assert PROTECTION.fixed_wing.alert_range_m == 300.0  # as the AOT challenge scores it
