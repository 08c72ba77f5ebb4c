"""Stabilisation from the ownship's attitude: previous frames warped onto the current one.

A target a few pixels across is told from ground clutter by its motion against the background,
and most of the background's motion between two frames is the ownship's own rotation. The UAV
knows its attitude every frame (the autopilot's state, in flight the IMU), so that part needs no
image registration: a point at infinity seen along the camera-frame ray ``c`` is seen after the
rotation along ``R_nowᵀ R_prev c`` (``R`` camera→world), and in pixels

    x_now ~ H x_prev,   H = K R_nowᵀ R_prev K⁻¹,

with ``K`` the pinhole's intrinsics in the camera axes of ``geometry.project`` (x along the
optical axis, y right, z down) and the image origin at the top-left pixel's centre, as OpenCV
has it. Warping the previous frame by ``H`` leaves, for the far background, only the sensor's
noise; what moves still is the ownship's *translation* seen against near ground (parallax) and
the intruders. :func:`ground_parallax_px` measures the first in closed form (``skydodge sim
parallax``): at 25 m/s and 10 Hz the ``paper`` camera sees flat ground 300 m below move by a
fifth of a pixel (median), but the ``daa`` camera, seven times finer, sees it move 1.9 px (p95
5.5 px), and at a drone's or a bird's 30–120 m tens of pixels. So on those cameras the rotation
alone does not stabilise the ground. The ownship knows its translation too (the autopilot's
velocity and height above ground), and flat ground at height ``h`` below the earlier camera moves
by the plane-induced homography

    H_ground = K R_nowᵀ (I − t nᵀ / h) R_prev K⁻¹,

``t`` the camera's displacement and ``n`` the ground's normal (down, NED). :class:`Stabiliser`
warps ground pixels (those whose current ray meets the ground) by it and sky pixels by ``H``:
what is left is terrain relief, clouds' drift and the intruders.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from skydodge.geometry import body_to_world, camera_rays, pixel_centres
from skydodge.sim.camera import CameraConfig

# Camera axes (x forward, y right, z down) → image axes (u right, v down, optical axis).
_TO_IMAGE = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def intrinsics(camera: CameraConfig) -> np.ndarray:
    """``K`` (3, 3) taking image-axis rays to OpenCV pixel coordinates (column, row)."""
    return np.array(
        [
            [camera.focal_px, 0.0, 0.5 * camera.width - 0.5],
            [0.0, camera.focal_px, 0.5 * camera.height - 0.5],
            [0.0, 0.0, 1.0],
        ]
    )


def camera_to_world(camera: CameraConfig, roll: float, pitch: float, heading: float) -> np.ndarray:
    """The camera→world rotation (3, 3) of an airframe attitude (radians), through the mount."""
    return body_to_world(roll, pitch, heading) @ camera.mount_rotation


def rotation_homography(
    camera: CameraConfig, previous: np.ndarray, current: np.ndarray
) -> np.ndarray:
    """``H`` (3, 3) taking pixels of the frame seen with camera→world rotation ``previous`` to
    where the same far point lies in the frame seen with ``current`` (module docstring)."""
    k = intrinsics(camera) @ _TO_IMAGE
    return k @ current.T @ previous @ np.linalg.inv(k)


def ground_homography(
    camera: CameraConfig,
    previous: np.ndarray,
    current: np.ndarray,
    displacement: np.ndarray,
    height_m: float,
) -> np.ndarray:
    """``H_ground`` (3, 3): where a point of flat ground, seen in the previous frame from
    ``height_m`` above it, lies after the camera moved by ``displacement`` (NED, m) and turned
    from ``previous`` to ``current`` (camera→world rotations; module docstring)."""
    if height_m <= 0:
        raise ValueError(f"the camera must be above the ground, got a height of {height_m} m")
    k = intrinsics(camera) @ _TO_IMAGE
    plane = np.eye(3) - np.outer(displacement, [0.0, 0.0, 1.0]) / height_m
    return k @ current.T @ plane @ previous @ np.linalg.inv(k)


def sees_ground(camera: CameraConfig, rotation: np.ndarray) -> np.ndarray:
    """(height, width) bool: the pixels whose ray, for camera→world ``rotation``, points down.
    The ray's down component is linear in the pixel's column and row, so this costs two
    multiply-adds a pixel."""
    down = (rotation @ np.linalg.inv(intrinsics(camera) @ _TO_IMAGE))[2]
    columns = np.arange(camera.width) * down[0]
    rows = np.arange(camera.height) * down[1] + down[2]
    return rows[:, None] + columns[None, :] > 0


@dataclass
class AlignedFrames:
    """The current frame and the previous ones warped onto it (most recent first); ``valid``
    marks, for each, the pixels the earlier view saw (the rest were outside it)."""

    current: np.ndarray
    previous: list[np.ndarray]
    valid: list[np.ndarray]


class Stabiliser:
    """Keeps the last ``history`` frames with their attitudes and aligns them on each new one.

    One per encounter: frames from another camera or after a gap belong to a fresh one
    (:meth:`reset`)."""

    def __init__(self, camera: CameraConfig, history: int = 2) -> None:
        if history < 1:
            raise ValueError(f"history must be at least 1 frame, got {history}")
        self.camera = camera
        self._past: deque[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = deque(maxlen=history)

    def reset(self) -> None:
        self._past.clear()

    def push(
        self, frame: np.ndarray, rotation: np.ndarray, position: np.ndarray | None = None
    ) -> AlignedFrames:
        """Align the kept frames on ``frame`` (seen with camera→world ``rotation``), then keep
        it. With the camera's ``position`` (NED, m; the ground at down = 0) ground pixels are
        aligned for the translation too; without it, for the rotation only. Bilinear, since
        nearest-neighbour would move a 2-px target by up to half a pixel."""
        size = (self.camera.width, self.camera.height)
        ground = sees_ground(self.camera, rotation) if position is not None else None
        previous, valid = [], []
        ones = np.ones(frame.shape[:2], np.uint8)
        for past_frame, past_rotation, past_position in reversed(self._past):
            sky = rotation_homography(self.camera, past_rotation, rotation)
            warped = cv2.warpPerspective(past_frame, sky, size, flags=cv2.INTER_LINEAR)
            seen = cv2.warpPerspective(ones, sky, size, flags=cv2.INTER_NEAREST) > 0
            if ground is not None and past_position is not None and past_position[2] < 0:
                h = ground_homography(
                    self.camera,
                    past_rotation,
                    rotation,
                    position - past_position,
                    -past_position[2],
                )
                on_ground = cv2.warpPerspective(past_frame, h, size, flags=cv2.INTER_LINEAR)
                seen_ground = cv2.warpPerspective(ones, h, size, flags=cv2.INTER_NEAREST) > 0
                mask = ground if warped.ndim == 2 else ground[..., None]
                warped = np.where(mask, on_ground, warped)
                seen = np.where(ground, seen_ground, seen)
            previous.append(warped)
            valid.append(seen)
        self._past.append((frame, rotation, None if position is None else np.asarray(position)))
        return AlignedFrames(frame, previous, valid)


def ground_parallax_px(
    camera: CameraConfig,
    altitude_m: float,
    speed: float,
    interval_s: float,
    pitch: float = 0.0,
) -> np.ndarray:
    """What rotation-only stabilisation leaves of flat ground's motion between two frames.

    The ownship flies level along its heading at ``speed`` for ``interval_s``, at ``altitude_m``
    above flat ground, pitched by ``pitch``. For every pixel whose ray meets the ground, the
    ground point is re-projected from the earlier position: the distance (pixels) between the two
    images of it is the parallax the homography cannot remove. NaN where the pixel sees sky.
    """
    rotation = camera_to_world(camera, 0.0, pitch, 0.0)
    u, v = pixel_centres(camera.width, camera.height)
    rays = camera_rays(np.stack([u, v], axis=-1), camera.focal_px) @ rotation.T  # world (NED)
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = np.where(rays[..., 2] > 0, altitude_m / rays[..., 2], np.nan)
    ground = rays * reach[..., None]  # ground points relative to the camera now
    earlier = ground + np.array([speed * interval_s, 0.0, 0.0])  # seen from farther back
    seen = earlier @ rotation  # camera frame (rows are vectors: Rᵀ p)
    with np.errstate(divide="ignore", invalid="ignore"):
        u0 = camera.focal_px * seen[..., 1] / seen[..., 0]
        v0 = camera.focal_px * seen[..., 2] / seen[..., 0]
    return np.hypot(u0 - u, v0 - v)


def parallax_figures(
    camera: CameraConfig, interval_s: float, speed: float, altitudes_m: list[float]
) -> dict[str, dict[str, float]]:
    """Per altitude, the ground's parallax after stabilisation over the pixels that see ground:
    median, 95th percentile and maximum (px), and the share of them that move a pixel or more."""
    figures = {}
    for altitude in altitudes_m:
        residual = ground_parallax_px(camera, altitude, speed, interval_s)
        ground = residual[np.isfinite(residual)]
        figures[f"{altitude:g} m"] = {
            "median_px": float(np.median(ground)),
            "p95_px": float(np.percentile(ground, 95)),
            "max_px": float(ground.max()),
            "share_over_1px": float(np.mean(ground >= 1.0)),
        }
    return figures
