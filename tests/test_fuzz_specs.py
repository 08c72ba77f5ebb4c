"""Fuzzed encounter specs and suites: any JSON, any bytes, any field of a real spec replaced by
anything; each is refused with a SkydodgeError or is a spec the simulator flies."""

import json

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import FUZZ, json_values, nasty_numbers, paths_of, replaced
from skydodge.errors import SkydodgeError
from skydodge.sim.camera import PinholeCamera
from skydodge.sim.encounters import load_spec, load_suite, resolve_suite
from skydodge.sim.world import EncounterWorld

SPEC = json.loads(resolve_suite("smoke")[0].model_dump_json())
LEAVES = paths_of(SPEC)


def leaf(path: tuple):
    value = SPEC
    for key in path:
        value = value[key]
    return value


NUMBERS = [path for path in LEAVES if isinstance(leaf(path), int | float)]


def fly_a_little(spec) -> None:
    """A validated spec must fly: reset and a few frames of the world, outcomes measured."""
    world = EncounterWorld(PinholeCamera())
    world.reset([spec])
    for _ in range(3):
        world.step(world.mission_heading, np.full(1, 0.3))
    world.scenes()
    assert np.isfinite(world.min_separation).all() and np.isfinite(world.obstacle.range_m).all()


def load_or_refuse(loader, path):
    """What ``loader`` makes of the file, or None where it refuses it with a SkydodgeError."""
    try:
        return loader(path)
    except SkydodgeError:
        return None


@FUZZ
@given(data=json_values)
def test_any_json_is_a_spec_or_refused(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("spec") / "fuzzed.json"
    path.write_text(json.dumps(data))
    load_or_refuse(load_spec, path)
    load_or_refuse(load_suite, path)


@FUZZ
@given(data=st.binary(max_size=200))
def test_any_bytes_are_a_suite_or_refused(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("suite") / "fuzzed.json"
    path.write_bytes(data)
    load_or_refuse(load_suite, path)


@FUZZ
@given(path=st.sampled_from(LEAVES), value=st.one_of(nasty_numbers, json_values))
def test_any_field_of_a_real_spec_replaced_by_anything_is_refused_or_flies(
    tmp_path_factory, path, value
):
    file = tmp_path_factory.mktemp("field") / "fuzzed.json"
    file.write_text(json.dumps(replaced(SPEC, path, value)))
    spec = load_or_refuse(load_spec, file)
    if spec is not None:
        fly_a_little(spec)


@FUZZ
@given(path=st.sampled_from(NUMBERS), value=nasty_numbers)
def test_any_number_of_a_real_spec_replaced_by_a_nasty_one_is_refused_or_flies(
    tmp_path_factory, path, value
):
    file = tmp_path_factory.mktemp("number") / "fuzzed.json"
    file.write_text(json.dumps(replaced(SPEC, path, value)))
    spec = load_or_refuse(load_spec, file)
    if spec is not None:
        fly_a_little(spec)
