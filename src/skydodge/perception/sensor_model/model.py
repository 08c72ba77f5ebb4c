"""The sensor model: what the vision agent's detector and tracker deliver, drawn from tables
fitted to recordings of them (``record.py``, ``fit.py``), so that the vision agent flies an
encounter without rendering or detecting a pixel — thousands of encounters a second instead of
a fraction of one.

It answers as the chain does: the ``Avoid-v0`` observation the tracker would give
(``tracked.py``), the confirmed track's id, and nothing of the truth it reads. Its form, for
an intruder of class ``k`` whose background is ``g`` (sky above the horizon, ground below), whose
true pixel count lies in band ``b`` (:data:`SIZE_EDGES`) and whose track is ``a`` old
(:data:`AGE_EDGES_S`):

Track life
    Not tracked → tracked with probability ``acquire[k, g, b]`` a frame, once the target has
    been in view for the tracker's ``confirm_hits`` frames (it confirms no sooner), or with
    ``reacquire[k, g, b]`` within :data:`REACQUIRE_S` of having been tracked (a target just
    seen is found again far sooner than one never seen: the detector's misses come in runs,
    and the tracker coasts through them); tracked → not tracked with ``lose[k, g, b]`` a
    frame, and at once when the target leaves the image. Each acquisition is a new track,
    with a new id.
Estimate
    While tracked, each of the six image features ``f`` — ``ū, v̄, Õ, dū/dt, dv̄/dt`` and the
    looming rate — is the truth plus ``mean[k, a, b, f] + std[k, a, b, f] · z_f``, where
    ``z_f`` is a unit AR(1) process of lag-one correlation ``rho[k, f]``, started afresh at each
    acquisition: the filter's error wanders rather than jitters, which is what the collision
    course judgement (``control/engage.py``), watching the bearing over a second, feels. The
    age bands carry the filter's settling (its rates start at zero).
False tracks
    While nothing is tracked, a track on clutter is born with probability ``clutter_rate[k]`` a
    frame and replays one of the clutter tracks recorded with intruders of that class, drawn at
    random, feature by feature to its end; the obstacle's acquisition ends it.
The observation
    Built as the tracker's (``tracked.py``): a track whose centre is outside the image is out of
    view; out of view, the obstacle sits at the margin where it was last seen, ``Õ = 0``, its
    rates 0, visible 0; bank and heading are the ownship's own.

What it leaves out: the target's contrast beyond its class and its background (the recordings'
sceneries average over it), and where a clutter track lies relative to the scene flown (it is
replayed from the scene it was recorded in). ``skydodge sensor check`` measures what that costs:
the same encounters flown through the model and pixel by pixel (``docs/results/sensor/``).

Randomness is counter-based: every draw is a hash of the encounter's seed, the frame's number
and the draw's purpose (:func:`uniform`), so that an encounter flies the same in any batch and
the batch's draws are whole arrays. NumPy's generators hold one stream each; one per encounter
would make every frame a Python loop over the encounters.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skydodge.envs.avoid import RATE_LIMIT, STATE_FEATURES, EnvConfig
from skydodge.errors import SkydodgeError
from skydodge.files import atomic_write_npz, read_npz_arrays
from skydodge.perception import PerceptionError
from skydodge.sim.world import Truth

FORMAT = "skydodge-sensor-model/1"
# The target's true pixel count (its projected area), banded. Finely below a pixel: the chain
# finds a bird of 0.2–1 px against the sky (the optics spread it over several pixels, and the
# motion gives it away), and when it does so decides the whole encounter.
SIZE_EDGES = (
    0.0,
    0.05,
    0.1,
    0.2,
    0.4,
    0.7,
    1.0,
    2.0,
    4.0,
    10.0,
    30.0,
    100.0,
    300.0,
    1000.0,
    np.inf,
)
AGE_EDGES_S = (0.0, 1.0, 3.0, np.inf)  # the track's age, banded
REACQUIRE_S = 2.0  # how long after a track ends the target counts as just seen
BACKGROUNDS = ("sky", "ground")
IMAGE_FEATURES = 6  # ū, v̄, Õ, dū/dt, dv̄/dt, looming: the features the chain estimates
VISIBLE = STATE_FEATURES.index("visible")
TABLES = ("acquire", "reacquire", "lose", "mean", "std", "rho", "clutter_rate")
BANK = ("clutter_features", "clutter_start", "clutter_kind")


def size_band(pixels: np.ndarray) -> np.ndarray:
    """The band of :data:`SIZE_EDGES` each pixel count falls in."""
    return np.clip(np.searchsorted(SIZE_EDGES, pixels, side="right") - 1, 0, len(SIZE_EDGES) - 2)


def age_band(age_s: np.ndarray) -> np.ndarray:
    """The band of :data:`AGE_EDGES_S` each track age (s) falls in."""
    return np.clip(np.searchsorted(AGE_EDGES_S, age_s, side="right") - 1, 0, len(AGE_EDGES_S) - 2)


def _mix(x: np.ndarray) -> np.ndarray:
    """SplitMix64's finaliser: a uint64 array to well-mixed uint64s."""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


def uniform(seeds: np.ndarray, frame: int, purpose: int) -> np.ndarray:
    """(N,) uniforms in (0, 1), one per encounter, fixed by its seed, the frame and the purpose."""
    with np.errstate(over="ignore"):
        key = _mix(seeds + np.uint64(0x9E3779B97F4A7C15) * np.uint64(frame * 64 + purpose + 1))
        key = _mix(key ^ np.uint64(0xD1B54A32D192ED03))
    return ((key >> np.uint64(11)).astype(np.float64) + 0.5) / 2.0**53


def normal(seeds: np.ndarray, frame: int, purpose: int, count: int) -> np.ndarray:
    """(N, count) standard normals: Box–Muller, two from each pair of :func:`uniform` draws
    (purposes ``purpose`` to ``purpose + count``, rounded up to even)."""
    columns = []
    for j in range(0, count, 2):
        radius = np.sqrt(-2.0 * np.log(uniform(seeds, frame, purpose + j)))
        angle = 2 * np.pi * uniform(seeds, frame, purpose + j + 1)
        columns += [radius * np.cos(angle), radius * np.sin(angle)]
    return np.column_stack(columns[:count])


@dataclass(frozen=True)
class SensorModel:
    """The fitted tables (module docstring) and where they came from."""

    acquire: np.ndarray  # (K, 2, B) per frame
    reacquire: np.ndarray  # (K, 2, B) per frame, within REACQUIRE_S of the last track
    lose: np.ndarray  # (K, 2, B) per frame
    mean: np.ndarray  # (K, A, B, 6) the estimate's error
    std: np.ndarray  # (K, A, B, 6)
    rho: np.ndarray  # (K, 6) the error's lag-one correlation
    clutter_rate: np.ndarray  # (K,) false-track births per frame with nothing tracked
    clutter_features: np.ndarray  # (T, 6) the recorded clutter tracks, end to end
    clutter_start: np.ndarray  # (S + 1,) where each of the S tracks starts in them
    clutter_kind: np.ndarray  # (S,) the class it was recorded with
    meta: dict  # camera preset and geometry, frame rate, confirm_hits, the recordings

    def save(self, path: Path) -> None:
        """Write the model atomically (a NumPy ``.npz`` of its arrays and its meta as JSON)."""
        arrays = {name: getattr(self, name) for name in TABLES + BANK}
        arrays["meta"] = np.array(json.dumps(self.meta | {"format": FORMAT}))
        atomic_write_npz(path, arrays)

    @classmethod
    def load(cls, path: Path) -> SensorModel:
        """A model file, or a clear refusal naming it."""
        try:
            arrays = read_npz_arrays(path)
            meta = json.loads(str(arrays.pop("meta")))
        except FileNotFoundError:
            raise PerceptionError(f"sensor model not found: {path}") from None
        except (KeyError, ValueError) as error:
            raise PerceptionError(f"{path}: not a sensor model ({error})") from None
        if meta.get("format") != FORMAT or set(arrays) != set(TABLES + BANK):
            raise PerceptionError(f"{path}: not a {FORMAT} file")
        return cls(**arrays, meta=meta)


def shipped_model_name(camera_preset: str) -> str:
    """The file name of the shipped sensor model of a camera preset."""
    return f"sensor_model_{camera_preset}.npz"


def load_for_env(path: str | Path | None, env: EnvConfig) -> SensorModel:
    """The sensor model at ``path`` (None: the shipped one of ``env``'s camera preset), refused
    unless it was fitted to ``env``'s camera: its tables are that camera's pixels."""
    from skydodge.shipped import shipped

    if path is None:
        try:
            path = shipped(shipped_model_name(env.camera_preset))
        except SkydodgeError:
            raise PerceptionError(
                f"no sensor model is shipped for the {env.camera_preset!r} camera: record the "
                "chain and fit one (skydodge sensor record, skydodge sensor fit)"
            ) from None
    model = SensorModel.load(Path(path))
    if model.meta["camera"] != env.camera.model_dump(mode="json"):
        raise PerceptionError(
            f"{path} was fitted to the {model.meta['camera_preset']!r} camera "
            f"({model.meta['camera']['width']}×{model.meta['camera']['height']}); "
            f"this run's is {env.camera_preset!r} ({env.camera.width}×{env.camera.height})"
        )
    return model


# The observer's arrays with one entry per encounter.
PER_ENCOUNTER = (
    "seeds",
    "tracked",
    "age",
    "untracked",
    "in_view_run",
    "z",
    "clutter",
    "clutter_step",
    "ids",
    "track_id",
    "exit_uv",
)


class SensorObserver:
    """The vision agent's observer on the sensor model: the truth in, the chain's observation
    out (module docstring), for N encounters at once."""

    reads_frames = False  # it reads the truth (sim/world.Truth) instead

    def __init__(self, model: SensorModel, frame_rate_hz: float) -> None:
        if abs(model.meta["frame_rate_hz"] - frame_rate_hz) > 1e-9:
            raise PerceptionError(
                f"the sensor model was fitted at {model.meta['frame_rate_hz']} Hz; "
                f"this env runs at {frame_rate_hz} Hz"
            )
        self.model = model
        self.dt = 1.0 / frame_rate_hz
        self.confirm_frames = int(model.meta["confirm_hits"])
        self.reacquire_frames = round(REACQUIRE_S * frame_rate_hz)
        self._bank = [np.flatnonzero(model.clutter_kind == k) for k in range(len(model.rho))]
        self._lengths = np.diff(model.clutter_start)  # each clutter track's frames
        self.seconds = 0.0

    def reset(self, seeds) -> None:
        num = len(seeds)
        self.seconds = 0.0
        self.frame = 0
        self.seeds = np.zeros(num, np.uint64)
        self.tracked = np.zeros(num, bool)
        self.age = np.zeros(num, int)  # frames since the track's acquisition
        self.untracked = np.zeros(num, int)  # frames since the obstacle was last tracked
        self.in_view_run = np.zeros(num, int)  # frames the target has been in view
        self.z = np.zeros((num, IMAGE_FEATURES))
        self.clutter = np.zeros(num, int)  # the clutter track replayed, −1 for none
        self.clutter_step = np.zeros(num, int)
        self.ids = np.zeros(num, int)  # tracks begun so far: the next id
        self.track_id = np.zeros(num, int)
        self.exit_uv = np.zeros((num, 2))
        self.restart(np.arange(num), seeds)

    def restart(self, rows: np.ndarray, seeds) -> None:
        """New encounters at ``rows``, each drawing from its seed, the others flying on (a
        training env's autoreset, ``envs/vector.py``): the rows' state as at a reset."""
        self.seeds[rows] = [int(seed) % 2**64 for seed in seeds]
        self.tracked[rows], self.age[rows], self.untracked[rows] = False, 0, 10**9
        self.in_view_run[rows], self.z[rows] = 0, 0.0
        self.clutter[rows], self.clutter_step[rows] = -1, 0
        self.ids[rows], self.track_id[rows], self.exit_uv[rows] = 0, -1, 0.0

    def unseen(self, state: np.ndarray) -> np.ndarray:
        """The observation of encounters at their first frame, before the chain has had the
        frames a track needs to be confirmed (``confirm_hits``): nothing seen, the ownship's
        own bank and heading. (What a first frame gives in a rollout, bar a clutter track
        born in it.)"""
        observation = np.zeros_like(state)
        observation[:, VISIBLE + 1 :] = state[:, VISIBLE + 1 :]
        return observation

    def keep(self, rows: np.ndarray) -> None:
        """Go on with the encounters at ``rows`` only (a rollout's compaction)."""
        for name in PER_ENCOUNTER:
            setattr(self, name, getattr(self, name)[rows])

    def observe_truth(self, state: np.ndarray, truth: Truth, active: np.ndarray) -> np.ndarray:
        """One frame of every encounter, its true observation ``state`` (N, 9) and ``truth``:
        the observation (N, 9) the chain would give; rows not ``active`` need no answer."""
        start = time.perf_counter()
        model, seeds, frame = self.model, self.seeds, self.frame
        kind, band = truth.kind, size_band(truth.pixels)
        ground = (~truth.above_horizon).astype(int)
        self.in_view_run = np.where(truth.visible, self.in_view_run + 1, 0)

        # Track life: lost, or acquired once the target has been in view long enough.
        lost = uniform(seeds, frame, 0) < model.lose[kind, ground, band]
        self.tracked &= truth.visible & ~lost
        recent = self.untracked <= self.reacquire_frames
        chance = np.where(
            recent, model.reacquire[kind, ground, band], model.acquire[kind, ground, band]
        )
        acquired = (
            ~self.tracked
            & (self.in_view_run >= self.confirm_frames)
            & (uniform(seeds, frame, 1) < chance)
        )
        self.tracked |= acquired
        self.untracked = np.where(self.tracked, 0, self.untracked + 1)
        self.age = np.where(acquired, 0, self.age + 1)

        # The estimate's error: an AR(1) process per feature, fresh at each acquisition.
        noise = normal(seeds, frame, 8, IMAGE_FEATURES)
        rho = model.rho[kind]
        self.z = np.where(acquired[:, None], noise, rho * self.z + np.sqrt(1 - rho**2) * noise)
        ages = age_band(self.age * self.dt)
        error = model.mean[kind, ages, band] + model.std[kind, ages, band] * self.z
        estimate = state[:, :IMAGE_FEATURES] + error

        # False tracks: born while nothing is tracked, replayed to their end.
        self.clutter[acquired] = -1
        self.clutter_step += 1
        ended = self.clutter >= 0
        ended[ended] = self.clutter_step[ended] >= self._lengths[self.clutter[ended]]
        self.clutter[ended] = -1
        born = (
            ~self.tracked
            & (self.clutter < 0)
            & (uniform(seeds, frame, 2) < model.clutter_rate[kind])
        )
        for k in np.unique(kind[born]):
            rows = np.flatnonzero(born & (kind == k))
            if len(self._bank[k]):
                pick = (uniform(seeds[rows], frame, 3) * len(self._bank[k])).astype(int)
                self.clutter[rows] = self._bank[k][pick]
                self.clutter_step[rows] = 0
        replaying = self.clutter >= 0
        if replaying.any():
            at = model.clutter_start[self.clutter[replaying]] + self.clutter_step[replaying]
            estimate[replaying] = model.clutter_features[at]

        # Track ids: each new track, the obstacle's or a clutter one, a new id.
        began = acquired | (born & replaying)
        self.ids += began
        shown = self.tracked | replaying
        self.track_id = np.where(shown, self.ids - 1, -1)
        self.frame += 1
        observation = self._observation(estimate, shown & active, state)
        self.seconds += time.perf_counter() - start
        return observation

    def _observation(self, estimate: np.ndarray, shown: np.ndarray, true: np.ndarray):
        """The tracker's observation of these estimates (module docstring, ``tracked.py``)."""
        uv = estimate[:, :2]
        reach = np.abs(uv).max(axis=1)
        seen = shown & (reach <= 1.0)
        np.copyto(self.exit_uv, uv / np.maximum(reach, 1e-12)[:, None], where=seen[:, None])
        observation = np.zeros_like(true)
        observation[:, :2] = np.where(seen[:, None], uv, self.exit_uv)
        observation[:, 2] = np.where(seen, np.clip(estimate[:, 2], 0.0, 1.0), 0.0)
        rates = np.clip(estimate[:, 3:IMAGE_FEATURES], -RATE_LIMIT, RATE_LIMIT)
        observation[:, 3:IMAGE_FEATURES] = np.where(seen[:, None], rates, 0.0)
        observation[:, VISIBLE] = seen
        observation[:, VISIBLE + 1 :] = true[:, VISIBLE + 1 :]  # bank and heading: the INS's
        self.track_id = np.where(seen, self.track_id, -1)
        return observation

    def timings(self) -> dict[str, float]:
        return {"sensor_model": self.seconds}

    def track_ids(self) -> np.ndarray:
        return self.track_id.copy()
