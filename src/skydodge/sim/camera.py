"""The ownship's forward camera: an ideal pinhole fixed to the airframe by a mount rotation.

The camera frame is the body frame turned by the mount (yaw, then pitch, then roll, the same
3-2-1 sequence as the airframe attitude), so with a zero mount it looks along body x. A positive
``mount_pitch_deg`` tilts the optical axis up, exactly like a nose-up pitch of the airframe.
Pixels are square: one focal length ``f = (w/2) / tan(hfov/2)`` serves both axes, so the
vertical field of view follows from the size, ``2·atan((h/2) / f)``.

The named cameras (``paper``, ``daa``, ``daa-half``) are in :mod:`skydodge.sim.presets`.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from skydodge.config import StrictModel
from skydodge.geometry import body_to_world, focal_length_px, project, world_to_camera
from skydodge.sim.presets import CAMERA_PRESETS, DEFAULT_CAMERA, CameraPreset, camera_preset

__all__ = [
    "CAMERA_PRESETS",
    "DEFAULT_CAMERA",
    "CameraConfig",
    "CameraPreset",
    "PinholeCamera",
    "camera_preset",
]


class CameraConfig(StrictModel):
    """Image size, field of view, colour and mount of the forward camera (angles in degrees).
    The defaults are the ``paper`` preset's."""

    width: int = Field(320, ge=8, description="image width, pixels")
    height: int = Field(240, ge=8, description="image height, pixels")
    hfov_deg: float = Field(60.0, gt=1.0, lt=170.0, description="horizontal field of view")
    colour: Literal["rgb", "grey"] = Field(
        "rgb", description="grey: a monochrome sensor; frames keep three, equal, channels"
    )
    mount_pitch_deg: float = Field(0.0, ge=-90.0, le=90.0, description="positive looks up")
    mount_yaw_deg: float = Field(0.0, ge=-180.0, le=180.0, description="positive looks right")
    mount_roll_deg: float = Field(0.0, ge=-180.0, le=180.0)

    @property
    def hfov(self) -> float:
        return float(np.radians(self.hfov_deg))

    @property
    def focal_px(self) -> float:
        """The pinhole's focal length in pixels, ``(w/2) / tan(hfov/2)``."""
        return float(focal_length_px(self.width, self.hfov))

    @property
    def vfov_deg(self) -> float:
        """The vertical field of view that square pixels give, ``2·atan((h/2) / f)``."""
        return float(np.degrees(2.0 * np.arctan(0.5 * self.height / self.focal_px)))

    @property
    def mount_rotation(self) -> np.ndarray:
        """Camera→body rotation (3, 3)."""
        angles = np.radians([self.mount_roll_deg, self.mount_pitch_deg, self.mount_yaw_deg])
        return body_to_world(*angles)


class PinholeCamera:
    """A distortion-free pinhole camera; every method is batched over N cameras."""

    def __init__(self, config: CameraConfig | None = None) -> None:
        self.config = config or CameraConfig()
        self.width = self.config.width
        self.height = self.config.height
        self.focal_px = focal_length_px(self.width, self.config.hfov)
        self._mount = self.config.mount_rotation
        self._mount_is_identity = bool(np.array_equal(self._mount, np.eye(3)))

    def pose(
        self, ownship_position: np.ndarray, body_to_world: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Camera position (N, 3) and camera→world rotation (N, 3, 3) for ownship poses.

        The camera sits at the ownship's reference point (a lever arm of a few decimetres is
        irrelevant at the ranges that matter).
        """
        position = np.asarray(ownship_position, dtype=float)
        rotation = np.asarray(body_to_world, dtype=float)
        if self._mount_is_identity:  # the usual forward mount: skip N 3×3 products
            return position.copy(), rotation.copy()
        return position.copy(), rotation @ self._mount

    def project(
        self, points_world: np.ndarray, camera_position: np.ndarray, camera_to_world: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Centred image coordinates ``uv`` (N, …, 2) and depth (N, …) of world points (N, …, 3).

        Camera ``i`` projects ``points_world[i]``; points at or behind the camera get ``nan``.
        """
        points = np.asarray(points_world, dtype=float)
        extra = points.ndim - 2  # the "…" axes between the camera axis and the xyz axis
        position = np.asarray(camera_position, dtype=float).reshape((-1,) + (1,) * extra + (3,))
        rotation = np.asarray(camera_to_world, dtype=float).reshape((-1,) + (1,) * extra + (3, 3))
        return project(world_to_camera(points, position, rotation), self.focal_px)
