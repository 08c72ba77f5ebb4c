"""Analytic 3-D shapes of the intruders: unions of ellipsoids and boxes.

A shape lives in the intruder's body frame (x forward, y right, z down, metres). The renderer
ray-casts these primitives exactly; the state-only environment uses their projected area, which
for an ellipsoid has a closed form (so it needs no rendering):

    an ellipsoid with semi-axes (a, b, c) seen along the unit direction d (in its own axes)
    covers, in orthographic projection, the area  π · a · b · c · ‖(dₓ/a, d_y/b, d_z/c)‖.

A box with half-extents (a, b, c) covers 4 · (b c |dₓ| + a c |d_y| + a b |d_z|).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

PrimitiveKind = Literal["ellipsoid", "box"]


@dataclass(frozen=True)
class Primitive:
    """One ellipsoid or box of an intruder's shape.

    ``rotation`` maps primitive axes to the intruder body frame; ``half_extents`` are the
    ellipsoid's semi-axes or the box's half sizes; ``albedo`` is its linear RGB reflectance.
    """

    kind: PrimitiveKind
    centre: np.ndarray
    half_extents: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    albedo: np.ndarray = field(default_factory=lambda: np.array([0.5, 0.5, 0.5]))

    def __post_init__(self) -> None:
        for name in ("centre", "half_extents", "albedo"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        object.__setattr__(self, "rotation", np.asarray(self.rotation, dtype=float))
        if np.any(self.half_extents <= 0):
            raise ValueError(f"primitive half extents must be positive, got {self.half_extents}")

    @property
    def bounding_radius(self) -> float:
        """Radius of a sphere about the body origin that contains the primitive."""
        reach = np.linalg.norm(self.half_extents) if self.kind == "box" else self.half_extents.max()
        return float(np.linalg.norm(self.centre) + reach)


def projected_area(primitive: Primitive, direction_body: np.ndarray) -> np.ndarray:
    """Orthographic projected area (m²) of one primitive along unit directions (…, 3) given in
    the intruder body frame."""
    d = np.asarray(direction_body, dtype=float) @ primitive.rotation  # into primitive axes
    a, b, c = primitive.half_extents
    if primitive.kind == "ellipsoid":
        return np.pi * a * b * c * np.linalg.norm(d / primitive.half_extents, axis=-1)
    return 4.0 * (b * c * np.abs(d[..., 0]) + a * c * np.abs(d[..., 1]) + a * b * np.abs(d[..., 2]))


class ShapeArea:
    """The projected area of a whole shape, vectorised: ``area(d)`` for directions (N, 3).

    It sums :func:`projected_area` over the primitives (overlaps between them are counted
    twice, which the docstring of ``world.py`` accounts for), with every primitive's rotation
    and scaling folded into one stacked matrix so a batch costs a few array operations.
    """

    def __init__(self, shape: list[Primitive]) -> None:
        ellipsoids = [p for p in shape if p.kind == "ellipsoid"]
        boxes = [p for p in shape if p.kind == "box"]
        # Ellipsoid: π a b c ‖diag(1/a, 1/b, 1/c) Rᵀ d‖; columns of (R / axes) side by side.
        self._ellipsoid = np.hstack(
            [p.rotation / p.half_extents for p in ellipsoids] or [np.zeros((3, 0))]
        )
        self._ellipsoid_scale = np.array([np.pi * np.prod(p.half_extents) for p in ellipsoids])
        # Box: 4 (bc, ac, ab) · |Rᵀ d|.
        self._box = np.hstack([p.rotation for p in boxes] or [np.zeros((3, 0))])
        self._box_faces = np.concatenate(
            [4.0 * np.prod(p.half_extents) / p.half_extents for p in boxes] or [np.zeros(0)]
        )

    def area(self, direction_body: np.ndarray) -> np.ndarray:
        """Orthographic projected area (m²) along unit directions (N, 3) in the body frame."""
        n = len(direction_body)
        scaled = (direction_body @ self._ellipsoid).reshape(n, -1, 3)
        area = np.sqrt(np.einsum("nki,nki->nk", scaled, scaled)) @ self._ellipsoid_scale
        return area + np.abs(direction_body @ self._box) @ self._box_faces


def bounding_radius(shape: list[Primitive]) -> float:
    """Radius of a sphere about the body origin that contains the whole shape."""
    return max(primitive.bounding_radius for primitive in shape)


def rotation_about(axis: str, angle: float) -> np.ndarray:
    """Rotation matrix about a body axis ``"x"``, ``"y"`` or ``"z"`` (right-handed)."""
    c, s = np.cos(angle), np.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    if axis == "z":
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")
