import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from skydodge.cli import app
from skydodge.errors import Interrupted
from skydodge.perception import PerceptionError
from skydodge.perception.saliency.data import SaliencyDataset, as_rgb, generate_dataset

runner = CliRunner()
KEYS = ["method", "maxF", "meanF", "adpF", "MAE", "Sm", "Em", "Pd", "FA_per_image"]
KEYS += ["centroid_err_px", "O_rel_err", "by_size"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Eight rendered frames, two of them without an obstacle (made through the CLI)."""
    root = tmp_path_factory.mktemp("sal") / "data"
    args = ["data", "generate", "--out", str(root), "--count", "8", "--seed", "5", "--looks", "1"]
    result = runner.invoke(app, [*args, "--empty-fraction", "0.25"])
    assert result.exit_code == 0, result.output
    return root


def test_generated_dataset_has_the_sod_layout_and_exact_meta(dataset):
    images = sorted(p.name for p in (dataset / "Image").iterdir())
    assert images == sorted(p.name for p in (dataset / "Mask").iterdir())
    assert len(images) == 8
    records = [json.loads(line) for line in (dataset / "meta.jsonl").read_text().splitlines()]
    assert [r["stem"] for r in records] == [name.removesuffix(".png") for name in images]
    assert sum(r["intruder"] is None for r in records) == 2
    for sample in SaliencyDataset(dataset):
        raw = cv2.imread(str(dataset / "Mask" / f"{sample.stem}.png"), cv2.IMREAD_UNCHANGED)
        assert set(np.unique(raw)) <= {0, 255}
        assert sample.image.shape == (240, 320, 3) and sample.mask.shape == (240, 320)
        assert sample.mask.sum() == sample.meta["pixels"]
        if sample.meta["intruder"] is None:
            assert not sample.mask.any() and sample.meta["range_m"] is None
        for key in ("encounter", "preset", "area_px", "bbox", "centre_uv", "above_horizon"):
            assert key in sample.meta


def test_generation_is_deterministic_and_refuses_a_full_folder(dataset, tmp_path):
    again = generate_dataset(tmp_path / "again", 8, 5, looks=1, empty_fraction=0.25, progress=False)
    assert (again / "meta.jsonl").read_bytes() == (dataset / "meta.jsonl").read_bytes()
    for name in ("Image/000003.png", "Mask/000003.png"):
        assert (again / name).read_bytes() == (dataset / name).read_bytes()
    with pytest.raises(PerceptionError, match="not empty"):
        generate_dataset(again, 8, 5, looks=1, progress=False)


def test_an_interrupted_generation_resumes_to_the_same_dataset(tmp_path, monkeypatch):
    from skydodge.sim.render import Renderer

    settings = {"count": 8, "seed": 5, "looks": 2, "empty_fraction": 0.25, "progress": False}
    reference = generate_dataset(tmp_path / "reference", **settings)
    original, calls = Renderer.render_batch, []

    def interrupted(self, scenes):
        calls.append(len(scenes))
        if len(calls) == 2:  # ^C as the second look renders
            raise KeyboardInterrupt
        return original(self, scenes)

    monkeypatch.setattr(Renderer, "render_batch", interrupted)
    out = tmp_path / "resumed"
    with pytest.raises(Interrupted, match=f"of 8 frames kept in {out}"):
        generate_dataset(out, **settings)
    assert not (out / "meta.jsonl").exists() and (out / "meta.partial.jsonl").is_file()
    monkeypatch.setattr(Renderer, "render_batch", original)
    with pytest.raises(PerceptionError, match="other settings"):
        generate_dataset(out, **(settings | {"seed": 6}))
    generate_dataset(out, **settings)
    assert (out / "meta.jsonl").read_bytes() == (reference / "meta.jsonl").read_bytes()
    assert not (out / "meta.partial.jsonl").exists()
    for folder in ("Image", "Mask"):
        names = sorted(p.name for p in (reference / folder).iterdir())
        assert sorted(p.name for p in (out / folder).iterdir()) == names
        for name in names:
            assert (out / folder / name).read_bytes() == (reference / folder / name).read_bytes()


@pytest.mark.parametrize(("looks", "sceneries", "distinct"), [(12, 4, 4), (12, 24, 12), (3, 2, 2)])
def test_looks_share_out_the_sceneries_asked_for(looks, sceneries, distinct):
    """Each scenery seed is its own terrain and clouds: as many as asked, at most one a look,
    every one of them used."""
    from skydodge.perception.saliency.data import draw_looks

    drawn = draw_looks(looks, ["clear", "dusk"], np.random.default_rng(0), sceneries)
    assert len(drawn) == looks and len({look.scenery_seed for look in drawn}) == distinct


def test_eval_writes_every_key_and_a_plot(dataset, tmp_path):
    out, plot = tmp_path / "eval.json", tmp_path / "pr.png"
    args = ["detector", "eval", "--data", str(dataset), "--method", "tophat", "--method", "sr"]
    result = runner.invoke(app, [*args, "--json", str(out), "--plot", str(plot)])
    assert result.exit_code == 0, result.output
    tophat, sr = json.loads(out.read_text())
    assert [tophat["method"], sr["method"]] == ["tophat", "sr"]
    assert set(KEYS) <= set(tophat)
    assert set(tophat["by_size"]) == {"none", "<10", "10-100", ">100"}
    assert tophat["frames"] == 8 and tophat["by_size"]["none"]["frames"] >= 2  # + any out of view
    assert cv2.imread(str(plot)) is not None
    paired = sr["paired_with_first"]["all"]  # target by target, against the first method
    assert "paired_with_first" not in tophat and paired["targets"] == tophat["obstacle_frames"]
    assert (paired["both"] + paired["only_first"]) / paired["targets"] == tophat["Pd"]
    assert (paired["both"] + paired["only_other"]) / paired["targets"] == sr["Pd"]


def write(path, image):
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), image)


@pytest.fixture
def duts(tmp_path):
    """A DUTS-style dataset: JPEG images, PNG masks, DUTS folder names."""
    root = tmp_path / "DUTS-TE"
    for stem, size in (("a", (30, 40)), ("b", (20, 20))):
        write(root / "DUTS-TE-Image" / f"{stem}.jpg", np.full((*size, 3), 90, np.uint8))
        mask = np.zeros(size, np.uint8)
        mask[5:10, 5:10] = 255
        write(root / "DUTS-TE-Mask" / f"{stem}.png", mask)
    return root


def test_reader_pairs_by_stem_in_duts_layout_and_warns_on_extra_masks(duts):
    write(duts / "DUTS-TE-Mask" / "orphan.png", np.zeros((4, 4), np.uint8))
    with pytest.warns(UserWarning, match="1 masks .* have no image"):
        dataset = SaliencyDataset(duts)
    assert dataset.stems == ["a", "b"]
    sample = dataset[0]
    assert sample.image.shape == (30, 40, 3) and sample.image.dtype == np.uint8
    assert sample.mask.dtype == bool and sample.mask.sum() == 25 and sample.meta is None


def test_reader_names_the_image_without_a_mask(duts):
    write(duts / "DUTS-TE-Image" / "c.png", np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(PerceptionError, match=r"no mask .*c\.png"):
        SaliencyDataset(duts)


def test_reader_names_both_files_of_a_size_mismatch(duts):
    write(duts / "DUTS-TE-Mask" / "b.png", np.zeros((21, 20), np.uint8))
    dataset = SaliencyDataset(duts)
    with pytest.raises(
        PerceptionError, match=r"size mismatch: image .*b\.jpg is 20×20, mask .*b\.png is 20×21"
    ):
        dataset[1]


def test_reader_names_a_corrupt_image(duts):
    (duts / "DUTS-TE-Image" / "a.jpg").write_bytes(b"not a jpeg at all")
    with pytest.raises(PerceptionError, match=r"cannot decode image .*a\.jpg"):
        SaliencyDataset(duts)[0]


def test_reader_rejects_two_images_with_one_stem_and_a_missing_folder(duts, tmp_path):
    write(duts / "DUTS-TE-Image" / "a.png", np.zeros((30, 40, 3), np.uint8))
    with pytest.raises(PerceptionError, match="two files with the stem 'a'"):
        SaliencyDataset(duts)
    (tmp_path / "empty").mkdir()
    with pytest.raises(PerceptionError, match="no image folder"):
        SaliencyDataset(tmp_path / "empty")


def test_greyscale_and_rgba_images_become_rgb(tmp_path):
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
    assert as_rgb(grey).shape == (3, 4, 3) and (as_rgb(grey)[..., 1] == grey).all()
    assert as_rgb(np.zeros((3, 4, 4), np.uint8)).shape == (3, 4, 3)
    write(tmp_path / "Image" / "g.png", grey)
    write(tmp_path / "Mask" / "g.png", np.zeros((3, 4), np.uint8))
    assert SaliencyDataset(tmp_path)[0].image.shape == (3, 4, 3)
