"""Stage 1: where in the whole frame something small stands out (``motion/__init__.py``).

The frame goes to grey, then to a pyramid of binned copies (level ``L`` is ``2^L × 2^L``
pixels averaged: what the same sensor would read out binned, noise included). At each level the
local contrast is the larger of the white top-hat (brighter than everything around within the
structuring element) and the black-hat (darker): a target narrower than the element keeps its
full contrast, a cloud or a field wider than it has none. The proposals are the contrast's
local maxima above ``min_contrast``, the strongest ``per_level`` of each level, so that a
cluttered ground cannot crowd the sky's few proposals out of a frame's budget, and a large,
close target (a few pixels at a coarse level) is proposed at the level where it is small.

Costs (``skydodge bench detector``): at 2448 × 2048, about ten OpenCV passes over the
full-resolution image, a sixteenth of that for level 2, all others negligible.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pydantic import Field, model_validator

from skydodge.config import StrictModel

CLUTTER_BLOCK = 16  # px: the clutter's RMS is taken over 3 × 3 blocks of this side
MIN_RATIO = 1.5  # contrast over (clutter + 1) below which a pixel is never proposed


class ProposalConfig(StrictModel):
    """The proposal stage's settings (module docstring)."""

    levels: tuple[int, ...] = Field((0, 2, 4), description="pyramid levels, binned 2^L × 2^L")
    per_level: tuple[int, ...] = Field((64, 24, 8), description="proposals kept at each level")
    element_px: int = Field(7, ge=3, le=31, description="top-hat element side, pixels")
    min_contrast: float = Field(4.0, ge=0.0, description="grey levels at the level")
    separation_px: int = Field(3, ge=1, description="closest two proposals of a level, pixels")

    @model_validator(mode="after")
    def _one_quota_per_level(self) -> ProposalConfig:
        if len(self.levels) != len(self.per_level):
            raise ValueError(
                f"one quota per level: levels {self.levels}, per_level {self.per_level}"
            )
        if list(self.levels) != sorted(set(self.levels)) or self.levels[0] < 0:
            raise ValueError(f"levels must rise from 0 or more, got {self.levels}")
        return self


@dataclass(frozen=True)
class Proposals:
    """One frame's proposals, strongest first within each level: the pyramid ``level``, the
    pixel ``x``, ``y`` (column, row) at that level, and the ``contrast`` there (grey levels)."""

    level: np.ndarray
    x: np.ndarray
    y: np.ndarray
    contrast: np.ndarray

    def __len__(self) -> int:
        return len(self.level)


def to_grey(frame: np.ndarray) -> np.ndarray:
    """(H, W) uint8 luminance of a grey (H, W) or an RGB (H, W, 3) frame."""
    if frame.ndim == 2:
        return frame
    return cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)


def pyramid(grey: np.ndarray, levels: tuple[int, ...]) -> list[np.ndarray]:
    """The grey frame binned ``2^L × 2^L`` for each level ``L`` (level 0: the frame itself)."""
    height, width = grey.shape
    return [
        grey
        if level == 0
        else cv2.resize(grey, (width >> level, height >> level), interpolation=cv2.INTER_AREA)
        for level in levels
    ]


def local_contrast(image: np.ndarray, element_px: int) -> np.ndarray:
    """(H, W) uint8: the larger of the white and black top-hats of ``image``. Unsmoothed: a
    3 × 3 Gaussian would cut a one-pixel target's contrast by 4 and the noise only by 2.7."""
    element = cv2.getStructuringElement(cv2.MORPH_RECT, (element_px, element_px))
    bright = cv2.morphologyEx(image, cv2.MORPH_TOPHAT, element)
    dark = cv2.morphologyEx(image, cv2.MORPH_BLACKHAT, element)
    return np.maximum(bright, dark)


def clutter(contrast: np.ndarray) -> np.ndarray:
    """(H / CLUTTER_BLOCK, W / CLUTTER_BLOCK) float32: the RMS of the contrast over each block
    and its eight neighbours, what a target must stand out of there (module docstring)."""
    height, width = contrast.shape
    blocks = (max(1, width // CLUTTER_BLOCK), max(1, height // CLUTTER_BLOCK))
    power = cv2.resize(
        cv2.multiply(contrast, contrast, dtype=cv2.CV_32F), blocks, interpolation=cv2.INTER_AREA
    )
    return np.sqrt(cv2.blur(power, (3, 3), borderType=cv2.BORDER_REPLICATE))


def propose(levels: list[np.ndarray], config: ProposalConfig) -> Proposals:
    """The proposals of one frame's pyramid (module docstring)."""
    parts = [
        _level_maxima(image, level, quota, config)
        for image, level, quota in zip(levels, config.levels, config.per_level, strict=True)
    ]
    return Proposals(*(np.concatenate([part[i] for part in parts]) for i in range(4)))


def _level_maxima(
    image: np.ndarray, level: int, quota: int, config: ProposalConfig
) -> tuple[np.ndarray, ...]:
    """The strongest ``quota`` local maxima of one level's contrast, at least
    ``separation_px`` apart (greedy, strongest first)."""
    contrast = local_contrast(image, config.element_px)
    background = clutter(contrast)
    # Only pixels standing MIN_RATIO times out of their clutter are looked at: a sparse set,
    # so the local-maximum test costs nothing where a whole-frame one would cost 30 ms at daa.
    floor = np.maximum(MIN_RATIO * (background + 1.0), config.min_contrast)
    floor = cv2.resize(
        np.minimum(np.ceil(floor), 255).astype(np.uint8),
        (contrast.shape[1], contrast.shape[0]),
        interpolation=cv2.INTER_NEAREST,
    )
    rows, cols = np.nonzero(contrast >= floor)
    values = contrast[rows, cols]
    padded = np.pad(contrast, 1)
    for dy, dx in ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)):
        peak = values >= padded[rows + 1 + dy, cols + 1 + dx]
        rows, cols, values = rows[peak], cols[peak], values[peak]
    block_rows = np.minimum(rows // CLUTTER_BLOCK, background.shape[0] - 1)
    block_cols = np.minimum(cols // CLUTTER_BLOCK, background.shape[1] - 1)
    values = values / (background[block_rows, block_cols] + 1.0)
    pool = min(len(values), 8 * quota)
    order = np.argpartition(-values, pool - 1)[:pool] if pool else []
    order = np.asarray(order)[np.argsort(-values[order], kind="stable")] if pool else order
    kept: list[int] = []
    for index in order:
        if len(kept) == quota:
            break
        near = (np.abs(cols[kept] - cols[index]) < config.separation_px) & (
            np.abs(rows[kept] - rows[index]) < config.separation_px
        )
        if not near.any():
            kept.append(int(index))
    kept_array = np.array(kept, int)
    return (
        np.full(len(kept_array), level),
        cols[kept_array],
        rows[kept_array],
        values[kept_array].astype(np.float32),
    )
