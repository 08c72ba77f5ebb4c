import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from skydodge.cli import app
from skydodge.perception import PerceptionError
from skydodge.perception.saliency import CLASSICAL, make_method

runner = CliRunner()


def sky(height=120, width=160, target=None):
    """A smooth vertical sky gradient, optionally with a dark square target (row, col, size)."""
    column = np.linspace(140, 210, height)[:, None, None]
    image = np.broadcast_to(column * np.array([0.8, 0.9, 1.0]), (height, width, 3)).copy()
    if target is not None:
        row, col, size = target
        image[row : row + size, col : col + size] = 60
    return np.round(image).astype(np.uint8)


@pytest.mark.parametrize("name", CLASSICAL)
def test_every_method_maps_any_image_to_a_unit_map_of_its_size(name):
    method = make_method(name)
    for image in (sky(61, 97), cv2.cvtColor(sky(40, 50), cv2.COLOR_RGB2GRAY)):
        saliency = method.predict(image)
        assert saliency.shape == image.shape[:2] and saliency.dtype == np.float32
        assert saliency.min() >= 0.0 and saliency.max() <= 1.0
    maps = method.predict_batch([sky(), sky(50, 70)])
    assert [m.shape for m in maps] == [(120, 160), (50, 70)]


@pytest.mark.parametrize("name", CLASSICAL)
def test_every_method_is_highest_on_a_target_against_the_sky(name):
    saliency = make_method(name).predict(sky(target=(50, 80, 12)))
    inside = saliency[50:62, 80:92].mean()
    outside = np.delete(saliency, np.s_[40:72], axis=0).mean()
    assert inside > 2 * outside


def test_tophat_keeps_an_absolute_scale_so_empty_sky_stays_dark():
    tophat = make_method("tophat")
    assert tophat.predict(sky()).max() < 0.2
    speck = tophat.predict(sky(target=(30, 40, 2)))
    assert np.unravel_index(np.argmax(speck), speck.shape) in {
        (30, 40),
        (30, 41),
        (31, 40),
        (31, 41),
    }
    assert speck.max() == 1.0


def test_unknown_names_and_misplaced_weights_fail_clearly(tmp_path):
    with pytest.raises(PerceptionError, match="not found"):
        make_method("u2netp", weights=tmp_path / "missing.pt")
    with pytest.raises(PerceptionError, match="unknown method 'sobel'"):
        make_method("sobel")
    with pytest.raises(PerceptionError, match="takes no --weights"):
        make_method("sr", weights="model.pt")


def test_predict_writes_one_map_per_image_with_its_size_and_stem(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    cv2.imwrite(str(folder / "grey.jpg"), cv2.cvtColor(sky(45, 77), cv2.COLOR_RGB2GRAY))
    cv2.imwrite(str(folder / "colour.png"), sky(target=(10, 10, 4)))
    out = tmp_path / "maps"
    result = runner.invoke(app, ["detector", "predict", "--input", str(folder), "--out", str(out)])
    assert result.exit_code == 0, result.output
    grey = cv2.imread(str(out / "grey.png"), cv2.IMREAD_UNCHANGED)
    colour = cv2.imread(str(out / "colour.png"), cv2.IMREAD_UNCHANGED)
    assert grey.shape == (45, 77) and grey.dtype == np.uint8
    assert colour.shape == (120, 160) and colour[11, 11] == 255


def test_predict_with_the_shipped_cnn_writes_a_map_of_the_image_size(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), sky(50, 70))
    args = ["detector", "predict", "--input", str(tmp_path / "a.png"), "--out", str(tmp_path / "o")]
    result = runner.invoke(app, [*args, "--method", "cnn"])
    assert result.exit_code == 0, result.output
    assert cv2.imread(str(tmp_path / "o" / "a.png"), cv2.IMREAD_UNCHANGED).shape == (50, 70)


def test_compare_tables_runs_on_one_dataset_and_refuses_mixed_ones(tmp_path):
    import json

    from skydodge.perception.saliency.metrics import SaliencyEvaluator

    def results(method: str, frames: int) -> str:
        evaluator = SaliencyEvaluator()
        for _ in range(frames):
            mask = np.zeros((20, 20), bool)
            mask[5:9, 5:9] = True
            evaluator.step(mask.astype(np.float32) * 0.9, mask)
        path = tmp_path / f"{method}-{frames}.json"
        path.write_text(json.dumps(evaluator.results(method)))
        return str(path)

    table = tmp_path / "table.md"
    args = ["detector", "compare", "--results", results("a", 2), "--results", results("b", 2)]
    result = runner.invoke(app, [*args, "--markdown", str(table)])
    assert result.exit_code == 0, result.output
    rows = [
        line
        for line in table.read_text().splitlines()
        if line.startswith("| a") or line.startswith("| b")
    ]
    assert len(rows) == 2 and "| 1.000 |" in rows[0]
    mixed = ["detector", "compare", "--results", results("a", 2), "--results", results("c", 3)]
    assert isinstance(runner.invoke(app, mixed).exception, PerceptionError)
