"""A pilot that flies from what a pilot sees: the scripted careful human.

It flies behind the batched :class:`~skydodge.control.policy.Policy` interface, keeping
per-episode memory (what it has seen, what it decided).

The scripted pilot
    flies like a careful human looking at the camera image. It sees only the image — where the
    obstacle is (``ū``), how big it looks (``Õ``) and whether it is in view, never its range —
    and sees it late: each episode draws a reaction delay (0.5–1 s by default) and the pilot
    acts on the observation of that long ago. It turns only for a collision course, the airman's
    "constant bearing, decreasing range" (``engage.py``, its :class:`PilotConfig`'s
    ``judgement``): the obstacle has stayed in view for ``judge_s``, its bearing across the
    image has drifted less than ``steady_rate`` per second over that time and it has grown. An
    obstacle whose bearing drifts will pass, and turning for it is what causes NMACs: a crossing
    intruder drifts across the image toward the side it is heading for, and turning away from
    its side turns into its path. Once on a collision course the pilot commits to turning away
    from the obstacle's side of the image (right of centre → turn left; dead ahead → turn right,
    as the rules of the air have it) — unless the bearing drifts inward after all, when it turns
    the other way, behind the intruder, so that the turn speeds the drift up rather than
    cancelling it — to a heading offset and with a bank it draws per episode, and holds that
    turn until the obstacle has left the image and stayed out for ``hold_s``; then it returns to
    the mission heading (``a₀ = 0``). Its hands shake a little: Gaussian noise on both action
    axes every frame.

    The hold matters: a 54° turn puts the obstacle out of the 60° image long before it has
    passed, and a pilot who turns back after 2 s meets it again (40% NMAC on the validation
    suite, against 1% with the 20 s default); a pilot who cannot see the range has to wait.

    With no delay, no noise and fixed choices it is the *geometric rule* (``baselines.py``).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, model_validator

from skydodge.config import StrictModel
from skydodge.control.engage import CollisionCourse, on_collision_course
from skydodge.envs.avoid import STATE_FEATURES

U, VISIBLE = STATE_FEATURES.index("u"), STATE_FEATURES.index("visible")
CRUISE, AVOID, HOLD, RETURN = range(4)


class PilotConfig(StrictModel):
    """How the scripted pilot flies; ranges are drawn uniformly, once per episode."""

    reaction_s: tuple[float, float] = Field((0.5, 1.0), description="reaction delay, s")
    turn: tuple[float, float] = Field(
        (0.5, 0.7), description="|a₀| of the avoidance turn (× 90° heading offset)"
    )
    bank: tuple[float, float] = Field((0.6, 1.0), description="a₁ while avoiding (bank limit)")
    noise: float = Field(0.05, ge=0, description="σ of the per-frame noise on both axes")
    hold_s: float = Field(20.0, ge=0, description="turn held after the obstacle left the image, s")
    deadband: float = Field(0.02, ge=0, le=1, description="|ū| below which it turns right")
    judgement: CollisionCourse = Field(
        default_factory=lambda: CollisionCourse(miss_ratio=0.0, axes=("u",)),
        description="its collision-course rule: the steady bearing across the image alone",
    )
    drift_deadband: float = Field(
        0.005, ge=0, description="|dū/dt| (per s) of an inward drift that turns it behind"
    )

    @model_validator(mode="after")
    def _ranges(self) -> PilotConfig:
        for name in ("reaction_s", "turn", "bank"):
            low, high = getattr(self, name)
            if low > high:
                raise ValueError(f"{name}: lower bound {low} exceeds upper bound {high}")
        if self.reaction_s[0] < 0 or not -1 <= self.bank[0] <= self.bank[1] <= 1:
            raise ValueError("reaction_s must be ≥ 0 and bank within [-1, 1]")
        if not 0 <= self.turn[0] <= self.turn[1] <= 1:
            raise ValueError("turn must be within [0, 1]")
        return self


class ScriptedPilot:
    """The careful human of the module docstring, for a batch of episodes flown at the env's
    ``frame_rate_hz`` (its delays and its judgement are counted in frames)."""

    def __init__(
        self, config: PilotConfig | None = None, *, frame_rate_hz: float, seed: int = 0
    ) -> None:
        self.config = config or PilotConfig()
        self.frame_rate_hz = frame_rate_hz
        self.judge_frames = self.config.judgement.judge_frames(frame_rate_hz)
        # How far back it must remember: its longest delay, then the bearing it judges by.
        self.memory_frames = round(self.config.reaction_s[1] * frame_rate_hz) + self.judge_frames
        self.rng = np.random.default_rng(seed)
        self.reset(1)

    def reset(self, num: int) -> None:
        cfg, rng = self.config, self.rng
        self.delay = np.round(rng.uniform(*cfg.reaction_s, num) * self.frame_rate_hz).astype(int)
        self.turn = rng.uniform(*cfg.turn, num)
        self.bank = rng.uniform(*cfg.bank, num)
        # What the pilot saw over the last frames, newest first; nothing before the start.
        self.seen = np.zeros((self.memory_frames + 1, num, len(STATE_FEATURES)))
        self.phase = np.full(num, CRUISE)
        self.side = np.zeros(num)
        self.out_of_view_s = np.zeros(num)

    def keep(self, rows: np.ndarray) -> None:
        """Go on with the episodes at ``rows`` only (``policy.py``). (A batch of pilots with
        hand noise draws it from one generator, so its flights depend on the batch's rows,
        dropped or not; ``pipeline.PilotAgent`` gives each encounter a pilot of its own.)"""
        self.delay, self.turn, self.bank = self.delay[rows], self.turn[rows], self.bank[rows]
        self.seen = self.seen[:, rows]
        self.phase, self.side = self.phase[rows], self.side[rows]
        self.out_of_view_s = self.out_of_view_s[rows]

    def act(self, observation: np.ndarray) -> np.ndarray:
        cfg = self.config
        self.seen = np.roll(self.seen, 1, axis=0)
        self.seen[0] = observation
        rows = np.arange(len(self.delay))
        # What it saw from its delay back over judge_s, newest first.
        window = self.seen[self.delay + np.arange(self.judge_frames + 1)[:, None], rows]
        perceived, before = window[0], window[-1]
        in_view = perceived[:, VISIBLE] > 0.5
        drift = (perceived[:, U] - before[:, U]) / cfg.judgement.judge_s
        colliding = on_collision_course(window, cfg.judgement)
        # A collision course commits to turning away from the obstacle's side of the image,
        # or behind it if its bearing drifts inward (module docstring).
        spotted = colliding & (self.phase != AVOID)
        u, inward = perceived[spotted, U], -drift[spotted]
        away = np.where(np.abs(u) < cfg.deadband, 1.0, -np.sign(u))
        behind = (np.abs(inward) > cfg.drift_deadband) & (np.sign(inward) == np.sign(u))
        self.side[spotted] = np.where(behind, -away, away)
        self.phase[spotted] = AVOID
        left = ~in_view & (self.phase == AVOID)
        self.phase[left], self.out_of_view_s[left] = HOLD, 0.0
        holding = self.phase == HOLD
        self.out_of_view_s[holding] += 1.0 / self.frame_rate_hz
        self.phase[holding & (self.out_of_view_s > self.config.hold_s)] = RETURN

        turning = (self.phase == AVOID) | (self.phase == HOLD)
        action = np.column_stack([np.where(turning, self.side * self.turn, 0.0), self.bank])
        if self.config.noise > 0:
            action += self.config.noise * self.rng.standard_normal(action.shape)
        return np.clip(action, -1.0, 1.0)
