"""Videos are written frame by frame and appear only when complete."""

import imageio.v2 as imageio
import numpy as np
import pytest

from skydodge.eval.video import VideoWriter, write_video


def frames(count: int) -> list[np.ndarray]:
    return [np.full((32, 48, 3), 40 * i, np.uint8) for i in range(count)]


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_frames_appended_one_at_a_time_make_the_whole_video(tmp_path, suffix):
    path = tmp_path / f"flight{suffix}"
    with VideoWriter(path, fps=10) as video:
        for frame in frames(4):
            video.append(frame)
            assert not path.exists()  # nothing to read before the file is complete
    assert video.frames == 4
    assert len(imageio.mimread(path)) == 4
    assert write_video(tmp_path / f"again{suffix}", frames(3), fps=10) == 3


def test_an_interrupted_video_leaves_no_file_behind(tmp_path):
    path = tmp_path / "cut.gif"
    with pytest.raises(KeyboardInterrupt), VideoWriter(path, fps=10) as video:
        video.append(frames(1)[0])
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
