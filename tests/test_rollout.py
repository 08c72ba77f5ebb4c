"""The one rollout: every caller's outcomes come from it, and configs reach every part."""

import numpy as np
import pytest

from skydodge import rollout
from skydodge.control.baselines import geometric_rule
from skydodge.control.engage import EngagedPolicy
from skydodge.control.evaluate import evaluate
from skydodge.envs.avoid import EnvConfig
from skydodge.eval.runner import RunConfig, agent_and_renderer, encounter_seeds, run_suite
from skydodge.geometry import focal_length_px
from skydodge.pipeline import AgentSpec, StateAgent, make_agent
from skydodge.rollout import fly
from skydodge.sim.camera import PinholeCamera
from skydodge.sim.encounters import CPA, OwnshipInit, generate_suite, spec_from_cpa
from skydodge.sim.intruders import IntruderKind
from skydodge.sim.render import Renderer

FLOWN = EnvConfig(terminate_on_nmac=False)


def head_on(name: str = "head-on", seconds: float = 3.0, miss_m: float = 0.0):
    cpa = CPA(
        time_s=seconds, horizontal_miss_m=miss_m, vertical_miss_m=0.0, relative_heading_deg=180
    )
    return spec_from_cpa(name, OwnshipInit(), IntruderKind.FIXED_WING, 40.0, cpa, 1.0)


def test_the_vision_agent_reads_the_frames_with_the_renderers_camera_and_frame_rate():
    """A camera other than the default (640 × 480 over 40°, at 20 Hz): the tracker's image size,
    focal length and frame interval, and the collision-course window, are the renderer's."""
    camera = {"width": 640, "height": 480, "hfov_deg": 40.0}
    env = EnvConfig(camera=camera, frame_rate_hz=20.0)
    agent, renderer = agent_and_renderer(RunConfig(agent=AgentSpec(name="vision"), env=env))
    agent.reset([0])
    tracked = agent.observer.tracked
    rendered = renderer.camera
    assert (tracked.width, tracked.height) == (rendered.width, rendered.height) == (640, 480)
    assert tracked.tracker.focal_px == pytest.approx(rendered.focal_px)
    assert tracked.tracker.focal_px == pytest.approx(focal_length_px(640, np.radians(40.0)))
    assert tracked.tracker.dt == pytest.approx(0.05)
    assert agent.policy.policy.judge_frames == 20  # one second of this env's frames
    flight = fly(
        agent,
        [head_on()],
        [encounter_seeds(0, 0)],
        env.model_copy(update={"terminate_on_nmac": False}),
        renderer,
    )
    assert flight.encounter_frames == round(head_on().duration_s * 20)  # at 20 frames/s
    assert np.isfinite(flight.first_detection[0])  # it sees the intruder it flies toward


def test_the_hook_sees_every_frame_and_the_one_the_flight_ended_in():
    frames, spec = [], head_on()
    agent = StateAgent(geometric_rule(10.0))
    flight = fly(agent, [spec], [(0, 0)], FLOWN, None, frames.append)
    steps = round(spec.duration_s * 10)
    assert len(frames) == flight.encounter_frames + 1 == steps + 1
    assert frames[0].reward is None and frames[0].action is not None
    assert all(frame.action is not None for frame in frames[:-1])
    last = frames[-1]
    assert last.action is None and last.truncated  # the agent does not answer the last frame
    assert last.info["min_separation_m"] == flight.min_separation[0]
    assert sum(frame.reward for frame in frames[1:]) == pytest.approx(flight.episode_return[0])
    times = [frame.info["time_s"] for frame in frames]
    assert times == pytest.approx(0.1 * np.arange(steps + 1))


def test_a_hook_and_the_renderer_change_no_outcome():
    specs = generate_suite("mc", 4, 3).encounters
    seeds = [encounter_seeds(3, index) for index in range(4)]
    config = FLOWN
    renderer = Renderer(PinholeCamera(config.camera), config.render, config.scenery_seed)
    bare = fly(make_agent(AgentSpec(name="pilot"), config), specs, seeds, config)
    seen = []
    hooked = fly(
        make_agent(AgentSpec(name="pilot"), config), specs, seeds, config, renderer, seen.append
    )
    for name in ("min_separation", "nmac", "goal", "manoeuvre_onset", "episode_return"):
        np.testing.assert_array_equal(getattr(bare, name), getattr(hooked, name))
    assert {frame.row for frame in seen} == {0, 1, 2, 3} and seen[0].image.shape == (240, 320, 3)


DAA_HALF = FLOWN.with_camera("daa-half")


@pytest.mark.parametrize(
    ("agent", "config"),
    [
        (AgentSpec(name="pilot"), FLOWN),
        (AgentSpec(name="oracle"), FLOWN),
        (AgentSpec(name="vision", observer="sensor-model"), DAA_HALF),
        (AgentSpec(name="vision", observer="sensor-model", policy="geometric"), DAA_HALF),
    ],
    ids=["pilot", "oracle", "sensor-model", "sensor-model-geometric"],
)
def test_dropping_the_ended_encounters_from_the_batch_changes_no_outcome(
    agent, config, monkeypatch
):
    """The batch shrinks as its encounters end (``rollout.COMPACT_AT``); every outcome is the
    one the whole batch flown to its end gives, in the order the encounters were given."""
    specs = generate_suite("mc", 40, 11, config.generator).encounters
    seeds = [encounter_seeds(11, index) for index in range(40)]
    compacted = fly(make_agent(agent, config), specs, seeds, config)
    monkeypatch.setattr(rollout, "COMPACT_AT", 0.0)  # never: the whole batch to the end
    whole = fly(make_agent(agent, config), specs, seeds, config)
    assert compacted.encounter_frames < 0.8 * whole.encounter_frames  # it did shrink
    assert compacted.outcome == whole.outcome
    for name, value in vars(whole).items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(getattr(compacted, name), value, err_msg=name)


class WithoutKeep:
    """A memoryless policy that cannot drop rows (as SB3's: ``control/sb3.py``)."""

    def reset(self, num):
        pass

    def act(self, observation):
        return np.tile([0.5, 1.0], (len(observation), 1))


def test_an_agent_whose_policy_cannot_drop_rows_flies_its_whole_batch():
    """Wrapped in the collision-course judgement, the policy without ``keep`` keeps the agent
    from compacting (the judgement alone could): it flies, every frame of every row."""
    specs = generate_suite("mc", 6, 4).encounters
    seeds = [encounter_seeds(4, index) for index in range(6)]
    agent = StateAgent(EngagedPolicy(WithoutKeep(), FLOWN.frame_rate_hz))
    assert not agent.keeps_rows
    assert StateAgent(EngagedPolicy(geometric_rule(10.0), FLOWN.frame_rate_hz)).keeps_rows
    flight = fly(agent, specs, seeds, FLOWN)
    assert flight.encounter_frames == 6 * round(flight.duration.max() * FLOWN.frame_rate_hz)
    assert np.isfinite(flight.engaged).any()  # it engaged the policy, which turned


def test_training_evaluations_and_the_eval_runner_fly_the_same_encounters_alike():
    suite = generate_suite("mc", 6, 2)
    trained = evaluate(geometric_rule(10.0), suite)
    evaluated = run_suite(suite, RunConfig(agent=AgentSpec(name="geometric"), chunk=6))
    np.testing.assert_array_equal(
        trained.min_separation_m, [r.min_separation_m for r in evaluated.results]
    )
    np.testing.assert_array_equal(trained.nmac, [r.nmac for r in evaluated.results])


def test_an_episode_that_ends_at_an_nmac_ends_there_when_the_env_says_so():
    spec = head_on(seconds=2.0)
    stopped = fly(make_agent(AgentSpec(name="none"), EnvConfig()), [spec], [(0, 0)], EnvConfig())
    flown = fly(make_agent(AgentSpec(name="none"), FLOWN), [spec], [(0, 0)], FLOWN)
    assert stopped.nmac[0] and flown.nmac[0]
    assert stopped.duration[0] < flown.duration[0] == pytest.approx(spec.duration_s)


def test_the_detection_rate_inputs_follow_the_range_and_the_sight_of_the_obstacle():
    """Head-on with an aircraft at 65 m/s closing: seen from the start, straight on, it is in
    sight for (start range − 300 m) / 65 m/s before the alert range; an encounter that starts
    inside the alert range is not one the rate can count."""
    from skydodge.control.baselines import Unequipped

    watcher = StateAgent(Unequipped())  # flies straight on and sees the truth
    far = head_on("far", seconds=8.0)
    flight = fly(watcher, [far], [(0, 0)], FLOWN)
    start = np.hypot(far.intruder.north_m - far.ownship.north_m,
                     far.intruder.east_m - far.ownship.east_m)  # fmt: skip
    assert flight.reaches_alert[0]
    assert flight.tracked_before_alert[0] == pytest.approx((start - 300.0) / 65.0, abs=0.25)
    near = fly(watcher, [head_on("near", seconds=2.0)], [(0, 0)], FLOWN)
    assert not near.reaches_alert[0]  # it starts 130 m away, inside the alert range
    assert flight.false_tracks[0] == 0  # an agent that sees the truth has no false track
