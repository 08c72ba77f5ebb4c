"""One rollout: N encounters flown together by any agent, and every outcome measured here.

Everything in skydodge that flies an encounter flies it through :func:`fly` — the Monte Carlo
evaluation (``eval/runner.py``), the training runs' evaluations (``control/evaluate.py``), the
tracking evaluation (``perception/track_eval.py``), recorded demonstrations
(``control/record.py``), the demo and ``sim render`` — so that an outcome means the same thing
wherever it is reported.

How a batch is flown
    The encounters start together in one batched :class:`~skydodge.envs.avoid.AvoidTask`. At
    every frame the agent (``pipeline.py``) is given what it may sense — the camera frames and
    the attitude for an agent that ``needs_frames``, the true ``Avoid-v0`` observation for the
    others — and its actions are flown. An encounter ends at its goal, at its scheduled end, or
    (when ``config.terminate_on_nmac``) at an NMAC; its outcome is taken at the step it ended,
    and the others fly on. Rows never mix: row ``i``'s flight depends only on row ``i``.

    Encounters end at very different times (a Monte Carlo encounter flies, on average, half
    as long as its batch's longest), so once a quarter of the batch has ended, the rows still
    flying are kept and the others dropped, by the task and the agent alike (their ``keep``):
    the batch shrinks as it flies, instead of stepping finished encounters to the end.
    Only agents that can drop rows are compacted (``pipeline.Agent``), and never a rendered
    or hooked flight, whose frames and hook are indexed by the batch's rows.

Randomness
    Each encounter brings two seeds (:data:`Seeds`): the agent's (``Agent.reset``: the scripted
    pilot's draws) and the camera noise's (the renderer's per-frame stream, continued frame by
    frame for that encounter alone), so an encounter flies the same in any batch.

The outcomes (:class:`Flight`, arrays over the encounters)
    * ``outcome`` (``collision``, ``nmac``, ``goal`` or ``clear``); ``nmac`` (collisions count
      as NMACs), ``lowc`` (a loss of well clear) and ``collision``, each against the intruder
      class's volumes (``sim/volumes.py``); the minimum horizontal, vertical and 3-D
      separations (continuous time, ``sim/world.py``); ``goal``, the return and the duration.
    * The first frame at which the agent sees *the obstacle* (:func:`sees_the_obstacle`: a
      vision agent's track on a patch of ground is not a detection) and the range then; the
      first frame its policy was engaged (``control/engage.py``) and the range then; the onset
      of its first manoeuvre (a heading command :data:`MANOEUVRE_DEG` or more off the
      mission); the largest cross-track deviation from the mission line.
    * What the field's detection figures need: the longest the agent saw the obstacle without
      a break before the range first fell to the class's alert range (``tracked_before_alert``,
      the encounter detection rate's input); whether the range, from beyond the alert range at
      the start, fell to 1.1 times it (``reaches_alert``: the encounters the rate counts, as the
      Airborne Object Tracking challenge does; one that starts inside the alert range cannot
      be tracked 3 s before it); the confirmed tracks that were not on the obstacle when
      confirmed (``false_tracks``).

The per-frame hook
    ``on_frame`` sees each encounter's every frame as a :class:`Frame`: what the simulator knows
    (the true observation, the info dict, the rendered image and its exact ground truth when a
    renderer is given), what the agent answered, and the reward and ending of the step that led
    to it. It also sees the frame in which each encounter ended, which the agent does not
    answer (its answer would not be flown); that frame is rendered only when there is a hook.
    The hook is how a caller draws videos, records demonstrations or scores a detector,
    without a flight loop of its own.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from skydodge.control.policy import keeps_rows
from skydodge.envs.avoid import AvoidTask, EnvConfig
from skydodge.errors import SkydodgeError
from skydodge.geometry import wrap_angle
from skydodge.pipeline import Agent, Decision, Sensed
from skydodge.sim.encounters import EncounterSpec
from skydodge.sim.render import GroundTruth, Renderer

COMPACT_AT = 0.75  # drop the ended encounters once no more than this share of the batch flies
MANOEUVRE_DEG = 5.0  # a heading command this far off the mission heading is a manoeuvre
DETECTION_TOLERANCE_PX = 10.0  # how far a track may sit from the obstacle and still be on it

Seeds = tuple[int, int]  # an encounter's (agent seed, camera noise seed)


@dataclass(frozen=True)
class Frame:
    """One frame of one encounter, as the per-frame hook sees it (module docstring)."""

    row: int  # the encounter's row in the batch
    observation: np.ndarray  # (9,) the true Avoid-v0 observation
    info: dict  # AvoidTask.info: time, true obstacle state, separations, NMAC
    attitude: np.ndarray  # (3,) roll, pitch, heading − mission heading (rad)
    positions: tuple[np.ndarray, np.ndarray]  # ownship and intruder, NED (m)
    ttc_true_s: float  # range / −range rate while closing, else inf
    image: np.ndarray | None  # the camera frame, when the rollout renders (valid during the
    # call only: the buffer is drawn over at the next frame; copy it to keep it)
    truth: GroundTruth | None  # its exact ground truth
    action: np.ndarray | None  # (2,) the agent's answer; None: the encounter ended here
    reward: float | None  # of the step into this frame; None at the first frame
    terminated: bool = False  # the step into this frame ended the episode (goal or NMAC)
    truncated: bool = False  # the encounter's time ran out at the step into this frame
    goal: bool = False  # the obstacle left the image at its margin, range opening
    engaged: bool = False  # the agent's policy flies as of this frame (control/engage.py)


FrameHook = Callable[[Frame], None]


@dataclass
class Flight:
    """Per-encounter outcomes of one batch (module docstring), and its time in each stage."""

    outcome: list[str]
    goal: np.ndarray
    nmac: np.ndarray
    lowc: np.ndarray
    collision: np.ndarray
    min_horizontal: np.ndarray
    min_vertical: np.ndarray
    min_separation: np.ndarray
    episode_return: np.ndarray
    duration: np.ndarray
    first_detection: np.ndarray  # s; NaN: never
    first_detection_range: np.ndarray
    engaged: np.ndarray  # s; NaN: never (or an agent without an engagement judgement)
    engaged_range: np.ndarray
    manoeuvre_onset: np.ndarray
    path_deviation: np.ndarray
    tracked_before_alert: np.ndarray  # s
    reaches_alert: np.ndarray
    false_tracks: np.ndarray  # int
    ended: np.ndarray  # each encounter reached its end (all, unless the flight was stopped)
    stage_s: dict[str, float]
    encounter_frames: int  # frames the agent answered, summed over the encounters

    @property
    def success(self) -> np.ndarray:
        """The goal reached without an NMAC."""
        return self.goal & ~self.nmac


def fly(
    agent: Agent,
    specs: Sequence[EncounterSpec],
    seeds: Sequence[Seeds],
    config: EnvConfig,
    renderer: Renderer | None = None,
    on_frame: FrameHook | None = None,
    stop: Callable[[], bool] | None = None,
) -> Flight:
    """Fly ``specs`` together with ``agent`` until each has ended (module docstring). Camera
    frames are rendered when ``renderer`` is given (an agent that ``needs_frames`` needs one);
    ``on_frame`` sees every frame of every encounter. ``stop``, asked before each frame, ends
    the flight early when it answers True: the encounters that had ended keep their outcomes,
    and ``Flight.ended`` tells them from the others (Ctrl-C on an evaluation, ``runner.py``)."""
    if agent.needs_frames and renderer is None:
        raise SkydodgeError("this agent needs camera frames: give fly() a renderer")
    num = len(specs)
    task = AvoidTask(config.model_copy(update={"suite": None}), num)
    observation = task.reset(list(specs))
    world = task.world
    agent.reset([agent_seed for agent_seed, _ in seeds])
    camera = None if renderer is None else _Camera(renderer, seeds, config)
    outcomes = _Outcomes(world, config)
    compacting = renderer is None and on_frame is None and keeps_rows(agent)
    step_into = None  # (reward, terminated, truncated, goal) of the step into this frame
    encounter_frames = 0
    while stop is None or not stop():
        done = outcomes.done
        # The frames shown now: those still flying and, to a hook, those that just ended.
        shown = ~done | outcomes.just_ended if on_frame is not None else ~done
        if camera is not None:
            camera.render(world, shown)
        own = world.ownship.state
        attitude = np.column_stack(
            [own.roll, own.pitch, wrap_angle(own.yaw - world.mission_heading)]
        )
        decision = None
        if not done.all():
            if agent.needs_frames:
                decision = agent.act(Sensed(attitude, frames=camera.frames, active=~done))
            else:
                sensed = Sensed(attitude, state=observation, truth=world.truth(), active=~done)
                decision = agent.act(sensed)
            outcomes.decided(decision)
        if on_frame is not None:
            for row in np.flatnonzero(shown):
                on_frame(_frame(task, row, observation, attitude, camera, decision, step_into))
        if decision is None:
            break
        observation, *step_into = task.step(decision.action)
        encounter_frames += task.num
        outcomes.stepped(*step_into)
        if outcomes.done.all() and on_frame is None:
            break
        flying = np.flatnonzero(~outcomes.done)
        if compacting and len(flying) <= COMPACT_AT * task.num:
            task.keep(flying)
            agent.keep(flying)
            outcomes.keep(flying)
            observation = observation[flying]
    stage_s = agent.timings() | ({"render": camera.seconds} if camera is not None else {})
    return outcomes.flight(stage_s, encounter_frames)


class _Camera:
    """The rendered frames of a batch: each encounter rendered with its own noise stream."""

    def __init__(self, renderer: Renderer, seeds: Sequence[Seeds], config: EnvConfig) -> None:
        self.renderer = renderer
        self.sensors = [np.random.default_rng(sensor_seed) for _, sensor_seed in seeds]
        shape = (len(seeds), config.camera.height, config.camera.width, 3)
        self.frames = np.zeros(shape, np.uint8)
        self.truths: list[GroundTruth | None] = [None] * len(seeds)
        self.seconds = 0.0

    def render(self, world, rows: np.ndarray) -> None:
        began = time.perf_counter()
        scenes = world.scenes()
        for row in np.flatnonzero(rows):
            self.renderer.reseed(self.sensors[row])  # this encounter's stream, continued
            self.frames[row], self.truths[row] = self.renderer.render(scenes[row])
        self.seconds += time.perf_counter() - began


class _Outcomes:
    """The outcomes of a batch (:class:`Flight`), measured as it flies: what the agent decided
    at each frame, and how each encounter stood when it ended. Its arrays follow the batch's
    rows as it is compacted (:meth:`keep`); each dropped encounter's outcome is kept in
    ``final``, in the order the encounters were given."""

    # The per-encounter arrays: those that become the Flight's, then those only measuring.
    RESULTS = (
        "done",
        "goal",
        "nmac",
        "lowc",
        "collision",
        "min_horizontal",
        "min_vertical",
        "min_separation",
        "returns",
        "duration",
        "first_detection",
        "first_range",
        "engaged",
        "engaged_range",
        "onset",
        "deviation",
        "tracked_before_alert",
        "reaches_alert",
        "false_tracks",
    )
    WORKING = (
        "start",
        "across",
        "just_ended",
        "alert_range",
        "alerted",
        "starts_outside",
        "seen_run",
        "last_track",
    )

    def __init__(self, world, config: EnvConfig) -> None:
        num = len(world.time)
        self.world, self.config = world, config
        self.start = world.ownship.state.position[:, :2].copy()
        heading = world.mission_heading
        self.across = np.column_stack([-np.sin(heading), np.cos(heading)])
        self.done, self.just_ended, self.goal = np.zeros((3, num), bool)
        self.nmac, self.lowc, self.collision = np.zeros((3, num), bool)
        kinds = [spec.intruder.kind for spec in world.specs]
        self.alert_range = np.array([world.volumes.of(kind).alert_range_m for kind in kinds])
        self.alerted, self.reaches_alert = np.zeros((2, num), bool)
        self.starts_outside = world.obstacle.range_m > self.alert_range  # else not counted
        self.seen_run, self.tracked_before_alert = np.zeros((2, num))
        self.false_tracks = np.zeros(num, int)
        self.counted_tracks: list[set[int]] = [set() for _ in range(num)]
        self.last_track = np.full(num, -1)
        self.first_detection, self.first_range = np.full((2, num), np.nan)
        self.engaged, self.engaged_range, self.onset = np.full((3, num), np.nan)
        self.deviation, self.duration, self.returns = np.zeros((3, num))
        self.min_horizontal, self.min_vertical, self.min_separation = np.zeros((3, num))
        self.index = np.arange(num)  # each row's encounter, in the order given
        self.final = {name: getattr(self, name).copy() for name in self.RESULTS}

    def keep(self, rows: np.ndarray) -> None:
        """Go on with the rows ``rows`` only: the others' outcomes (all ended) into ``final``."""
        self._retire(np.setdiff1d(np.arange(len(self.index)), rows))
        for name in self.RESULTS + self.WORKING:
            setattr(self, name, getattr(self, name)[rows])
        self.counted_tracks = [self.counted_tracks[row] for row in rows]
        self.index = self.index[rows]

    def _retire(self, rows: np.ndarray) -> None:
        for name in self.RESULTS:
            self.final[name][self.index[rows]] = getattr(self, name)[rows]

    def decided(self, decision: Decision) -> None:
        """The agent's answer to this frame: a first detection, engagement or manoeuvre."""
        world, flying = self.world, ~self.done
        seen = sees_the_obstacle(decision, world.obstacle, self.config) & flying
        self._first(seen, self.first_detection, self.first_range)
        self._track_before_alert(seen, flying)
        if decision.track_id is not None:
            self._count_false_tracks(decision.track_id, seen, flying)
        if decision.engaged is not None:
            self._first(decision.engaged & flying, self.engaged, self.engaged_range)
        heading_change = np.abs(np.clip(decision.action[:, 0], -1, 1))
        turning = (heading_change * self.config.max_heading_change_deg >= MANOEUVRE_DEG) & flying
        self.onset[turning & np.isnan(self.onset)] = world.time[turning & np.isnan(self.onset)]

    def _track_before_alert(self, seen: np.ndarray, flying: np.ndarray) -> None:
        """The longest unbroken run of frames with the obstacle seen, up to the alert range."""
        world = self.world
        self.seen_run = np.where(seen, self.seen_run + self.config.dt, 0.0)
        before = flying & ~self.alerted
        self.tracked_before_alert[before] = np.maximum(
            self.tracked_before_alert[before], self.seen_run[before]
        )
        self.alerted |= flying & (world.obstacle.range_m <= self.alert_range)
        near = world.obstacle.range_m <= 1.1 * self.alert_range
        self.reaches_alert |= flying & self.starts_outside & near

    def _count_false_tracks(self, track_id: np.ndarray, seen: np.ndarray, flying) -> None:
        """A track counts once, when first seen confirmed: false if not on the obstacle then.
        (A row whose track is the last frame's has counted it: only the others are looked up.)"""
        changed = flying & (track_id >= 0) & (track_id != self.last_track)
        self.last_track = np.where(flying, track_id, self.last_track)
        for row in np.flatnonzero(changed):
            if int(track_id[row]) not in self.counted_tracks[row]:
                self.counted_tracks[row].add(int(track_id[row]))
                self.false_tracks[row] += not seen[row]

    def _first(self, now: np.ndarray, when: np.ndarray, at_range: np.ndarray) -> None:
        first = now & np.isnan(when)
        when[first], at_range[first] = self.world.time[first], self.world.obstacle.range_m[first]

    def stepped(self, reward, terminated, truncated, reached) -> None:
        """After a step: the return, the deviation, and each encounter that ended with it."""
        world, done = self.world, self.done
        self.returns += np.where(done, 0.0, reward)
        position = world.ownship.state.position[:, :2]
        cross_track = np.abs(np.einsum("nd,nd->n", position - self.start, self.across))
        self.deviation = np.where(done, self.deviation, np.maximum(self.deviation, cross_track))
        ended = (terminated | truncated) & ~done
        self.goal[ended], self.duration[ended] = reached[ended], world.time[ended]
        self.nmac[ended], self.collision[ended] = world.nmac[ended], world.collision[ended]
        self.lowc[ended] = world.lowc[ended]
        self.min_horizontal[ended] = world.min_horizontal[ended]
        self.min_vertical[ended] = world.min_vertical[ended]
        self.min_separation[ended] = world.min_separation[ended]
        self.done |= ended
        self.just_ended = ended

    def flight(self, stage_s: dict[str, float], encounter_frames: int) -> Flight:
        self._retire(np.arange(len(self.index)))
        final = self.final
        collision, nmac, goal = final["collision"], final["nmac"], final["goal"]
        outcome = np.where(
            collision, "collision", np.where(nmac, "nmac", np.where(goal, "goal", "clear"))
        )
        return Flight(
            outcome=outcome.tolist(),
            goal=goal,
            nmac=nmac | collision,
            lowc=final["lowc"],
            collision=collision,
            min_horizontal=final["min_horizontal"],
            min_vertical=final["min_vertical"],
            min_separation=final["min_separation"],
            episode_return=final["returns"],
            duration=final["duration"],
            first_detection=final["first_detection"],
            first_detection_range=final["first_range"],
            engaged=final["engaged"],
            engaged_range=final["engaged_range"],
            manoeuvre_onset=final["onset"],
            path_deviation=final["deviation"],
            tracked_before_alert=final["tracked_before_alert"],
            reaches_alert=final["reaches_alert"],
            false_tracks=final["false_tracks"],
            ended=final["done"],
            stage_s=stage_s,
            encounter_frames=encounter_frames,
        )


def _frame(task: AvoidTask, row: int, observation, attitude, camera, decision, step_into):
    """Row ``row``'s :class:`Frame` now (module docstring)."""
    world = task.world
    rate = float(world.range_rate[row])
    reward = terminated = truncated = reached = False
    if step_into is not None:
        reward, terminated, truncated, reached = (value[row] for value in step_into)
    ended_here = bool(terminated or truncated)  # so the agent's answer is not flown
    return Frame(
        row=row,
        observation=observation[row],
        info=task.info(row),
        attitude=attitude[row],
        positions=(world.ownship.state.position[row].copy(), world.intruder_position[row].copy()),
        ttc_true_s=float(world.obstacle.range_m[row]) / -rate if rate < 0 else np.inf,
        image=None if camera is None else camera.frames[row],
        truth=None if camera is None else camera.truths[row],
        action=None if ended_here else np.asarray(decision.action[row], float),
        reward=None if step_into is None else float(reward),
        terminated=bool(terminated),
        truncated=bool(truncated),
        goal=bool(reached),
        engaged=not ended_here and decision.engaged is not None and bool(decision.engaged[row]),
    )


def sees_the_obstacle(decision: Decision, obstacle, config: EnvConfig) -> np.ndarray:
    """Does each agent see *the obstacle* in this frame (N,)? A state agent sees the truth, so
    its detection is one. A vision agent's track may be on a patch of ground: it counts only
    with the obstacle in view and the track's centre within ``DETECTION_TOLERANCE_PX`` plus the
    obstacle's radius (of a disc of its pixel count) of the obstacle's true centre."""
    if decision.uv is None:
        return decision.detected
    half = np.array([config.camera.width, config.camera.height]) / 2
    miss_px = np.linalg.norm(decision.uv * half - np.column_stack([obstacle.u, obstacle.v]), axis=1)
    radius = np.sqrt(obstacle.pixels / np.pi)
    return decision.detected & obstacle.visible & (miss_px <= DETECTION_TOLERANCE_PX + radius)
