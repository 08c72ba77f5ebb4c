"""Procedural, tileable textures for the renderer: farmland with forest and roads, and clouds.

Everything is made once from a seeded Generator (no files), and tiles seamlessly, so the
renderer can map an unbounded ground plane or cloud layer onto one texture with
``cv2.BORDER_WRAP``. Fractal noise is value noise: random lattices upsampled bicubically from a
periodically padded grid (periodic padding is what makes each octave tile exactly).
"""

from __future__ import annotations

import cv2
import numpy as np

GROUND_TEXELS = 2048  # ground tile side, texels (the texel size in metres is configurable)
CLOUD_TEXELS = 1024  # cloud tile side, texels

# Display-referred colours (RGB 0..255) of crops, bare soil, meadows and forest seen from above.
FIELD_PALETTE = np.array(
    [
        (78, 98, 48),
        (96, 116, 58),
        (118, 126, 70),
        (150, 142, 88),
        (166, 150, 100),
        (118, 98, 72),
        (96, 82, 62),
        (84, 108, 60),
        (132, 134, 80),
    ],
    dtype=np.float32,
)
FOREST_COLOUR = np.array((38, 56, 32), dtype=np.float32)
ROAD_COLOUR = (128, 124, 116)


def fractal_noise(
    rng: np.random.Generator, size: int, cells: int, octaves: int, persistence: float = 0.5
) -> np.ndarray:
    """Tileable fractal value noise (size, size) float32 in [0, 1]; ``cells`` lattice cells per
    side in the coarsest octave, doubling per octave (``size`` must be a multiple of each)."""
    total = np.zeros((size, size), np.float32)
    amplitude = 1.0
    pad = 3
    for octave in range(octaves):
        n = cells * 2**octave
        scale = size // n
        lattice = np.pad(rng.random((n, n), dtype=np.float32), pad, mode="wrap")
        smooth = cv2.resize(lattice, ((n + 2 * pad) * scale,) * 2, interpolation=cv2.INTER_CUBIC)
        start = pad * scale
        total += amplitude * smooth[start : start + size, start : start + size]
        amplitude *= persistence
    total -= total.min()
    return total / total.max()


def _field_layout(rng: np.random.Generator, size: int) -> np.ndarray:
    """Field index per texel: the tile split recursively into rectangles (like parcels of
    farmland), then bent by a smooth displacement so borders are not ruler-straight."""
    layout = np.zeros((size, size), np.int32)
    stack = [(0, 0, size, size)]
    count = 0
    while stack:
        x, y, w, h = stack.pop()
        if max(w, h) > 200 or (max(w, h) > 70 and rng.random() < 0.6):
            if w >= h:
                cut = int(w * rng.uniform(0.3, 0.7))
                stack += [(x, y, cut, h), (x + cut, y, w - cut, h)]
            else:
                cut = int(h * rng.uniform(0.3, 0.7))
                stack += [(x, y, w, cut), (x, y + cut, w, h - cut)]
        else:
            layout[y : y + h, x : x + w] = count
            count += 1
    grid_x, grid_y = np.meshgrid(
        np.arange(size, dtype=np.float32), np.arange(size, dtype=np.float32)
    )
    bend_x = (fractal_noise(rng, size, 4, 3) - 0.5) * 60.0
    bend_y = (fractal_noise(rng, size, 4, 3) - 0.5) * 60.0
    return cv2.remap(
        layout.astype(np.float32),
        grid_x + bend_x,
        grid_y + bend_y,
        cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_WRAP,
    ).astype(np.int32)


def _draw_roads(rng: np.random.Generator, image: np.ndarray, count: int) -> None:
    """Periodic, gently curving roads (drawn three times, shifted by a tile, so they wrap)."""
    size = image.shape[0]
    x = np.linspace(0, size, 65)
    for index in range(count):
        offset = rng.uniform(0, size)
        wiggle = rng.uniform(20, 120) * np.sin(2 * np.pi * (x / size * rng.integers(1, 3)))
        line = offset + wiggle
        points = np.stack([x, line], axis=1) if index % 2 else np.stack([line, x], axis=1)
        for shift in (-size, 0, size):
            shifted = points + (np.array([0, shift]) if index % 2 else np.array([shift, 0]))
            cv2.polylines(
                image,
                [np.round(shifted * 16).astype(np.int32)],
                False,
                ROAD_COLOUR,
                thickness=3,
                lineType=cv2.LINE_AA,
                shift=4,
            )


def ground_texture(rng: np.random.Generator, size: int = GROUND_TEXELS) -> np.ndarray:
    """Farmland RGB (size, size, 3) uint8, display-referred, under unit illumination."""
    layout = _field_layout(rng, size)
    palette = FIELD_PALETTE * rng.uniform(0.9, 1.1, (len(FIELD_PALETTE), 1)).astype(np.float32)
    choice = rng.integers(0, len(palette), layout.max() + 1)
    colour = palette[choice[layout]]

    # Crop rows: fine stripes, along x or y depending on the field.
    stripes = np.sin(np.arange(size, dtype=np.float32) * (2 * np.pi / 4.0))
    along = rng.integers(0, 3, layout.max() + 1)[layout]
    rows = np.where(along == 0, stripes[None, :], np.where(along == 1, stripes[:, None], 0.0))
    detail = fractal_noise(rng, size, 64, 4)
    colour *= (1.0 + 0.05 * rows + 0.25 * (detail - 0.5))[..., None]

    # Forest patches: blobs of dark, rough canopy.
    woods = fractal_noise(rng, size, 8, 5)
    forest = np.clip((woods - 0.62) / 0.04, 0.0, 1.0)[..., None]
    canopy = FOREST_COLOUR * (0.7 + 0.6 * fractal_noise(rng, size, 256, 2))[..., None]
    colour = colour * (1.0 - forest) + canopy * forest

    # Large-scale brightness variation (soil moisture, terrain).
    colour *= (0.8 + 0.4 * fractal_noise(rng, size, 4, 3))[..., None]
    image = np.clip(colour, 0, 255).astype(np.uint8)
    _draw_roads(rng, image, count=4)
    return image


def cloud_density(rng: np.random.Generator, size: int = CLOUD_TEXELS) -> np.ndarray:
    """Fractal cloud field (size, size) float32 in [0, 1], billowy (ridged low octaves)."""
    return fractal_noise(rng, size, 4, 7, persistence=0.55)
