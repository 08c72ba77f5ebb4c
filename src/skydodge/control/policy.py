"""The one interface every control policy in skydodge flies behind.

Every policy is batched: :meth:`Policy.reset` starts ``num`` episodes and :meth:`Policy.act`
maps their observations ``(num, 9)`` (the ``Avoid-v0`` state observation,
``envs.avoid.STATE_FEATURES``) to actions ``(num, 2)`` in ``[−1, 1]²``. Pilots and the
collision-course judgement keep per-episode memory (what they have seen, what they decided);
learned policies are memoryless and ignore ``reset``.

A policy may also offer ``keep(rows)``: go on with the episodes at ``rows`` only, dropping the
others' memory. A rollout uses it to stop flying the encounters that have ended (``rollout.py``);
a policy without it is flown on the whole batch to its end.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Policy(Protocol):
    """Anything that maps a batch of state observations to actions (module docstring)."""

    def reset(self, num: int) -> None: ...

    def act(self, observation: np.ndarray) -> np.ndarray: ...


def keeps_rows(component: object) -> bool:
    """Whether a batched component (a policy, an observer, an agent) can drop rows: one that
    wraps another says so itself (its ``keeps_rows``: as the wrapped one can), any other by
    having ``keep``."""
    declared = getattr(component, "keeps_rows", None)
    return declared if isinstance(declared, bool) else callable(getattr(component, "keep", None))
