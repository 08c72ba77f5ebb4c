import numpy as np
import pytest

from skydodge.eval.metrics import EncounterResult, bootstrap_ratio, summarise
from skydodge.eval.runner import RunConfig, run_suite
from skydodge.pipeline import AgentSpec
from skydodge.sim.encounters import (
    CPA,
    EncounterSuite,
    OwnshipInit,
    spec_from_cpa,
)
from skydodge.sim.intruders import IntruderKind
from skydodge.sim.volumes import MANNED_NMAC


def record(
    index,
    outcome,
    unequipped_nmac,
    miss,
    deviation=0.0,
    lowc=None,
    lowc_unequipped=None,
    tracked_s=0.0,
    reaches_alert=False,
    false_tracks=0,
):
    failed = outcome in ("nmac", "collision")
    return EncounterResult(
        index=index,
        name=f"e{index}",
        intruder="bird" if index % 2 else "fixed_wing",
        geometry="head_on",
        outcome=outcome,
        nmac=failed,
        lowc=failed if lowc is None else lowc,
        collision=outcome == "collision",
        min_horizontal_m=miss,
        min_vertical_m=0.0,
        min_separation_m=miss,
        first_detection_s=0.0,
        first_detection_range_m=1000.0 + index,
        manoeuvre_onset_s=None,
        path_deviation_m=deviation,
        duration_s=30.0,
        tracked_before_alert_s=tracked_s,
        reaches_alert=reaches_alert,
        false_tracks=false_tracks,
        nmac_unequipped=unequipped_nmac,
        lowc_unequipped=unequipped_nmac if lowc_unequipped is None else lowc_unequipped,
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
    bird = figures["by_class"]["bird"]
    assert (bird["encounters"], bird["colliding"]) == (5, 2)
    assert bird["nmac_rate"] == 1 / 2  # e1 collided, e3 did not
    assert bird["induced_nmac_rate"] == 0.0 and bird["risk_ratio"] == 1 / 2
    lo, hi = bird["risk_ratio_ci95"]
    assert 0.0 <= lo <= 1 / 2 <= hi <= 1.0


def test_the_detection_rate_counts_a_track_held_3_s_before_the_alert_range():
    results = [
        record(0, "goal", True, 300.0, tracked_s=3.0, reaches_alert=True),  # exactly 3 s: in
        record(1, "goal", True, 300.0, tracked_s=2.9, reaches_alert=True),
        record(2, "goal", True, 300.0, tracked_s=9.0, reaches_alert=False),  # not counted
        record(3, "goal", True, 300.0, tracked_s=8.0, reaches_alert=True, false_tracks=2),
    ]
    figures = summarise(results)
    assert (figures["edr"], figures["edr_encounters"]) == (2 / 3, 3)
    assert figures["false_tracks_per_hour"] == pytest.approx(2 / (4 * 30.0 / 3600))


def test_the_loss_of_well_clear_ratio_is_the_risk_ratio_of_the_larger_volume():
    results = [
        record(0, "goal", True, 300.0, lowc=True),  # clear of the NMAC, not of well clear
        record(2, "goal", False, 500.0, lowc=False, lowc_unequipped=True),
        record(4, "goal", False, 500.0, lowc=False, lowc_unequipped=False),
    ]
    figures = summarise(results)
    assert figures["lowc_ratio"] == 1 / 2 and figures["risk_ratio"] == 0.0
    assert figures["by_class"]["fixed_wing"]["lowc_ratio"] == 1 / 2


def test_the_bootstrap_interval_holds_the_true_ratio_as_often_as_it_says():
    """Synthetic samples with a known risk ratio (P(NMAC | equipped) = 0.1 of the colliding
    encounters, 0.02 induced on the safe ones, half colliding: true ratio 0.12): the 95%
    interval holds it in about 95% of the samples."""
    rng = np.random.default_rng(4)
    held = 0
    for _ in range(200):
        colliding = rng.random(400) < 0.5
        nmac = np.where(colliding, rng.random(400) < 0.1, rng.random(400) < 0.02)
        lo, hi = bootstrap_ratio(nmac, colliding, resamples=500, seed=int(rng.integers(1 << 30)))
        held += lo <= 0.12 <= hi
    assert 0.88 <= held / 200 <= 0.99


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
        known_nmac = (
            horizontal < MANNED_NMAC.horizontal_m and abs(vertical) < MANNED_NMAC.vertical_m
        )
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


def test_no_equipped_nmac_still_has_an_upper_bound_on_the_risk_ratio():
    """Zero NMACs in 12 colliding encounters is no proof of a zero risk ratio: the upper end
    is the exact binomial bound, 1 − 0.025^(1/12) = 0.264, over the unequipped rate of 1."""
    lo, hi = bootstrap_ratio(np.zeros(12, bool), np.ones(12, bool))
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 12))


def test_a_large_sample_is_bootstrapped_by_its_counts_to_the_same_interval():
    from skydodge.eval.metrics import MULTINOMIAL_ABOVE, bootstrap_ratio

    rng = np.random.default_rng(3)
    n = MULTINOMIAL_ABOVE - 1  # the largest sample still drawn index by index
    unequipped = rng.random(n) < 0.3
    equipped = unequipped & (rng.random(n) < 0.1) | (~unequipped & (rng.random(n) < 0.002))
    by_index = bootstrap_ratio(equipped, unequipped)
    doubled = bootstrap_ratio(np.tile(equipped, 2), np.tile(unequipped, 2))  # by counts
    ratio = equipped.sum() / unequipped.sum()
    assert by_index[0] < ratio < by_index[1]
    # Twice the sample: the interval narrows by about √2 about the same ratio.
    width, half = by_index[1] - by_index[0], doubled[1] - doubled[0]
    assert width / half == pytest.approx(np.sqrt(2), rel=0.15)
    assert doubled[0] < ratio < doubled[1]


def test_a_large_run_shows_its_risk_ratio_settling_on_its_first_n_encounters():
    from skydodge.eval.metrics import CONVERGENCE_FROM

    rng = np.random.default_rng(8)
    records = []
    for i in range(CONVERGENCE_FROM):
        colliding = rng.random() < 0.5
        failed = colliding and rng.random() < 0.2  # a true risk ratio of 0.2
        records.append(record(i, "nmac" if failed else "goal", colliding, 10.0))
    rows = summarise(records)["convergence"]
    assert [row["encounters"] for row in rows] == [1000, 2000, 5000, CONVERGENCE_FROM]
    widths = [row["all"]["risk_ratio_ci95"][1] - row["all"]["risk_ratio_ci95"][0] for row in rows]
    assert widths == sorted(widths, reverse=True)  # it narrows as the encounters grow
    assert rows[-1]["all"]["risk_ratio"] == summarise(records)["risk_ratio"]
    low, high = rows[-1]["all"]["risk_ratio_ci95"]
    assert low < 0.2 < high
    assert {"bird", "fixed_wing"} <= rows[0].keys()
    assert "convergence" not in summarise(records[:100])  # small runs: none
