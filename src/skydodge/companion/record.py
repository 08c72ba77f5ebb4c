"""``fly --record OUT``: the annotated video (the demo's tracking overlay, the command sent)
and a JSONL log of every frame, its detections, track, command and each stage's latency.

Both survive an interruption: each log line is flushed as it is written, and the video is
encoded on a thread of its own as the frames come (``eval/video.py`` writes it atomically, so
it appears complete, with every frame drawn before the interruption).
"""

from __future__ import annotations

import json
import queue
import threading
from pathlib import Path
from typing import Any

import numpy as np

from skydodge.envs.avoid import EnvConfig
from skydodge.eval.video import write_video
from skydodge.perception.tracked import TrackedObserver
from skydodge.viz.demo import draw_command
from skydodge.viz.tracking import draw_lines, draw_track, tint

SCALE = 2  # the overlay's upscaling, as in the demo
QUEUED_FRAMES = 32  # frames waiting for the encoder before the loop waits for it


class Recorder:
    """The log (always, when given a folder) and the annotated video of one flight."""

    def __init__(self, out: Path, config: EnvConfig) -> None:
        out.mkdir(parents=True, exist_ok=True)
        self.config = config
        self.log = (out / "log.jsonl").open("w", encoding="utf-8")
        self._frames: queue.Queue[np.ndarray | None] = queue.Queue(QUEUED_FRAMES)
        frames = _until_closed(self._frames)
        fps = config.frame_rate_hz
        self._encoder = threading.Thread(
            target=write_video, args=(out / "companion.mp4", frames, fps), daemon=True
        )
        self._encoder.start()

    def note(self, entry: dict[str, Any]) -> None:
        """One line of the log."""
        self.log.write(json.dumps(entry) + "\n")
        self.log.flush()

    def frame(
        self,
        image: np.ndarray,
        saliency: np.ndarray,
        observer: TrackedObserver,
        action: np.ndarray | None,
        status: str,
    ) -> None:
        """The frame as the demo's camera view draws it, with the command and its status."""
        canvas = np.repeat(np.repeat(tint(image, saliency), SCALE, axis=0), SCALE, axis=1)
        lines = draw_track(canvas, observer, SCALE)
        if action is not None:
            draw_command(canvas, action, self.config)
        draw_lines(canvas, [*lines, status])
        self._frames.put(canvas)

    def close(self) -> None:
        self._frames.put(None)
        self._encoder.join()
        self.log.close()


def _until_closed(frames: queue.Queue[np.ndarray | None]):
    """The frames put on ``frames`` until the None that closes it."""
    while (frame := frames.get()) is not None:
        yield frame
