"""Shared pytest set-up: the ``slow`` marker, and the ``skydodge`` command run in-process.

``slow`` marks the tests that train (the CNN detector, the Stable-Baselines3 baselines), start
Ray, fly the demo end to end, or interrupt a real ``eval`` and resume it. ``uv run --locked
pytest`` runs every test, as CI does; ``uv run --locked pytest -m "not slow"`` runs the rest,
the fast set to run while editing.
"""

import sys

import pytest


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "slow: trains a detector or an SB3 baseline, starts Ray, flies the demo, or interrupts "
        'a real eval (deselect with -m "not slow")',
    )


@pytest.fixture
def skydodge(capsys, monkeypatch):
    """The ``skydodge`` command run in this process as a user runs it (errors, exit codes and
    all: ``exit_cli.py``): ``skydodge(*args)`` gives its exit code and its output."""
    from skydodge.cli import main

    def run(*args: str) -> tuple[int, str]:
        monkeypatch.setattr(sys, "argv", ["skydodge", *map(str, args)])
        with pytest.raises(SystemExit) as ended:
            main()
        captured = capsys.readouterr()
        return ended.value.code or 0, captured.out + captured.err

    return run
