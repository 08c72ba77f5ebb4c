"""Extended Kalman tracking of the obstacle in target-size units, for N encounters at once; its
time to collision.

State and model
    ``x = (a, b, c, ȧ, ḃ, ċ)`` with ``a = u/√O``, ``b = v/√O``, ``c = 1/√O``: the obstacle's
    centre ``(u, v)`` (px, DESIGN.md image coordinates) and pixel count ``O`` expressed in
    units of the target's own size. For a target of fixed size ``L`` at camera-frame position
    ``(x, y, z)`` (x along the optical axis), ``u = f·y/x``, ``v = f·z/x`` and ``√O = f·L/x``,
    so ``a = y/L``, ``b = z/L``, ``c = x/(f·L)``: the relative position itself, up to the one
    scale ``L`` a single camera cannot see. In straight relative flight each is linear in time,
    so a constant-velocity model ``F = [[I, dt·I], [0, I]]`` on ``(a, b, c)`` is *exact*: the
    bearing's acceleration as the target sweeps past near the closest approach, and the ever
    faster growth of the target, come out of the model instead of lagging behind it. A
    constant-velocity filter on ``(u, v, ln O)`` lags exactly there, where the target is big
    enough to matter (the tests hold the two to a synthetic encounter). On rendered encounters
    the gain is smaller than the geometry promises, because a real target's pixel count grows
    faster than ``1/x²`` in the last seconds (its aspect changes as it sweeps past, and thin
    wings cross the detection threshold), so ``c`` is not quite linear there (the comparison:
    ``docs/results/tracking/NOTES.md``, "Moved from the code").

    Why ``O``: the pixel count is what the detector measures, and ``√O ∝ 1/x`` holds for any
    shape seen from a fixed aspect; a flapping bird or a turning aircraft changes its area,
    which the size noise covers.

    Process noise: white acceleration, piecewise constant over a frame, per axis
    ``[[dt⁴/4, dt³/2], [dt³/2, dt²]]·σ²``, with ``σ`` the sum (in quadrature) of a physical
    relative acceleration of ``accel_sizes_s2`` target sizes per s² (the intruder's weave and
    manoeuvres, the ownship's turns) and an image-space part — ``accel_uv_px_s2`` in ``u, v``
    and ``accel_size_s2`` in ``ln O`` — carried into size units at the current ``c``
    (``δa = c·δu``, ``δc = −c·δ(ln O)/2``): what the exact geometry leaves out (the
    centroid wandering over a changing silhouette, the area's changes with aspect).

    Own rotation. The model is exact in camera axes that stay fixed in the world; the camera
    turns with the airframe. Between frames the ownship's attitude (from its INS, known to the
    UAV) gives the camera's rotation ``M`` (previous camera axes → current ones), and
    :meth:`Tracker.predict` re-expresses the predicted relative position and velocity in the
    new axes: ``(c, a/f, b/f) ← M·(c, a/f, b/f)``, a linear map, exact for the covariance too.
    Without it a bank or a turn would be an image acceleration of hundreds of px/s² (the
    ownship's translation during a turn is a true relative acceleration, left to the noise).

Measurement
    ``z = (u, v, ln O) = h(x) = (a/c, b/c, −2 ln c)`` of the chosen blob, nonlinear, so the
    filter is an extended Kalman filter (first-order ``h`` about the prediction; Joseph form as
    filterpy's ``ExtendedKalmanFilter``, which the tests hold it to). Noise depends on the
    target's size: a blob's centre is good to a fraction of a pixel when it is small, and
    wanders with the segmentation of its outline when it is large, by an amount that grows
    with its linear size: ``σ_uv² = σ₀² + k²·O``; its pixel count is wrong by about its
    boundary pixels, whose share falls as ``1/√O``: ``σ_s² = s₀² + c_b²/O``. ``O`` is the
    size the blob stands for, through the detector's size calibration when it has one
    (``saliency/size.py``). The floor ``s₀`` is large (0.6: the area good to a factor of about
    1.8) because what the detector counts is not the geometric ``O``: a target's area changes
    several-fold with its aspect as it sweeps past, and the share of it above the threshold
    grows with its size, so the count grows faster than ``1/x²`` near the closest approach.
    Trusted more, it reads as a faster approach (a short τ) and bends the predicted path early;
    trusted less, τ comes late (``docs/results/tracking/NOTES.md``, "Noise settings", has the
    figures of that trade).

    A blob cut by the image's margin is a *partial* measurement (``obstacle.py``, step 4): its
    ``ln O`` is NaN in ``z`` and the update uses ``(u, v)`` alone (the exact marginal: their
    rows of ``H`` and block of ``R``, ``R`` at the predicted size), and the coordinate across
    the margin carries the extra variance ``(k_cut·√Ô)²``, ``√Ô`` the predicted linear size:
    the visible part's centre lies up to about half the target inside the whole target's.

Track life
    A detection with no track starts a *tentative* track: the measured ``(u, v, ln O)`` with
    zero image rates and wide rate uncertainty, carried into size units through ``h⁻¹``. It is
    *confirmed* once it has ``confirm_hits`` (M) detections within its first ``confirm_window``
    (N) frames, and dropped as soon as M can no longer be reached. Only a full measurement
    starts a track; a partial one updates, and counts as a detection of, a track that exists.
    A confirmed track whose gate is empty while a full detection lies within
    ``reacquire_sizes`` predicted blob sizes ``√O`` of its predicted centre is *re-acquired*
    (``obstacle.py``, step 5): it keeps its identity, and its state restarts at that detection
    (its noise ``R``) with the predicted image rates and their covariance, since the rates
    were right and the position lagged. A confirmed track *coasts*
    through missed frames (prediction only) and is deleted at the ``max_coast + 1``-th miss in
    a row, or as soon as it is predicted to have passed the camera's plane (``c ≤ 0``). Only
    confirmed tracks are reported.

    The gate (``gate_chi2`` 18.4: 99.99% of a true detection's ``d²``), the re-acquisition
    radius (``reacquire_sizes`` 5) and the coasting (``max_coast`` 20 frames, 2 s) are wide
    together because near the closest approach the prediction lags the target by a good part
    of its size, and the detector loses an aircraft against the ground for a second or more:
    a track whose gate rejects the target, or that stops coasting too soon, is lost, and the
    track that follows restarts its size on the first blobs it finds. The price is paid by a
    lossy observer, whose longer coasts predict from an older state
    (``docs/results/tracking/NOTES.md`` has the table these settings were chosen by).

Time to collision
    Range over closing speed, the evaluation's definition: with ``p = (c, a/f, b/f)`` (the
    relative position up to scale), ``τ = −|p|² / (p·ṗ)``, scale-free. ``ρ = p·ṗ/|p|²`` is the
    relative range rate. τ is the filter's estimate, ``−1/ρ``, whenever ``ρ < 0`` (infinite
    when the range is not shrinking), with its first-order standard deviation; whether the
    approach is *significant* is a separate flag: *closing* when ``−ρ`` exceeds ``ttc_sigmas``
    of its standard deviation, *receding* when ``ρ`` does. The two answer different questions:
    how soon (τ ± σ), and how sure that it is coming at all (the flag). A young track of a
    one-pixel target has a good τ long before the flag is raised, since its size is counted in
    whole pixels and its growth takes seconds to stand out of the counting; folding the flag
    into τ (τ infinite unless closing) would throw that estimate away on a third of the frames
    with a true τ under 10 s.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from pydantic import Field, model_validator

from skydodge.config import StrictModel
from skydodge.geometry import focal_length_px
from skydodge.perception.obstacle import Candidate, Gate
from skydodge.sim.camera import CameraConfig

DIM_X, DIM_Z = 6, 3
DEFAULT_FOCAL_PX = focal_length_px(CameraConfig().width, CameraConfig().hfov)


class TrackerConfig(StrictModel):
    """Noise and track-management settings of :class:`Tracker` (module docstring)."""

    accel_sizes_s2: float = Field(0.3, ge=0, description="σ of relative acceleration, sizes/s²")
    accel_uv_px_s2: float = Field(3.0, ge=0, description="σ of image acceleration, px/s²")
    accel_size_s2: float = Field(0.1, ge=0, description="σ of ln O's acceleration, 1/s²")
    centroid_noise_px: float = Field(0.4, gt=0, description="σ₀ of the centre, px")
    centroid_noise_per_sqrt_px: float = Field(
        0.08, ge=0, description="k: the centre's noise grows as k·√O"
    )
    size_noise: float = Field(0.6, gt=0, description="s₀ of ln O (module docstring)")
    size_noise_boundary: float = Field(0.5, ge=0, description="c_b: ln O's noise grows as c_b/√O")
    initial_speed_px_s: float = Field(40.0, gt=0, description="σ of u̇, v̇ at initiation")
    initial_size_rate_s: float = Field(0.5, gt=0, description="σ of d ln O/dt at initiation, 1/s")
    confirm_hits: int = Field(3, ge=1, description="M of M-of-N initiation")
    confirm_window: int = Field(4, ge=1, description="N of M-of-N initiation, frames")
    max_coast: int = Field(20, ge=0, description="missed frames a confirmed track coasts")
    gate_chi2: float = Field(18.4, gt=0, description="gate on d² of (u, v); 18.4: 99.99 %, 2 dof")
    ttc_sigmas: float = Field(2.0, gt=0, description="closing speed / its σ that counts as closing")
    reacquire_sizes: float = Field(
        5.0, ge=0, description="re-acquisition radius in predicted blob sizes √O; 0: never"
    )
    cut_noise_sizes: float = Field(
        0.5, ge=0, description="k_cut: σ added across the margin to a cut blob's centre, in √O"
    )
    switch_ratio: float = Field(
        0.5,
        ge=0,
        le=1,
        description="a closing challenger takes over the obstacle's track when its τ is below "
        "this share of the track's (tracked.py); 0: never",
    )

    @model_validator(mode="after")
    def _window_holds_the_hits(self) -> TrackerConfig:
        if self.confirm_hits > self.confirm_window:
            raise ValueError(
                f"confirm_hits {self.confirm_hits} exceeds confirm_window {self.confirm_window}"
            )
        return self


def transition(dt: float) -> np.ndarray:
    """``F`` of the constant-velocity model over ``dt`` seconds."""
    return np.block([[np.eye(3), dt * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])


def process_noise(config: TrackerConfig, dt: float, c: np.ndarray, focal_px: float) -> np.ndarray:
    """``Q`` (N, 6, 6) of tracks at size coordinate ``c`` (N,) (module docstring)."""
    c = np.asarray(c, float)
    lateral = config.accel_sizes_s2**2 + (c * config.accel_uv_px_s2) ** 2
    axial = (config.accel_sizes_s2 / focal_px) ** 2 + (c * config.accel_size_s2 / 2) ** 2
    sigma2 = np.stack([lateral, lateral, axial], axis=-1)
    per_axis = np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    Q = np.einsum("ij,nk,kl->nikjl", per_axis, sigma2.reshape(-1, 3), np.eye(3))
    return Q.reshape((*c.shape, DIM_X, DIM_X))


def measurement_noise(config: TrackerConfig, pixels: np.ndarray) -> np.ndarray:
    """``R`` (…, 3, 3) of measurements of blobs of ``pixels`` (module docstring)."""
    pixels = np.maximum(np.asarray(pixels, float), 1.0)
    centre = config.centroid_noise_px**2 + config.centroid_noise_per_sqrt_px**2 * pixels
    size = config.size_noise**2 + config.size_noise_boundary**2 / pixels
    diagonal = np.stack([centre, centre, size], axis=-1)
    return diagonal[..., None] * np.eye(DIM_Z)


def measurement(candidate: Candidate | None) -> np.ndarray:
    """``z = (u, v, ln O)`` of a chosen blob, NaN where it measures nothing (a blob cut by the
    margin) and NaNs for no detection (what :meth:`Tracker.update` takes)."""
    if candidate is None:
        return np.full(DIM_Z, np.nan)
    return candidate.measured()


def to_image(x: np.ndarray) -> np.ndarray:
    """The image state ``(u, v, ln O, u̇, v̇, d ln O/dt)`` (N, 6) of size-unit states (N, 6);
    its first three are ``h(x)``."""
    a, b, c, da, db, dc = np.moveaxis(x, -1, 0)
    u, v = a / c, b / c
    return np.stack([u, v, -2 * np.log(c), (da - u * dc) / c, (db - v * dc) / c, -2 * dc / c], -1)


def image_jacobian(x: np.ndarray) -> np.ndarray:
    """``∂ to_image / ∂x`` (N, 6, 6); its first three rows are the measurement Jacobian."""
    a, b, c, da, db, dc = np.moveaxis(x, -1, 0)
    J = np.zeros((*x.shape[:-1], DIM_X, DIM_X))
    J[..., 0, 0] = J[..., 1, 1] = J[..., 3, 3] = J[..., 4, 4] = 1 / c
    J[..., 0, 2], J[..., 1, 2] = -a / c**2, -b / c**2
    J[..., 2, 2] = -2 / c
    J[..., 3, 0] = J[..., 4, 1] = -dc / c**2
    J[..., 3, 2] = -da / c**2 + 2 * a * dc / c**3
    J[..., 4, 2] = -db / c**2 + 2 * b * dc / c**3
    J[..., 3, 5], J[..., 4, 5] = -a / c**2, -b / c**2
    J[..., 5, 2], J[..., 5, 5] = 2 * dc / c**2, -2 / c
    return J


def from_image(y: np.ndarray) -> np.ndarray:
    """The inverse of :func:`to_image`: size-unit states (N, 6) of image states (N, 6)."""
    u, v, s, du, dv, ds = np.moveaxis(y, -1, 0)
    c = np.exp(-s / 2)
    dc = -c * ds / 2
    return np.stack([u * c, v * c, c, c * du + u * dc, c * dv + v * dc, dc], -1)


def camera_rotation(previous: np.ndarray, current: np.ndarray) -> np.ndarray:
    """``M`` (N, 3, 3) taking camera-frame vectors of the previous frame to the current one,
    from the camera→world rotations of both frames (N, 3, 3)."""
    return np.swapaxes(current, -1, -2) @ previous


def rotation_in_state(rotation: np.ndarray, focal_px: float) -> np.ndarray:
    """The camera rotation ``M`` (N, 3, 3) as a map of size-unit states (N, 6, 6): ``(a, b, c)``
    is the camera-frame position ``(x, y, z)`` up to scale as ``(f·y, f·z, x)/f`` (module doc)."""
    T = np.array([[0, 0, 1], [1 / focal_px, 0, 0], [0, 1 / focal_px, 0]])  # (a, b, c) → p
    G = np.linalg.inv(T) @ rotation @ T
    zero = np.zeros_like(G)
    return np.block([[G, zero], [zero, G]])


@dataclass(frozen=True)
class TimeToCollision:
    """τ (s; inf where the range is not shrinking), its standard deviation, and the flags (N,)
    that say whether the approach, or the retreat, is significant (module docstring)."""

    tau: np.ndarray
    tau_std: np.ndarray
    closing: np.ndarray
    receding: np.ndarray


class Tracker:
    """N independent single-obstacle tracks (one per encounter), as arrays.

    Each frame: :meth:`predict` (with the camera's rotation since the last frame, if known),
    then the extractor picks a blob inside :meth:`gate`, then :meth:`update` with the
    measurements (NaN rows: nothing detected, or the frame was lost). ``x`` and ``P`` are in
    size units (module docstring); :meth:`image_state` gives them in image terms.
    """

    ROW_STATE = ("x", "P", "active", "confirmed", "hits", "age", "misses", "track_id")

    def __init__(
        self,
        config: TrackerConfig,
        dt: float,
        num: int = 1,
        focal_px: float = DEFAULT_FOCAL_PX,
        ids: Iterator[int] | None = None,
    ) -> None:
        """``ids`` numbers new tracks; trackers that :meth:`exchange` tracks share one, so that
        a track keeps an identity no other track has."""
        self.config = config
        self.dt = dt
        self.num = num
        self.focal_px = focal_px
        self.F = transition(dt)
        self.x = np.tile([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], (num, 1))
        self.P = np.tile(np.eye(DIM_X), (num, 1, 1))
        self.active = np.zeros(num, bool)  # a track exists (tentative or confirmed)
        self.confirmed = np.zeros(num, bool)
        self.hits = np.zeros(num, int)  # detections since the track started
        self.age = np.zeros(num, int)  # frames since the track started, that one included
        self.misses = np.zeros(num, int)  # missed frames in a row
        self.track_id = np.full(num, -1)  # -1: no track; else unique among those of `ids`
        self._ids = itertools.count() if ids is None else ids

    def reset(self, rows: np.ndarray | slice = slice(None)) -> None:
        """Forget the tracks at ``rows`` (new encounters there)."""
        self.active[rows] = self.confirmed[rows] = False
        self.hits[rows] = self.age[rows] = self.misses[rows] = 0
        self.track_id[rows] = -1
        self.x[rows] = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]  # a harmless state: h(x) finite

    # ------------------------------------------------------------- filter
    def _step(self, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One frame of the constant-velocity model, in fixed camera axes."""
        Q = process_noise(self.config, self.dt, x[:, 2], self.focal_px)
        return x @ self.F.T, self.F @ P @ self.F.T + Q

    def predict(self, rotation: np.ndarray | None = None) -> None:
        """Advance every active track one frame; ``rotation`` (N, 3, 3) is the camera's turn
        since the last frame (:func:`camera_rotation`), None for a camera fixed in the world."""
        rows = self.active
        x, P = self._step(self.x[rows], self.P[rows])
        if rotation is not None:
            G = rotation_in_state(np.asarray(rotation, float)[rows], self.focal_px)
            x, P = np.einsum("nij,nj->ni", G, x), G @ P @ G.transpose(0, 2, 1)
        self.x[rows], self.P[rows] = x, P
        self.reset(rows & ~self._in_domain())  # e.g. passed the camera's plane

    def gate(self, row: int) -> Gate | None:
        """Where the track at ``row`` expects its next detection; None without a track."""
        if not self.active[row]:
            return None
        x = self.x[row]
        H = image_jacobian(x)[:DIM_Z]
        noise = measurement_noise(self.config, 1 / x[2] ** 2)
        innovation = H @ self.P[row] @ H.T + noise
        reacquire = self.config.reacquire_sizes / x[2] if self.confirmed[row] else 0.0  # k·√O
        cut = float(self.config.cut_noise_sizes**2 / x[2] ** 2)
        return Gate(to_image(x)[:DIM_Z], innovation, self.config.gate_chi2, float(reacquire), cut)

    def update(
        self, z: np.ndarray, restart: np.ndarray | None = None, cut: np.ndarray | None = None
    ) -> None:
        """Fold in this frame's measurements ``z`` (N, 3), NaN rows for none and NaN entries for
        what a partial one does not measure, and run the track life (module docstring):
        update, initiate, confirm, re-acquire, coast, delete. ``restart`` (N,) marks the
        detections that re-acquire their confirmed track (:attr:`Extraction.reacquired`),
        ``cut`` (N, 2) those whose ``u`` or ``v`` is cut by a margin (:class:`Candidate`)."""
        z = np.asarray(z, float).reshape(self.num, DIM_Z)
        cut = np.zeros((self.num, 2), bool) if cut is None else np.asarray(cut, bool)
        full = np.all(np.isfinite(z), axis=1)
        detected = np.any(np.isfinite(z), axis=1)
        restart = full & self.confirmed & (False if restart is None else np.asarray(restart))
        fuse = detected & self.active & ~restart
        if fuse.any():
            self._fuse(fuse, z[fuse], cut[fuse])
        if restart.any():
            self._restart(restart, z[restart])
        start = full & ~self.active
        if start.any():
            self._initiate(start, z[start])
        old = self.active & ~start
        self.age[old] += 1
        self.hits[fuse | restart] += 1
        self.misses[fuse | restart] = 0
        self.misses[old & ~detected] += 1
        cfg = self.config
        self.confirmed |= self.active & (self.hits >= cfg.confirm_hits)
        hopeless = ~self.confirmed & (self.hits + cfg.confirm_window - self.age < cfg.confirm_hits)
        lost = self.confirmed & (self.misses > cfg.max_coast)
        self.reset(self.active & (hopeless | lost | ~self._in_domain()))

    def _in_domain(self) -> np.ndarray:
        """Rows whose state the model can express: finite, and in front of the camera
        (``c > 0``). An update with a large innovation can push ``c`` through zero, a
        prediction can carry a passing target behind the camera; such a track is deleted,
        never handed on as NaN."""
        return np.all(np.isfinite(self.x), axis=1) & (self.x[:, 2] > 0.0)

    def _fuse(self, rows: np.ndarray, z: np.ndarray, cut: np.ndarray) -> None:
        """The extended Kalman update of the tracks at ``rows`` (Joseph form, as filterpy), each
        over the components its measurement has, a cut coordinate's noise raised (module
        docstring)."""
        x, P = self.x[rows], self.P[rows]
        predicted = to_image(x)[:, :DIM_Z]
        known = np.isfinite(z)
        R = measurement_noise(self.config, np.exp(np.where(known[:, 2], z[:, 2], predicted[:, 2])))
        R[:, [0, 1], [0, 1]] += cut * (self.config.cut_noise_sizes**2 / x[:, 2:3] ** 2)
        H = image_jacobian(x)[:, :DIM_Z]
        for pattern in np.unique(known, axis=0):
            group = np.all(known == pattern, axis=1)
            Hg, Rg = H[group][:, pattern], R[group][:, pattern][:, :, pattern]
            innovation = (z[group] - predicted[group])[:, pattern]
            PHt = P[group] @ Hg.transpose(0, 2, 1)
            K = PHt @ np.linalg.inv(Hg @ PHt + Rg)
            x[group] += np.einsum("nij,nj->ni", K, innovation)
            I_KH = np.eye(DIM_X) - K @ Hg
            P[group] = I_KH @ P[group] @ I_KH.transpose(0, 2, 1) + K @ Rg @ K.transpose(0, 2, 1)
        self.x[rows], self.P[rows] = x, P

    def _restart(self, rows: np.ndarray, z: np.ndarray) -> None:
        """Re-acquired tracks at ``rows``: their state at the detections ``z`` with the
        predicted image rates (module docstring, track life)."""
        y, P_y = _image_moments(self.x[rows], self.P[rows])
        y[:, :DIM_Z] = z
        P_image = np.zeros_like(P_y)
        P_image[:, :3, :3] = measurement_noise(self.config, np.exp(z[:, 2]))
        P_image[:, 3:, 3:] = P_y[:, 3:, 3:]
        x = from_image(y)
        J = np.linalg.inv(image_jacobian(x))  # ∂x/∂y
        self.x[rows], self.P[rows] = x, J @ P_image @ J.transpose(0, 2, 1)

    def _initiate(self, rows: np.ndarray, z: np.ndarray) -> None:
        """Tentative tracks at ``rows`` from first detections ``z`` (module docstring)."""
        cfg = self.config
        count = int(rows.sum())
        y = np.hstack([z, np.zeros((count, 3))])
        rates = np.array([cfg.initial_speed_px_s] * 2 + [cfg.initial_size_rate_s]) ** 2
        P_image = np.zeros((count, DIM_X, DIM_X))
        P_image[:, :3, :3] = measurement_noise(cfg, np.exp(z[:, 2]))
        P_image[:, 3:, 3:] = np.diag(rates)
        x = from_image(y)
        J = np.linalg.inv(image_jacobian(x))  # ∂x/∂y
        self.x[rows] = x
        self.P[rows] = J @ P_image @ J.transpose(0, 2, 1)
        self.active[rows] = True
        self.hits[rows], self.age[rows], self.misses[rows] = 1, 1, 0
        self.track_id[rows] = [next(self._ids) for _ in range(count)]

    def exchange(self, other: Tracker, rows: np.ndarray) -> None:
        """Swap the tracks at ``rows`` (N,) bool with ``other``'s (same size and model)."""
        for name in self.ROW_STATE:
            mine, theirs = getattr(self, name), getattr(other, name)
            mine[rows], theirs[rows] = theirs[rows].copy(), mine[rows].copy()

    # ------------------------------------------------------------ outputs
    def image_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean (N, 6) and covariance (N, 6, 6) of ``(u, v, ln O, u̇, v̇, d ln O/dt)`` of every
        track (first order); rows without a track are garbage."""
        return _image_moments(self.x, self.P)

    def predict_ahead(self, horizon_s: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`image_state` ``horizon_s`` ahead (rounded to whole frames), as the filter's
        own model sees it with the camera's attitude held; rows without a track are garbage."""
        x, P = self.x.copy(), self.P.copy()
        for _ in range(round(horizon_s / self.dt)):
            x, P = self._step(x, P)
        return _image_moments(x, P)

    def trajectory(self, horizon_s: float) -> np.ndarray:
        """Predicted centres ``(u, v)`` (N, K, 2) at each of the next K = horizon/dt frames: the
        straight relative flight of the model, projected (the bearing's acceleration included)."""
        steps = np.arange(1, round(horizon_s / self.dt) + 1) * self.dt
        position = self.x[:, None, :3] + steps[None, :, None] * self.x[:, None, 3:]
        c = np.maximum(position[..., 2:], 1e-9)  # past the camera's plane: far off the image
        return position[..., :2] / c

    def time_to_collision(self) -> TimeToCollision:
        """τ = range / closing speed from the size-unit state (module docstring)."""
        T = np.array([[0, 0, 1], [1 / self.focal_px, 0, 0], [0, 1 / self.focal_px, 0]])
        p, dp = self.x[:, :3] @ T.T, self.x[:, 3:] @ T.T
        norm2 = np.einsum("ni,ni->n", p, p)
        rate = np.einsum("ni,ni->n", p, dp) / norm2  # ρ, 1/s
        # ∂ρ/∂p = (ṗ − 2ρp)/|p|², ∂ρ/∂ṗ = p/|p|², through T to the state
        grad = np.hstack([(dp - 2 * rate[:, None] * p) @ T, p @ T]) / norm2[:, None]
        std = np.sqrt(np.einsum("ni,nij,nj->n", grad, self.P, grad))
        approaching = rate < 0.0
        safe = np.where(approaching, -rate, 1.0)
        tau = np.where(approaching, 1.0 / safe, np.inf)
        tau_std = np.where(approaching, std / safe**2, np.inf)
        closing = -rate > self.config.ttc_sigmas * std
        receding = rate > self.config.ttc_sigmas * std
        return TimeToCollision(tau, tau_std, closing, receding)


def _image_moments(x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    J = image_jacobian(x)
    return to_image(x), J @ P @ J.transpose(0, 2, 1)
