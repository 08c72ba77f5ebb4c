"""Evaluation: metrics, runners, reports and videos.

``metrics.py`` (per-encounter records and the safety figures over a suite), ``runner.py`` (a
suite flown by an agent on a local process pool or on Ray, resumable), ``cli.py``
(``skydodge eval``) and ``video.py`` (video files). The agents themselves are in
``skydodge/pipeline.py``.
"""

from skydodge.errors import SkydodgeError


class EvalError(SkydodgeError, ValueError):
    """An evaluation request, agent or results file is invalid (the message names it)."""
