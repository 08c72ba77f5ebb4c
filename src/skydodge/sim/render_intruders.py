"""Exact ray casting of intruder shapes (unions of ellipsoids and boxes) on supersampled grids.

Rays are cast only inside an intruder's projected bounding box, on a regular grid of s×s
samples per pixel. The sample count adapts to the target's size so that every target, however
small, is hit by a few hundred rays: a 0.3 px² bird is then an exact-area coverage splat (its
pixel coverages sum to its projected area to within a few percent), and a target hundreds of
pixels wide still gets anti-aliased edges.

A camera ray through centred image coordinates (u, v) has the un-normalised camera-frame
direction (f, u, v); in any other frame it is K·(f, u, v) for a 3×3 K, so each direction
component on the grid is an outer sum of a column term and a row term — no per-sample matrix
products. The ray parameter t is the same in every frame, which makes depths of different
primitives and intruders directly comparable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skydodge.sim.shapes import Primitive, bounding_radius

MIN_SAMPLES_ACROSS = 24  # rays across a target's bounding diameter, at least
MAX_SUPERSAMPLING = 64  # samples per pixel side, at most (tiny, far targets)


@dataclass(frozen=True)
class Footprint:
    """Pixel rectangle ``[row0:row1, col0:col1]`` to ray-cast, and samples per pixel side."""

    row0: int
    row1: int
    col0: int
    col1: int
    samples: int

    def overlaps(self, other: Footprint) -> bool:
        return (
            self.row0 < other.row1
            and other.row0 < self.row1
            and self.col0 < other.col1
            and other.col0 < self.col1
        )


@dataclass
class Hits:
    """Nearest hit per sample on a grid: ray parameter (inf: miss), primitive index and the
    cosines of the surface normal with the sun direction and with world down."""

    t: np.ndarray
    primitive: np.ndarray
    cos_sun: np.ndarray
    cos_down: np.ndarray


def footprint(
    shape: list[Primitive],
    position_camera: np.ndarray,
    focal_px: float,
    width: int,
    height: int,
) -> Footprint | None:
    """Conservative pixel box of the shape's bounding sphere, or None when out of view.

    The sphere lies in the camera-frame cube centre ± r, so the extreme projections of that
    cube's faces bound its image. A sphere reaching behind the camera gets the whole image.
    """
    x, y, z = position_camera
    radius = bounding_radius(shape)
    if x + radius <= 0.0:
        return None
    if x - radius <= 1e-3:
        u0, u1, v0, v1 = -width / 2, width / 2, -height / 2, height / 2
        diameter_px = float(width)
    else:
        near, far = x - radius, x + radius
        u0 = focal_px * min((y - radius) / near, (y - radius) / far)
        u1 = focal_px * max((y + radius) / near, (y + radius) / far)
        v0 = focal_px * min((z - radius) / near, (z - radius) / far)
        v1 = focal_px * max((z + radius) / near, (z + radius) / far)
        diameter_px = 2.0 * radius * focal_px / x
    col0 = max(int(np.floor(u0 + width / 2)), 0)
    col1 = min(int(np.ceil(u1 + width / 2)), width)
    row0 = max(int(np.floor(v0 + height / 2)), 0)
    row1 = min(int(np.ceil(v1 + height / 2)), height)
    if col0 >= col1 or row0 >= row1:
        return None
    if diameter_px >= 64:
        samples = 2 if diameter_px >= 160 else 3
    else:
        samples = int(np.clip(np.ceil(MIN_SAMPLES_ACROSS / diameter_px), 4, MAX_SUPERSAMPLING))
    return Footprint(row0, row1, col0, col1, samples)


def sample_grid(area: Footprint, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Centred image coordinates of the sub-pixel sample centres: u (n_u,), v (n_v,)."""
    s = area.samples
    offsets_u = (np.arange((area.col1 - area.col0) * s) + 0.5) / s
    offsets_v = (np.arange((area.row1 - area.row0) * s) + 0.5) / s
    return offsets_u + (area.col0 - width / 2), offsets_v + (area.row0 - height / 2)


def trace(
    shape: list[Primitive],
    position: np.ndarray,
    body_to_world: np.ndarray,
    camera_position: np.ndarray,
    camera_to_world: np.ndarray,
    focal_px: float,
    u: np.ndarray,
    v: np.ndarray,
    sun_world: np.ndarray,
) -> Hits:
    """Nearest intersection of every grid ray (v × u) with the shape."""
    grid = (len(v), len(u))
    hits = Hits(
        t=np.full(grid, np.inf),
        primitive=np.zeros(grid, np.int8),
        cos_sun=np.zeros(grid),
        cos_down=np.zeros(grid),
    )
    origin_body = body_to_world.T @ (camera_position - position)
    for index, primitive in enumerate(shape):
        world_to_primitive = primitive.rotation.T @ body_to_world.T
        camera_to_primitive = world_to_primitive @ camera_to_world
        origin = primitive.rotation.T @ (origin_body - primitive.centre)
        # Direction components on the grid: K[i,0]·f + K[i,1]·u + K[i,2]·v.
        direction = [
            (k[0] * focal_px + k[2] * v)[:, None] + (k[1] * u)[None, :] for k in camera_to_primitive
        ]
        sun = world_to_primitive @ sun_world
        down = world_to_primitive[:, 2]
        if primitive.kind == "ellipsoid":
            t, cos_sun, cos_down = _ellipsoid(primitive.half_extents, origin, direction, sun, down)
        else:
            t, cos_sun, cos_down = _box(primitive.half_extents, origin, direction, sun, down)
        nearer = t < hits.t
        hits.t = np.where(nearer, t, hits.t)
        hits.primitive[nearer] = index
        hits.cos_sun = np.where(nearer, cos_sun, hits.cos_sun)
        hits.cos_down = np.where(nearer, cos_down, hits.cos_down)
    return hits


def _ellipsoid(half, origin, direction, sun, down):
    """Ray–ellipsoid: scale the primitive axes so the ellipsoid is the unit sphere."""
    o = origin / half
    d = [component / h for component, h in zip(direction, half, strict=True)]
    a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    b = o[0] * d[0] + o[1] * d[1] + o[2] * d[2]
    c = float(o @ o) - 1.0
    disc = b * b - a * c
    hit = disc >= 0.0
    t = (-b - np.sqrt(np.where(hit, disc, 0.0))) / a
    t = np.where(hit & (t > 0.0), t, np.inf)
    # On the unit sphere the point is its own normal; back in primitive axes n = p / half.
    n = [(o[i] + t * d[i]) / half[i] for i in range(3)]
    norm = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    with np.errstate(invalid="ignore"):
        cos_sun = (n[0] * sun[0] + n[1] * sun[1] + n[2] * sun[2]) / norm
        cos_down = (n[0] * down[0] + n[1] * down[1] + n[2] * down[2]) / norm
    return t, cos_sun, cos_down


def _box(half, origin, direction, sun, down):
    """Ray–box slab test; the face hit is the slab whose entry is the latest."""
    entry, exit_ = [], []
    for i in range(3):
        d = np.where(direction[i] == 0.0, 1e-300, direction[i])
        t1 = (-half[i] - origin[i]) / d
        t2 = (half[i] - origin[i]) / d
        entry.append(np.minimum(t1, t2))
        exit_.append(np.maximum(t1, t2))
    t_in = np.maximum(np.maximum(entry[0], entry[1]), entry[2])
    t_out = np.minimum(np.minimum(exit_[0], exit_[1]), exit_[2])
    t = np.where((t_in <= t_out) & (t_in > 0.0), t_in, np.inf)
    # Outward normal of the entry face: −sign(d_i)·e_i for the slab with the latest entry.
    axis = np.where(t_in == entry[0], 0, np.where(t_in == entry[1], 1, 2))
    sign = -np.sign(np.choose(axis, direction))
    cos_sun = sign * np.asarray(sun)[axis]
    cos_down = sign * np.asarray(down)[axis]
    return t, cos_sun, cos_down


def pixel_means(values: np.ndarray, area: Footprint) -> np.ndarray:
    """Average s×s sample blocks (n_v, n_u, …) into pixels (rows, cols, …)."""
    s = area.samples
    rows, cols = area.row1 - area.row0, area.col1 - area.col0
    blocks = values.reshape(rows, s, cols, s, *values.shape[2:])
    return blocks.mean(axis=(1, 3))
