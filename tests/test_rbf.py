import numpy as np
import pytest

from skydodge.config import validate
from skydodge.control.rbf import RBFConfig, RBFFeatures, RBFNetwork
from skydodge.envs.avoid import STATE_FEATURES
from skydodge.errors import ConfigError


def observations(count, seed=0):
    rng = np.random.default_rng(seed)
    obs = np.zeros((count, len(STATE_FEATURES)))
    obs[:, 0:2] = rng.uniform(-1.2, 1.2, (count, 2))  # a little outside the grid too
    obs[:, 2] = rng.uniform(0.0, 0.5, count)
    return obs


@pytest.mark.parametrize("normalised", [True, False])
def test_features_and_their_jacobian_match_finite_differences(normalised):
    features = RBFFeatures(RBFConfig(centres=(5, 4, 3), width=0.8, normalised=normalised))
    obs = observations(6)
    analytic = features.jacobian(obs)  # (N, K, D)
    eps = 1e-6
    for d, column in enumerate(features.config.columns):
        step = np.zeros_like(obs)
        step[:, column] = eps
        numeric = (features(obs + step) - features(obs - step)) / (2 * eps)
        np.testing.assert_allclose(analytic[:, :, d], numeric, atol=1e-7, rtol=1e-5)


def test_normalised_features_are_a_partition_of_unity_even_far_away():
    features = RBFFeatures()
    obs = observations(5)
    obs[0, :3] = [40.0, -40.0, 9.0]
    phi = features(obs)
    assert phi.shape == (5, 9 * 5 * 6)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0)
    assert np.isfinite(phi).all()


def test_network_gradient_in_its_weights_is_the_features():
    features = RBFFeatures(RBFConfig(centres=(4, 3, 3)))
    rng = np.random.default_rng(1)
    network = RBFNetwork(features, 2, rng.normal(size=(features.size, 2)))
    obs = observations(3)
    k, out, eps = 7, 1, 1e-6
    before = network(obs)[:, out]
    network.weights[k, out] += eps
    np.testing.assert_allclose(
        (network(obs)[:, out] - before) / eps, features(obs)[:, k], rtol=1e-4
    )


def test_least_squares_fit_reproduces_a_smooth_function():
    features = RBFFeatures()
    obs = observations(4000)
    target = np.tanh(2 * obs[:, :1])
    network = RBFNetwork(features, 1)
    network.fit(features(obs), target, ridge=1e-6)
    inside = np.abs(obs[:, 0]) < 0.9
    assert np.abs(network(obs) - target)[inside].max() < 0.05


def test_network_round_trips_through_arrays():
    features = RBFFeatures(
        RBFConfig(inputs=("u", "size"), low=(-1, 0), high=(1, 1), centres=(3, 2))
    )
    network = RBFNetwork(features, 2, np.arange(12.0).reshape(6, 2))
    loaded = RBFNetwork.from_arrays(network.to_arrays("actor"), "actor")
    obs = observations(4)
    np.testing.assert_array_equal(loaded(obs), network(obs))
    assert loaded.features.config == features.config


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="range"):
        validate(
            RBFConfig,
            {"inputs": ["u", "range"], "low": [-1, 0], "high": [1, 1], "centres": [3, 3]},
            "test",
        )
    with pytest.raises(ConfigError, match="one entry per input"):
        validate(RBFConfig, {"centres": [3, 3]}, "test")
