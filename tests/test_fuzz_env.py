"""The env's edges: any action array steps the env or is refused with an EnvError; a config is
an EnvConfig, a dict of its fields or a TOML file; an ended episode is not stepped on."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import skydodge  # noqa: F401  (registers the envs)
from fuzzing import FUZZ
from skydodge.envs.avoid import AvoidEnv
from skydodge.errors import ConfigError, EnvError

actions = st.one_of(
    hnp.arrays(
        st.sampled_from([np.float32, np.float64, np.int64, np.bool_]),
        hnp.array_shapes(min_dims=0, max_dims=3, max_side=3),
        elements=None,
    ),
    st.lists(st.one_of(st.floats(), st.text(max_size=2), st.none()), max_size=3),
)


@pytest.fixture(scope="module")
def env():
    return AvoidEnv()


@FUZZ
@given(action=actions)
def test_any_action_steps_the_env_or_is_refused_naming_the_action(env, action):
    env.reset(seed=0)
    try:
        observation, reward, *_ = env.step(action)
    except EnvError as error:
        assert "action" in str(error)
        return
    assert np.isfinite(observation).all() and np.isfinite(reward)


def test_a_wrong_shape_action_is_refused_with_its_shape(env):
    env.reset(seed=0)
    with pytest.raises(EnvError, match=r"an action is 1 × 2 numbers .* got shape \(3,\)"):
        env.step(np.zeros(3))


def test_gym_make_takes_a_dict_or_a_toml_file_as_config(tmp_path):
    env = gym.make("skydodge/Avoid-v0", config={"frame_rate_hz": 5.0})
    assert env.unwrapped.config.frame_rate_hz == 5.0
    toml = tmp_path / "env.toml"
    toml.write_text("frame_rate_hz = 4.0\n")
    assert gym.make("skydodge/Avoid-v0", config=str(toml)).unwrapped.config.frame_rate_hz == 4.0
    with pytest.raises(ConfigError, match="frame_rate_hz"):
        gym.make("skydodge/Avoid-v0", config={"frame_rate_hz": float("nan")})
    with pytest.raises(EnvError, match="config must be"):
        AvoidEnv(config=3)


def test_an_ended_episode_is_not_stepped_on():
    env = AvoidEnv({"suite": "smoke"})
    with pytest.raises(EnvError, match="call reset"):
        env.step(np.zeros(2))  # before any reset
    env.reset(seed=0)
    ended = False
    while not ended:
        _, _, terminated, truncated, _ = env.step(np.zeros(2))
        ended = terminated or truncated
    with pytest.raises(EnvError, match="episode has ended"):
        env.step(np.zeros(2))
    env.reset(seed=1)
    env.step(np.zeros(2))  # a new episode steps again
