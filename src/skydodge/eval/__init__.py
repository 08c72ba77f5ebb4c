"""Evaluation: metrics, runners, reports and videos.

``metrics.py`` (per-encounter records and the safety figures over a suite), ``runner.py`` (a
suite flown by an agent on a local process pool or on Ray, resumable, and the summary ``eval``
writes), ``demo.py`` (``skydodge demo``), ``report.py`` (the report from the result files),
``cli.py`` (``skydodge eval``) and ``video.py`` (video files). The agents themselves are in
``skydodge/pipeline.py``, and every flight goes through ``skydodge/rollout.py``.
"""

from skydodge.errors import SkydodgeError


class EvalError(SkydodgeError, ValueError):
    """An evaluation request, agent or results file is invalid (the message names it)."""
