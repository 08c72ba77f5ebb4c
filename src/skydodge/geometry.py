"""Frames, rotations and the pinhole projection shared by the simulator and the perception stack.

Conventions (see ``DESIGN.md``):

* **World** is NED: x north, y east, z down, metres. Altitude is ``-z``.
* **Body** is x forward, y right, z down. Attitude is the aerospace 3-2-1 sequence
  (yaw ψ, then pitch θ, then roll φ); :func:`body_to_world` returns the matrix that maps body
  vectors into the world.
* **Camera** axes coincide with body axes (the camera looks along body x) after an optional
  mount rotation; image ``u`` grows with camera y (right) and ``v`` with camera z (down).
* **Image coordinates** have their origin at the image centre: ``u ∈ [−w/2, w/2]``,
  ``v ∈ [−h/2, h/2]``. Pixel column ``c`` spans ``u ∈ [c − w/2, c + 1 − w/2]``, so its centre is
  at ``u = c + ½ − w/2`` (rows likewise).

Angles are radians everywhere in the code.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

GRAVITY = 9.80665  # m/s², standard gravity


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to ``[−π, π)`` so heading errors take the short way round."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def body_to_world(roll, pitch, yaw) -> np.ndarray:
    """Rotation matrices (…, 3, 3) that map body-frame vectors to NED world vectors.

    Accepts scalars or arrays that broadcast together. This is SciPy's intrinsic ``"ZYX"``
    sequence (``Rotation.from_euler("ZYX", [yaw, pitch, roll])``, the aerospace convention),
    written out in closed form because it sits on the simulator's hot path, where it is about
    twenty times faster than building ``Rotation`` objects; the tests hold it to SciPy.
    """
    roll, pitch, yaw = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (roll, pitch, yaw))
    )
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    matrix = np.empty((*roll.shape, 3, 3))
    matrix[..., 0, 0] = cy * cp
    matrix[..., 0, 1] = cy * sp * sr - sy * cr
    matrix[..., 0, 2] = cy * sp * cr + sy * sr
    matrix[..., 1, 0] = sy * cp
    matrix[..., 1, 1] = sy * sp * sr + cy * cr
    matrix[..., 1, 2] = sy * sp * cr - cy * sr
    matrix[..., 2, 0] = -sp
    matrix[..., 2, 1] = cp * sr
    matrix[..., 2, 2] = cp * cr
    return matrix


def euler_from_matrix(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`body_to_world`: ``(roll, pitch, yaw)`` of body→world matrices."""
    matrix = np.asarray(matrix, dtype=float)
    yaw, pitch, roll = Rotation.from_matrix(matrix.reshape(-1, 3, 3)).as_euler("ZYX").T
    shape = matrix.shape[:-2]
    return roll.reshape(shape), pitch.reshape(shape), yaw.reshape(shape)


def focal_length_px(width: int, horizontal_fov: float) -> float:
    """Pinhole focal length in pixels for an image ``width`` pixels wide."""
    if not 0.0 < horizontal_fov < np.pi:
        raise ValueError(f"horizontal field of view must be in (0, π) rad, got {horizontal_fov}")
    return 0.5 * width / np.tan(0.5 * horizontal_fov)


def world_to_camera(points: np.ndarray, camera_position: np.ndarray, camera_to_world: np.ndarray):
    """Express world points in the camera frame.

    ``points`` (…, 3), ``camera_position`` (…, 3) and ``camera_to_world`` (…, 3, 3) broadcast
    together; the result is ``Rᵀ (p − c)``.
    """
    relative = np.asarray(points, dtype=float) - np.asarray(camera_position, dtype=float)
    return np.einsum("...ji,...j->...i", camera_to_world, relative)


def project(points_camera: np.ndarray, focal_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection of camera-frame points to centred image coordinates.

    Returns ``uv`` (…, 2) and ``depth`` (…,), the distance along the optical axis. Points at or
    behind the camera (``depth <= 0``) get ``nan`` coordinates, so callers cannot mistake them
    for visible ones.
    """
    points_camera = np.asarray(points_camera, dtype=float)
    depth = points_camera[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(depth > 0.0, focal_px / depth, np.nan)
    uv = points_camera[..., 1:3] * scale[..., None]
    return uv, depth


def camera_rays(uv: np.ndarray, focal_px: float) -> np.ndarray:
    """Unit ray directions in the camera frame through centred image coordinates ``uv`` (…, 2)."""
    uv = np.asarray(uv, dtype=float)
    rays = np.concatenate([np.full((*uv.shape[:-1], 1), focal_px), uv], axis=-1)
    return rays / np.linalg.norm(rays, axis=-1, keepdims=True)


def pixel_centres(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Centred image coordinates ``(u, v)`` of every pixel centre, each of shape (height, width)."""
    u = np.arange(width) + 0.5 - 0.5 * width
    v = np.arange(height) + 0.5 - 0.5 * height
    return np.meshgrid(u, v)


def uv_to_pixel(uv: np.ndarray, width: int, height: int) -> np.ndarray:
    """Centred image coordinates to OpenCV pixel coordinates (column, row), in which integers are
    pixel centres and (0, 0) is the centre of the top-left pixel."""
    uv = np.asarray(uv, dtype=float)
    return uv + np.array([0.5 * width - 0.5, 0.5 * height - 0.5])
