"""Fuzzed files where skydodge reads them: images, masks, demonstrations, detections
recordings and eval results files, as random bytes and as real files damaged at random; each
is read or refused with a SkydodgeError."""

import io
import json

import cv2
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import FUZZ, json_values
from skydodge.errors import SkydodgeError
from skydodge.eval.runner import RunConfig, fingerprint, read_results, resolve_eval_suite
from skydodge.perception.recording import Recording
from skydodge.perception.saliency.data import read_image, read_mask
from skydodge.pipeline import AgentSpec

PNG = cv2.imencode(".png", np.full((6, 8, 3), 120, np.uint8))[1].tobytes()


def damaged(data: bytes, draw) -> bytes:
    """``data`` cut short, or with a few bytes overwritten at random places."""
    if draw(st.booleans()):
        return data[: draw(st.integers(0, len(data)))]
    data = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    return bytes(data)


def refused_or_read(read, path):
    try:
        return read(path)
    except SkydodgeError:
        return None


@FUZZ
@given(data=st.data())
def test_images_and_masks_are_read_or_refused(data, tmp_path_factory):
    raw = data.draw(st.one_of(st.binary(max_size=100), st.builds(lambda: PNG)))
    if data.draw(st.booleans()):
        raw = damaged(PNG, data.draw)
    path = tmp_path_factory.mktemp("image") / "frame.png"
    path.write_bytes(raw)
    image = refused_or_read(read_image, path)
    assert image is None or (image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8)
    refused_or_read(read_mask, path)


def npz_bytes(arrays: dict) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


@FUZZ
@given(data=st.data())
def test_demonstrations_and_recordings_are_read_or_refused(data, tmp_path_factory):
    from skydodge.control.demos import load_demo

    names = st.sampled_from(["meta", "actions", "observations", "rewards", "terminated", "x"])
    arrays = data.draw(
        st.dictionaries(
            names,
            st.one_of(
                st.builds(lambda value: np.array(json.dumps(value)), json_values),
                st.builds(
                    np.array, st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6)
                ),
            ),
            max_size=5,
        )
    )
    raw = npz_bytes(arrays)
    if data.draw(st.booleans()):
        raw = damaged(raw, data.draw)
    path = tmp_path_factory.mktemp("npz") / "file.npz"
    path.write_bytes(raw)
    refused_or_read(load_demo, path)
    refused_or_read(Recording.load, path)


SUITE = resolve_eval_suite("mc:3:1")
RUN = RunConfig(agent=AgentSpec(name="none"), chunk=2)
HEADER = {"skydodge_eval": 2, "chunk": 2, "fingerprint": fingerprint(SUITE, RUN)}


@FUZZ
@given(lines=st.lists(json_values, max_size=4), tail=st.binary(max_size=30))
def test_a_results_file_is_resumed_or_refused(lines, tail, tmp_path_factory):
    path = tmp_path_factory.mktemp("results") / "run.jsonl"
    text = "".join(json.dumps(line) + "\n" for line in [HEADER, *lines])
    path.write_bytes(text.encode() + tail)
    try:
        done, _ = read_results(path, HEADER, SUITE, RUN)
    except SkydodgeError:
        return
    assert set(done) <= set(range(len(SUITE)))
