"""Shared pytest set-up: the ``slow`` marker.

``slow`` marks the tests that train (the CNN detector, the Stable-Baselines3 baselines), start
Ray, or fly the demo end to end. ``uv run --locked pytest`` runs every test, as CI does;
``uv run --locked pytest -m "not slow"`` runs the rest, the fast set to run while editing.
"""


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "slow: trains a detector or an SB3 baseline, starts Ray, or flies the demo (deselect "
        'with -m "not slow")',
    )
