"""Analytic 3-D shapes of the intruders: unions of ellipsoids and boxes.

A shape lives in the intruder's body frame (x forward, y right, z down, metres). The renderer
ray-casts these primitives exactly; the state-only environment uses their projected area, which
for an ellipsoid has a closed form (so it needs no rendering):

    an ellipsoid with semi-axes (a, b, c) seen along the unit direction d (in its own axes)
    covers, in orthographic projection, the area  π · a · b · c · ‖(dₓ/a, d_y/b, d_z/c)‖.

A box with half-extents (a, b, c) covers 4 · (b c |dₓ| + a c |d_y| + a b |d_z|).
"""

from __future__ import annotations

import hashlib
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


def silhouette_hits(shape: list[Primitive], directions: np.ndarray, resolution: int) -> np.ndarray:
    """Orthographic silhouettes: which cells of a ``resolution²`` grid, square on the shape's
    bounding sphere and perpendicular to each direction (D, 3), each primitive covers.

    Returns a boolean array (D, P, resolution²): line of sight through the cell meets the
    primitive. Ellipsoids: the line's distance from the centre in unit-sphere space is < 1.
    Boxes: the slab intervals along the line overlap.
    """
    radius = bounding_radius(shape)
    directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    helper = np.where(np.abs(directions[:, [2]]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    across = np.cross(directions, helper)
    across /= np.linalg.norm(across, axis=1, keepdims=True)
    up = np.cross(directions, across)
    offsets = (np.arange(resolution) + 0.5) / resolution * 2.0 - 1.0
    x, y = (radius * g.ravel() for g in np.meshgrid(offsets, offsets))
    points = (x[None, :, None] * across[:, None] + y[None, :, None] * up[:, None]).astype(
        np.float32
    )  # (D, G, 3); float32 halves the memory traffic of the biggest arrays
    hits = []
    for primitive in shape:
        if primitive.kind == "ellipsoid":
            # In unit-sphere space the line misses iff its distance from the centre is ≥ 1.
            to_unit = (primitive.rotation / primitive.half_extents).astype(np.float32)
            q = (points - primitive.centre.astype(np.float32)) @ to_unit
            d = (directions @ to_unit)[:, None, :]
            qd = np.sum(q * d, axis=2)
            hits.append(np.sum(q * q, axis=2) - qd * qd / np.sum(d * d, axis=2) < 1.0)
        else:
            rotation = primitive.rotation.astype(np.float32)
            origin = (points - primitive.centre.astype(np.float32)) @ rotation
            along = (directions @ rotation)[:, None, :]
            h = primitive.half_extents.astype(np.float32)
            with np.errstate(divide="ignore", invalid="ignore"):
                t1, t2 = (-h - origin) / along, (h - origin) / along
            parallel = np.abs(along) < 1e-9
            inside = np.abs(origin) <= h
            low = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
            high = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
            hits.append(low.max(axis=2) <= high.min(axis=2))
    return np.stack(hits, axis=1)


# The view directions of the union-ratio table: azimuth uniform, elevation denser near level,
# where encounters are seen from and where thin parts (rotor discs, wings edge-on) make the
# silhouette change fastest.
RATIO_AZIMUTHS = 24
RATIO_ELEVATIONS_DEG = np.array(
    [-90, -60, -40, -25, -15, -8, -4, -1.5, 0, 1.5, 4, 8, 15, 25, 40, 60, 90], dtype=float
)
RATIO_RESOLUTION = 64


def union_ratio_table(shape: list[Primitive]) -> np.ndarray:
    """Silhouette of the union / sum of the primitives' silhouettes, over the table's view
    directions (elevation × azimuth). Measuring both terms on the same orthographic grid
    cancels most of the rasterisation error, and the ratio is smooth in the direction."""
    azimuth = np.linspace(-np.pi, np.pi, RATIO_AZIMUTHS, endpoint=False)
    elevation = np.radians(RATIO_ELEVATIONS_DEG)
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    directions = np.stack(
        [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)], axis=-1
    ).reshape(-1, 3)
    hits = silhouette_hits(shape, directions, RATIO_RESOLUTION)
    union = hits.any(axis=1).sum(axis=1)
    separate = hits.sum(axis=(1, 2))
    return (union / np.maximum(separate, 1)).reshape(len(elevation), RATIO_AZIMUTHS)


def shape_fingerprint(shape: list[Primitive]) -> str:
    """A digest of the shape's geometry and the table's grid: a stale table is caught."""
    digest = hashlib.sha256(
        np.concatenate([RATIO_ELEVATIONS_DEG, [RATIO_AZIMUTHS, RATIO_RESOLUTION]]).tobytes()
    )
    for primitive in shape:
        digest.update(primitive.kind.encode())
        for array in (primitive.centre, primitive.half_extents, primitive.rotation):
            digest.update(np.round(array, 9).tobytes())
    return digest.hexdigest()[:16]


class ShapeArea:
    """The projected area of a whole shape, vectorised: ``area(d)`` for directions (N, 3).

    The exact sum of :func:`projected_area` over the primitives counts the parts where they
    overlap twice (a drone's arms under its body, a wing root in the fuselage), which for a
    multirotor is half as much again as its true silhouette. So the sum is scaled by the
    union ratio (:func:`union_ratio_table`), interpolated bilinearly in azimuth and
    elevation. Every primitive's rotation and scaling is folded into stacked matrices, so a
    batch costs a few array operations.
    """

    def __init__(self, shape: list[Primitive], union_ratio: np.ndarray | None = None) -> None:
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
        self._union_ratio = union_ratio_table(shape) if union_ratio is None else union_ratio
        if self._union_ratio.shape != (len(RATIO_ELEVATIONS_DEG), RATIO_AZIMUTHS):
            raise ValueError(f"union ratio table has shape {self._union_ratio.shape}")

    def primitive_sum(self, direction_body: np.ndarray) -> np.ndarray:
        """Σ of the primitives' exact projected areas (m²), overlaps counted twice."""
        n = len(direction_body)
        scaled = (direction_body @ self._ellipsoid).reshape(n, -1, 3)
        area = np.sqrt(np.einsum("nki,nki->nk", scaled, scaled)) @ self._ellipsoid_scale
        return area + np.abs(direction_body @ self._box) @ self._box_faces

    def area(self, direction_body: np.ndarray) -> np.ndarray:
        """Orthographic projected area (m²) of the shape along unit directions (N, 3)."""
        x, y, z = direction_body.T
        nodes = RATIO_ELEVATIONS_DEG
        elevation = np.degrees(np.arcsin(np.clip(-z, -1.0, 1.0)))
        row = np.interp(elevation, nodes, np.arange(len(nodes), dtype=float))
        col = (np.arctan2(y, x) + np.pi) / (2 * np.pi) * RATIO_AZIMUTHS
        r0 = np.minimum(row.astype(int), len(nodes) - 2)
        c0 = col.astype(int) % RATIO_AZIMUTHS
        c1 = (c0 + 1) % RATIO_AZIMUTHS
        fr, fc = row - r0, col - np.floor(col)
        table = self._union_ratio
        ratio = (1 - fr) * ((1 - fc) * table[r0, c0] + fc * table[r0, c1]) + fr * (
            (1 - fc) * table[r0 + 1, c0] + fc * table[r0 + 1, c1]
        )
        return self.primitive_sum(direction_body) * ratio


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
