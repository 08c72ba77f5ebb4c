"""The detector's diagnoses (``perception/saliency/diagnose.py``, ``skydodge detector diagnose``),
the detector evaluation as a library function (``perception/saliency/evaluate.py``), the track
misses (``perception/track_diagnose.py``) and the tables and grids they draw (``viz/``), on tiny
data made here: frames whose red channel is the mask, so that a detector can be exact."""

import json
import warnings

import cv2
import numpy as np
import pytest
from py_sod_metrics import MAE, Emeasure, Fmeasure, Smeasure
from typer.testing import CliRunner

from skydodge.perception import PerceptionError
from skydodge.perception.blobs import Truth
from skydodge.perception.obstacle import Candidate
from skydodge.perception.recording import Encounter, FrameTruth, Recording
from skydodge.perception.saliency import SaliencyMethod, make_method
from skydodge.perception.saliency.cli import detector_app
from skydodge.perception.saliency.data import SaliencyDataset, write_png
from skydodge.perception.saliency.diagnose import (
    CAMERAS,
    LEVELS,
    Rates,
    band_targets,
    camera_stress,
    confirmation_sweep,
    context_probe,
    find_misses,
    found_on_crop,
    max_f_bound,
    misses_figure,
    noise,
    rates,
    size_check,
    tally,
)
from skydodge.perception.saliency.evaluate import (
    evaluate_detector,
    evaluate_detectors,
    make_detectors,
)
from skydodge.perception.saliency.metrics import FrameScore, SaliencyEvaluator, paired_detections
from skydodge.perception.saliency.size import SizeCalibration
from skydodge.perception.track_diagnose import CLASSES, track_misses
from skydodge.viz.gallery import grid, target_tile
from skydodge.viz.tables import detector_table, markdown_table

runner = CliRunner()
SIDE = 64

# stem: (target box x0, y0, width, height or None for no target, above the horizon)
FRAMES = {
    "a0": ((20, 20, 2, 2), True),  # 4 px
    "a1": ((30, 10, 3, 3), False),  # 9 px
    "a2": ((10, 40, 2, 3), False),  # 6 px
    "b0": ((20, 20, 4, 4), False),  # 16 px
    "b1": ((25, 30, 6, 6), True),  # 36 px
    "b2": ((0, 30, 5, 5), False),  # 25 px, on the left margin
    "b3": ((40, 40, 8, 8), False),  # 64 px
    "c0": ((20, 20, 12, 12), True),  # 144 px
    "n0": (None, True),
}
SIZES = {"a0": 4, "a1": 9, "a2": 6, "b0": 16, "b1": 36, "b2": 25, "b3": 64, "c0": 144}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Frames of grey with a white target (red = the mask), green noise, and meta.jsonl."""
    root = tmp_path_factory.mktemp("tiny")
    rng = np.random.default_rng(0)
    lines = []
    for stem, (box, above) in FRAMES.items():
        mask = np.zeros((SIDE, SIDE), bool)
        if box is not None:
            x, y, w, h = box
            mask[y : y + h, x : x + w] = True
        image = np.zeros((SIDE, SIDE, 3), np.uint8)
        image[..., 0] = np.where(mask, 255, 30)
        image[..., 1] = rng.integers(0, 120, (SIDE, SIDE))
        write_png(root / "Image" / f"{stem}.png", image)
        write_png(root / "Mask" / f"{stem}.png", (mask * 255).astype(np.uint8))
        meta = {"stem": stem, "above_horizon": above, "intruder": "bird", "range_m": 42.0}
        lines.append(json.dumps(meta))
    (root / "meta.jsonl").write_text("\n".join(lines) + "\n")
    return SaliencyDataset(root)


class Exact(SaliencyMethod):
    """The mask itself (the red channel), certain."""

    name = "exact"

    def predict(self, image):
        return (image[..., 0] > 127).astype(np.float32)


class Scaled(SaliencyMethod):
    """The exact map scaled by ``peak``: found only where the confirmation level is ≤ it."""

    def __init__(self, peak):
        self.name, self.peak = f"scaled {peak}", peak

    def predict(self, image):
        return self.peak * (image[..., 0] > 127).astype(np.float32)


class Blind(SaliencyMethod):
    name = "blind"

    def predict(self, image):
        return np.zeros(image.shape[:2], np.float32)


class Noisy(SaliencyMethod):
    """A noisy map: 0.6 on the mask plus the frame's green noise."""

    name = "noisy"

    def predict(self, image):
        return (0.6 * (image[..., 0] > 127) + image[..., 1] / 255.0).clip(0, 1).astype(np.float32)


class NeedsCrop(SaliencyMethod):
    """Exact on crops smaller than the frame, blind on the whole frame: context talks it out."""

    name = "needs-crop"

    def predict(self, image):
        found = image.shape[0] < SIDE and image.shape[1] < SIDE
        return Exact().predict(image) if found else Blind().predict(image)


def band_of(stem):
    pixels = SIZES[stem]
    return "<10" if pixels < 10 else "10-100" if pixels <= 100 else ">100"


# ------------------------------------------------------------------------------ shared helpers
def test_band_targets_are_of_the_band_clear_of_the_margin_and_on_the_asked_side(dataset):
    stems = [s.stem for s, _ in band_targets(dataset, "10-100")]
    assert stems == ["b0", "b1", "b3"]  # b2 touches the left margin
    assert [s.stem for s, _ in band_targets(dataset, "10-100", above=False)] == ["b0", "b3"]
    assert [s.stem for s, _ in band_targets(dataset, "10-100", above=True)] == ["b1"]
    assert [s.stem for s, _ in band_targets(dataset, "<10", limit=2)] == ["a0", "a1"]
    truth = next(t for _, t in band_targets(dataset, ">100"))
    assert truth.pixels == 144 and truth.box == (20, 20, 32, 32)
    with pytest.raises(PerceptionError, match="size band"):
        list(band_targets(dataset, "huge"))


def test_band_targets_need_the_metadata_to_tell_the_horizon(dataset, tmp_path):
    for folder in ("Image", "Mask"):
        (tmp_path / folder).mkdir()
        for path in (dataset.root / folder).glob("b*.png"):
            (tmp_path / folder / path.name).write_bytes(path.read_bytes())
    bare = SaliencyDataset(tmp_path)
    assert len(list(band_targets(bare, "10-100"))) == 3
    with pytest.raises(PerceptionError, match=r"meta\.jsonl"):
        list(band_targets(bare, "10-100", above=False))


def test_rates_add_up_the_tallies():
    meta_below, meta_above = {"above_horizon": False}, {"above_horizon": True}
    rows = [
        tally(FrameScore("10-100", True, 0, 0.5, 0.1), meta_below),
        tally(FrameScore("10-100", False, 2, None, None), meta_below),
        tally(FrameScore(">100", True, 0, 0.5, 0.1), meta_above),
        tally(FrameScore("<10", True, 1, 0.5, 0.1), None),
        tally(FrameScore("none", False, 1, None, None), None),
    ]
    assert rows[0] == (True, True, True, 0) and rows[3] == (False, False, True, 1)
    found = rates(np.array(rows))
    assert found == Rates(pytest.approx(2 / 3), pytest.approx(0.5), pytest.approx(4 / 5))
    assert Rates(1.0, 0.5, 0.0125).cell() == "1.000 / 0.500 / 0.0125"


# ------------------------------------------------------------------------------------- bound
def test_max_f_of_exact_maps_is_one_and_exact_bands_raise_a_blind_detector(dataset):
    exact = max_f_bound(dataset, Exact())
    assert exact.frames == {"<10": 3, "10-100": 4, ">100": 1}  # the empty frame is not scored
    assert len(exact.exact) == 7  # none, each band, each pair of bands
    assert all(value == pytest.approx(1.0) for value in exact.exact.values())
    assert exact.own_from_10px == pytest.approx(1.0)
    assert exact.one_pixel_wide < 1.0  # the small targets' halo costs precision

    blind = max_f_bound(dataset, Blind())
    assert blind.exact[()] < 0.1
    assert blind.exact[("<10", "10-100")] > blind.exact[("<10",)] > blind.exact[()]
    assert blind.exact[("<10", "10-100")] == pytest.approx(7 / 8)  # F is 1 on 7 frames of 8
    lines = blind.lines("blind on tiny")
    assert (
        lines[0]
        == "blind on tiny: frames with an obstacle by band {'<10': 3, '10-100': 4, '>100': 1}"
    )
    assert lines[1].startswith("  exact maps for none           max-F ")
    assert lines[-2].startswith("  exact maps, those under 10 px one pixel too wide: max-F ")


# ------------------------------------------------------------------------------------ misses
def test_a_target_the_detector_cannot_miss_is_not_among_the_misses(dataset):
    search = find_misses(dataset, Exact(), "10-100", above=None)
    assert search.misses == [] and search.looked == 3


def test_the_misses_are_the_first_targets_missed_and_stop_at_the_count(dataset):
    search = find_misses(dataset, Blind(), "10-100", above=False)
    assert [m.sample.stem for m in search.misses] == ["b0", "b3"] and search.looked == 2
    first = search.misses[0]
    assert first.peak == 0.0 and first.caption == "b0 bird 42 m O=16 peak 0e+00"
    search = find_misses(dataset, Blind(), "10-100", above=None, count=1)
    assert len(search.misses) == 1 and search.looked == 1
    figure = misses_figure(find_misses(dataset, Blind(), "10-100", above=None).misses, columns=2)
    assert figure.shape == (2 * 192, 2 * 2 * 192, 3)  # 3 tiles and a black one, 2 to a row
    assert not figure[192:, 2 * 192 :].any()
    with pytest.raises(PerceptionError):
        misses_figure([])


# ------------------------------------------------------------------------------ camera stress
def test_camera_stress_scores_each_detector_through_each_camera(dataset):
    result = camera_stress(dataset, {"exact": Exact(), "blind": Blind()}, limit=5)
    assert result.frames == 5 and list(result.rates) == list(CAMERAS)
    assert result.rates["as rendered"]["exact"] == Rates(1.0, 1.0, 0.0)
    assert all(r["blind"] == Rates(0.0, 0.0, 0.0) for r in result.rates.values())
    lines = result.lines("tiny")
    assert lines[0] == "tiny (5 frames): Pd (>= 10 px) / Pd (10-100 px below the horizon)"
    assert lines[2:4] == ["  [0] exact", "  [1] blind"]
    assert lines[4] == f"  {'as rendered':<42} 1.000 / 1.000 / 0.0000   0.000 / 0.000 / 0.0000"


def test_the_degradations_keep_the_frame_and_repeat_with_the_seed(dataset):
    image = dataset[0].image
    for camera in CAMERAS.values():
        out = camera(image, np.random.default_rng(3))
        assert out.shape == image.shape and out.dtype == np.uint8
    first = noise(0.04)(image, np.random.default_rng(3))
    assert np.array_equal(first, noise(0.04)(image, np.random.default_rng(3)))
    assert not np.array_equal(first, image)


# ------------------------------------------------------------------------------------- sizes
def test_sizes_of_exact_maps_follow_the_true_areas_with_slope_one(dataset):
    identity = SizeCalibration(np.array([0.0, 8.0]), np.array([0.0, 8.0]))
    check = size_check(dataset, Exact(), identity)
    assert check.targets == 7  # every target but the one on the margin
    for fit in (check.raw, check.calibrated):
        assert fit.slope == pytest.approx(1.0)
        assert fit.error == pytest.approx(0.0)
        assert np.isnan(fit.medians[0]) and np.isnan(fit.medians[1])  # no area of 1-4 px
        assert fit.medians[2:] == pytest.approx((5.0, 9.0, 16.0))  # 4 and 6; 9; 16
    doubled = SizeCalibration(np.array([0.0, 8.0]), np.array([0.0, 8.0]) + np.log(2.0))
    check = size_check(dataset, Exact(), doubled)
    assert check.calibrated.slope == pytest.approx(1.0)
    assert check.calibrated.error == pytest.approx(np.log(2.0))
    lines = check.lines("exact on tiny")
    assert lines[0] == "exact on tiny: 7 detected targets clear of the margin"
    assert lines[1].startswith(
        "  raw        slope 1.00   median size at 1-2 .. 16-32 px: nan / nan"
    )


# ------------------------------------------------------------------------------------- sweep
def test_a_confirmation_level_above_the_peak_loses_the_targets(dataset):
    sweep = confirmation_sweep(dataset, Scaled(0.93))
    assert sweep.frames == len(FRAMES) and list(sweep.rates) == list(LEVELS)
    for level, found in sweep.rates.items():
        hits = 1.0 if level < 0.93 else 0.0
        assert found == Rates(hits, hits, 0.0)
    lines = sweep.lines("scaled on tiny")
    assert lines[0] == f"scaled on tiny ({len(FRAMES)} frames)"
    assert (
        lines[2]
        == "  0.5            1.000                             1.000                  0.0000"
    )


# ----------------------------------------------------------------------------------- context
def test_context_probe_tells_a_detector_that_needs_the_crop_from_one_that_does_not(dataset):
    probe = context_probe(dataset, NeedsCrop(), "10-100", crops=(32, 16))
    assert (probe.above.targets, probe.below.targets) == (1, 2)
    assert probe.below.found == 0 and probe.below.misses == 2
    assert probe.below.recovered == {32: 2, 16: 2}  # the 8-px target fits a 16-px crop
    exact = context_probe(dataset, Exact(), "10-100", crops=(32,))
    assert exact.below.found == 2 and exact.below.recovered == {32: 0}
    assert exact.lines("tiny") == [
        "10-100 px targets of tiny, found on the whole frame and on crops round them",
        "above the horizon: 1 targets, 1 found on the whole frame; of its 0 misses, found on a "
        "crop of 32: 0",
        "below the horizon: 2 targets, 2 found on the whole frame; of its 0 misses, found on a "
        "crop of 32: 0",
    ]


def test_a_crop_slides_inside_the_frame_and_must_fit_in_it(dataset):
    sample = dataset[dataset.stems.index("b3")]  # the target at the bottom right
    truth = Truth.of(sample.mask)
    assert found_on_crop(Exact(), sample.image, truth, 48)
    with pytest.raises(PerceptionError, match="does not fit"):
        found_on_crop(Exact(), sample.image, truth, SIDE + 1)


# ------------------------------------------------------------------------------ the commands
def invoke(*args):
    result = runner.invoke(detector_app, [str(a) for a in args])
    return result


def test_the_diagnose_commands_print_the_library_figures(dataset, tmp_path):
    root = dataset.root
    tophat = make_method("tophat")
    result = invoke("diagnose", "bound", "--data", root, "--method", "tophat")
    assert result.exit_code == 0, result.output
    expected = max_f_bound(dataset, tophat).lines(f"tophat on {root}")
    assert result.output == "\n".join(expected) + "\n"

    result = invoke("diagnose", "sweep", "--data", root, "--method", "tophat", "--limit", 4)
    expected = confirmation_sweep(dataset, tophat, limit=4).lines(f"shipped tophat on {root}")
    assert result.exit_code == 0 and result.output == "\n".join(expected) + "\n"

    result = invoke("diagnose", "camera-stress", "--data", root, "--method", "tophat", "--limit", 2)
    expected = camera_stress(dataset, {"shipped tophat": tophat}, limit=2).lines(str(root))
    assert result.exit_code == 0 and result.output == "\n".join(expected) + "\n"

    args = ("diagnose", "context", "--data", root, "--method", "tophat", "--crop", 32)
    result = invoke(*args)
    expected = context_probe(dataset, tophat, crops=(32,)).lines(str(root))
    assert result.exit_code == 0 and result.output == "\n".join(expected) + "\n"

    out = tmp_path / "misses.png"
    args = ("diagnose", "misses", "--data", root, "--method", "tophat", "--band", ">100")
    result = invoke(*args, "--horizon", "any", "--out", out)
    assert result.exit_code == 0, result.output
    assert result.output == f"wrote {out}: the first 1 misses, among 1 targets\n"
    assert cv2.imread(str(out)).shape == (192, 2 * 192 * 3, 3)  # one tile, two blank

    result = invoke(*args, "--horizon", "below", "--out", out)
    assert isinstance(result.exception, PerceptionError)  # no target of > 100 px below
    result = invoke(*args, "--horizon", "sideways", "--out", out)
    assert "--horizon" in str(result.exception)
    result = invoke("diagnose", "context", "--data", root, "--method", "tophat", "--band", "big")
    assert isinstance(result.exception, PerceptionError)
    result = invoke("diagnose", "sizes", "--data", root, "--method", "tophat")
    assert "learned" in str(result.exception)


@pytest.mark.slow
def test_the_sizes_command_reads_the_shipped_detector_and_its_calibration(dataset):
    result = invoke("diagnose", "sizes", "--data", dataset.root, "--limit", 4)
    assert result.exit_code == 0, result.output
    assert result.output.startswith("/") and "detector_cnn.pt on " in result.output
    assert "detected targets clear of the margin" in result.output


# ------------------------------------------------------------------------- detector evaluation
def test_the_evaluation_agrees_with_pysodmetrics_and_pairs_the_methods(dataset):
    noisy, exact = evaluate_detectors(dataset, [Noisy(), Exact()])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Fmeasure (v1) announces its retirement
        fmeasure = Fmeasure(beta=0.3)
    mae, sm, em = MAE(), Smeasure(), Emeasure()
    for sample in dataset:
        if sample.mask.any():
            pred = Noisy().predict(sample.image)
            for metric in (fmeasure, mae, sm, em):
                metric.step(pred, sample.mask, normalize=False)
    curve = fmeasure.get_results()["fm"]["curve"]
    assert noisy["method"] == "noisy" and noisy["frames"] == len(FRAMES)
    assert noisy["maxF"] == pytest.approx(curve.max())
    assert noisy["meanF"] == pytest.approx(curve.mean())
    assert noisy["MAE"] == pytest.approx(mae.get_results()["mae"])
    assert noisy["Sm"] == pytest.approx(sm.get_results()["sm"])
    assert noisy["Em"] == pytest.approx(em.get_results()["em"]["curve"].mean())
    assert "paired_with_first" not in noisy
    assert exact["maxF"] == pytest.approx(1.0) and exact["Pd"] == 1.0
    assert exact["FA_per_image"] == 0.0
    assert exact["by_horizon"]["below"]["Pd_by_size"]["10-100"] == 1.0
    scores = []
    for method in (Noisy(), Exact()):
        evaluator = SaliencyEvaluator()
        for sample in dataset:
            evaluator.step(method.predict(sample.image), sample.mask)
        scores.append(evaluator.scores)
    assert exact["paired_with_first"] == paired_detections(*scores)


def test_evaluate_detector_is_the_first_of_evaluate_detectors_and_honours_the_limit(dataset):
    one = evaluate_detector(dataset.root, "tophat", limit=3)
    assert one["frames"] == 3 and one["method"] == "tophat"
    assert json.dumps(one) == json.dumps(evaluate_detectors(dataset, ["tophat"], limit=3)[0])
    with pytest.raises(PerceptionError, match="--weights"):
        make_detectors(["tophat"], ["some.onnx"])
    assert [d.name for d in make_detectors(["tophat", Exact()])] == ["tophat", "exact"]


def test_detector_eval_writes_what_the_library_gives(dataset, tmp_path):
    out, table = tmp_path / "eval.json", tmp_path / "eval.md"
    args = ["eval", "--data", dataset.root, "--method", "tophat", "--method", "ft"]
    result = invoke(*args, "--json", out, "--markdown", table, "--limit", 4)
    assert result.exit_code == 0, result.output
    results = evaluate_detectors(dataset, ["tophat", "ft"], limit=4)
    assert out.read_text() == json.dumps(results, indent=1)
    assert table.read_text() == detector_table(results)


# ------------------------------------------------------------------------------------- tables
def test_markdown_table_and_the_detector_table():
    assert markdown_table(["a", "b"], [["1", "2"], ["3", "–"]]) == (
        "| a | b |\n|---|---|\n| 1 | 2 |\n| 3 | – |\n"
    )
    assert markdown_table(["only"], []) == "| only |\n|---|\n"
    group = {"frames": 2, "maxF": 0.5, "Pd": 1.0, "FA_per_image": 0.25}
    result = {
        "method": "m",
        "maxF": 0.5,
        "by_size": dict.fromkeys(("none", "<10", "10-100", ">100"), group),
    }
    text = detector_table([result])
    lines = text.splitlines()
    assert lines[0].startswith("| method | maxF | meanF |") and lines[0].endswith(
        "FA_per_image (none) |"
    )
    assert lines[2].startswith("| m | 0.500 | – |")
    assert lines[1].count("---|") == len(lines[0].split(" | "))
    assert text.endswith(
        "\n\nFrames per size band (target pixels): none: 2, <10: 2, 10-100: 2, >100: 2.\n"
    )


# -------------------------------------------------------------------------------------- grids
def test_the_grid_fills_its_last_row_and_a_target_tile_outlines_the_mask():
    tiles = [np.full((4, 6, 3), value, np.uint8) for value in (10, 20, 30)]
    image = grid(tiles, 2)
    assert image.shape == (8, 12, 3) and not image[4:, 6:].any() and image[4, 0, 0] == 30
    frame = np.zeros((40, 40, 3), np.uint8)
    mask = np.zeros((40, 40), bool)
    mask[18:22, 18:22] = True
    tile = target_tile(frame, mask, (20.0, 20.0), "caption")
    assert tile.shape == (192, 384, 3)
    red = (tile[..., 2] == 255) & (tile[..., 1] == 0)
    assert not red[:, :192].any() and red[:, 192:].any()  # the outline on the right copy only


@pytest.mark.slow
def test_the_gallery_renders_every_tile(tmp_path):
    from skydodge.sim.camera import CameraConfig
    from skydodge.viz.gallery import TILES, render_gallery

    out = tmp_path / "gallery.png"
    image = render_gallery(out, columns=5)
    camera, rows = CameraConfig(), -(-len(TILES) // 5)
    assert image.shape == (rows * camera.height, 5 * camera.width, 3)
    assert not image[-camera.height :, -camera.width :].any()  # the last row filled out
    assert np.array_equal(cv2.imread(str(out)), image)


# ------------------------------------------------------------------------------- track misses
def recording_of(encounters):
    from skydodge.envs.avoid import EnvConfig

    meta = {"suite": "tiny", "method": "truth-noise", "seed": 0}
    meta["env_config"] = EnvConfig().model_dump(mode="json")
    return Recording(meta, encounters)


def frame(bbox, pixels=16):
    return FrameTruth(pixels, bbox, np.zeros(2), True, np.inf, 0.0, 0.0, 0.0)


def test_track_misses_sorts_the_frames_by_why_they_are_not_held():
    from skydodge.envs.avoid import EnvConfig

    camera = EnvConfig().camera
    cx, cy = camera.width // 2, camera.height // 2
    box = (cx - 2, cy - 2, cx + 2, cy + 2)  # a 4 × 4 target at the centre, uv (0, 0)
    on_it = Candidate(0.0, 0.0, 16, 0.99, 0.99)
    seen = [(frame(box), [on_it]) for _ in range(30)]
    tiny = [(frame(box, pixels=2), [on_it])]  # under 4 px: not counted
    unseen = [(frame(box), []) for _ in range(5)] + [(frame(box), "bad map")]
    misses = track_misses(
        recording_of([Encounter("bird", 0, seen + tiny), Encounter("drone", 1, unseen)])
    )
    assert misses.total == 36
    initiating = misses.frames(CLASSES[2])
    assert 0 < initiating < 10  # until the track is confirmed
    assert misses.frames(CLASSES[0]) == 30 - initiating
    assert misses.frames(CLASSES[0], intruder="bird") == 30 - initiating
    assert misses.frames(CLASSES[1]) == misses.frames(CLASSES[1], "10-100", "drone") == 6
    assert misses.frames(CLASSES[3]) == 0
    assert misses.share(CLASSES[1]) == pytest.approx(6 / 36)
    lines = misses.lines("tiny.npz")
    assert lines[0] == "tiny.npz: 36 frames with a target of >= 4 px"
    assert (
        lines[3] == f"  {CLASSES[1]:<28}{6 / 36:8.3f}        0        6        0  bird 0, drone 6"
    )
    assert track_misses(recording_of([])).lines("empty")[2].split()[1] == "–"


def test_the_track_misses_command_prints_the_library_figures(tmp_path):
    from skydodge.perception.track_cli import track_app

    box = (150, 118, 156, 124)
    detections = [(frame(box, pixels=36), [Candidate(-7.0, -7.0, 36, 0.99, 0.99)])] * 12
    recording = recording_of([Encounter("aircraft", 0, detections)])
    path = tmp_path / "recording.npz"
    recording.save(path)
    result = runner.invoke(track_app, ["misses", str(path)])
    assert result.exit_code == 0, result.output
    expected = track_misses(Recording.load(path)).lines(str(path))
    assert result.output == "\n".join(expected) + "\n"
    assert f"{path}: 12 frames with a target of >= 4 px" in result.output
