import numpy as np
import pytest

from skydodge.eval.metrics import EncounterResult, summarise
from skydodge.eval.runner import RunConfig, run_suite
from skydodge.pipeline import AgentSpec
from skydodge.sim.encounters import (
    CPA,
    NMAC_HORIZONTAL_M,
    NMAC_VERTICAL_M,
    EncounterSuite,
    OwnshipInit,
    spec_from_cpa,
)
from skydodge.sim.intruders import IntruderKind


def record(index, outcome, unequipped_nmac, miss, deviation=0.0):
    failed = outcome in ("nmac", "collision")
    return EncounterResult(
        index=index,
        name=f"e{index}",
        intruder="bird" if index % 2 else "fixed_wing",
        geometry="head_on",
        outcome=outcome,
        nmac=failed,
        collision=outcome == "collision",
        min_horizontal_m=miss,
        min_vertical_m=0.0,
        min_separation_m=miss,
        first_detection_s=0.0,
        first_detection_range_m=1000.0 + index,
        manoeuvre_onset_s=None,
        path_deviation_m=deviation,
        duration_s=30.0,
        nmac_unequipped=unequipped_nmac,
        min_separation_unequipped_m=10.0 if unequipped_nmac else 300.0,
    )


def test_figures_of_hand_made_records_with_known_nmacs():
    results = [
        # four colliding unequipped: one NMAC and one collision remain, two are resolved
        record(0, "nmac", True, 10.0, deviation=10.0),
        record(1, "collision", True, 20.0),
        record(2, "goal", True, 300.0, deviation=50.0),
        record(3, "clear", True, 400.0),
        # six safe unequipped: the agent causes one NMAC
        record(4, "nmac", False, 100.0),
        *(record(i, "goal", False, 500.0) for i in range(5, 10)),
    ]
    figures = summarise(results)
    assert figures["encounters"] == 10
    assert (figures["colliding"], figures["safe"], figures["nmacs"]) == (4, 6, 3)
    assert figures["nmac_rate"] == 2 / 4
    assert figures["risk_ratio"] == 3 / 4  # the induced NMAC counts against the agent
    assert figures["induced_nmac_rate"] == 1 / 6
    assert figures["success_rate"] == 6 / 10
    assert figures["miss_median_m"] == 160.0  # over the colliding encounters: 10, 20, 300, 400
    assert figures["miss_p05_m"] == pytest.approx(10.0 + 0.05 * 3 * 10.0)
    assert figures["deviation_mean_m"] == 6.0
    assert figures["by_intruder"]["bird"] == {
        "encounters": 5,
        "nmac_rate": 1 / 2,  # e1 collided, e3 did not
        "induced_nmac_rate": 0.0,
    }


def test_empty_denominators_are_none_not_zero():
    safe_only = summarise([record(0, "goal", False, 300.0)])
    assert safe_only["nmac_rate"] is None and safe_only["risk_ratio"] is None
    assert safe_only["miss_median_m"] is None and safe_only["induced_nmac_rate"] == 0.0
    colliding_only = summarise([record(0, "nmac", True, 5.0)])
    assert colliding_only["induced_nmac_rate"] is None and colliding_only["risk_ratio"] == 1.0


# Straight-line encounters whose unequipped miss is known exactly: (horizontal, vertical) miss.
DESIGNED = [(50.0, 0.0), (100.0, 20.0), (100.0, 40.0), (200.0, 0.0), (0.0, -10.0)]


@pytest.fixture(scope="module")
def straight_suite():
    specs = [
        spec_from_cpa(
            f"straight-{i}",
            OwnshipInit(),
            IntruderKind.FIXED_WING,
            30.0,
            CPA(time_s=20.0, horizontal_miss_m=h, vertical_miss_m=v, relative_heading_deg=180),
        )
        for i, (h, v) in enumerate(DESIGNED)
    ]
    return EncounterSuite(name="straight", seed=3, encounters=specs)


def test_unequipped_trajectories_have_exactly_the_designed_misses(straight_suite):
    results = run_suite(straight_suite, RunConfig(agent=AgentSpec(name="none"))).results
    for result, (horizontal, vertical) in zip(results, DESIGNED, strict=True):
        known_nmac = horizontal < NMAC_HORIZONTAL_M and abs(vertical) < NMAC_VERTICAL_M
        assert result.nmac == result.nmac_unequipped == known_nmac
        assert result.min_horizontal_m == pytest.approx(horizontal, abs=1e-6)
        assert result.min_vertical_m == pytest.approx(abs(vertical), abs=1e-6)
        assert result.min_separation_m == pytest.approx(np.hypot(horizontal, vertical), abs=1e-6)
        assert result.first_detection_s is None and result.manoeuvre_onset_s is None
        assert result.path_deviation_m == pytest.approx(0.0, abs=1e-6)
    figures = summarise(results)
    assert (figures["colliding"], figures["nmac_rate"], figures["risk_ratio"]) == (3, 1.0, 1.0)
    assert figures["induced_nmac_rate"] == 0.0
    assert figures["miss_median_m"] == pytest.approx(np.hypot(50.0, 0.0), abs=1e-6)


def test_the_geometric_rule_resolves_the_head_on_encounters(straight_suite):
    results = run_suite(straight_suite, RunConfig(agent=AgentSpec(name="geometric"))).results
    figures = summarise(results)
    assert figures["nmac_rate"] == 0.0 and figures["risk_ratio"] == 0.0
    for result in results:
        assert result.first_detection_s == 0.0  # in view from the start
        assert result.first_detection_range_m == pytest.approx(30.0 * 20 + 25.0 * 20, rel=0.05)
        if not result.nmac_unequipped and result.manoeuvre_onset_s is None:
            continue  # a bearing that drifts will pass: the rule holds course
        # the rule turns once it has watched the bearing hold steady for 1 s
        assert result.manoeuvre_onset_s == pytest.approx(1.0)
        assert result.min_separation_m > result.min_separation_unequipped_m
        assert result.path_deviation_m > 100.0
    assert all(r.manoeuvre_onset_s is not None for r in results if r.nmac_unequipped)
