import math
import subprocess
import sys
import warnings

import numpy as np
import pytest
from py_sod_metrics import MAE, Emeasure, Fmeasure, Smeasure

from skydodge.perception import PerceptionError
from skydodge.perception.blobs import Truth, find_blobs
from skydodge.perception.saliency.metrics import (
    FrameScore,
    SaliencyEvaluator,
    paired_detections,
    score_frame,
)
from skydodge.perception.saliency.size import SizeCalibration


def known_maps(count=5, shape=(60, 80), seed=0):
    """Masks of random boxes and maps that are noisy, blurred versions of them."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        mask = np.zeros(shape, bool)
        y, x = rng.integers(0, shape[0] - 10), rng.integers(0, shape[1] - 10)
        mask[y : y + rng.integers(2, 10), x : x + rng.integers(2, 10)] = True
        noisy = 0.7 * mask + rng.uniform(0.0, 0.5, shape)
        yield np.clip(noisy, 0.0, 1.0), mask


def test_standard_metrics_agree_with_pysodmetrics():
    evaluator = SaliencyEvaluator()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Fmeasure (v1) announces its retirement
        fmeasure = Fmeasure(beta=0.3)
    mae, sm, em = MAE(), Smeasure(), Emeasure()
    for pred, mask in known_maps():
        evaluator.step(pred, mask)
        for metric in (fmeasure, mae, sm, em):
            metric.step(pred, mask, normalize=False)
    ours = evaluator.results("known")
    reference = fmeasure.get_results()
    curve = reference["fm"]["curve"]
    assert ours["maxF"] == pytest.approx(curve.max())
    assert ours["meanF"] == pytest.approx(curve.mean())
    assert ours["adpF"] == pytest.approx(reference["fm"]["adp"])
    assert ours["MAE"] == pytest.approx(mae.get_results()["mae"])
    assert ours["Sm"] == pytest.approx(sm.get_results()["sm"])
    assert ours["Em"] == pytest.approx(em.get_results()["em"]["curve"].mean())
    assert ours["curves"]["precision"] == pytest.approx(reference["pr"]["p"][::-1])
    assert ours["curves"]["F"] == pytest.approx(curve[::-1])


def test_standard_metrics_of_hand_made_maps():
    mask = np.zeros((20, 20), bool)
    mask[:2, :20] = True  # 10 % of the image
    evaluator = SaliencyEvaluator()
    evaluator.step(np.full((20, 20), 0.25), mask)
    assert evaluator.results("flat")["MAE"] == pytest.approx(0.9 * 0.25 + 0.1 * 0.75)
    perfect = SaliencyEvaluator()
    perfect.step(mask.astype(np.float32), mask)
    assert perfect.results("perfect")["maxF"] == pytest.approx(1.0)
    assert perfect.results("perfect")["MAE"] == 0.0


def test_an_object_on_the_right_edge_has_a_finite_s_measure():
    mask = np.zeros((30, 40), bool)
    mask[10, 39] = True
    evaluator = SaliencyEvaluator()
    evaluator.step(mask.astype(np.float32), mask)
    assert np.isfinite(evaluator.results("edge")["Sm"])


def test_the_tracker_does_not_import_pysodmetrics():
    """Only an evaluation pays for pysodmetrics (and scikit-learn through it): the tracker and
    the size calibration use the detection rules and size bands of ``metrics``, not its
    standard metrics."""
    probe = "import sys, skydodge.perception.tracked; print('py_sod_metrics' in sys.modules)"
    loaded = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    )
    assert loaded.stdout.strip() == "False"


def target_mask():
    mask = np.zeros((60, 80), bool)
    mask[20:23, 30:33] = True  # 9 px, box (30, 20, 33, 23), centroid (31.5, 21.5)
    return mask


def test_detection_of_a_hand_made_map_with_a_known_answer():
    saliency = np.zeros((60, 80), np.float32)
    saliency[21:26, 31:36] = 0.99  # 25 px, centroid (33.5, 23.5): 2√2 px from the truth
    saliency[50:52, 70:72] = 0.98  # weaker: a false alarm
    score = score_frame(saliency, target_mask())
    assert score.band == "<10" and score.detected and score.false_alarms == 1
    assert score.centroid_err_px == pytest.approx(2 * np.sqrt(2))
    assert score.o_rel_err == pytest.approx((25 - 9) / 9)
    # A detector known to draw a 9-px target as a 25-px blob: read through the calibration
    # that says so (one knot, unit slope in ln O), the blob's O is the truth's.
    bloated = SizeCalibration(np.log([25.0]), np.log([9.0]))
    calibrated = score_frame(saliency, target_mask(), bloated)
    assert calibrated.o_rel_err == pytest.approx(0.0, abs=1e-12)
    assert SaliencyEvaluator(bloated).step(saliency, target_mask()) == calibrated


def test_the_strongest_blob_is_the_highest_peak_even_when_smaller():
    saliency = np.zeros((60, 80), np.float32)
    saliency[40:55, 5:25] = 0.98  # big, weaker clutter
    saliency[21, 31] = 1.0  # the target's one bright pixel
    blobs = find_blobs(saliency)
    assert (blobs[0].x, blobs[0].y, blobs[0].pixels) == (31.5, 21.5, 1)
    score = score_frame(saliency, target_mask())
    assert score.detected and score.false_alarms == 1 and score.centroid_err_px == 0.0


def test_the_ground_truth_box_grows_by_three_pixels():
    truth = Truth.of(target_mask())
    assert truth.box == (30, 20, 33, 23) and (truth.x, truth.y) == (31.5, 21.5)
    assert truth.contains(36.0, 21.5) and not truth.contains(36.5, 21.5)
    assert truth.contains(30, 17) and not truth.contains(30, 16.9)


def test_faint_and_unconfirmed_responses_are_ignored_and_a_miss_is_a_false_alarm():
    faint = np.zeros((60, 80), np.float32)
    faint[21, 31] = 0.4  # under the threshold's floor
    faint[40:42, 40:42] = 0.9  # above it, but its peak does not confirm it
    assert find_blobs(faint) == []
    # At a lower confirmation level (measuring what the confirmation does), it is a blob.
    assert [(b.x, b.y, b.pixels) for b in find_blobs(faint, confirm_peak=0.8)] == [(41, 41, 4)]
    miss = np.zeros((60, 80), np.float32)
    miss[5, 70] = 0.99
    score = score_frame(miss, target_mask())
    assert not score.detected and score.false_alarms == 1 and score.centroid_err_px is None


def test_frames_without_an_obstacle_count_toward_false_alarms_only():
    evaluator = SaliencyEvaluator()
    blank = np.zeros((60, 80), np.float32)
    blank[10, 10] = blank[40, 40] = 1.0
    evaluator.step(blank, np.zeros((60, 80), bool))
    hit = np.zeros((60, 80), np.float32)
    hit[21, 31] = 1.0
    evaluator.step(hit, target_mask())
    results = evaluator.results("two")
    assert results["Pd"] == 1.0 and results["FA_per_image"] == 1.0
    assert results["obstacle_frames"] == 1 and results["by_size"]["none"]["FA_per_image"] == 2.0
    assert results["by_size"]["<10"]["Pd"] == 1.0 and results["by_size"][">100"]["Pd"] is None


@pytest.mark.parametrize(
    ("pixels", "band"), [(9, "<10"), (10, "10-100"), (100, "10-100"), (101, ">100")]
)
def test_size_bands(pixels, band):
    mask = np.zeros((20, 20), bool)
    mask.ravel()[:pixels] = True
    assert Truth.of(mask).band == band


def test_targets_above_and_below_the_horizon_are_scored_apart_where_it_is_known():
    evaluator = SaliencyEvaluator()
    hit = np.zeros((60, 80), np.float32)
    hit[21, 31] = 1.0
    evaluator.step(hit, target_mask(), above_horizon=True)
    evaluator.step(np.zeros((60, 80), np.float32), target_mask(), above_horizon=False)  # missed
    evaluator.step(hit, target_mask(), above_horizon=False)
    evaluator.step(hit, target_mask())  # real data: no horizon in its metadata
    by_horizon = evaluator.results("split")["by_horizon"]
    assert by_horizon["above"]["Pd"] == 1.0 and by_horizon["above"]["obstacle_frames"] == 1
    assert by_horizon["below"]["Pd"] == 0.5 and by_horizon["below"]["Pd_by_size"]["<10"] == 0.5
    assert by_horizon["below"]["Pd_by_size"][">100"] is None
    unknown = SaliencyEvaluator()
    unknown.step(hit, target_mask())
    assert "by_horizon" not in unknown.results("real")


def scores(bands_and_hits):
    return [FrameScore(band, hit, 0, None, None) for band, hit in bands_and_hits]


def test_paired_detections_count_target_by_target_with_the_exact_sign_test():
    """Model B finds 20 targets of >= 10 px that A misses, A 4 that B misses: the sign test's
    two-sided p is twice the binomial tail P(X <= 4 | n = 24, 1/2). Small targets and frames
    without an obstacle count only in "all" and nowhere, respectively."""
    a = [("10-100", True)] * 30 + [(">100", True)] * 4 + [("10-100", False)] * 20
    b = [("10-100", True)] * 30 + [(">100", False)] * 4 + [("10-100", True)] * 20
    a += [("10-100", False)] * 5 + [("<10", True)] * 3 + [("none", False)] * 7
    b += [("10-100", False)] * 5 + [("<10", False)] * 3 + [("none", False)] * 7
    paired = paired_detections(scores(a), scores(b))
    big = paired[">=10"]
    assert (big["targets"], big["both"], big["only_first"], big["only_other"]) == (59, 30, 4, 20)
    assert big["neither"] == 5
    tail = sum(math.comb(24, k) for k in range(5)) / 2**24
    assert big["p_value"] == pytest.approx(2 * tail, rel=1e-9)
    assert paired["all"]["targets"] == 62 and paired["all"]["only_first"] == 7
    equal = paired_detections(scores(a[:30]), scores(b[:30]))[">=10"]
    assert equal["only_first"] == equal["only_other"] == 0 and equal["p_value"] == 1.0


def test_paired_detections_refuse_scores_of_different_frames():
    with pytest.raises(PerceptionError, match="same frames"):
        paired_detections(scores([("<10", True)]), scores([("none", False)]))
