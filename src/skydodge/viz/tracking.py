"""The tracking panel: a camera frame with the detector's saliency, the candidate blobs, the
chosen one and the obstacle's track drawn on it, as ``track run`` and the demo show it."""

from __future__ import annotations

import cv2
import numpy as np

from skydodge.geometry import uv_to_pixel
from skydodge.perception.track_eval import HORIZON_S
from skydodge.perception.tracked import TrackedObserver
from skydodge.rollout import Frame
from skydodge.viz.overlay import draw_overlay

CANDIDATE, CHOSEN, TRACK = (120, 255, 120), (0, 255, 255), (255, 255, 0)


def draw_tracking(
    frame: Frame, saliency: np.ndarray, observer: TrackedObserver, path: list
) -> np.ndarray:
    """The 2× overlay view (``overlay.py``) of a frame (a ``rollout.Frame``, rendered) with its
    saliency map tinted in, and the observer's (a ``TrackedObserver``) candidates, chosen blob
    and track (its 2-σ ellipse, predicted path and τ) drawn on it; ``path`` is both flights'
    positions so far, for the inset map."""
    scale = 2
    canvas = draw_overlay(tint(frame.image, saliency), frame.truth, frame.info, path, scale)
    lines = draw_track(canvas, observer, scale)
    if observer.tracker.confirmed[0]:
        true_tau = f"{frame.ttc_true_s:.1f} s" if np.isfinite(frame.ttc_true_s) else "-"
        lines.append(f"true tau {true_tau}")
    draw_lines(canvas, lines)
    return canvas


def tint(image: np.ndarray, saliency: np.ndarray) -> np.ndarray:
    """The frame with its saliency map tinted in (a faint response left untinted)."""
    saliency = np.clip(saliency, 0, 1)
    heat = cv2.applyColorMap((saliency * 255).astype(np.uint8), cv2.COLORMAP_HOT)
    weight = 0.7 * np.clip((saliency - 0.2) / 0.8, 0, 1)[..., None]
    return (image * (1 - weight) + heat[..., ::-1] * weight).astype(np.uint8)


def draw_track(canvas: np.ndarray, observer: TrackedObserver, scale: int) -> list[str]:
    """The observer's candidates, chosen blob and track (2-σ ellipse, predicted path) on a
    ``scale``× canvas of the frame; returns the lines that describe them."""
    width, height = observer.width, observer.height

    def at(uv) -> tuple[int, int]:
        column, row = (uv_to_pixel(np.asarray(uv), width, height) + 0.5) * scale
        return int(column), int(row)

    extraction = observer.extractions[0]
    for candidate in extraction.candidates:
        cv2.circle(canvas, at((candidate.u, candidate.v)), 6, CANDIDATE, 1, cv2.LINE_AA)
    if extraction.chosen is not None:
        centre = at((extraction.chosen.u, extraction.chosen.v))
        cv2.drawMarker(canvas, centre, CHOSEN, cv2.MARKER_SQUARE, 14, 1, cv2.LINE_AA)
    tracker = observer.tracker
    lines = [extraction.problem] if extraction.problem else []
    if not tracker.confirmed[0]:
        return [*lines, "no track"]
    mean, covariance = tracker.image_state()
    x, covariance = mean[0], covariance[0, :2, :2]
    values, vectors = np.linalg.eigh(covariance)
    axes = tuple(int(2 * scale * np.sqrt(max(value, 0.0))) + 1 for value in values)
    angle = float(np.degrees(np.arctan2(vectors[1, 0], vectors[0, 0])))
    cv2.ellipse(canvas, at(x[:2]), axes, angle, 0, 360, TRACK, 1, cv2.LINE_AA)
    points = np.array([at(x[:2])] + [at(uv) for uv in observer.trajectory(HORIZON_S)[0]])
    cv2.polylines(canvas, [points.astype(np.int32)], False, TRACK, 1, cv2.LINE_AA)
    ttc = tracker.time_to_collision()
    state = "closing" if ttc.closing[0] else "receding" if ttc.receding[0] else "steady"
    tau = f"{ttc.tau[0]:.1f} +- {ttc.tau_std[0]:.1f} s" if np.isfinite(ttc.tau[0]) else "-"
    coast = f"   coasting {tracker.misses[0]}" if tracker.misses[0] else ""
    return [*lines, f"track {tracker.track_id[0]}  tau {tau}  {state}{coast}"]


def draw_lines(canvas: np.ndarray, lines: list[str]) -> None:
    """Text lines at the bottom left of a canvas."""
    for i, line in enumerate(lines):
        y = canvas.shape[0] - 10 - 16 * (len(lines) - 1 - i)
        cv2.putText(canvas, line, (6, y), cv2.FONT_HERSHEY_SIMPLEX, 0.42, TRACK, 1, cv2.LINE_AA)
