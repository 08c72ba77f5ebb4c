"""Video files, written atomically: a run that is interrupted leaves no half-written video.

Frames go to the encoder one at a time (:class:`VideoWriter`), so that a flight at the ``daa``
camera (15 MB a frame, hundreds of frames) never holds its frames in memory.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType

import imageio.v2 as imageio
import numpy as np

VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi", ".gif")  # ffmpeg's containers, and GIF


class VideoWriter:
    """``with VideoWriter(path, fps) as video: video.append(frame)``: RGB uint8 frames encoded to
    ``path`` (format from its suffix, e.g. ``.mp4`` or ``.gif``) as they come. The file appears
    only when the block ends without an error; ``frames`` counts what was written."""

    def __init__(self, path: str | os.PathLike, fps: float) -> None:
        self.path = Path(path)
        self.fps = fps
        self.frames = 0

    def __enter__(self) -> VideoWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(
            dir=self.path.parent, prefix=f".{self.path.stem}.", suffix=self.path.suffix
        )
        os.close(handle)
        self._temporary = Path(temporary)
        try:
            os.chmod(temporary, 0o644)
            options: dict = {"fps": self.fps}
            if self.path.suffix.lower() == ".gif":  # Pillow's GIF writer takes milliseconds
                options = {"duration": 1000.0 / self.fps, "loop": 0}
            elif self.path.suffix.lower() in VIDEO_SUFFIXES:
                # H.264 at constant quality (CRF 23, the x264 default): sharp enough to read the
                # overlays, ~20× smaller than imageio's quality=8 on noisy sensor frames.
                options |= {
                    "codec": "libx264",
                    "quality": None,
                    "macro_block_size": 16,
                    "pixelformat": "yuv420p",
                    "ffmpeg_params": ["-crf", "23", "-preset", "veryfast"],
                }
            self._writer = imageio.get_writer(temporary, **options)
        except BaseException:
            self._temporary.unlink(missing_ok=True)
            raise
        return self

    def append(self, frame: np.ndarray) -> None:
        self._writer.append_data(np.ascontiguousarray(frame))
        self.frames += 1

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        try:
            self._writer.close()
            if kind is None:
                os.replace(self._temporary, self.path)
        finally:
            self._temporary.unlink(missing_ok=True)


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float) -> int:
    """Encode RGB uint8 frames to ``path`` (:class:`VideoWriter`); the number written."""
    with VideoWriter(path, fps) as video:
        for frame in frames:
            video.append(frame)
    return video.frames
