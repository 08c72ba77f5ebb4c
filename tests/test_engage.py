import numpy as np
import pytest
from pydantic import ValidationError

from skydodge.control.engage import CollisionCourse, EngagedPolicy, on_collision_course
from skydodge.envs.avoid import STATE_FEATURES

U, V, SIZE, LOOMING, VISIBLE = (
    STATE_FEATURES.index(name) for name in ("u", "v", "size", "looming", "visible")
)


def observation(u=0.3, v=0.1, size=0.10, visible=True, looming=0.0) -> np.ndarray:
    row = np.zeros((1, len(STATE_FEATURES)))
    row[0, [U, V, SIZE, LOOMING, VISIBLE]] = u, v, size, looming, float(visible)
    return row


def judged(now, before, **config) -> bool:
    """The judgement of a window that holds ``before`` and, ever since, ``now``."""
    config = CollisionCourse(**config)
    window = np.stack([now] * config.judge_frames(10.0) + [before])
    return bool(on_collision_course(window, config)[0])


def test_a_steady_growing_bearing_is_a_collision_course_and_anything_else_is_not():
    before = observation()
    assert judged(observation(size=0.12), before)
    assert not judged(observation(size=0.10), before)  # not growing
    assert not judged(observation(size=0.08), before)  # receding
    assert not judged(observation(u=0.32, size=0.12), before)  # drifts 0.02/s across
    assert not judged(observation(v=0.12, size=0.12), before)  # drifts 0.02/s down
    assert judged(observation(v=0.12, size=0.12), before, axes=("u",))  # down is not judged
    assert not judged(observation(size=0.12, visible=False), before)
    assert not judged(observation(size=0.12), observation(visible=False))


def test_the_drift_threshold_is_per_second_of_the_judged_window():
    before, now = observation(u=0.30), observation(u=0.31, size=0.12)  # 0.01 in the window
    assert judged(now, before, judge_s=1.0)  # 0.01/s: steady
    assert not judged(now, before, judge_s=0.5)  # 0.02/s: drifting


def test_a_near_obstacle_may_drift_by_as_much_as_it_will_miss_by():
    # Drifting 0.05/s: steady for an obstacle 2 s away (looming 1/s: drift·τ = 0.1 < 0.25) …
    before = observation(u=0.30)
    assert judged(observation(u=0.35, size=0.12, looming=1.0), before)
    # … not for one 10 s away (drift·τ = 0.5), nor without the allowance.
    assert not judged(observation(u=0.35, size=0.12, looming=0.2), before)
    assert not judged(observation(u=0.35, size=0.12, looming=1.0), before, miss_ratio=0.0)


class AlwaysTurn:
    def __init__(self):
        self.resets = []

    def reset(self, num):
        self.resets.append(num)

    def act(self, observation):
        return np.ones((len(observation), 2))


def fly(policy, observations):
    return [policy.act(row)[0].tolist() for row in observations]


def test_the_policy_flies_once_the_course_is_judged_and_to_the_end_of_the_episode():
    config = CollisionCourse(judge_s=0.3)  # 3 frames at 10 Hz
    inner = AlwaysTurn()
    policy = EngagedPolicy(inner, 10.0, config)
    policy.reset(1)
    looming = [observation(size=0.1 + 0.01 * frame) for frame in range(5)]
    gone = [observation(u=1.0, size=0.0, visible=False)] * 3
    actions = fly(policy, looming + gone)
    # Frames 0–2 have no observation 0.3 s earlier in view; frame 3 compares with frame 0.
    assert actions[:3] == [[0.0, 0.0]] * 3
    assert actions[3:] == [[1.0, 1.0]] * 5  # engaged, and still after the obstacle left
    assert inner.resets[-1] == 1
    policy.reset(1)  # a new episode starts unengaged
    assert fly(policy, looming[:1]) == [[0.0, 0.0]]


def test_a_drifting_obstacle_never_engages_the_policy():
    policy = EngagedPolicy(AlwaysTurn(), 10.0, CollisionCourse(judge_s=0.3))
    policy.reset(1)
    crossing = [observation(u=0.3 - 0.01 * frame, size=0.1 + 0.01 * frame) for frame in range(30)]
    assert fly(policy, crossing) == [[0.0, 0.0]] * 30  # 0.1/s across: it will pass


def test_rows_are_judged_apart():
    policy = EngagedPolicy(AlwaysTurn(), 10.0, CollisionCourse(judge_s=0.1))
    policy.reset(2)
    first = np.concatenate([observation(), observation(u=0.5)])
    second = np.concatenate([observation(size=0.2), observation(u=0.4, size=0.2)])
    policy.act(first)
    assert policy.act(second)[:, 0].tolist() == [1.0, 0.0]


def test_the_judged_axes_are_checked():
    with pytest.raises(ValidationError):
        CollisionCourse(axes=())
    with pytest.raises(ValidationError):
        CollisionCourse(axes=("w",))
