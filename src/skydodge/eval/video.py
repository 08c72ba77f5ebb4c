"""Video files, written atomically: a run that is interrupted leaves no half-written video."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import imageio.v2 as imageio
import numpy as np

VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi", ".gif")  # ffmpeg's containers, and GIF


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float) -> int:
    """Encode RGB uint8 frames to ``path`` (format from its suffix, e.g. ``.mp4`` or ``.gif``).

    Returns the number of frames written. The file appears only once it is complete.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix
    )
    os.close(handle)
    count = 0
    try:
        os.chmod(temporary, 0o644)
        options = {"fps": fps}
        if path.suffix.lower() in VIDEO_SUFFIXES[:-1]:
            # H.264 at constant quality (CRF 23, the x264 default): sharp enough to read the
            # overlays, ~20× smaller than imageio's quality=8 on noisy sensor frames.
            options |= {
                "codec": "libx264",
                "quality": None,
                "macro_block_size": 16,
                "pixelformat": "yuv420p",
                "ffmpeg_params": ["-crf", "23", "-preset", "veryfast"],
            }
        with imageio.get_writer(temporary, **options) as writer:
            for frame in frames:
                writer.append_data(np.ascontiguousarray(frame))
                count += 1
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return count
