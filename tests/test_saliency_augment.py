"""The random camera of the detector's training crops: its presets differ only in their ranges."""

import numpy as np
import pytest

from skydodge.perception.saliency.augment import CAMERAS, augment, random_camera
from skydodge.perception.saliency.train import TrainConfig

# A faint 3×3 target, 16 grey levels above a flat background: what JPEG and noise erase first.
FAINT = np.full((64, 64, 3), 120, np.uint8)
FAINT[30:33, 30:33] += 16


def _target_as_seen(camera: str, seed: int) -> tuple[float, float]:
    """The target's mean above the background's median: as a share of the 16 levels it had,
    and in units of the background's spread (its contrast to noise)."""
    seen = random_camera(FAINT, np.random.default_rng(seed), CAMERAS[camera]).astype(float)
    grey = seen.mean(axis=2)
    ring = np.concatenate([grey[26:37, 26:29].ravel(), grey[26:37, 34:37].ravel()])
    above = grey[30:33, 30:33].mean() - np.median(ring)
    return above / 16, above / (ring.std() + 1e-6)


def test_the_presets_draw_the_same_numbers_in_the_same_order():
    """Two runs that differ only in the camera must see the same crops (augment.py)."""
    generators = {name: np.random.default_rng(5) for name in CAMERAS}
    for _ in range(50):
        outputs = {
            name: augment(FAINT, np.zeros((64, 64), bool), rng, CAMERAS[name])[0]
            for name, rng in generators.items()
        }
    next_draws = {name: rng.random() for name, rng in generators.items()}
    assert len(set(next_draws.values())) == 1
    assert not np.array_equal(outputs["standard"], outputs["mild"])


def test_the_default_camera_is_the_standard_one():
    rng_default, rng_standard = np.random.default_rng(3), np.random.default_rng(3)
    assert np.array_equal(
        random_camera(FAINT, rng_default), random_camera(FAINT, rng_standard, CAMERAS["standard"])
    )
    assert TrainConfig().camera == "standard"


def test_the_mild_camera_keeps_the_faintest_targets_but_not_a_different_average_camera():
    standard = np.array([_target_as_seen("standard", seed) for seed in range(400)])
    mild = np.array([_target_as_seen("mild", seed) for seed in range(400)])
    # The worst cameras (5th percentile) leave a faint target almost invisible in the standard
    # preset (measured 2.9 background spreads) and clearly visible in the mild one (5.3) ...
    assert np.percentile(mild[:, 1], 5) > 1.5 * np.percentile(standard[:, 1], 5)
    assert np.percentile(standard[:, 1], 5) < 4.0
    # ... while the typical camera keeps the same share of the target (measured 0.77, 0.80).
    assert abs(np.median(mild[:, 0]) - np.median(standard[:, 0])) < 0.05


def test_an_unknown_camera_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown camera 'harsh'; the presets are standard, mild"):
        TrainConfig(camera="harsh")
