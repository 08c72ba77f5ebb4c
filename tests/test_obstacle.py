import numpy as np
import pytest

from skydodge.perception.blobs import CONFIRM_PEAK, detection_threshold
from skydodge.perception.obstacle import Gate, extract
from skydodge.perception.tracked import TrackedObserver
from skydodge.perception.tracker import TrackerConfig

SHAPE = (60, 80)


def blob_map() -> np.ndarray:
    saliency = np.zeros(SHAPE, np.float32)
    saliency[20:23, 30:33] = 0.8  # the target: 9 px centred on pixel (31, 21)
    saliency[21, 31] = 0.99  # its peak confirms it (module doc of obstacle.py, step 1)
    saliency[50:52, 70:72] = 1.0  # brighter clutter, far away
    return saliency


def test_candidates_have_centred_coordinates_pixel_count_peak_and_mean():
    extraction = extract(blob_map(), SHAPE)
    assert extraction.problem is None and len(extraction.candidates) == 2
    clutter, target = extraction.candidates  # strongest (highest peak) first
    assert (clutter.u, clutter.v, clutter.pixels, clutter.peak) == (31.0, 21.0, 4, 1.0)
    assert target.u == pytest.approx(31.5 - 40) and target.v == pytest.approx(21.5 - 30)
    assert target.pixels == 9 and target.peak == pytest.approx(0.99)
    assert target.mean == pytest.approx((8 * 0.8 + 0.99) / 9)
    assert extraction.chosen == clutter  # no track: the strongest


def test_gating_rejects_a_far_clutter_blob():
    gate = Gate(np.array([-8.0, -8.0]), np.eye(2) * 4.0, threshold=13.8)
    chosen = extract(blob_map(), SHAPE, gate).chosen
    assert (chosen.u, chosen.v) == pytest.approx((-8.5, -8.5))
    only_clutter = blob_map()
    only_clutter[20:23, 30:33] = 0.0
    assert extract(only_clutter, SHAPE, gate).chosen is None


def test_a_fragment_nearer_the_predicted_centre_does_not_replace_the_target_s_body():
    saliency = np.zeros(SHAPE, np.float32)
    saliency[20:26, 30:36] = 0.99  # the body, 36 px, centred 6 px left of the prediction
    saliency[23, 39] = 0.98  # a one-pixel wingtip, 0.5 px from the predicted centre
    predicted = np.array([39.0 - 40, 23.0 - 30, np.log(36.0)])
    gate = Gate(predicted, np.diag([9.0, 9.0, 0.1]), threshold=13.8)
    chosen = extract(saliency, SHAPE, gate).chosen
    assert chosen.pixels == 36
    centre_only = Gate(predicted[:2], np.diag([9.0, 9.0]), threshold=13.8)
    assert extract(saliency, SHAPE, centre_only).chosen.pixels == 1  # what size tells apart


def test_the_threshold_adapts_to_a_bright_map_above_its_floor():
    assert detection_threshold(np.zeros(SHAPE)) == 0.5
    bright = np.full(SHAPE, 0.4, np.float32)
    bright[10:12, 10:12] = 0.7
    assert detection_threshold(bright) == pytest.approx(0.8, abs=1e-3)
    assert extract(bright, SHAPE).candidates == []


def test_a_blob_is_outlined_at_the_threshold_and_confirmed_by_its_peak():
    saliency = np.zeros(SHAPE, np.float32)
    saliency[10:14, 10:14] = 0.6  # 16 px above the threshold of 0.5 …
    saliency[11, 11] = 0.985  # … confirmed by one pixel: all 16 are the target's
    saliency[40:44, 40:44] = CONFIRM_PEAK - 0.02  # strong, but never reaches the confirmation
    (blob,) = extract(saliency, SHAPE).candidates
    assert blob.pixels == 16 and blob.peak == pytest.approx(0.985)


@pytest.mark.parametrize(
    ("saliency", "problem"),
    [
        (np.full(SHAPE, np.nan, np.float32), "4800 NaN or infinite"),
        (np.where(blob_map() > 0, np.inf, 0).astype(np.float32), "13 NaN or infinite"),
        (np.zeros((0, 0), np.float32), "empty"),
        (np.zeros((SHAPE[1], SHAPE[0]), np.float32), "shape (80, 60), expected (60, 80)"),
        (np.zeros((*SHAPE, 3), np.float32), "shape (60, 80, 3)"),
        (np.zeros(SHAPE, np.uint8), "dtype uint8"),
        ([[0.0]], "a list, not a NumPy array"),
    ],
)
def test_bad_maps_are_flagged_and_the_tracking_loop_coasts_through_them(saliency, problem):
    extraction = extract(saliency, SHAPE)
    assert problem in extraction.problem and extraction.chosen is None
    config = TrackerConfig(confirm_hits=2, confirm_window=2, max_coast=3)
    observer = TrackedObserver((SHAPE[1], SHAPE[0]), 0.6, 0.1, config, hfov=np.radians(60.0))
    good = blob_map()
    good[50:52, 70:72] = 0.0
    for _ in range(3):
        observer.observe_maps([good], [0.0], [0.0])
    observation = observer.observe_maps([saliency], [0.0], [0.0])
    assert observer.extractions[0].problem == extraction.problem
    assert observer.tracker.confirmed[0] and observer.tracker.misses[0] == 1
    assert np.all(np.isfinite(observation)) and observation[0, 6] == 1.0


def test_a_blob_cut_by_the_margin_is_a_partial_measurement():
    saliency = np.zeros(SHAPE, np.float32)
    saliency[20:26, 0:3] = 0.99  # cut by the left margin: u and O are the visible part's
    saliency[0:2, 40:44] = 0.99  # cut by the top margin
    saliency[40:43, 40:43] = 0.99  # whole
    left, whole, top = extract(saliency, SHAPE).candidates  # by saliency mass: 18, 9, 8 px
    assert (left.cut_u, left.cut_v, top.cut_u, top.cut_v, whole.cut) == (1, 0, 0, 1, 0)
    np.testing.assert_allclose(left.measured(), [1.5 - 40, 23.0 - 30, np.nan])  # no ln O
    np.testing.assert_allclose(top.measured(), [42.0 - 40, 1.0 - 30, np.nan])
    np.testing.assert_allclose(whole.measured(), [41.5 - 40, 41.5 - 30, np.log(9)])
    # Gated on (u, v) alone, u 6.5 px off (σ 2), with the cut's variance added across the margin.
    centre, covariance = np.array([-45.0, -7.0, np.log(40.0)]), np.diag([4.0, 4.0, 0.1])
    assert Gate(centre, covariance, 13.8).distances([left])[0] == pytest.approx(6.5**2 / 4)
    loose = Gate(centre, covariance, 13.8, cut_variance=32.0)
    assert loose.distances([left])[0] == pytest.approx(6.5**2 / 36) and loose.inside([left])[0]
    assert not Gate(centre + np.array([0, 9, 0]), covariance, 13.8, cut_variance=32.0).inside(
        [left]
    )[0]


def test_a_confirmed_track_re_acquires_a_jumped_target_within_its_radius_only():
    saliency = np.zeros(SHAPE, np.float32)
    saliency[20:30, 40:50] = 0.99  # 100 px centred at (5, -5): 25 px from the prediction
    predicted, covariance = np.array([-20.0, -5.0, np.log(100.0)]), np.diag([4.0, 4.0, 0.1])
    extraction = extract(saliency, SHAPE, Gate(predicted, covariance, 13.8, reacquire_px=30.0))
    assert extraction.reacquired and extraction.chosen.pixels == 100
    assert extract(saliency, SHAPE, Gate(predicted, covariance, 13.8, 20.0)).chosen is None
    inside = Gate(np.array([5.0, -5.0, np.log(100.0)]), covariance, 13.8, reacquire_px=30.0)
    assert not extract(saliency, SHAPE, inside).reacquired
