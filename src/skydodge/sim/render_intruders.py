"""Exact ray casting of intruder shapes (unions of ellipsoids and boxes) on supersampled grids.

Rays are cast on a regular grid of s×s samples per pixel, and only inside the *sample window*:
the union of the projected bounding boxes of the shape's primitives. The sample count adapts
to the target's size so that every target, however small, is hit by a few hundred rays: a
0.3 px² bird is then an exact-area coverage splat (its pixel coverages sum to its projected
area to within a few percent), and a target hundreds of pixels wide still gets anti-aliased
edges. A sample outside the window cannot hit the shape, so casting only the window gives the
same coverage as casting whole pixels for a fraction of the rays (a far bird at 64×64 samples
per pixel covers a few hundred of the 8 192 samples of its two pixels).

Most targets are a few pixels, so the cost is the number of NumPy calls, not their size. The
depth pass therefore intersects all primitives of one kind at once (a leading primitive axis),
and never forms per-sample direction vectors: a camera ray through centred image coordinates
(u, v) has the un-normalised camera-frame direction r = (f, u, v), in primitive axes K·r, so
the ray–ellipsoid coefficients |K r|² and o·K r are a quadratic and a linear form in (u, v),
i.e. outer sums of a row and a column term, and each slab of a box is one outer sum. The ray
parameter t is the same in every frame, which makes depths of different primitives and
intruders directly comparable. Normals are computed afterwards, only for the visible hits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skydodge.sim.shapes import Primitive

MIN_SAMPLES_ACROSS = 24  # rays across a target's bounding diameter, at least
MAX_SUPERSAMPLING = 64  # samples per pixel side, at most (tiny, far targets)
SPLIT_SAMPLES = 40_000  # above this many samples × primitives, cast each primitive's own box


@dataclass(frozen=True)
class Footprint:
    """Pixel rectangle ``[row0:row1, col0:col1]`` that holds the sample window, the samples
    per pixel side, and the window itself: sample rows ``[sample_row0, sample_row1)`` and
    columns ``[sample_col0, sample_col1)`` counted from the image's top-left corner."""

    row0: int
    row1: int
    col0: int
    col1: int
    samples: int
    sample_row0: int
    sample_row1: int
    sample_col0: int
    sample_col1: int

    def overlaps(self, other: Footprint) -> bool:
        return (
            self.row0 < other.row1
            and other.row0 < self.row1
            and self.col0 < other.col1
            and other.col0 < self.col1
        )

    def pixel_index(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Flat index into the footprint's pixels of window samples at (rows, cols)."""
        s = self.samples
        row = (rows + self.sample_row0) // s - self.row0
        return row * (self.col1 - self.col0) + (cols + self.sample_col0) // s - self.col0


class ShapeView:
    """An intruder's shape seen from one camera: everything ray casting needs, computed once
    per frame. Per primitive: the camera→primitive rotation K, the camera position in
    primitive axes, the sun and world-down directions in primitive axes, and the bounds of
    its bounding sphere on the image plane (in units of the focal length)."""

    def __init__(
        self,
        shape: list[Primitive],
        position: np.ndarray,
        body_to_world: np.ndarray,
        camera_position: np.ndarray,
        camera_to_world: np.ndarray,
        focal_px: float,
        sun_world: np.ndarray,
    ) -> None:
        self.focal_px = focal_px
        rotation = np.array([p.rotation for p in shape])  # primitive → body
        centre = np.array([p.centre for p in shape])
        self.half = np.array([p.half_extents for p in shape])
        self.albedo = np.array([p.albedo for p in shape])
        self.is_box = np.array([p.kind == "box" for p in shape])
        self.kinds = [(kind, np.flatnonzero(self.is_box == (kind == "box"))) for kind in KINDS]
        to_primitive = rotation.transpose(0, 2, 1) @ body_to_world.T  # world → primitive
        self.k = to_primitive @ camera_to_world
        offset = body_to_world.T @ (camera_position - position) - centre
        self.origin = np.einsum("pji,pj->pi", rotation, offset)
        self.lights = np.stack([to_primitive @ sun_world, to_primitive[:, :, 2]], axis=1)

        # Bounding spheres in the camera frame: the sphere lies in the cube centre ± r, so the
        # extreme projections of that cube's faces bound its image.
        x, *yz = -np.einsum("pji,pj->ip", self.k, self.origin)
        reach = np.where(self.is_box, np.linalg.norm(self.half, axis=1), self.half.max(axis=1))
        self.radius = float(np.max(np.linalg.norm(centre, axis=1) + reach))
        self.distance = float(camera_to_world[:, 0] @ (position - camera_position))
        self.in_front = x + reach > 0.0
        near, far = x - reach, x + reach
        low, high = np.array(yz) - reach, np.array(yz) + reach  # (2, P): y and z
        with np.errstate(divide="ignore", invalid="ignore"):
            bounds = [np.minimum(low / near, low / far), np.maximum(high / near, high / far)]
        # (P, 4): u0, u1, v0, v1 over f; a sphere reaching behind the camera: the whole plane.
        bounds = np.stack(bounds, axis=-1).transpose(1, 0, 2).reshape(-1, 4)
        self.bounds = np.where((near > 1e-3)[:, None], bounds, [-np.inf, np.inf] * 2)

    def depth(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray parameter of the nearest hit (inf: miss) and the primitive hit, on the grid of
        rays through (v × u); u and v ascend."""
        count = len(self.half)
        t = np.full((count, len(v), len(u)), np.inf)
        if count > 1 and t.size > SPLIT_SAMPLES:  # large target: each primitive in its own box
            f = self.focal_px
            for index in np.flatnonzero(self.in_front):
                u0, u1, v0, v1 = self.bounds[index] * f
                j0, j1 = np.searchsorted(u, (u0, u1))
                i0, i1 = np.searchsorted(v, (v0, v1))
                if j0 < j1 and i0 < i1:
                    kind = "box" if self.is_box[index] else "ellipsoid"
                    window = INTERSECT[kind](self, [index], u[j0:j1], v[i0:i1])
                    t[index, i0:i1, j0:j1] = window[0]
        else:
            for kind, index in self.kinds:
                if len(index):
                    t[index] = INTERSECT[kind](self, index, u, v)
        return t.min(axis=0), t.argmin(axis=0)

    def shade(
        self, u: np.ndarray, v: np.ndarray, t: np.ndarray, primitive: np.ndarray, index: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Cosines of the surface normal with the sun and with world down, (m, 2), at the grid
        samples with flat indices ``index`` (hits), and the primitive hit there (m,)."""
        rows, cols = np.divmod(index, len(u))
        hit = primitive.ravel()[index]
        ray = np.stack([np.full(len(index), self.focal_px), u[cols], v[rows]], axis=1)
        ray *= t.ravel()[index, None]  # from the camera to the hit
        point = self.origin[hit] + np.einsum("mij,mj->mi", self.k[hit], ray)
        scaled = point / self.half[hit]  # on the unit sphere or the surface of the unit cube
        magnitude = np.abs(scaled)
        on_face = magnitude == magnitude.max(axis=1, keepdims=True)
        normal = np.where(
            self.is_box[hit, None], np.where(on_face, np.sign(scaled), 0.0), scaled / self.half[hit]
        )
        cosines = np.einsum("mi,mki->mk", normal, self.lights[hit])
        return cosines / np.linalg.norm(normal, axis=1, keepdims=True), hit


def footprint(view: ShapeView, width: int, height: int) -> Footprint | None:
    """Conservative sample window of the primitives' bounding spheres, or None when out of
    view. A sphere reaching behind the camera gets the whole image. The sample density
    follows the bounding sphere of the whole shape."""
    if view.distance + view.radius <= 0.0 or not view.in_front.any():
        return None
    f = view.focal_px
    if view.distance - view.radius > 1e-3:
        diameter_px = 2.0 * view.radius * f / view.distance
    else:
        diameter_px = float(width)
    if diameter_px >= 64:
        s = 2 if diameter_px >= 160 else 3
    else:
        s = int(np.clip(np.ceil(MIN_SAMPLES_ACROSS / diameter_px), 4, MAX_SUPERSAMPLING))
    bounds = view.bounds[view.in_front]
    u0, v0 = bounds[:, [0, 2]].min(axis=0) * f
    u1, v1 = bounds[:, [1, 3]].max(axis=0) * f
    col0 = int(np.floor(max((u0 + width / 2) * s, 0)))
    col1 = int(np.ceil(min((u1 + width / 2) * s, width * s)))
    row0 = int(np.floor(max((v0 + height / 2) * s, 0)))
    row1 = int(np.ceil(min((v1 + height / 2) * s, height * s)))
    if col0 >= col1 or row0 >= row1:
        return None
    return Footprint(row0 // s, -(-row1 // s), col0 // s, -(-col1 // s), s, row0, row1, col0, col1)


def sample_grid(area: Footprint, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Centred image coordinates of the window's sample centres: u (n_u,), v (n_v,)."""
    s = area.samples
    u = (np.arange(area.sample_col0, area.sample_col1) + 0.5) / s - width / 2
    v = (np.arange(area.sample_row0, area.sample_row1) + 0.5) / s - height / 2
    return u, v


def _outer(row: np.ndarray, col: np.ndarray) -> np.ndarray:
    """``row[…, i] + col[…, j]``: (…, n_v) and (…, n_u) to (…, n_v, n_u)."""
    return row[..., :, None] + col[..., None, :]


def _ellipsoids(view: ShapeView, index, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Ray–ellipsoid: in axes scaled so the ellipsoid is the unit sphere, the ray o + t·K r
    meets it where a t² − 2 b t + c = 0, with a = |K r|², b = −o·K r, c = |o|² − 1."""
    f = view.focal_px
    k = view.k[index] / view.half[index][:, :, None]
    o = view.origin[index] / view.half[index]
    m = k.transpose(0, 2, 1) @ k  # a = rᵀ M r
    w = -np.einsum("pji,pj->pi", k, o)  # b = w·r
    c = np.einsum("pi,pi->p", o, o) - 1.0
    m00, m11, m22 = (m[:, i, i, None] for i in range(3))
    m01, m02, m12 = (2 * m[:, i, j, None] for i, j in ((0, 1), (0, 2), (1, 2)))
    a = _outer(m00 * f * f + (m02 * f + m22 * v) * v, (m01 * f + m11 * u) * u)
    a += m12[:, :, None] * np.outer(v, u)
    b = _outer(w[:, :1] * f + w[:, 2:] * v, w[:, 1:2] * u)
    with np.errstate(invalid="ignore"):  # a miss has a negative discriminant: nan, then inf
        t = (b - np.sqrt(b * b - a * c[:, None, None])) / a
    return np.where(t > 0.0, t, np.inf)


def _boxes(view: ShapeView, index, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Ray–box slab test, all three slabs at once: the ray is inside the box between the
    latest slab entry and the earliest slab exit."""
    f = view.focal_px
    k, o, half = view.k[index], view.origin[index], view.half[index]
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = 1.0 / _outer(k[..., :1] * f + k[..., 2:] * v, k[..., 1:2] * u)  # (P, 3, …)
        t1 = (-half - o)[..., None, None] * inverse
        t2 = (half - o)[..., None, None] * inverse
        t_in = np.minimum(t1, t2).max(axis=1)
        t_out = np.maximum(t1, t2, out=t1).min(axis=1)
    return np.where((t_in <= t_out) & (t_in > 0.0), t_in, np.inf)


KINDS = ("ellipsoid", "box")
INTERSECT = {"ellipsoid": _ellipsoids, "box": _boxes}
