import json

import numpy as np
import pytest

from skydodge.envs.avoid import EnvConfig
from skydodge.eval.runner import RunConfig, resolve_eval_suite, run_suite
from skydodge.perception import PerceptionError
from skydodge.perception.sensor_model.fit import fit
from skydodge.perception.sensor_model.model import (
    AGE_EDGES_S,
    IMAGE_FEATURES,
    SIZE_EDGES,
    SensorModel,
    SensorObserver,
    load_for_env,
    size_band,
    uniform,
)
from skydodge.perception.sensor_model.record import FORMAT, REQUEST_FILE, _write, encounter_file
from skydodge.pipeline import AgentSpec
from skydodge.sim.world import Truth

ENV = EnvConfig()  # the paper camera, 10 Hz
KINDS, BANDS, AGES = 3, len(SIZE_EDGES) - 1, len(AGE_EDGES_S) - 1


def synthetic_model(
    acquire=1.0, lose=0.0, mean=0.0, std=0.0, rho=0.5, clutter_rate=0.0, bank=(), reacquire=None
) -> SensorModel:
    """A model of known tables; ``bank``: clutter tracks of the fixed-wing class, (L, 6) each;
    ``reacquire`` by default ``acquire``."""
    starts = np.concatenate([[0], np.cumsum([len(track) for track in bank])]).astype(int)
    return SensorModel(
        acquire=np.full((KINDS, 2, BANDS), acquire),
        reacquire=np.full((KINDS, 2, BANDS), acquire if reacquire is None else reacquire),
        lose=np.full((KINDS, 2, BANDS), lose),
        mean=np.full((KINDS, AGES, BANDS, IMAGE_FEATURES), mean),
        std=np.full((KINDS, AGES, BANDS, IMAGE_FEATURES), std),
        rho=np.full((KINDS, IMAGE_FEATURES), rho),
        clutter_rate=np.full(KINDS, clutter_rate),
        clutter_features=np.concatenate(bank) if bank else np.zeros((0, IMAGE_FEATURES)),
        clutter_start=starts,
        clutter_kind=np.zeros(len(bank), int),
        meta={
            "camera_preset": ENV.camera_preset,
            "camera": ENV.camera.model_dump(mode="json"),
            "frame_rate_hz": ENV.frame_rate_hz,
            "confirm_hits": 3,
        },
    )


def truth_at(num: int, u=0.1, pixels=20.0, visible=True) -> tuple[np.ndarray, Truth]:
    """N encounters' true observation and truth: a fixed-wing target at ``(u, 0)``, in the sky."""
    state = np.zeros((num, 9), np.float32)
    state[:, 0] = u
    state[:, 2] = np.log1p(pixels) / np.log1p(ENV.camera.width * ENV.camera.height)
    state[:, 6] = visible
    truth = Truth(
        pixels=np.full(num, pixels),
        visible=np.full(num, visible),
        above_horizon=np.ones(num, bool),
        kind=np.zeros(num, int),
    )
    return state, truth


def test_draws_are_uniform_and_each_encounters_own():
    seeds = np.arange(20000, dtype=np.uint64)
    draws = uniform(seeds, frame=3, purpose=1)
    assert draws.min() > 0 and draws.max() < 1
    assert abs(draws.mean() - 0.5) < 0.01 and abs(draws.var() - 1 / 12) < 0.003
    assert np.array_equal(uniform(seeds[5:6], 3, 1), draws[5:6])  # the batch does not matter
    assert not np.allclose(uniform(seeds, 4, 1), draws)  # the frame does
    assert not np.allclose(uniform(seeds, 3, 2), draws)  # and the purpose
    assert abs(np.corrcoef(draws, uniform(seeds, 3, 2))[0, 1]) < 0.03


def test_a_perfect_chain_shows_the_truth_once_the_track_is_confirmed():
    observer = SensorObserver(synthetic_model(), ENV.frame_rate_hz)
    observer.reset([1, 2])
    state, truth = truth_at(2)
    shown = [observer.observe_truth(state, truth, np.ones(2, bool)) for _ in range(5)]
    # Confirmed at the third frame in view (confirm_hits 3), no sooner.
    assert [bool(frame[0, 6]) for frame in shown] == [False, False, True, True, True]
    np.testing.assert_allclose(shown[-1][:, :6], state[:, :6], atol=1e-6)
    assert observer.track_ids().tolist() == [0, 0]  # one track each, kept


def test_a_lost_track_comes_back_with_a_new_id_and_an_unseen_target_never_does():
    observer = SensorObserver(synthetic_model(lose=1.0), ENV.frame_rate_hz)
    observer.reset([7])
    state, truth = truth_at(1)
    ids = []
    for _ in range(6):
        observer.observe_truth(state, truth, np.ones(1, bool))
        ids.append(int(observer.track_ids()[0]))
    assert ids == [-1, -1, 0, 1, 2, 3]  # lost each frame, re-acquired each frame: new tracks
    observer = SensorObserver(synthetic_model(acquire=0.0), ENV.frame_rate_hz)
    observer.reset([7])
    for _ in range(20):
        assert observer.observe_truth(state, truth, np.ones(1, bool))[0, 6] == 0.0


def test_errors_follow_their_ar1_process():
    rho, std = 0.9, 0.01
    observer = SensorObserver(synthetic_model(std=std, rho=rho), ENV.frame_rate_hz)
    observer.reset(range(4000))
    state, truth = truth_at(4000)
    errors = []
    for _ in range(40):
        errors.append(observer.observe_truth(state, truth, np.ones(4000, bool))[:, 0] - 0.1)
    errors = np.array(errors[3:])  # confirmed from the third frame
    assert abs(errors.std() - std) < 0.001
    lag_one = np.mean(errors[1:] * errors[:-1]) / np.mean(errors**2)
    assert abs(lag_one - rho) < 0.02


def test_clutter_tracks_replay_their_bank_while_nothing_is_tracked():
    bank = [np.tile([-0.8, 0.5, 0.01, 0.0, 0.0, 0.0], (4, 1))]
    observer = SensorObserver(synthetic_model(acquire=0.0, clutter_rate=1.0, bank=bank), 10.0)
    observer.reset([3])
    state, truth = truth_at(1)
    frames = [observer.observe_truth(state, truth, np.ones(1, bool)) for _ in range(9)]
    assert all(frame[0, 6] == 1.0 for frame in frames[:4])
    np.testing.assert_allclose(frames[0][0, :2], [-0.8, 0.5])
    assert observer.track_ids()[0] >= 1  # a second clutter track by now: a new id


def write_recording(folder, model, encounters=30, frames=300, seed=0):
    """Recordings of a synthetic chain: the sensor model itself, so the fit must give it back."""
    folder.mkdir()
    request = {
        "format": FORMAT,
        "suite": "synthetic",
        "suite_seed": seed,
        "kinds": ["fixed_wing"] * encounters,
        "run": RunConfig(agent=AgentSpec(name="vision"), env=ENV).model_dump(mode="json"),
    }
    (folder / REQUEST_FILE).write_text(json.dumps(request))
    observer = SensorObserver(model, ENV.frame_rate_hz)
    observer.reset(range(seed, seed + encounters))
    state, truth = truth_at(encounters)
    half = np.array([ENV.camera.width, ENV.camera.height]) / 2
    kept = {name: [] for name in ("estimate", "track_id")}
    for _ in range(frames):
        kept["estimate"].append(observer.observe_truth(state, truth, np.ones(encounters, bool)))
        kept["track_id"].append(observer.track_ids())
    for row in range(encounters):
        _write(
            encounter_file(folder, row),
            {
                "time_s": np.arange(frames) * ENV.dt,
                "observation": np.repeat(state[row : row + 1], frames, axis=0),
                "estimate": np.array([frame[row] for frame in kept["estimate"]]),
                "track_id": np.array([ids[row] for ids in kept["track_id"]]),
                "engaged": np.zeros(frames, bool),
                "pixels": np.full(frames, truth.pixels[row]),
                "uv_px": np.tile(state[row, :2] * half, (frames, 1)),
                "visible": np.ones(frames, bool),
                "above_horizon": np.ones(frames, bool),
                "range_m": np.full(frames, 500.0),
            },
        )


def test_the_fit_gives_back_the_tables_of_the_chain_it_was_recorded_from(tmp_path):
    bank = [np.tile([-0.8, 0.6, 0.01, 0.0, 0.0, 0.0], (6, 1))]
    known = synthetic_model(
        acquire=0.2,
        reacquire=0.5,
        lose=0.05,
        mean=0.002,
        std=0.004,
        rho=0.8,
        clutter_rate=0.03,
        bank=bank,
    )
    write_recording(tmp_path / "chain", known, encounters=60)
    fitted = fit([tmp_path / "chain"])
    cell = (0, 0, size_band(np.array([20.0]))[0])  # fixed wing, sky, 10–30 px
    assert fitted.acquire[cell] == pytest.approx(0.2, abs=0.05)  # once an encounter
    assert fitted.reacquire[cell] == pytest.approx(0.5, abs=0.05)
    assert fitted.lose[cell] == pytest.approx(0.05, abs=0.01)
    assert fitted.mean[0, 2, cell[2], 0] == pytest.approx(0.002, abs=0.0005)
    assert fitted.std[0, 2, cell[2], 0] == pytest.approx(0.004, abs=0.0005)
    assert fitted.rho[0, 0] == pytest.approx(0.8, abs=0.05)
    assert fitted.clutter_rate[0] == pytest.approx(0.03, abs=0.01)
    assert len(fitted.clutter_kind) > 10
    lengths = np.diff(fitted.clutter_start)  # each to its end, or cut by the obstacle's track
    assert lengths.max() == 6 and lengths.min() >= 1
    # Classes never recorded borrow the recorded one's tables.
    assert fitted.acquire[1, 0, cell[2]] == pytest.approx(fitted.acquire[cell], abs=0.02)


def test_model_files_round_trip_and_the_wrong_ones_are_refused(tmp_path):
    model = synthetic_model(acquire=0.3)
    model.save(tmp_path / "model.npz")
    loaded = load_for_env(tmp_path / "model.npz", ENV)
    np.testing.assert_array_equal(loaded.acquire, model.acquire)
    with pytest.raises(PerceptionError, match="fitted to the 'paper' camera"):
        load_for_env(tmp_path / "model.npz", EnvConfig(camera_preset="daa-half"))
    (tmp_path / "junk.npz").write_bytes(b"not a model")
    with pytest.raises(PerceptionError, match=r"junk\.npz"):
        load_for_env(tmp_path / "junk.npz", ENV)
    with pytest.raises(PerceptionError, match="not found"):
        load_for_env(tmp_path / "none.npz", ENV)


def test_the_vision_agent_on_the_model_flies_the_same_in_any_batch(tmp_path):
    synthetic_model(acquire=0.3, lose=0.02, std=0.003, rho=0.9).save(tmp_path / "m.npz")
    suite = resolve_eval_suite("mc:12:5")
    spec = AgentSpec(name="vision", observer="sensor-model", sensor_model=str(tmp_path / "m.npz"))
    lines = []
    for chunk in (12, 5):
        path = tmp_path / f"run{chunk}.jsonl"
        run_suite(suite, RunConfig(agent=spec, env=ENV, chunk=chunk), results=path)
        records = [json.loads(line)["result"] for line in path.read_text().splitlines()[1:]]
        lines.append(sorted(json.dumps(r) for r in records))
    assert lines[0] == lines[1]
    detected = [json.loads(line)["first_detection_s"] for line in lines[0]]
    assert any(value is not None for value in detected)


def test_the_sensor_model_stands_in_for_the_detector_not_beside_it():
    with pytest.raises(ValueError, match="stands in for the detector"):
        AgentSpec(name="vision", observer="sensor-model", detector="models/detector_cnn.onnx")
    with pytest.raises(ValueError, match="only agent 'vision'"):
        AgentSpec(name="oracle", observer="sensor-model")


def test_block_suites_resume_block_by_block_and_refuse_another_run(tmp_path, monkeypatch):
    from skydodge.eval import EvalError, blocks
    from skydodge.outputs import OutputError

    monkeypatch.setattr(blocks, "BLOCK", 5)
    synthetic_model(acquire=0.3, std=0.003).save(tmp_path / "m.npz")
    spec = AgentSpec(name="vision", observer="sensor-model", sensor_model=str(tmp_path / "m.npz"))
    run = RunConfig(agent=spec, env=ENV, chunk=3)
    first = blocks.run_blocks(12, 4, run, tmp_path / "run")
    assert [r.index for r in first.results] == list(range(12)) and first.flown == 12
    assert sorted(p.name for p in (tmp_path / "run").glob("block-*")) == [
        "block-00000.jsonl",
        "block-00001.jsonl",
        "block-00002.jsonl",
    ]
    (tmp_path / "run" / "block-00001.jsonl").unlink()  # as if its worker had been killed
    again = blocks.run_blocks(12, 4, run, tmp_path / "run")
    assert again.flown == 5 and again.results == first.results
    # Block b is the suite drawn from (seed, b): its own encounters, whatever else is flown.
    assert blocks.block_suite(4, 1, 5, ENV.generator).encounters[0].name.startswith("mcb-4-00001")
    with pytest.raises(OutputError, match="another run"):
        blocks.run_blocks(12, 5, run, tmp_path / "run")
    with pytest.raises(EvalError, match="mcb:N:SEED"):
        blocks.parse("mcb:0:1")


def test_an_mcb_run_refuses_what_it_cannot_honour_in_one_line(tmp_path):
    from typer.testing import CliRunner

    from skydodge.cli import app
    from skydodge.eval import EvalError

    base = ["eval", "--suite", "mcb:10:1", "--agent", "oracle", "--json", str(tmp_path / "r.json")]
    for extra, says in (
        (["--fresh"], "delete it to start over"),
        (["--count", "3"], "an mcb suite is its N"),
        (["--address", "127.0.0.1:1"], "pass --backend ray"),
    ):
        outcome = CliRunner().invoke(app, base + extra)  # main() prints it as one line, exit 2
        assert isinstance(outcome.exception, EvalError) and says in str(outcome.exception)
    assert not (tmp_path / "r.blocks").exists()


def test_a_training_env_through_the_sensor_model_observes_what_the_chain_would_give():
    """The same encounters with and without the model: the rewards are the true state's, the
    first observation sees nothing, the tracked ones carry the chain's error, and a seed
    fixes them all."""
    from skydodge.envs.avoid import STATE_FEATURES
    from skydodge.envs.vector import AvoidVectorEnv
    from skydodge.sim.encounters import GeneratorConfig

    visible, u = STATE_FEATURES.index("visible"), STATE_FEATURES.index("u")
    config = EnvConfig(generator=GeneratorConfig(colliding_fraction=1.0)).with_camera("daa-half")

    def sensed_env():
        model = load_for_env(None, config)
        return AvoidVectorEnv(16, config, sensor=SensorObserver(model, config.frame_rate_hz))

    sensed, twin, true = sensed_env(), sensed_env(), AvoidVectorEnv(16, config)
    first, _ = sensed.reset(seed=3)
    np.testing.assert_array_equal(first, twin.reset(seed=3)[0])
    truth, _ = true.reset(seed=3)
    assert not first[:, visible].any() and truth[:, visible].any()  # nothing tracked yet
    np.testing.assert_array_equal(first[:, visible + 1 :], truth[:, visible + 1 :])  # the INS's
    errors = []
    for _ in range(200):
        action = np.zeros((16, 2))
        observed, reward, terminated, truncated, _ = sensed.step(action)
        np.testing.assert_array_equal(observed, twin.step(action)[0])
        truth, true_reward, *_ = true.step(action)
        np.testing.assert_array_equal(reward, true_reward)
        if (terminated | truncated).any():
            break  # the next episodes are drawn after the sensor's seeds: no longer twins
        both = (observed[:, visible] > 0.5) & (truth[:, visible] > 0.5)
        errors += list(observed[both, u] - truth[both, u])
    assert len(errors) > 100  # tracks were confirmed
    typical = np.median(np.abs(errors))  # (the largest are clutter tracks shown instead)
    assert 0 < typical < 0.02  # the chain's error on the obstacle's bearing: not zero, small
