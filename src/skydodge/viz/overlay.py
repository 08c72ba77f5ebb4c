"""The ``rgb_array`` view of the environments: the camera frame with ground-truth overlays and an
inset top-down map of both flights, so a person can see at a glance what happened."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from skydodge.geometry import uv_to_pixel

TEXT = (255, 255, 255)
TRUTH = (255, 64, 64)
OWNSHIP = (80, 200, 255)
INTRUDER = (255, 170, 60)


def draw_overlay(
    image: np.ndarray,
    truth: Any,
    info: dict[str, Any],
    trajectory: list[tuple[np.ndarray, np.ndarray]],
    scale: int = 2,
) -> np.ndarray:
    """Upscale the frame by ``scale`` and draw the truth box, centre, status text and map."""
    height, width = image.shape[:2]
    canvas = cv2.resize(image, (width * scale, height * scale), interpolation=cv2.INTER_NEAREST)
    if truth is not None and truth.bbox is not None:
        x0, y0, x1, y1 = (round(c * scale) for c in truth.bbox)
        cv2.rectangle(
            canvas, (x0 - 2, y0 - 2), (x1 + scale + 1, y1 + scale + 1), TRUTH, 1, cv2.LINE_AA
        )
    if info.get("visible"):
        column, row = (uv_to_pixel(np.array([info["u"], info["v"]]), width, height) + 0.5) * scale
        centre = (int(column), int(row))
        cv2.drawMarker(canvas, centre, TRUTH, cv2.MARKER_CROSS, 10, 1, cv2.LINE_AA)
    lines = [
        f"t {info['time_s']:5.1f} s   range {info['range_m']:7.1f} m",
        f"O {info['pixels']:7.1f} px   sep h {info['horizontal_separation_m']:6.1f} "
        f"v {info['vertical_separation_m']:5.1f} m",
    ]
    if info.get("nmac"):
        lines.append("NMAC")
    for i, line in enumerate(lines):
        cv2.putText(
            canvas, line, (6, 16 + 16 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.42, TEXT, 1, cv2.LINE_AA
        )
    draw_map(canvas, trajectory)
    return canvas


def draw_map(
    canvas: np.ndarray, trajectory: list[tuple[np.ndarray, np.ndarray]], size: int = 150
) -> None:
    """Top-down (north up) inset of the ownship's and the intruder's paths so far."""
    if not trajectory:
        return
    own = np.array([p[0][:2] for p in trajectory])
    intruder = np.array([p[1][:2] for p in trajectory])
    points = np.vstack([own, intruder])
    centre = 0.5 * (points.min(0) + points.max(0))
    span = max(float(np.ptp(points, axis=0).max()), 100.0) * 1.15
    x0, y0 = canvas.shape[1] - size - 6, canvas.shape[0] - size - 6
    inset = canvas[y0 : y0 + size, x0 : x0 + size]
    inset[:] = (0.35 * inset).astype(np.uint8)

    def to_pixels(ne: np.ndarray) -> np.ndarray:
        east = (ne[:, 1] - centre[1]) / span + 0.5
        north = 0.5 - (ne[:, 0] - centre[0]) / span
        return np.round(np.column_stack([east, north]) * size).astype(np.int32)

    for path, colour in ((own, OWNSHIP), (intruder, INTRUDER)):
        pixels = to_pixels(path)
        cv2.polylines(inset, [pixels], False, colour, 1, cv2.LINE_AA)
        cv2.circle(inset, tuple(int(c) for c in pixels[-1]), 3, colour, -1, cv2.LINE_AA)
    cv2.putText(
        inset, f"{span:.0f} m", (4, size - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.35, TEXT, 1, cv2.LINE_AA
    )
