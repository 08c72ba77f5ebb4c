"""The camera's rotation from the images alone, for a flight without telemetry.

The tracker takes the camera's rotation out of the image motion (``perception/tracker.py``);
with no ``ATTITUDE`` from an autopilot (a recorded clip, a dry run on the bench) the rotation
between frames is estimated by registering each frame on the one before it: OpenCV's phase
correlation finds the shift of the whole image, which for a distant scene is the camera's yaw
(horizontal shift) and pitch (vertical shift) over the focal length. Roll is not estimated (it
turns the image about its centre, which a shift cannot express) and is taken as level. A scene
with a near foreground, or an obstacle that fills the frame, biases the estimate: it is the
fallback, said so in the log, never a replacement for the INS.
"""

from __future__ import annotations

import cv2
import numpy as np

from skydodge.geometry import focal_length_px

WORKING_WIDTH = 320  # px: registration is done on frames scaled to this width


class ImageRegistration:
    """An attitude ``(roll, pitch, heading offset)`` (rad) integrated from frame-to-frame
    shifts, starting level on the mission heading."""

    def __init__(self, width: int, hfov: float) -> None:
        self.scale = min(1.0, WORKING_WIDTH / width)
        self.focal_px = focal_length_px(width, hfov) * self.scale
        self.previous: np.ndarray | None = None
        self.pitch = self.heading = 0.0

    def attitude(self, image: np.ndarray) -> np.ndarray:
        """The attitude at ``image`` (RGB), from its shift against the previous frame."""
        grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        if self.scale < 1.0:
            grey = cv2.resize(
                grey, None, fx=self.scale, fy=self.scale, interpolation=cv2.INTER_AREA
            )
        grey = np.float32(grey)
        if self.previous is not None and self.previous.shape == grey.shape:
            window = cv2.createHanningWindow(grey.shape[::-1], cv2.CV_32F)
            (shift_u, shift_v), _ = cv2.phaseCorrelate(self.previous, grey, window)
            # A yaw to the right moves the scene left (−u); a pitch up moves it down (+v).
            self.heading -= shift_u / self.focal_px
            self.pitch += shift_v / self.focal_px
        self.previous = grey
        return np.array([0.0, self.pitch, self.heading])
