"""One clear line, before any work, where a command used to end in a traceback or a wrong
message: a video path with the wrong suffix, weights that are no checkpoint, a file that is no
recording, an unknown tracking source."""

import numpy as np
import pytest
import torch

from skydodge.perception import PerceptionError
from skydodge.perception.recording import Recording
from skydodge.perception.saliency.infer import load_weights
from skydodge.perception.track_eval import SourceSpec


def test_sim_render_checks_the_video_suffix_before_rendering(skydodge, tmp_path):
    code, output = skydodge("sim", "render", "--suite", "smoke", "--out", tmp_path / "x.txt")
    assert code == 2 and "must end in .mp4" in output
    assert not list(tmp_path.iterdir())


def test_weights_that_are_no_checkpoint_get_no_advice_to_unpickle_them(tmp_path):
    text, objects = tmp_path / "text.pt", tmp_path / "objects.pt"
    text.write_text("hello")
    torch.save({"array": np.zeros(3)}, objects)  # a pickle of other objects than tensors
    for path, reason in [(text, "not a weights file"), (objects, "Python objects")]:
        with pytest.raises(PerceptionError, match=reason) as error:
            load_weights(path)
        assert "weights_only" not in str(error.value) and len(str(error.value)) < 200


def test_an_npz_that_is_no_recording_says_what_it_lacks(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, x=np.zeros(3))
    with pytest.raises(PerceptionError, match=r"not a detections recording .* no 'meta'"):
        Recording.load(path)


def test_an_unknown_tracking_source_lists_truth_noise_too():
    with pytest.raises(PerceptionError, match=r"choose one of .*truth-noise"):
        SourceSpec("zz")


@pytest.mark.parametrize(
    "args",
    [
        ("sim", "gallery", "--out", "{tmp}/g.jpg"),
        ("track", "run", "--suite", "smoke", "--out", "{tmp}/t.txt"),
        ("detector", "diagnose", "misses", "--data", "{tmp}", "--out", "{tmp}/m.jpg"),
    ],
    ids=["sim gallery", "track run", "detector diagnose misses"],
)
def test_the_newer_commands_check_their_output_suffix_before_any_work(skydodge, tmp_path, args):
    code, output = skydodge(*(arg.format(tmp=tmp_path) for arg in args))
    assert code == 2 and "must end in" in output
    assert not list(tmp_path.iterdir())


def test_track_misses_refuses_a_file_that_is_no_recording_in_one_line(skydodge, tmp_path):
    path = tmp_path / "x.npz"
    np.savez(path, meta=np.array("[]"))
    code, output = skydodge("track", "misses", path)
    assert code == 2 and "not a detections recording" in output
    assert len(output.strip().splitlines()) == 1
