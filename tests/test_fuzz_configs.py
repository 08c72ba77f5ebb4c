"""Fuzzed configuration: every config model given random fields (its own names, hostile
values) and random TOML text; each is a valid config or a ConfigError naming the file."""

import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import FUZZ, json_values, nasty_numbers, paths_of, replaced
from skydodge.config import load_toml, load_validated
from skydodge.control.actor_critic import ActorCriticConfig
from skydodge.control.engage import CollisionCourse
from skydodge.control.pilots import PilotConfig
from skydodge.control.rbf import RBFConfig
from skydodge.control.train import TrainConfig as PolicyTrainConfig
from skydodge.envs.avoid import EnvConfig, RewardConfig, load_env_config
from skydodge.errors import ConfigError, SkydodgeError
from skydodge.eval.runner import RunConfig
from skydodge.perception.saliency.train import TrainConfig as DetectorTrainConfig
from skydodge.perception.track_eval import TruthNoiseConfig
from skydodge.perception.tracker import TrackerConfig
from skydodge.sim.camera import CameraConfig
from skydodge.sim.encounters import GeneratorConfig
from skydodge.sim.ownship import AirframeConfig
from skydodge.sim.render import RenderConfig

MODELS = [
    EnvConfig,
    RewardConfig,
    CameraConfig,
    RenderConfig,
    AirframeConfig,
    GeneratorConfig,
    TrackerConfig,
    TruthNoiseConfig,
    ActorCriticConfig,
    RBFConfig,
    PilotConfig,
    CollisionCourse,
    PolicyTrainConfig,
    DetectorTrainConfig,
    RunConfig,
]


def fields_of(model) -> st.SearchStrategy[dict]:
    """Dicts of some of the model's own field names (and the odd stranger), hostile values."""
    names = st.sampled_from([*model.model_fields, "typo"])
    return st.dictionaries(names, st.one_of(nasty_numbers, json_values), max_size=4)


@pytest.mark.parametrize("model", MODELS, ids=lambda model: model.__qualname__)
@FUZZ
@given(data=st.data())
def test_every_config_model_takes_any_fields_or_refuses_them(model, data, tmp_path_factory):
    fields = data.draw(fields_of(model))
    path = tmp_path_factory.mktemp("config") / "fuzzed.json"
    path.write_text(json.dumps(fields))
    try:
        config = load_validated(model, path, json.loads)
    except ConfigError as error:
        assert str(path) in str(error)
        return
    assert_finite(config.model_dump())


def assert_finite(data) -> None:
    """Every number in an accepted config is finite."""
    for path in paths_of(data):
        value = data
        for key in path:
            value = value[key]
        assert not isinstance(value, float) or math.isfinite(value), path


def defaults(model) -> dict:
    """A model's default fields as JSON (RunConfig needs an agent)."""
    built = model(agent={"name": "none"}) if model is RunConfig else model()
    return json.loads(built.model_dump_json())


@pytest.mark.parametrize("model", MODELS, ids=lambda model: model.__qualname__)
@FUZZ
@given(data=st.data())
def test_any_field_of_a_default_config_replaced_by_a_nasty_number_is_refused_or_finite(
    model, data, tmp_path_factory
):
    fields = defaults(model)
    path = data.draw(st.sampled_from(paths_of(fields)))
    mutated = replaced(fields, path, data.draw(nasty_numbers))
    file = tmp_path_factory.mktemp("config") / "fuzzed.json"
    file.write_text(json.dumps(mutated))
    try:
        assert_finite(load_validated(model, file, json.loads).model_dump())
    except ConfigError as error:
        field = [key for key in path if isinstance(key, str)][-1]
        assert field in str(error) and str(file) in str(error)  # it names what is wrong


@FUZZ
@given(text=st.text(max_size=200))
def test_any_toml_text_is_an_env_config_or_one_error(text, tmp_path_factory):
    path = tmp_path_factory.mktemp("toml") / "env.toml"
    path.write_text(text, encoding="utf-8")
    for read in (lambda: load_env_config(path), lambda: load_toml(TrackerConfig, path)):
        try:
            read()
        except SkydodgeError as error:
            assert str(path) in str(error)
