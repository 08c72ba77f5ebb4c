"""Frames in: a video file, an HTTP/RTSP stream or a V4L2 device, through OpenCV's
``VideoCapture`` (its FFmpeg backend for files and streams), each frame timestamped on arrival.

A live source (a stream or a device) is read on a thread of its own that keeps only the newest
frame: the avoider must act on what the camera sees now, so a frame it had no time for is
dropped (and counted), never queued behind. A file is read frame by frame, none dropped, its
frames timestamped as they are read (a file has no "now").
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from skydodge.errors import SkydodgeError

OPEN_TIMEOUT_MS = 5000
READ_TIMEOUT_MS = 2000


class VideoError(SkydodgeError):
    """A video source that cannot be opened or does not hold video."""


@dataclass(frozen=True)
class VideoFrame:
    """One frame, RGB, with its number in the source and its arrival (``time.monotonic()``)."""

    number: int
    image: np.ndarray
    arrived: float


def open_capture(source: str) -> cv2.VideoCapture:
    """``source`` opened, or one clear error: a device number or ``/dev/video*`` through V4L2,
    anything else (a file, ``http://``, ``rtsp://``) through FFmpeg, with timeouts so that an
    unreachable stream fails in seconds."""
    if source.isdigit() or source.startswith("/dev/video"):
        capture = cv2.VideoCapture(int(source) if source.isdigit() else source, cv2.CAP_V4L2)
    else:
        if "://" not in source and not Path(source).is_file():
            raise VideoError(f"video {source!r}: no such file")
        timeouts = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, OPEN_TIMEOUT_MS]
        timeouts += [cv2.CAP_PROP_READ_TIMEOUT_MSEC, READ_TIMEOUT_MS]
        capture = cv2.VideoCapture(source, cv2.CAP_FFMPEG, timeouts)
    if not capture.isOpened():
        raise VideoError(f"video {source!r}: cannot be opened as video (unreachable, or not video)")
    return capture


class VideoSource:
    """Frames of ``source`` (module docstring). :meth:`next` gives the next frame to act on;
    :attr:`dropped` counts the frames a live source replaced before they were taken."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.live = "://" in source or source.isdigit() or source.startswith("/dev/video")
        self.capture = open_capture(source)
        ok, first = self.capture.read()
        if not ok:
            self.capture.release()
            raise VideoError(f"video {source!r}: opened, but no frame could be decoded")
        self.received, self.dropped, self.ended = 1, 0, False
        self._newest: VideoFrame | None = _frame(0, first)
        self._taken = -1
        self._closing = False
        self._ready = threading.Condition()
        if self.live:
            self._reader = threading.Thread(target=self._read_live, daemon=True)
            self._reader.start()

    def _read_live(self) -> None:
        while not self._closing:
            ok, image = self.capture.read()
            with self._ready:
                if not ok:
                    self.ended = True
                    self._ready.notify_all()
                    return
                if self._newest is not None and self._newest.number > self._taken:
                    self.dropped += 1  # replaced before the avoider took it
                self._newest = _frame(self.received, image)
                self.received += 1
                self._ready.notify_all()

    def next(self, timeout_s: float) -> VideoFrame | None:
        """The next frame to act on: a live source's newest one not yet taken (waiting up to
        ``timeout_s`` for it), a file's next; None when none came (see :attr:`ended`)."""
        if not self.live:
            return self._next_from_file()
        with self._ready:
            self._ready.wait_for(
                lambda: self.ended or self._newest.number > self._taken, timeout=timeout_s
            )
            if self._newest.number <= self._taken:
                return None
            self._taken = self._newest.number
            return self._newest

    @property
    def newest_arrival(self) -> float:
        """When the newest frame arrived (−inf: none waiting, a file's)."""
        return self._newest.arrived if self._newest is not None else -math.inf

    def _next_from_file(self) -> VideoFrame | None:
        if self._newest is not None:
            frame, self._newest = self._newest, None
            return VideoFrame(frame.number, frame.image, time.monotonic())
        ok, image = self.capture.read()
        if not ok:
            self.ended = True
            return None
        self.received += 1
        return _frame(self.received - 1, image)

    def close(self) -> None:
        """Stop reading (a live reader ends within the read timeout) and release the source."""
        self._closing = True
        if self.live:
            self._reader.join(timeout=READ_TIMEOUT_MS / 1000 + 1)
        self.capture.release()


def _frame(number: int, bgr: np.ndarray) -> VideoFrame:
    arrived = time.monotonic()
    image = cv2.cvtColor(bgr, cv2.COLOR_GRAY2RGB if bgr.ndim == 2 else cv2.COLOR_BGR2RGB)
    return VideoFrame(number, image, arrived)
