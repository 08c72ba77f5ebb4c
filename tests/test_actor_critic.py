from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from skydodge.control import ControlError
from skydodge.control.actor_critic import (
    MIRRORED,
    ActorCriticConfig,
    RBFActorCritic,
    cacla_update,
    discounted_returns,
    td_lambda_update,
)
from skydodge.control.baselines import load_policy
from skydodge.control.rbf import RBFConfig
from skydodge.control.train import TrainConfig, train, training_env
from skydodge.envs.avoid import STATE_FEATURES


@pytest.mark.parametrize("trace_decay", [0.0, 0.8])
def test_td_lambda_on_a_chain_converges_to_the_known_values(trace_decay):
    """Five states in a row, always stepping right; reward 1 for leaving the last one.
    With one-hot features the critic must learn V(s) = γ^(4 − s)."""
    states, gamma, parallel = 5, 0.9, 3
    weights, traces = np.zeros(states), np.zeros((parallel, states))
    position = np.array([0, 2, 4])  # the parallel episodes start out of step
    eye = np.eye(states)
    for _ in range(3000):
        terminated = position == states - 1
        reward = terminated.astype(float)
        following = np.where(terminated, 0, position + 1)  # the next episode's start
        td_lambda_update(
            weights,
            traces,
            eye[position],
            reward,
            weights[following],
            terminated,
            terminated,
            gamma,
            trace_decay,
            lr=0.2,
        )
        position = following
    np.testing.assert_allclose(weights, gamma ** (states - 1 - np.arange(states)), atol=1e-3)


def test_cacla_moves_the_actor_toward_better_actions_only():
    weights = np.zeros((2, 2))
    phi = np.eye(2)
    action = np.array([[1.0, -1.0], [0.5, 0.5]])
    cacla_update(weights, phi, action, delta=np.array([1.0, -1.0]), lr=1.0)
    np.testing.assert_allclose(weights, [[0.5, -0.5], [0.0, 0.0]])  # lr / N · (a − μ)


def test_discounted_returns():
    np.testing.assert_allclose(discounted_returns(np.array([1.0, 0.0, 2.0]), 0.5), [1.5, 1.0, 2.0])


def small_agent(seed=0):
    agent = RBFActorCritic(ActorCriticConfig(rbf=RBFConfig(centres=(4, 3, 3))))
    rng = np.random.default_rng(seed)
    agent.actor.weights = rng.normal(size=agent.actor.weights.shape)
    agent.critic.weights = rng.normal(size=agent.critic.weights.shape)
    return agent


def test_a_saved_policy_acts_identically_after_loading(tmp_path):
    agent = small_agent()
    path = tmp_path / "policy.npz"
    agent.save(path)
    loaded = load_policy(str(path), 10.0)
    obs = np.random.default_rng(2).uniform(-1, 1, (50, len(STATE_FEATURES)))
    np.testing.assert_array_equal(loaded.act(obs), agent.act(obs))
    np.testing.assert_array_equal(loaded.value(obs), agent.value(obs))
    assert loaded.config == agent.config
    assert np.abs(agent.act(obs)).max() <= 1.0


MIRRORED_AGENT = ActorCriticConfig(
    mirrored=True,
    rbf=RBFConfig(
        inputs=("u", "v", "size", "u_rate"),
        low=(-1.0, -1.0, 0.0, -0.5),
        high=(1.0, 1.0, 0.4, 0.5),
        centres=(5, 3, 3, 3),
    ),
)


def reflected(observation: np.ndarray) -> np.ndarray:
    """The same encounters seen in a mirror: the obstacle and the ownship on the other side."""
    image = observation.copy()
    image[:, MIRRORED] *= -1.0
    return image


def test_a_mirrored_agent_flies_the_mirror_image_of_an_encounter_as_its_mirror_image():
    rng = np.random.default_rng(4)
    agent = RBFActorCritic(MIRRORED_AGENT)
    agent.actor.weights = rng.normal(size=agent.actor.weights.shape)
    agent.critic.weights = rng.normal(size=agent.critic.weights.shape)
    obs = rng.uniform(-1, 1, (50, len(STATE_FEATURES)))
    action, image_action = agent.act(obs), agent.act(reflected(obs))
    np.testing.assert_allclose(image_action[:, 0], -action[:, 0])  # the turn reversed
    np.testing.assert_allclose(image_action[:, 1], action[:, 1])  # the same bank limit
    np.testing.assert_allclose(agent.value(reflected(obs)), agent.value(obs))
    assert np.abs(action[:, 0]).max() > 0.1  # not a policy that never turns


def test_a_mirrored_agent_learns_from_one_side_what_to_do_on_the_other():
    """Demonstrations of a pilot turning left, away from obstacles on the right: fitted to them,
    the mirrored agent turns right, away, from an obstacle on the left it was never shown."""
    rng = np.random.default_rng(5)
    steps = 200
    observations = rng.uniform(-1, 1, (steps + 1, len(STATE_FEATURES)))
    observations[:, STATE_FEATURES.index("u")] = rng.uniform(0.1, 1.0, steps + 1)
    observations[:, STATE_FEATURES.index("size")] = rng.uniform(0.0, 0.4, steps + 1)
    actions = np.column_stack([np.full(steps, -0.6), np.full(steps, 0.8)])
    demo = SimpleNamespace(observations=observations, actions=actions, rewards=np.zeros(steps))
    agent = RBFActorCritic(MIRRORED_AGENT.model_copy(update={"ridge": 1e-3}))
    agent.fit_demos([demo])
    on_the_left = reflected(observations[:50])
    np.testing.assert_allclose(agent.act(on_the_left), [[0.6, 0.8]] * 50, atol=0.05)
    unmirrored = RBFActorCritic(MIRRORED_AGENT.model_copy(update={"mirrored": False}))
    unmirrored.fit_demos([demo])
    assert np.abs(unmirrored.act(on_the_left)[:, 0] - 0.6).mean() > 0.3  # it was never shown


def test_a_file_that_is_not_a_policy_is_rejected_by_name(tmp_path):
    path = tmp_path / "weights.npz"
    np.savez(path, weights=np.zeros(3))
    with pytest.raises(ControlError, match=r"weights\.npz"):
        RBFActorCritic.load(path)
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(ControlError, match=r"text\.npz as \.npz: not a NumPy") as error:
        RBFActorCritic.load(tmp_path / "text.npz")
    assert "pickle" not in str(error.value)  # NumPy's advice to unpickle is not for a user


def board_scalars(run: Path, tag: str) -> list[tuple[int, float]]:
    """A training run's TensorBoard scalar ``tag`` as TensorBoard shows it (purges applied)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    board = EventAccumulator(str(run / "tensorboard"))
    board.Reload()
    return [(event.step, event.value) for event in board.Scalars(tag)]


def tiny_run(steps, **extra):
    return TrainConfig(
        steps=steps,
        num_envs=8,
        eval_every=400,
        checkpoint_every=400,
        eval_suite="smoke",
        agent=ActorCriticConfig(rbf=RBFConfig(centres=(5, 3, 3))),
        **extra,
    )


def test_a_resumed_run_continues_exactly_where_it_stopped(tmp_path):
    whole = train(tiny_run(2400), tmp_path / "whole")
    train(tiny_run(1200), tmp_path / "split")
    split = train(tiny_run(2400), tmp_path / "split", resume=True)
    a, b = RBFActorCritic.load(whole), RBFActorCritic.load(split)
    np.testing.assert_array_equal(a.actor.weights, b.actor.weights)
    np.testing.assert_array_equal(a.critic.weights, b.critic.weights)
    for log in ("episodes.csv", "evals.csv"):
        assert (tmp_path / "whole" / log).read_text() == (tmp_path / "split" / log).read_text()
    for tag in ("evals/success_rate", "episodes/return"):  # TensorBoard's view: the same
        assert board_scalars(tmp_path / "whole", tag) == board_scalars(tmp_path / "split", tag)
    assert [step for step, _ in board_scalars(tmp_path / "whole", "evals/success_rate")] == [
        0,
        400,
        800,
        1200,
        1600,
        2000,
        2400,
    ]
    evals = (tmp_path / "whole" / "evals.csv").read_text().splitlines()
    assert [row.split(",")[0] for row in evals[1:]] == [
        "0",
        "400",
        "800",
        "1200",
        "1600",
        "2000",
        "2400",
    ]


def test_resume_refuses_a_different_run_and_a_fresh_run_refuses_an_old_folder(tmp_path):
    train(tiny_run(400), tmp_path)
    with pytest.raises(ControlError, match="different run"):
        train(tiny_run(800, seed=5), tmp_path, resume=True)
    with pytest.raises(ControlError, match="--resume"):
        train(tiny_run(800), tmp_path)
    with pytest.raises(ControlError, match="nothing to resume"):
        train(tiny_run(800), tmp_path / "empty", resume=True)


def test_a_run_through_the_sensor_model_learns_from_its_observations_and_resumes_exactly(
    tmp_path,
):
    """``observer = "sensor-model"``: the learner sees the chain's observations (its
    checkpoint keeps the model's state mid-flight, so a resumed run is the same run)."""
    env = training_env().with_camera("daa-half")
    sensed = {"observer": "sensor-model", "env": env}
    whole = train(tiny_run(1600, **sensed), tmp_path / "whole")
    train(tiny_run(800, **sensed), tmp_path / "split")
    split = train(tiny_run(1600, **sensed), tmp_path / "split", resume=True)
    np.testing.assert_array_equal(
        RBFActorCritic.load(whole).actor.weights, RBFActorCritic.load(split).actor.weights
    )
    true = train(tiny_run(1600, env=env), tmp_path / "true")
    assert not np.array_equal(  # the same encounters, observed otherwise
        RBFActorCritic.load(whole).actor.weights, RBFActorCritic.load(true).actor.weights
    )
