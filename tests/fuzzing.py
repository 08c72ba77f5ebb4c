"""What the fuzz tests (``test_fuzz_*.py``) share: reproducible Hypothesis settings and the
strategies for hostile data.

Every fuzz test asks one thing of an edge of skydodge: given anything, it either works or
raises :class:`~skydodge.errors.SkydodgeError` (the one line the CLI prints), never another
exception, never a hang. ``derandomize`` makes the examples the same on every run, so CI
reports the same thing twice; the deadline bounds each example's time.
"""

import math

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

FUZZ = settings(
    derandomize=True,
    max_examples=60,
    deadline=2000,  # ms per example: a hang fails the test instead of stalling CI
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    database=None,
)

# Numbers a hostile or careless file holds: the edges of every range and what lies past them.
nasty_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e12, -1e12, 1e308, math.nan, math.inf, -math.inf]),
    st.integers(min_value=-(2**70), max_value=2**70),
)
json_leaves = st.one_of(st.none(), st.booleans(), nasty_numbers, st.text(max_size=12))
json_values = st.recursive(
    json_leaves,
    lambda children: st.one_of(
        st.lists(children, max_size=4), st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)


def paths_of(data, prefix=()) -> list[tuple]:
    """Every key path to a leaf of nested dicts and lists (where a mutation can go)."""
    if isinstance(data, dict):
        return [p for key, value in data.items() for p in paths_of(value, (*prefix, key))]
    if isinstance(data, list) and data:
        return [p for index, value in enumerate(data) for p in paths_of(value, (*prefix, index))]
    return [prefix]


def replaced(data, path: tuple, value):
    """A deep copy of ``data`` with the leaf at ``path`` replaced by ``value``."""
    if not path:
        return value
    copy = dict(data) if isinstance(data, dict) else list(data)
    copy[path[0]] = replaced(data[path[0]], path[1:], value)
    return copy
