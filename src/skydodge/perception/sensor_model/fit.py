"""Fit the sensor model's tables (``model.py``) to recordings of the real chain (``record.py``).

Every recorded frame is first judged as the rollout judges it (``rollout.sees_the_obstacle``):
the chain *tracks the obstacle* when its confirmed track's centre is on the target; a track
reported elsewhere is a *clutter track*. Then, per cell of the model:

* ``lose``: of the frames after one with the obstacle tracked and the target still in view,
  the share without that track on it (a track handed to another, as the tracker's challenger
  may, is lost and a new one acquired); ``acquire``: of the frames without the last frame's
  track kept, with the target in view for at least ``confirm_hits`` frames, the share in which
  it is tracked (the model tries at once after a loss, as this counts), counted apart as
  ``reacquire`` where the obstacle was tracked within ``REACQUIRE_S`` before;
* ``mean``, ``std``: the estimate's error, feature by feature, over the frames with the
  obstacle tracked (the rates' and the looming's only where the truth has them: the target in
  view in the frame before too); ``rho``: the lag-one correlation of the standardised error
  within each track;
* ``clutter_rate``: clutter tracks begun per frame without the obstacle tracked, and the bank:
  every clutter track's six features, frame by frame, from its first frame to its last. (A
  track that was the obstacle's before and strays off it is no clutter track: it is the
  obstacle's track lost for a while, which ``lose`` and ``acquire`` count.)

Cells with few frames borrow from their neighbours by shrinkage: each estimate is pulled
towards the same estimate pooled over the backgrounds (then over the classes, then over the
bands) with the weight of :data:`PRIOR_FRAMES` frames, so a cell with a handful of frames says
what its band says, and a cell with thousands says what it saw.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from skydodge.envs.avoid import EnvConfig
from skydodge.perception import PerceptionError
from skydodge.perception.sensor_model.model import (
    AGE_EDGES_S,
    IMAGE_FEATURES,
    REACQUIRE_S,
    SIZE_EDGES,
    SensorModel,
    age_band,
    size_band,
)
from skydodge.perception.sensor_model.record import read_recordings
from skydodge.perception.tracker import TrackerConfig
from skydodge.pipeline import Decision
from skydodge.rollout import sees_the_obstacle
from skydodge.sim.intruders import KINDS

PRIOR_FRAMES = 20.0  # a cell's estimates weigh its frames against this many of its pool's
RATE_COLUMNS = slice(3, IMAGE_FEATURES)  # the rates and the looming: need two frames of truth
MIN_STD = 1e-4  # an error's spread is never taken as zero


def judged(frames: dict[str, np.ndarray], env: EnvConfig) -> dict[str, np.ndarray]:
    """One encounter's frames, with each frame's verdict: ``tracked`` (the obstacle),
    ``clutter`` (a track elsewhere), ``in_view_run`` and the track's ``age`` (frames)."""
    estimate = frames["estimate"]
    decision = Decision(np.zeros((len(estimate), 2)), estimate[:, 6] > 0.5, uv=estimate[:, :2])
    obstacle = SimpleNamespace(
        u=frames["uv_px"][:, 0],
        v=frames["uv_px"][:, 1],
        pixels=frames["pixels"],
        visible=frames["visible"].astype(bool),
    )
    tracked = sees_the_obstacle(decision, obstacle, env)
    track_id = frames["track_id"]
    clutter = (estimate[:, 6] > 0.5) & ~tracked
    run = np.zeros(len(tracked), int)
    age = np.zeros(len(tracked), int)
    untracked = np.zeros(len(tracked), int)  # frames since last tracked, as the model counts
    for t in range(len(tracked)):
        run[t] = run[t - 1] + 1 if t and obstacle.visible[t] else int(obstacle.visible[t])
        untracked[t] = 0 if tracked[t] else (untracked[t - 1] + 1 if t else 10**9)
        same = t and tracked[t] and tracked[t - 1] and track_id[t] == track_id[t - 1]
        age[t] = age[t - 1] + 1 if same else 0
    return frames | {
        "tracked": tracked,
        "clutter": clutter,
        "in_view_run": run,
        "age": age,
        "untracked": untracked,
    }


def _shrunk(total: np.ndarray, weight: np.ndarray, pool_axes: tuple[int, ...]) -> np.ndarray:
    """``total / weight`` per cell, each pulled towards its pool's value (module docstring):
    the pools are the sums over ``pool_axes[:1]``, then ``pool_axes[:2]`` … and finally all of
    them. ``total`` may have trailing axes that ``weight`` lacks (features)."""
    extra = total.ndim - weight.ndim
    pooled_total, pooled_weight = total, weight
    chain = []
    for axis in pool_axes:
        pooled_total = pooled_total.sum(axis=axis, keepdims=True)
        pooled_weight = pooled_weight.sum(axis=axis, keepdims=True)
        chain.append((pooled_total, pooled_weight))
    value = None
    for level_total, level_weight in reversed(chain):
        w = level_weight.reshape(level_weight.shape + (1,) * extra)
        if value is None:
            value = level_total / np.maximum(w, 1e-12)
        else:
            value = (level_total + PRIOR_FRAMES * value) / (w + PRIOR_FRAMES)
    w = weight.reshape(weight.shape + (1,) * extra)
    return np.broadcast_to((total + PRIOR_FRAMES * value) / (w + PRIOR_FRAMES), total.shape)


def fit(folders: list[Path]) -> SensorModel:
    """The sensor model fitted to the recordings in ``folders`` (one camera, one detector)."""
    requests, encounters = [], []
    for folder in folders:
        request, recorded = read_recordings(folder)
        requests.append(request)
        encounters += recorded
    envs = {str(r["run"]["env"]) for r in requests}
    detectors = {str(r["run"]["agent"].get("detector")) for r in requests}
    if len(envs) > 1 or len(detectors) > 1:
        raise PerceptionError("the recordings mix cameras or detectors: fit one model to each")
    run = requests[0]["run"]
    env = EnvConfig.model_validate(run["env"])
    confirm = TrackerConfig.model_validate(run["tracker"]).confirm_hits
    kinds, bands, ages = len(KINDS), len(SIZE_EDGES) - 1, len(AGE_EDGES_S) - 1
    acquire_n, acquire_k = np.zeros((2, kinds, 2, bands))
    again_n, again_k = np.zeros((2, kinds, 2, bands))
    reacquire_frames = round(REACQUIRE_S * env.frame_rate_hz)
    lose_n, lose_k = np.zeros((2, kinds, 2, bands))
    error_n = np.zeros((kinds, ages, bands, IMAGE_FEATURES))
    error_sum, error_square = np.zeros((2, kinds, ages, bands, IMAGE_FEATURES))
    tracks: list[tuple] = []  # per encounter: class, errors, (age, band) cells, track ids
    clutter_frames = np.zeros(kinds)
    clutter_births = np.zeros(kinds)
    bank: list[np.ndarray] = []
    bank_kind: list[int] = []
    for recorded in encounters:
        frames = judged(recorded, env)
        k = [kind.value for kind in KINDS].index(recorded["kind"])
        tracked, visible = frames["tracked"], frames["visible"].astype(bool)
        track_id = frames["track_id"]
        band = size_band(frames["pixels"])
        ground = (~frames["above_horizon"].astype(bool)).astype(int)
        before, now = slice(None, -1), slice(1, None)
        kept = tracked[before] & tracked[now] & (track_id[before] == track_id[now])
        ready = ~kept & visible[now] & (frames["in_view_run"][now] >= confirm)
        # As the model decides: before this frame's acquisition, after its loss.
        recent = frames["untracked"][before] <= reacquire_frames
        for n, hits, chosen in ((acquire_n, acquire_k, ~recent), (again_n, again_k, recent)):
            cells = (k, ground[now][ready & chosen], band[now][ready & chosen])
            np.add.at(n, cells, 1)
            np.add.at(hits, cells, tracked[now][ready & chosen])
        held = tracked[before] & visible[now]
        np.add.at(lose_n, (k, ground[now][held], band[now][held]), 1)
        np.add.at(lose_k, (k, ground[now][held], band[now][held]), ~kept[held])

        error = frames["estimate"][:, :IMAGE_FEATURES] - frames["observation"][:, :IMAGE_FEATURES]
        has = np.repeat(tracked[:, None], IMAGE_FEATURES, axis=1)
        has[:, RATE_COLUMNS] &= np.concatenate([[False], visible[:-1]])[:, None]
        age = age_band(frames["age"] * env.dt)
        cells = (k, age, band)
        np.add.at(error_n, cells, has)
        np.add.at(error_sum, cells, np.where(has, error, 0.0))
        np.add.at(error_square, cells, np.where(has, error**2, 0.0))
        tracks.append((k, np.where(has, error, np.nan), np.column_stack([age, band]), track_id))

        clutter = frames["clutter"]
        same_track = np.concatenate([[False], clutter[:-1] & (track_id[:-1] == track_id[1:])])
        starts = clutter & ~same_track
        starts &= ~_seen_before(track_id, tracked)  # the obstacle's own track, off it a while
        clutter_frames[k] += np.sum(~tracked & ~np.concatenate([[False], clutter[:-1]]))
        clutter_births[k] += starts.sum()
        for start in np.flatnonzero(starts):
            end = start + 1
            while end < len(clutter) and clutter[end] and track_id[end] == track_id[start]:
                end += 1
            bank.append(frames["estimate"][start:end, :IMAGE_FEATURES])
            bank_kind.append(k)

    acquire = _shrunk(acquire_k, acquire_n, (1, 0, 2))
    reacquire = _shrunk(again_k, again_n, (1, 0, 2))
    lose = _shrunk(lose_k, lose_n, (1, 0, 2))
    mean = _shrunk(error_sum, error_n, (1, 0, 2))
    square = _shrunk(error_square, error_n, (1, 0, 2))
    std = np.sqrt(np.maximum(square - mean**2, MIN_STD**2))
    rho = _correlation(tracks, mean, std, kinds)
    clutter_rate = _shrunk(clutter_births, clutter_frames, (0,))
    starts = np.concatenate([[0], np.cumsum([len(track) for track in bank])]).astype(int)
    features = np.concatenate(bank) if bank else np.zeros((0, IMAGE_FEATURES))
    return SensorModel(
        acquire=np.ascontiguousarray(acquire),
        reacquire=np.ascontiguousarray(reacquire),
        lose=np.ascontiguousarray(lose),
        mean=np.ascontiguousarray(mean),
        std=np.ascontiguousarray(std),
        rho=rho,
        clutter_rate=np.ascontiguousarray(clutter_rate),
        clutter_features=features,
        clutter_start=starts,
        clutter_kind=np.array(bank_kind, int),
        meta={
            "camera_preset": env.camera_preset,
            "camera": env.camera.model_dump(mode="json"),
            "frame_rate_hz": env.frame_rate_hz,
            "confirm_hits": confirm,
            "detector": run["agent"].get("detector"),
            "recordings": [
                {"folder": str(folder), "suite": r["suite"], "suite_seed": r["suite_seed"]}
                for folder, r in zip(folders, requests, strict=True)
            ],
            "encounters": len(encounters),
            "frames": int(sum(len(e["time_s"]) for e in encounters)),
            "frames_per_cell": {
                "acquire": acquire_n.astype(int).tolist(),
                "reacquire": again_n.astype(int).tolist(),
                "lose": lose_n.astype(int).tolist(),
            },
        },
    )


def _seen_before(track_id: np.ndarray, tracked: np.ndarray) -> np.ndarray:
    """(F,) bool: the frame's track was the obstacle's at an earlier frame. Off the target for
    a while (its error beyond the rollout's tolerance), it is no new track: the rollout counts
    a track once, when first seen, and so does the model (its loss and re-acquisition)."""
    seen: set[int] = set()
    before = np.zeros(len(track_id), bool)
    for t, (track, on) in enumerate(zip(track_id, tracked, strict=True)):
        before[t] = track in seen
        if on:
            seen.add(int(track))
    return before


def _correlation(tracks, mean: np.ndarray, std: np.ndarray, kinds: int) -> np.ndarray:
    """(K, 6) lag-one correlation of the standardised errors within each track, per class,
    pulled towards all classes' as the other tables are."""
    products, squares = np.zeros((2, kinds, IMAGE_FEATURES))
    for k, error, cells, track_id in tracks:
        z = (error - mean[k, cells[:, 0], cells[:, 1]]) / std[k, cells[:, 0], cells[:, 1]]
        same = (track_id[1:] == track_id[:-1])[:, None]
        pair = np.isfinite(z[1:]) & np.isfinite(z[:-1]) & same
        products[k] += np.where(pair, z[1:] * z[:-1], 0.0).sum(axis=0)
        squares[k] += np.where(pair, 0.5 * (z[1:] ** 2 + z[:-1] ** 2), 0.0).sum(axis=0)
    return np.clip(_shrunk(products, squares, (0,)), -0.99, 0.999)
