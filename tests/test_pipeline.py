import numpy as np
import pytest

from skydodge.config import ConfigError, validate
from skydodge.envs.avoid import AvoidTask, EnvConfig
from skydodge.pipeline import AGENTS, AgentSpec, Sensed, make_agent
from skydodge.shipped import POLICY, display_path, shipped
from skydodge.sim.encounters import resolve_suite


@pytest.fixture(scope="module")
def sensed():
    """The first frame of four smoke encounters, as a state agent is given it."""
    task = AvoidTask(EnvConfig(), 4)
    observation = task.reset(resolve_suite("smoke").encounters[:4])
    return Sensed(np.zeros((4, 3)), state=observation)


@pytest.mark.parametrize("name", ["oracle", "geometric", "pilot", "none"])
def test_state_agents_answer_every_encounter_and_time_their_policy(name, sensed):
    agent = make_agent(AgentSpec(name=name), EnvConfig())
    assert not agent.needs_frames
    agent.reset([1, 2, 3, 4])
    decision = agent.act(sensed)
    assert decision.action.shape == (4, 2) and np.all(np.abs(decision.action) <= 1)
    # every smoke intruder is in view at the start; the unequipped aircraft has no sensor
    assert decision.detected.tolist() == [name != "none"] * 4
    assert agent.timings()["policy"] > 0


def test_the_oracle_flies_the_shipped_policy():
    assert AgentSpec(name="oracle").policy_path == shipped(POLICY)


def test_results_name_a_shipped_file_by_its_place_in_the_checkout(tmp_path):
    """Committed results must not name the machine that wrote them."""
    assert display_path(shipped(POLICY)) == f"models/{POLICY}"
    own = tmp_path / POLICY  # the same name elsewhere is the user's own file
    assert display_path(own) == str(own)
    assert AgentSpec(name="geometric").policy_path is None


def test_each_pilot_draws_from_its_own_encounters_seed(sensed):
    agent = make_agent(AgentSpec(name="pilot"), EnvConfig())
    rows = [sensed.state[[0]], sensed.state]

    def actions(seeds, state, frames=30):
        agent.reset(seeds)
        return np.stack(
            [
                agent.act(Sensed(np.zeros((len(state), 3)), state=state)).action
                for _ in range(frames)
            ]
        )

    alone, together = actions([7], rows[0]), actions([7, 8, 9, 10], rows[1])
    assert np.array_equal(alone[:, 0], together[:, 0])  # its batch-mates change nothing
    assert not np.array_equal(together[:, 1], together[:, 2])  # different seeds, different hands


def test_agent_specs_are_checked_at_the_edge():
    assert set(AGENTS) == {"vision", "oracle", "sb3", "policy", "geometric", "pilot", "none"}
    with pytest.raises(ConfigError, match="sb3"):
        validate(AgentSpec, {"name": "sb3"}, "options")
    with pytest.raises(ConfigError, match="flies no policy"):
        validate(AgentSpec, {"name": "geometric", "policy": "x.npz"}, "options")
    with pytest.raises(ConfigError, match="name"):
        validate(AgentSpec, {"name": "bogus"}, "options")


def test_the_vision_agent_flies_from_the_camera_through_detector_and_tracker():
    """Short encounters flown by the runner with the shipped detector, tracker and policy:
    every stage is timed, and the agent sees the intruder it is flying toward."""
    from skydodge.eval.runner import RunConfig, fly_chunk
    from skydodge.sim.encounters import CPA, OwnshipInit, spec_from_cpa
    from skydodge.sim.intruders import IntruderKind

    cpa = CPA(time_s=6.0, horizontal_miss_m=0.0, vertical_miss_m=0.0, relative_heading_deg=180)
    specs = [
        spec_from_cpa(f"head-on-{i}", OwnshipInit(), IntruderKind.FIXED_WING, 40.0, cpa, 2.0)
        for i in range(2)
    ]
    run = RunConfig(agent=AgentSpec(name="vision"))
    lines = fly_chunk([0, 1], specs, 0, run)
    assert [line["result"]["nmac_unequipped"] for line in lines] == [True, True]
    assert all(line["result"]["first_detection_s"] is not None for line in lines)
    assert set(lines[0]["timing_ms"]) >= {"detector", "tracker", "policy", "render"}
    with pytest.raises(ConfigError, match="only agent 'vision'"):
        validate(AgentSpec, {"name": "oracle", "detector": "x.onnx"}, "options")


def test_the_vision_agent_can_fly_the_geometric_rule_which_judges_for_itself():
    from skydodge.control.engage import EngagedPolicy
    from skydodge.control.pilots import ScriptedPilot

    spec = AgentSpec(name="vision", policy="geometric", observer="sensor-model")
    assert spec.policy_path is None  # code, not a file
    agent = make_agent(spec, EnvConfig().with_camera("daa-half"))
    assert isinstance(agent.policy.policy, ScriptedPilot)  # no collision-course wrapper
    assert not isinstance(agent.policy.policy, EngagedPolicy)
    with pytest.raises(ValueError, match="policy 'geometric' is for agent 'vision'"):
        AgentSpec(name="oracle", policy="geometric")
