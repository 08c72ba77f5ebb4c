import json
from pathlib import Path

import numpy as np
import pytest

from skydodge.control.baselines import load_policy
from skydodge.envs.avoid import AvoidVisionEnv, EnvConfig
from skydodge.perception.saliency import make_method
from skydodge.perception.tracked import TrackedObservationEnv, TrackedObserver
from skydodge.perception.tracker import TrackerConfig

WIDTH, HEIGHT, MAX_BANK, HFOV = 80, 60, 0.6, np.radians(60.0)
POLICY = Path(__file__).parents[1] / "models" / "rbf_ac_policy.npz"


def square(column: int, row: int, side: int = 4) -> np.ndarray:
    saliency = np.zeros((HEIGHT, WIDTH), np.float32)
    saliency[row : row + side, column : column + side] = 1.0
    return saliency


def test_the_observation_is_avoid_v0_s_features_from_the_track():
    config = TrackerConfig(confirm_hits=3, confirm_window=3)
    observer = TrackedObserver((WIDTH, HEIGHT), MAX_BANK, 0.1, config, hfov=HFOV)
    first = observer.observe_maps([square(50, 20)], [0.3], [np.pi / 2])
    # Not confirmed yet: out of view, nothing seen so far (the centre), bank and heading known.
    np.testing.assert_allclose(first[0], [0, 0, 0, 0, 0, 0, 0, 0.5, 0.5], atol=1e-6)
    for _ in range(2):  # the same attitude: a camera that turned would see the blob move
        observation = observer.observe_maps([square(50, 20)], [0.3], [np.pi / 2])[0]
    u, v = 52 - WIDTH / 2, 22 - HEIGHT / 2
    expected_size = np.log1p(16) / np.log1p(WIDTH * HEIGHT)
    np.testing.assert_allclose(observation[:3], [u / 40, v / 30, expected_size], rtol=1e-5)
    assert observation[6] == 1.0 and observation.dtype == np.float32


def test_a_target_leaving_the_image_gives_the_goal_state_at_the_margin():
    observer = TrackedObserver(
        (WIDTH, HEIGHT), MAX_BANK, 0.1, TrackerConfig(max_coast=20), hfov=HFOV
    )
    for column in range(40, 77, 3):  # moving right at 30 px/s
        observer.observe_maps([square(column, 28)], [0.0], [0.0])
    for _ in range(10):  # gone: the track coasts out of the image
        observation = observer.observe_maps([np.zeros((HEIGHT, WIDTH), np.float32)], [0], [0])
    assert observation[0, 6] == 0.0 and observation[0, 0] == pytest.approx(1.0)
    assert observation[0, 2] == 0.0 and np.all(observation[0, 3:6] == 0.0)


@pytest.mark.parametrize(("jump", "reacquired"), [(11, True), (13, False)])
def test_a_track_that_loses_a_jumped_target_re_acquires_it_within_its_radius(jump, reacquired):
    config = TrackerConfig(reacquire_sizes=3.0)  # 4×4 px: √O = 4, radius 12 px
    observer = TrackedObserver((WIDTH, HEIGHT), MAX_BANK, 0.1, config, hfov=HFOV)
    for _ in range(5):
        observer.observe_maps([square(30, 28)], [0.0], [0.0])
    track_id = observer.tracker.track_id[0]
    observer.observe_maps([square(30 + jump, 28)], [0.0], [0.0])
    tracker, extraction = observer.tracker, observer.extractions[0]
    assert extraction.reacquired == reacquired and tracker.track_id[0] == track_id
    assert tracker.confirmed[0] and tracker.misses[0] == (0 if reacquired else 1)
    u = tracker.image_state()[0][0, 0]
    assert u == pytest.approx(32 + jump - WIDTH / 2, abs=0.5) if reacquired else abs(u + 8) < 1


def test_a_target_cut_by_the_margin_updates_only_the_coordinate_along_it():
    observer = TrackedObserver((WIDTH, HEIGHT), MAX_BANK, 0.1, TrackerConfig(), hfov=HFOV)
    for _ in range(5):
        observer.observe_maps([square(72, 28, side=6)], [0.0], [0.0])
    before = observer.tracker.image_state()[0][0]
    cut = np.zeros((HEIGHT, WIDTH), np.float32)
    cut[30:36, 76:80] = 1.0  # the target slid 4 px right and 2 down, and is cut at the margin
    observer.observe_maps([cut], [0.0], [0.0])
    after = observer.tracker.image_state()[0][0]
    assert observer.extractions[0].chosen.cut_u and observer.tracker.misses[0] == 0
    assert after[1] - before[1] > 0.5  # v followed the blob
    assert abs(after[0] - before[0]) < 1.0 and abs(after[2] - before[2]) < 0.05  # u, ln O held
    fresh = TrackedObserver((WIDTH, HEIGHT), MAX_BANK, 0.1, TrackerConfig(), hfov=HFOV)
    fresh.observe_maps([cut], [0.0], [0.0])
    assert not fresh.tracker.active[0]  # a cut blob starts no track


def test_the_wrapper_flies_avoid_vision_on_the_tracked_state_with_the_shipped_policy():
    env = TrackedObservationEnv(
        AvoidVisionEnv(EnvConfig(suite="smoke")), make_method("tophat"), TrackerConfig()
    )
    policy = load_policy(str(POLICY), 10.0)
    policy.reset(1)
    observation, info = env.reset(seed=0, options={"index": 0})
    assert env.observation_space.shape == (9,) and "ttc_s" in info
    for _ in range(20):
        assert env.observation_space.contains(observation)
        action = policy.act(observation[None])[0]
        observation, reward, *_, info = env.step(action)
        assert np.isfinite(reward) and {"tracked", "ttc_std_s", "range_m"} <= info.keys()
    env.close()


def test_the_wrapper_refuses_an_env_that_gives_no_frames():
    from skydodge.envs.avoid import AvoidEnv

    with pytest.raises(TypeError, match="wraps AvoidVision-v0"):
        TrackedObservationEnv(AvoidEnv(), make_method("tophat"))


def test_track_cli_writes_the_figures_and_a_video(tmp_path):
    from typer.testing import CliRunner

    from skydodge.cli import app
    from skydodge.sim.encounters import CPA, EncounterSuite, OwnshipInit, save_suite, spec_from_cpa
    from skydodge.sim.intruders import IntruderKind

    cpa = CPA(time_s=4.0, horizontal_miss_m=20.0, vertical_miss_m=0.0, relative_heading_deg=180)
    spec = spec_from_cpa("short", OwnshipInit(), IntruderKind.FIXED_WING, 30.0, cpa, 1.0)
    suite = tmp_path / "suite.json"
    save_suite(EncounterSuite(name="short", encounters=[spec]), suite)
    runner, out = CliRunner(), tmp_path / "track.json"
    args = ["track", "eval", "--suite", str(suite), "--method", "truth-noise", "--json", str(out)]
    result = runner.invoke(app, [*args, "--workers", "1"])
    assert result.exit_code == 0, result.output
    keys = ("track_held", "pred_rmse_px", "pred_rmse_hold_px", "pred_rmse_drop30_px")
    keys += ("ttc_rel_err_median", "false_tracks_per_min")
    figures = json.loads(out.read_text())
    assert set(keys) <= figures.keys() and figures["frames"] == 51
    assert list(figures["by_kind"]) == ["fixed_wing"]  # the figures again, per intruder kind
    assert figures["by_kind"]["fixed_wing"]["track_held"] == figures["track_held"]
    video = tmp_path / "track.mp4"
    args = ["track", "run", "--suite", str(suite), "--method", "truth-noise", "--out", str(video)]
    assert runner.invoke(app, args).exit_code == 0 and video.stat().st_size > 0


def test_a_looming_target_takes_the_track_from_a_clutter_blob_that_held_it():
    """A fixed 4×4 clutter blob, brighter, holds the track from the first frame; a target on a
    collision course (τ = 3 s at its first frame, its side growing as 1/τ) appears elsewhere:
    the challenger tracks it, and takes over the obstacle's track, identity and all."""
    observer = TrackedObserver((WIDTH, HEIGHT), MAX_BANK, 0.1, hfov=HFOV)

    def frame(t: float) -> np.ndarray:
        saliency = square(10, 40)
        if t >= 0.5:
            side = 2 * 3.0 / (3.5 - t)  # 2 px at τ = 3 s, 4 px at 1.5 s
            top, left = int(20 - side / 2), int(55 - side / 2)
            saliency[top : top + round(side), left : left + round(side)] = 0.99
        return saliency

    owners = []
    for step in range(30):
        observer.observe_maps([frame(0.1 * step)], [0.0], [0.0])
        owners.append((observer.tracker.track_id[0], observer.tracker.image_state()[0][0, 0]))
    clutter_id, clutter_u = owners[4]
    assert clutter_u == pytest.approx(12 - WIDTH / 2, abs=0.5)  # the clutter's, at first
    target_id, target_u = owners[-1]
    assert target_id != clutter_id and target_u == pytest.approx(55 - WIDTH / 2, abs=1.5)
    assert observer.challenger.track_id[0] == clutter_id  # swapped, not restarted


def test_without_a_faster_looming_rival_the_track_stays():
    observer = TrackedObserver((WIDTH, HEIGHT), MAX_BANK, 0.1, hfov=HFOV)
    for _ in range(30):  # two fixed blobs: neither closes, the first track keeps the obstacle
        saliency = square(10, 40)
        saliency[20:24, 55:59] = 0.99
        observer.observe_maps([saliency], [0.0], [0.0])
    assert observer.tracker.image_state()[0][0, 0] == pytest.approx(12 - WIDTH / 2, abs=0.5)
    assert observer.challenger.confirmed[0]
