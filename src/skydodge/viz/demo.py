"""The demo's canvas: the commanded angles on the camera view, and the top-down map of the
equipped and the unequipped flights."""

from __future__ import annotations

import cv2
import numpy as np

from skydodge.envs.avoid import EnvConfig
from skydodge.viz.overlay import INTRUDER, OWNSHIP, TEXT

UNEQUIPPED = (150, 150, 150)
MAP_SIZE = 480


def draw_command(canvas: np.ndarray, action: np.ndarray, config: EnvConfig) -> None:
    """The commanded reference heading offset and bank limit, top right (degrees)."""
    heading = np.degrees(action[0] * np.radians(config.max_heading_change_deg))
    bank = np.degrees(0.5 * (action[1] + 1.0) * config.airframe.max_bank)
    text = f"psi_ref {heading:+5.0f} deg  phi_ref {bank:4.0f} deg"
    x = canvas.shape[1] - 8 - 7 * len(text)
    cv2.putText(canvas, text, (x, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.42, TEXT, 1, cv2.LINE_AA)


def draw_flights(
    vision: list[tuple[np.ndarray, np.ndarray]],
    unequipped: list[tuple[np.ndarray, np.ndarray]],
    size: int = MAP_SIZE,
    label: str = "vision agent",
) -> np.ndarray:
    """Top-down map (north up) of both flights so far: ownship equipped (flown by ``label``),
    unequipped, intruder."""
    canvas = np.full((size, size, 3), 24, np.uint8)
    own = np.array([p[0][:2] for p in vision])
    straight = np.array([p[0][:2] for p in unequipped])
    intruder = np.array([p[1][:2] for p in vision])
    points = np.vstack([own, straight, intruder])
    centre = 0.5 * (points.min(0) + points.max(0))
    span = max(float(np.ptp(points, axis=0).max()), 200.0) * 1.1

    def to_pixels(ne: np.ndarray) -> np.ndarray:
        east = (ne[:, 1] - centre[1]) / span + 0.5
        north = 0.5 - (ne[:, 0] - centre[0]) / span
        return np.round(np.column_stack([east, north]) * size).astype(np.int32)

    paths = (
        (straight, UNEQUIPPED, "unequipped"),
        (own, OWNSHIP, label),
        (intruder, INTRUDER, "intruder"),
    )
    for line, (path, colour, name) in enumerate(paths):
        pixels = to_pixels(path)
        cv2.polylines(canvas, [pixels], False, colour, 2, cv2.LINE_AA)
        cv2.circle(canvas, tuple(int(c) for c in pixels[-1]), 5, colour, -1, cv2.LINE_AA)
        y = 20 + 18 * line
        cv2.putText(canvas, name, (10, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    cv2.putText(
        canvas, f"{span:.0f} m across", (10, size - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, TEXT, 1
    )
    return canvas
