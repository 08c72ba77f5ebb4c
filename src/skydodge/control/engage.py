"""When to avoid: the collision-course judgement, and a policy that waits for it.

A policy trained on the method's state ``s = (u, v, O)`` knows *how* to get an obstacle out of
the image, but not *whether* it has to: one frame of ``(u, v, O)`` cannot tell an intruder on a
collision course from one that will pass, and turning for one that would pass is what induces
near mid-air collisions (a crossing intruder drifts across the image toward the side it is
heading for, so turning away from its side turns into its path). What tells them apart is the
airman's rule, *constant bearing, decreasing range*: the obstacle is in view now and was
``judge_s`` ago, its bearing has drifted less than ``steady_rate`` per second since (in
normalised image units, ``ū = u / (w/2)``) along every judged axis, and it has grown. The
scripted pilot (``pilots.py``) judges by exactly this before it turns; :class:`EngagedPolicy`
gives the same judgement to any policy.

Why it holds for a camera on a straight-flying aircraft: an obstacle on a collision course
stays at the image point of the collision (its bearing is constant) while it looms, whereas one
that will pass drifts toward the side it passes on, and ground clutter — fixed in the world —
streams away from the point the aircraft flies toward. Once the aircraft manoeuvres, bearings
move for every object, so the judgement is made once: an engaged policy stays engaged to the
end of the episode.

*Near obstacles.* "Constant" is relative to the range: an obstacle that will pass at a
distance ``d`` drifts at ``(d / r) / τ`` (bearing rate ≈ miss angle over time to contact), so
the same near miss that barely drifts at 2 km drifts tenfold at 300 m, where a camera that
found the obstacle late first sees it. The drift allowed is therefore the larger of
``steady_rate`` and ``miss_ratio / τ``, with ``1/τ`` read from the looming rate
(``d ln(1+O)/dt ≈ 2/τ``, averaged over the window): the obstacle is on a collision course if
its drift over the time left would carry it less than ``miss_ratio`` across the image
(normalised units: 0.25 is about 8° at the 60° camera's centre, a miss of about a seventh of
the current range). Far away the looming is slow and ``steady_rate`` rules; the
scripted pilot, who judges by the steady bearing alone, has ``miss_ratio = 0``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from skydodge.config import StrictModel
from skydodge.control.policy import Policy, keeps_rows
from skydodge.envs.avoid import STATE_FEATURES

AXES = {"u": STATE_FEATURES.index("u"), "v": STATE_FEATURES.index("v")}
SIZE, LOOMING, VISIBLE = (STATE_FEATURES.index(name) for name in ("size", "looming", "visible"))


class CollisionCourse(StrictModel):
    """How a collision course is judged (module docstring)."""

    judge_s: float = Field(1.0, gt=0, description="how long the bearing is watched, s")
    steady_rate: float = Field(
        0.015, gt=0, description="|bearing drift| (per s, normalised) below which it is steady"
    )
    miss_ratio: float = Field(
        0.25,
        ge=0,
        description="|bearing drift| × τ (normalised) below which a near obstacle still hits",
    )
    axes: tuple[Literal["u", "v"], ...] = Field(
        ("u", "v"), min_length=1, description="bearing axes judged"
    )

    def judge_frames(self, frame_rate_hz: float) -> int:
        """The frames the bearing is watched over, at the env's frame rate."""
        return max(1, round(self.judge_s * frame_rate_hz))


def on_collision_course(window: np.ndarray, config: CollisionCourse) -> np.ndarray:
    """(N,) bool: the observations of the last ``judge_s`` (``judge_frames + 1`` of them, newest
    first: (F, N, 9)) show a collision course (module docstring)."""
    now, before = window[0], window[-1]
    columns = [AXES[axis] for axis in config.axes]
    drift = (now[:, columns] - before[:, columns]) / config.judge_s
    # d ln(1+O)/dt over the window ≈ 2/τ, so drift·τ < miss_ratio ⇔ drift < miss_ratio·rate/2.
    looming = np.clip(window[:-1, :, LOOMING].mean(axis=0), 0.0, None)
    allowed = np.maximum(config.steady_rate, 0.5 * config.miss_ratio * looming)
    return (
        (now[:, VISIBLE] > 0.5)
        & (before[:, VISIBLE] > 0.5)
        & np.all(np.abs(drift) < allowed[:, None], axis=1)
        & (now[:, SIZE] > before[:, SIZE])
    )


class EngagedPolicy:
    """Fly the mission (``a = 0``) until the obstacle is on a collision course, then let
    ``policy`` fly for the rest of the episode (module docstring). ``frame_rate_hz`` is the
    env's: the judgement's window is counted in its frames.

    ``policy`` is a learned one, memoryless (``policy.py``), so it is asked only for the
    engaged encounters' actions: in a large batch most are still flying their mission, and
    asking for theirs was most of the sensor model's flights' time."""

    def __init__(
        self, policy: Policy, frame_rate_hz: float, config: CollisionCourse | None = None
    ) -> None:
        self.policy = policy
        self.config = config or CollisionCourse()
        self.judge_frames = self.config.judge_frames(frame_rate_hz)
        self.reset(1)

    def reset(self, num: int) -> None:
        self.policy.reset(num)
        # The last judge_frames + 1 observations, newest first; nothing in view before the start.
        self.seen = np.zeros((self.judge_frames + 1, num, len(STATE_FEATURES)))
        self.engaged = np.zeros(num, bool)

    @property
    def keeps_rows(self) -> bool:
        return keeps_rows(self.policy)

    def keep(self, rows: np.ndarray) -> None:
        """Go on with the episodes at ``rows`` only (``policy.py``)."""
        self.policy.keep(rows)
        self.seen, self.engaged = self.seen[:, rows], self.engaged[rows]

    def act(self, observation: np.ndarray) -> np.ndarray:
        self.seen = np.roll(self.seen, 1, axis=0)
        self.seen[0] = observation
        self.engaged |= on_collision_course(self.seen, self.config)
        action = np.zeros((len(observation), 2))
        if self.engaged.any():
            action[self.engaged] = self.policy.act(np.asarray(observation)[self.engaged])
        return action
