"""The camera's sight lines: what covers pixels before an NMAC (``sim/sight.py``)."""

import pytest

from skydodge.sim.camera import CameraConfig
from skydodge.sim.encounters import GeneratorConfig, generate_suite
from skydodge.sim.sight import sight_lines, table


@pytest.fixture(scope="module")
def aircraft():
    generator = GeneratorConfig(intruders=["fixed_wing"], colliding_fraction=1.0)
    return generate_suite("aircraft", 12, seed=3, config=generator)


def test_twice_the_focal_length_sees_four_times_the_area_at_the_same_range(aircraft):
    # O grows as f², so O ≥ 4 px with 2f happens exactly where O ≥ 1 px does with f.
    narrow = sight_lines(aircraft, CameraConfig())["by_class"]["fixed_wing"]
    sharp = sight_lines(aircraft, CameraConfig(width=640, height=480))["by_class"]
    sharp = sharp["fixed_wing"]
    assert sharp["colliding"] == narrow["colliding"] > 0
    assert sharp["px_4"]["range_median_m"] == pytest.approx(
        narrow["px_1"]["range_median_m"], rel=0.03
    )
    assert sharp["px_4"]["lead_median_s"] == pytest.approx(narrow["px_1"]["lead_median_s"], abs=0.1)
    # Bigger pixel counts come later: nearer, and with less time left.
    assert narrow["px_1"]["range_median_m"] > narrow["px_4"]["range_median_m"]
    assert narrow["px_1"]["lead_median_s"] > narrow["px_4"]["lead_median_s"] > 0


def test_only_colliding_encounters_are_counted():
    generator = GeneratorConfig(intruders=["bird"], colliding_fraction=0.0)
    safe = generate_suite("safe", 6, seed=4, config=generator)
    assert sight_lines(safe)["by_class"] == {}


def test_the_table_has_a_column_per_pixel_count_and_says_never_for_a_size_never_reached():
    seen = {"range_median_m": 321.4, "before_nmac": 0.99, "lead_median_s": 3.456}
    unseen = {"range_median_m": None, "before_nmac": 0.0, "lead_median_s": 0.0}
    figures = {"by_class": {"bird": {"colliding": 5, "px_10": unseen, "px_4": seen}}}
    header, rows = table(figures)
    assert header == ["intruder", "colliding", "O ≥ 4 px", "O ≥ 10 px"]
    assert rows == [["bird", "5", "321 m · 99.0% · 3.46 s", "never · 0.0% · 0.00 s"]]
