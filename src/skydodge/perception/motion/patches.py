"""What the verification network sees of a proposal: its patch now and in the previous frames,
the earlier ones warped onto the current one by the camera's rotation (``stabilise.py``).

Only the patches are warped, never the whole frame: a patch of ``PATCH × PATCH`` pixels costs
one small ``warpPerspective`` (which computes the output pixels only), so a frame's 64
proposals cost less than a millisecond where warping one 5-Mpx frame costs 8 ms. The
rotation homography ``H`` of the full-resolution pixels becomes, at pyramid level ``L``,
``S⁻¹ H S`` with ``S`` taking level-``L`` pixels (centres at ``2^L (x + ½) − ½``) to full
resolution.

:class:`History` keeps each encounter's last frames (their pyramids and camera rotations). An
encounter's first frames have no past: the missing ones are the current patch again, the
picture of a target that does not move, so the network needs no second input for them and
falls back to what one frame shows.
"""

from __future__ import annotations

from collections import deque

import cv2
import numpy as np

from skydodge.perception.motion.proposals import Proposals
from skydodge.perception.stabilise import rotation_homography
from skydodge.sim.camera import CameraConfig

PATCH = 32  # side of a patch, pixels at its level
FRAMES = 3  # the patch now and in the two previous frames
NOISE_FLOOR = 2.0  # grey levels added to a patch's spread: a flat sky is not amplified


def patch_corner(x: int, y: int) -> np.ndarray:
    """(3, 3): patch pixels → the pixels of its level, for a patch centred on ``(x, y)``."""
    return np.array([[1.0, 0.0, x - PATCH // 2], [0.0, 1.0, y - PATCH // 2], [0.0, 0.0, 1.0]])


def level_scale(level: int) -> np.ndarray:
    """``S`` (3, 3): level-``level`` pixel coordinates → full-resolution ones."""
    s = float(1 << level)
    return np.array([[s, 0.0, 0.5 * s - 0.5], [0.0, s, 0.5 * s - 0.5], [0.0, 0.0, 1.0]])


class History:
    """One encounter's last ``FRAMES − 1`` pyramids with their camera→world rotations."""

    def __init__(self, camera: CameraConfig) -> None:
        self.camera = camera
        self._past: deque[tuple[list[np.ndarray], np.ndarray]] = deque(maxlen=FRAMES - 1)

    def reset(self) -> None:
        self._past.clear()

    def stacks(
        self, levels: list[np.ndarray], rotation: np.ndarray, found: Proposals, level_ids
    ) -> np.ndarray:
        """(K, FRAMES, PATCH, PATCH) uint8: each proposal's patch now, then in the earlier
        frames (most recent first) aligned onto it; then the current frame joins the history.
        ``level_ids`` gives the pyramid level of each entry of ``levels``."""
        index = {level: i for i, level in enumerate(level_ids)}
        out = np.empty((len(found), FRAMES, PATCH, PATCH), np.uint8)
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        past = list(reversed(self._past))
        back = [  # current full-resolution pixels → the same far point in each past frame
            np.linalg.inv(rotation_homography(self.camera, past_rotation, rotation))
            for _, past_rotation in past
        ]
        for k, (level, x, y) in enumerate(zip(found.level, found.x, found.y, strict=True)):
            i = index[int(level)]
            corner = patch_corner(x, y)
            image = levels[i]
            out[k, 0] = cv2.warpPerspective(
                image, corner, (PATCH, PATCH), flags=flags, borderMode=cv2.BORDER_REPLICATE
            )
            scale = level_scale(int(level))
            for j in range(1, FRAMES):
                if j - 1 < len(past):
                    to_past = np.linalg.inv(scale) @ back[j - 1] @ scale @ corner
                    out[k, j] = cv2.warpPerspective(
                        past[j - 1][0][i],
                        to_past,
                        (PATCH, PATCH),
                        flags=flags,
                        borderMode=cv2.BORDER_REPLICATE,
                    )
                else:
                    out[k, j] = out[k, j - 1]
        self._past.append((levels, rotation))
        return out


def normalise(stacks: np.ndarray) -> np.ndarray:
    """(K, FRAMES, P, P) uint8 → float32 network input: each stack less its current patch's
    median, over that patch's robust spread (1.4826 × the median absolute deviation) plus
    :data:`NOISE_FLOOR`, so that a target reads the same on a bright and a dark sky and a
    textured ground's clutter reads weaker than the same contrast on a flat sky."""
    pixels = stacks.astype(np.float32)
    current = pixels[:, 0].reshape(len(pixels), -1)
    centre = np.median(current, axis=1)
    spread = 1.4826 * np.median(np.abs(current - centre[:, None]), axis=1) + NOISE_FLOOR
    scaled = (pixels - centre[:, None, None, None]) / spread[:, None, None, None]
    return np.clip(scaled, -32.0, 32.0)
