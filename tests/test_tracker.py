import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter
from pydantic import ValidationError

from skydodge.geometry import body_to_world
from skydodge.perception.tracker import (
    DIM_Z,
    Tracker,
    TrackerConfig,
    camera_rotation,
    from_image,
    image_jacobian,
    measurement_noise,
    process_noise,
    rotation_in_state,
    to_image,
    transition,
)

DT, FOCAL = 0.1, 277.0


def encounter(rng, num: int, frames: int, yaw_rate: float = 0.0):
    """Straight-line 3-D encounters in a camera yawing at ``yaw_rate``: a 2-m target passing
    8–20 m beside and 2–6 m above the camera at 50 m/s, its closest approach at 4 s; returns
    the exact (u, v, ln O), range over closing speed, and the camera→world rotations per frame.
    """
    t = np.arange(frames) * DT
    miss = np.column_stack([np.zeros(num), rng.uniform(8, 20, num), -rng.uniform(2, 6, num)])
    world = miss[:, None, :] + (4.0 - t)[None, :, None] * np.array([50.0, 0.0, 0.0])
    camera = body_to_world(0.0, 0.0, yaw_rate * t)  # (frames, 3, 3)
    p = np.einsum("kji,nkj->nki", camera, world)
    z = np.stack([FOCAL * p[..., 1] / p[..., 0], FOCAL * p[..., 2] / p[..., 0]], -1)
    size = np.log((FOCAL * 2.0 / p[..., 0]) ** 2)
    rate = np.einsum("nki,i->nk", world, [-50.0, 0, 0]) / np.linalg.norm(world, axis=-1)
    return np.concatenate([z, size[..., None]], -1), np.linalg.norm(world, axis=-1) / -rate, camera


def cv_in_image(config: TrackerConfig) -> KalmanFilter:
    """The constant-velocity filter on (u, v, ln O) that this tracker replaced, as reference."""
    kf = KalmanFilter(dim_x=6, dim_z=3)
    kf.F, kf.H = transition(DT), np.hstack([np.eye(3), np.zeros((3, 3))])
    kf.Q = np.kron([[DT**4 / 4, DT**3 / 2], [DT**3 / 2, DT**2]], np.diag([30.0, 30.0, 0.1]) ** 2)
    return kf


def test_a_straight_encounter_is_predicted_and_timed_near_cpa_far_better_than_cv_in_image():
    rng = np.random.default_rng(0)
    num, frames, ahead = 20, 36, 5  # to 0.4 s before CPA, the target ~500 px
    z, tau_true, _ = encounter(rng, num, frames)
    noisy = z + rng.normal(0, [0.3, 0.3, 0.05], z.shape)
    config = TrackerConfig()
    tracker = Tracker(config, DT, num, FOCAL)
    references = [cv_in_image(config) for _ in range(num)]
    errors, cv_errors, tau_errors = [], [], []
    for k in range(frames - ahead):
        tracker.predict()
        tracker.update(noisy[:, k])
        for n, kf in enumerate(references):
            if k == 0:
                kf.x, kf.P = np.r_[noisy[n, 0], 0, 0, 0][:, None], np.diag([1, 1, 0.1, 1e3, 1e3, 1])
            else:
                kf.predict()
                kf.update(noisy[n, k], R=measurement_noise(config, np.exp(noisy[n, k, 2])))
        if k >= frames - ahead - 10:  # the last second scored: the bearing accelerates
            future = z[:, k + ahead, :2]
            errors += list(np.linalg.norm(tracker.trajectory(0.5)[:, -1] - future, axis=1))
            cv = np.array([(kf.x[:2, 0] + 0.5 * kf.x[3:5, 0]) for kf in references])
            cv_errors += list(np.linalg.norm(cv - future, axis=1))
            tau_errors += list(np.abs(tracker.time_to_collision().tau / tau_true[:, k] - 1))
    rmse, cv_rmse = np.sqrt(np.mean(np.square(errors))), np.sqrt(np.mean(np.square(cv_errors)))
    assert rmse < 3.0 and rmse < cv_rmse / 5
    assert np.median(tau_errors) < 0.05
    assert np.all(tracker.confirmed)


def test_the_camera_s_rotation_between_frames_is_taken_out_of_the_image_motion():
    rng = np.random.default_rng(1)
    num, frames = 10, 31
    z, tau_true, camera = encounter(rng, num, frames, yaw_rate=0.15)  # 2.6 °/frame, 13 px
    figures = {}
    for compensated in (True, False):
        tracker = Tracker(TrackerConfig(), DT, num, FOCAL)
        errors = []
        for k in range(frames):
            turn = np.broadcast_to(camera_rotation(camera[k - 1], camera[k]), (num, 3, 3))
            tracker.predict(turn if k and compensated else None)
            if k >= 10:  # where the filter expects the target, before it sees it
                errors += list(np.linalg.norm(to_image(tracker.x)[:, :2] - z[:, k, :2], axis=1))
            tracker.update(z[:, k])
        tau_error = np.abs(tracker.time_to_collision().tau / tau_true[:, -1] - 1).max()
        figures[compensated] = np.sqrt(np.mean(np.square(errors))), tau_error
    (rmse, tau_error), (rmse_turning, tau_error_turning) = figures[True], figures[False]
    assert rmse < 0.1 and rmse_turning > 20 * rmse
    assert tau_error < 0.01 and tau_error_turning > 10 * tau_error


def test_the_batched_filter_is_filterpy_s_extended_kalman_filter():
    config = TrackerConfig()
    rng = np.random.default_rng(2)
    tracker = Tracker(config, DT, 1, FOCAL)
    tracker.update(np.array([[10.0, -4.0, np.log(6.0)]]))  # initiation
    reference = ExtendedKalmanFilter(dim_x=6, dim_z=3)
    reference.x, reference.P = tracker.x[0].copy()[:, None], tracker.P[0].copy()
    for k in range(40):
        turn = body_to_world(0.01 * k, 0.0, 0.02)[None]
        G = rotation_in_state(turn, FOCAL)[0]
        reference.F = G @ transition(DT)
        reference.Q = G @ process_noise(config, DT, reference.x[2:3, 0], FOCAL)[0] @ G.T
        tracker.predict(turn)
        reference.predict()
        z = np.array([[10 + 3 * k * DT, -4 - k * DT, np.log(6 + k)]]) + rng.normal(0, 0.3, 3)
        if k % 7 == 3:  # a missed frame: prediction only, in both
            z[:] = np.nan
        else:
            reference.update(
                z[0][:, None],
                lambda x: image_jacobian(x[:, 0])[:DIM_Z],
                lambda x: to_image(x[:, 0])[:DIM_Z, None],
                R=measurement_noise(config, np.exp(z[0, 2])),
            )
        tracker.update(z)
        np.testing.assert_allclose(tracker.x[0], reference.x[:, 0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(tracker.P[0], reference.P, rtol=1e-8, atol=1e-14)


def test_the_image_state_and_its_jacobian_are_exact():
    x = np.array([[3.0, -1.0, 0.2, 0.5, 0.3, -0.04]])
    np.testing.assert_allclose(from_image(to_image(x)), x, rtol=1e-12)
    step = 1e-7
    numeric = np.column_stack(
        [(to_image(x + step * e) - to_image(x - step * e))[0] / (2 * step) for e in np.eye(6)]
    )
    np.testing.assert_allclose(image_jacobian(x)[0], numeric, rtol=1e-5, atol=1e-6)


def step(tracker: Tracker, detected: bool) -> None:
    tracker.predict()
    tracker.update(np.array([[5.0, 5.0, np.log(20.0)]]) if detected else np.full((1, 3), np.nan))


def test_m_of_n_confirms_and_drops_tentative_tracks_at_the_configured_counts():
    config = TrackerConfig(confirm_hits=3, confirm_window=4)
    tracker = Tracker(config, DT)
    for detected, confirmed in ((True, False), (False, False), (True, False), (True, True)):
        step(tracker, detected)
        assert tracker.confirmed[0] == confirmed
    hopeless = Tracker(config, DT)
    step(hopeless, True)
    step(hopeless, False)
    assert hopeless.active[0]  # 1 hit + 2 frames left can still make 3
    step(hopeless, False)
    assert not hopeless.active[0]  # 1 hit + 1 frame left cannot


def test_a_confirmed_track_coasts_for_max_coast_frames_with_growing_covariance_then_is_deleted():
    config = TrackerConfig(confirm_hits=2, confirm_window=2, max_coast=5)
    tracker = Tracker(config, DT)
    for _ in range(5):
        step(tracker, True)
    track_id, variance = tracker.track_id[0], tracker.image_state()[1][0, 0, 0]
    for miss in range(1, 6):
        step(tracker, False)
        assert tracker.confirmed[0] and tracker.misses[0] == miss
        assert tracker.image_state()[1][0, 0, 0] > variance
        variance = tracker.image_state()[1][0, 0, 0]
    step(tracker, False)
    assert not tracker.active[0] and not tracker.confirmed[0] and tracker.track_id[0] == -1
    step(tracker, True)  # a new detection starts a new, tentative track
    assert tracker.active[0] and not tracker.confirmed[0] and tracker.track_id[0] != track_id


def test_a_track_pushed_behind_the_camera_is_deleted_not_handed_on_as_nan():
    tracker = Tracker(TrackerConfig(confirm_hits=2, confirm_window=2), DT)
    for _ in range(3):
        step(tracker, True)
    assert tracker.confirmed[0]
    tracker.x[0, 2] = -1e-3  # what a large innovation can do to c = 1/√O
    tracker.update(np.full((1, 3), np.nan))
    assert not tracker.active[0] and not tracker.confirmed[0]
    assert np.all(np.isfinite(tracker.image_state()[0]))


def test_time_to_collision_of_a_target_on_the_axis():
    tracker = Tracker(TrackerConfig(size_noise=0.08), DT, num=2)  # exact sizes, trusted as such
    range_m = np.array([[100.0], [50.0]]) + np.array([[-10.0], [10.0]]) * np.arange(60) * DT
    pixels = (FOCAL * 2.0 / range_m) ** 2  # closing at 10 m/s from 100 m; receding from 50 m
    for k in range(50):
        tracker.predict()
        tracker.update(np.column_stack([np.zeros((2, 2)), np.log(pixels[:, k])]))
    ttc = tracker.time_to_collision()
    assert ttc.tau[0] == pytest.approx(range_m[0, 49] / 10.0, rel=1e-2)
    assert ttc.closing[0] and not ttc.receding[0] and 0 < ttc.tau_std[0] < 0.3 * ttc.tau[0]
    assert ttc.tau[1] == np.inf and ttc.receding[1] and not ttc.closing[1]


def test_tau_is_estimated_before_the_approach_is_significant():
    """With the default (distrustful) size noise, a target closing from 10 s out has a τ within
    10% after 3 s of track, a second before the approach stands out of the noise (tracker.py,
    Time to collision): the estimate and the flag answer different questions."""
    tracker = Tracker(TrackerConfig(), DT)
    range_m = 100.0 - 10.0 * np.arange(45) * DT
    flags = []
    for k, pixels in enumerate((FOCAL * 2.0 / range_m) ** 2):
        tracker.predict()
        tracker.update(np.array([[0.0, 0.0, np.log(pixels)]]))
        ttc = tracker.time_to_collision()
        flags.append(bool(ttc.closing[0]))
        if k == 29:
            assert ttc.tau[0] == pytest.approx(range_m[k] / 10.0, rel=0.1)
    assert not any(flags[:30]) and flags[-1]


def test_predictions_follow_the_straight_relative_flight_of_the_model():
    tracker = Tracker(TrackerConfig(), DT)
    for k in range(30):
        tracker.predict()
        tracker.update(np.array([[2.0 * k * DT, -1.0 * k * DT, 3.0 + 0.2 * k * DT]]))
    path = tracker.trajectory(0.5)
    assert path.shape == (1, 5, 2)
    a, b, c, da, db, dc = tracker.x[0]
    np.testing.assert_allclose(
        path[0, -1], [(a + 0.5 * da) / (c + 0.5 * dc), (b + 0.5 * db) / (c + 0.5 * dc)]
    )
    mean, covariance = tracker.predict_ahead(0.5)
    np.testing.assert_allclose(mean[0, :2], path[0, -1])
    assert covariance[0, 0, 0] > tracker.image_state()[1][0, 0, 0]


def test_measurement_noise_grows_with_size_for_the_centre_and_shrinks_for_ln_o():
    config = TrackerConfig()
    small, large = measurement_noise(config, np.array([4.0, 400.0]))
    assert large[0, 0] > small[0, 0] and large[2, 2] < small[2, 2]


def test_the_confirmation_window_must_hold_the_hits():
    with pytest.raises(ValidationError, match="confirm_hits 5 exceeds confirm_window 3"):
        TrackerConfig(confirm_hits=5, confirm_window=3)
