"""Every bad value is refused at the edge, with one short message naming the field: non-finite
and absurd numbers in suites and specs, negative seeds, empty suites, unbounded counts."""

import json

import pytest

from skydodge.errors import SkydodgeError
from skydodge.eval.runner import resolve_eval_suite
from skydodge.sim.encounters import EncounterError, load_suite, resolve_suite

SMOKE = json.loads(resolve_suite("smoke").model_dump_json())


def suite_with(tmp_path, path: tuple, value) -> str:
    """The smoke suite's file with one field of its first encounter changed."""
    data = json.loads(json.dumps(SMOKE))
    target = data["encounters"][0]
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    file = tmp_path / "suite.json"
    file.write_text(json.dumps(data))  # NaN and Infinity as JSON's readers take them
    return str(file)


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("intruder", "north_m"), float("nan"), "encounters.0.intruder.north_m"),
        (("intruder", "altitude_m"), float("inf"), "encounters.0.intruder.altitude_m"),
        (("intruder", "flap_phase"), float("nan"), "encounters.0.intruder.flap_phase"),
        (("duration_s",), float("inf"), "encounters.0.duration_s"),
        (("intruder", "north_m"), 1e12, "encounters.0.intruder.north_m"),
        (("ownship", "altitude_m"), 1e9, "encounters.0.ownship.altitude_m"),
        (("seed",), -1, "encounters.0.seed"),
    ],
)
def test_non_finite_and_absurd_numbers_in_a_suite_are_refused_by_field(
    tmp_path, path, value, field
):
    with pytest.raises(EncounterError) as error:
        load_suite(suite_with(tmp_path, path, value))
    message = str(error.value)
    assert field in message and "suite.json" in message
    assert len(message.splitlines()) <= 3


def test_a_suite_without_encounters_is_refused(tmp_path):
    file = tmp_path / "empty.json"
    file.write_text(json.dumps({"name": "empty", "encounters": []}))
    with pytest.raises(EncounterError, match="encounters"):
        load_suite(file)


def test_a_suite_error_names_the_field_without_dumping_the_suite(tmp_path):
    data = json.loads(json.dumps(SMOKE))
    data["encounters"][3]["intruder"]["weave_amplitude_m"] = [1.0]  # a model-level error
    file = tmp_path / "suite.json"
    file.write_text(json.dumps(data))
    with pytest.raises(EncounterError) as error:
        load_suite(file)
    assert "encounters.3.intruder" in str(error.value)
    assert len(str(error.value)) < 300  # not the 196 lines of the encounter it sits in


def test_a_negative_index_is_refused_not_counted_from_the_end():
    suite = resolve_suite("smoke")
    with pytest.raises(EncounterError, match="0 to 11; index -1 is out of range"):
        suite[-1]


@pytest.mark.parametrize(
    ("name", "message"),
    [("mc:2:-5", "seed must be 0 or more"), ("mc:100000000000", "count must be 1 to 1,000,000")],
)
def test_monte_carlo_suites_refuse_negative_seeds_and_unbounded_counts(name, message):
    with pytest.raises(SkydodgeError, match=message):
        resolve_eval_suite(name)


def test_the_command_line_refuses_them_in_one_line(skydodge, tmp_path):
    out = tmp_path / "s.json"
    for args, message in [
        (("sim", "suite", "--seed", "-1", "--out", out), "seed must be 0 or more"),
        (("sim", "suite", "--count", "100000000000", "--out", out), "count must be 1 to"),
        (
            ("sim", "render", "--suite", "smoke", "--index", "-1", "--out", tmp_path / "v.mp4"),
            "index -1 is out of range",
        ),
    ]:
        code, output = skydodge(*args)
        assert code == 2 and message in output and "Traceback" not in output
        assert len(output.strip().splitlines()) == 1
    assert not out.exists()


def test_a_monte_carlo_suite_is_drawn_by_the_runs_own_generator():
    """A JSBSim run sets generator.ownship_airspeed to its Cessna's; its mc:N suite must fly
    at that speed, not the default generator's 25 m/s that the envelope refuses."""
    from skydodge.sim.encounters import GeneratorConfig

    suite = resolve_eval_suite("mc:3", GeneratorConfig(ownship_airspeed=50.0))
    assert {spec.ownship.airspeed for spec in suite.encounters} == {50.0}
    assert resolve_eval_suite("mc:3").encounters == resolve_eval_suite("mc:3", None).encounters
