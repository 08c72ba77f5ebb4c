"""Fuzzed command lines: ``sim suite`` and ``sim render`` with random counts, seeds, fractions,
indices and intruder names, and ``eval`` with random ``mc:`` suite names. Each works (exit 0),
or is refused as a usage error or in one line (exit 2); never an unexpected error (exit 1)."""

from hypothesis import given, settings
from hypothesis import strategies as st

from fuzzing import FUZZ

numbers = st.one_of(
    st.integers(-3, 3),
    st.sampled_from(["-1", "1e3", "nan", "inf", "", "0x10", "100000000000", "2.5"]),
    st.text(max_size=4),
)


# A command line starts a command: slower than a reader, so fewer examples, each of them bounded.
COMMAND_LINES = settings(FUZZ, max_examples=25, deadline=20_000)


def refused_or_done(code: int, output: str) -> None:
    assert code in (0, 2), output
    assert "Traceback" not in output


@COMMAND_LINES
@given(count=numbers, seed=numbers, fraction=numbers, intruder=st.text(max_size=10))
def test_sim_suite_takes_any_options(skydodge, tmp_path_factory, count, seed, fraction, intruder):
    out = tmp_path_factory.mktemp("suite") / "s.json"
    args = ["sim", "suite", "--out", out, "--count", count, "--seed", seed]
    refused_or_done(
        *skydodge(*args, "--colliding-fraction", fraction, "--intruders", intruder or "bird")
    )


@COMMAND_LINES
@given(
    name=st.one_of(
        st.from_regex(r"mc:-?[0-9]{0,2}(:-?[0-9]{0,3})?", fullmatch=True),  # drawn in seconds
        st.sampled_from(["mc:100000000000", "mc:1:2:3", "mc:1e3", "mc::", "smoke", "x.json"]),
        numbers,
    )
)
def test_eval_takes_any_suite_name_or_refuses_it_before_flying(skydodge, tmp_path_factory, name):
    out = tmp_path_factory.mktemp("eval") / "r.json"
    code, output = skydodge(
        "eval", "--suite", name, "--agent", "none", "--count", "1", "--workers", "1", "--json", out
    )
    refused_or_done(code, output)


@COMMAND_LINES
@given(index=numbers)
def test_sim_render_takes_any_index_or_refuses_it(skydodge, tmp_path_factory, index):
    out = tmp_path_factory.mktemp("render") / "v.txt"  # refused after the index is checked
    code, output = skydodge("sim", "render", "--suite", "smoke", "--index", index, "--out", out)
    refused_or_done(code, output)
