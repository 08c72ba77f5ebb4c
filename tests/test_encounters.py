import json

import numpy as np
import pytest

from skydodge.errors import EncounterError
from skydodge.sim.airspace import ENCOUNTER_ALTITUDE_M
from skydodge.sim.encounters import (
    CPA,
    GeneratorConfig,
    Geometry,
    OwnshipInit,
    generate_suite,
    line_of_sight_in_view,
    load_spec,
    load_suite,
    resolve_suite,
    save_suite,
    spec_from_cpa,
)
from skydodge.sim.intruders import CATALOGUE, IntruderKind


def straight_line_miss(spec):
    """Closed-form CPA of the two straight, level flights a spec describes."""

    def velocity(heading_deg, speed):
        psi = np.radians(heading_deg)
        return speed * np.array([np.cos(psi), np.sin(psi)])

    p = np.array(
        [spec.intruder.north_m - spec.ownship.north_m, spec.intruder.east_m - spec.ownship.east_m]
    )
    v = velocity(spec.intruder.heading_deg, spec.intruder.speed) - velocity(
        spec.ownship.heading_deg, spec.ownship.airspeed
    )
    t = -p @ v / (v @ v)
    return t, np.linalg.norm(p + v * t)


@pytest.mark.parametrize("relative_heading", [180.0, 120.0, -60.0, 5.0])
def test_spec_from_cpa_passes_at_the_designed_miss(relative_heading):
    cpa = CPA(
        time_s=20.0,
        horizontal_miss_m=35.0,
        vertical_miss_m=-8.0,
        relative_heading_deg=relative_heading,
        side=-1,
    )
    speed = 10.0 if abs(relative_heading) < 30 else 40.0
    spec = spec_from_cpa(
        "t",
        OwnshipInit(heading_deg=33.0),
        IntruderKind.FIXED_WING if speed == 40.0 else IntruderKind.MULTIROTOR,
        speed,
        cpa,
    )
    t, miss = straight_line_miss(spec)
    assert t == pytest.approx(20.0) and miss == pytest.approx(35.0)
    assert spec.intruder.altitude_m == pytest.approx(spec.ownship.altitude_m - 8.0)
    assert spec.duration_s > cpa.time_s
    # 35 m is inside an aircraft's NMAC, and clear of a multirotor's small one (volumes.py)
    assert spec.nmac_unequipped == (speed == 40.0)


def test_parallel_equal_speed_flight_has_no_cpa():
    cpa = CPA(time_s=20.0, horizontal_miss_m=0.0, vertical_miss_m=0.0, relative_heading_deg=0.0)
    with pytest.raises(EncounterError, match="relative speed"):
        spec_from_cpa("t", OwnshipInit(airspeed=25.0), IntruderKind.FIXED_WING, 25.0, cpa)


def test_same_seed_same_suite_and_json_round_trip(tmp_path):
    first = generate_suite("a", 40, seed=7)
    assert first == generate_suite("a", 40, seed=7)
    assert first != generate_suite("a", 40, seed=8)
    path = tmp_path / "suite.json"
    save_suite(first, path)
    assert load_suite(path) == first
    assert resolve_suite(str(path)) == first


def test_generator_honours_fraction_kinds_and_visibility():
    config = GeneratorConfig(
        colliding_fraction=0.25, intruders=[IntruderKind.BIRD], geometries=[Geometry.CROSSING_LEFT]
    )
    suite = generate_suite("b", 200, seed=1, config=config)
    colliding = np.mean([spec.nmac_unequipped for spec in suite.encounters])
    assert colliding == pytest.approx(0.25, abs=0.08)
    assert {spec.intruder.kind for spec in suite.encounters} == {IntruderKind.BIRD}
    for spec in suite.encounters:
        assert 30.0 <= spec.cpa.relative_heading_deg <= 150.0
        assert line_of_sight_in_view(spec, np.array([0.0]), config)


def test_crossing_from_the_left_starts_on_the_left_of_the_image():
    suite = generate_suite(
        "c",
        30,
        seed=2,
        config=GeneratorConfig(colliding_fraction=1.0, geometries=[Geometry.CROSSING_LEFT]),
    )
    for spec in suite.encounters:
        psi = np.radians(spec.ownship.heading_deg)
        offset = np.array([spec.intruder.north_m, spec.intruder.east_m])
        assert offset @ np.array([-np.sin(psi), np.cos(psi)]) < 0  # to the left


def test_bad_files_are_reported_by_name(tmp_path):
    missing = tmp_path / "nope.json"
    with pytest.raises(EncounterError, match=r"nope\.json"):
        load_suite(missing)
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(EncounterError, match=r"broken\.json"):
        load_suite(broken)
    suite = json.loads(generate_suite("d", 2, seed=3).model_dump_json())
    suite["encounters"][1]["intruder"]["speed"] = -5
    invalid = tmp_path / "invalid.json"
    invalid.write_text(json.dumps(suite))
    with pytest.raises(EncounterError, match=r"invalid\.json[\s\S]*encounters.1.intruder.speed"):
        load_suite(invalid)
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"name": "x"}))
    with pytest.raises(EncounterError, match=r"spec\.json"):
        load_spec(spec)
    with pytest.raises(EncounterError, match="unknown suite"):
        resolve_suite("no-such-suite")


def test_each_class_is_met_in_its_own_altitude_band_and_speed_range():
    suite = generate_suite("mc", 300, 11)
    seen = set()
    for spec in suite.encounters:
        kind = spec.intruder.kind
        seen.add(kind)
        low, high = ENCOUNTER_ALTITUDE_M[kind]
        assert low <= spec.ownship.altitude_m <= high
        speed_low, speed_high = CATALOGUE[kind].speed_range
        if spec.cpa.geometry is not Geometry.OVERTAKING:
            assert speed_low <= spec.intruder.speed <= speed_high
    assert seen == set(IntruderKind)
    drones = [s.ownship.altitude_m for s in suite.encounters if s.intruder.kind == "multirotor"]
    assert max(drones) <= 120.0 < 150.0  # below Part 107's 400 ft, under every aircraft


def test_invalid_generator_config_is_rejected():
    with pytest.raises(ValueError, match="time_to_cpa_s"):
        GeneratorConfig(time_to_cpa_s=(30.0, 10.0))
    with pytest.raises(ValueError, match="colliding_fraction"):
        GeneratorConfig(colliding_fraction=1.5)
    with pytest.raises(ValueError, match="no band for the intruder class multirotor"):
        GeneratorConfig(altitude_m={"fixed_wing": (150.0, 600.0)})


@pytest.mark.parametrize("name", ["standard", "smoke", "validation", "heldout", "tracking"])
def test_shipped_suites_are_reproduced_by_their_seed_and_generator(name):
    """Every field as shipped, the numbers to a few ulp: NumPy's vectorised sines and cosines
    may differ in the last bit from one CPU to another."""
    shipped = resolve_suite(name)
    again = generate_suite(name, len(shipped), shipped.seed, shipped.generator)
    assert _numbers_approx(again.model_dump(mode="json")) == shipped.model_dump(mode="json")


def _numbers_approx(value):
    """``value`` with every float wrapped in ``pytest.approx`` (nested dicts and lists)."""
    if isinstance(value, dict):
        return {key: _numbers_approx(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_numbers_approx(item) for item in value]
    if isinstance(value, float):
        return pytest.approx(value, rel=1e-12, abs=1e-12)
    return value
