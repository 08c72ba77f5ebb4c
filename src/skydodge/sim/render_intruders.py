"""Exact ray casting of intruder shapes (unions of ellipsoids and boxes) on supersampled grids,
for every intruder of a batch of frames at once.

Rays are cast on a regular grid of s×s samples per pixel, and only inside the *sample window*:
the union of the primitives' image bounds (the projections of the corners of each box, or of
each ellipsoid's bounding box, which are tighter than bounding spheres for the long, thin
parts aircraft are made of; a box reaching behind the camera gets the whole image). The
sample positions are fixed per pixel, so the window only decides which samples are cast, never
what they see. The sample count adapts
to the target's size so that every target, however small, is hit by a few hundred rays: a
0.3 px² bird is then an exact-area coverage splat (its pixel coverages sum to its projected
area to within a few percent), and a target hundreds of pixels wide still gets anti-aliased
edges. Each primitive is intersected only with the samples inside its own projected bounding
box (a sample outside it cannot hit it), so a thin wing or rotor arm costs its own few rays.

Most targets are a few pixels, so the cost is the number of NumPy calls, not their size. So
no NumPy call is made per intruder: every (window, primitive) pair of the batch is a *pair
box* of samples (only the index lists are built in Python), all pair boxes are flattened into
one array of samples, and each NumPy call works on all of them. A camera ray through centred
image coordinates (u, v) has the un-normalised camera-frame direction r = (f, u, v), in
primitive axes K·r, so the ray–ellipsoid coefficients |K r|² and o·K r are a quadratic and a
linear form in (u, v) whose coefficients are per pair box, and each slab of a box is a linear
form. The ray parameter t is the same in every frame, which makes depths of different
primitives and intruders directly comparable: a window's samples are also cast against the
other intruders of its frame, and a sample counts for the intruder whose primitive is nearest
(its own on a tie). Normals are computed afterwards, only for the visible hits.

A cast is *planned* first (:func:`plan`: sample densities, windows and pair boxes, no rays),
which says what it will cost, then *executed* (:func:`execute`) whole, for some of its
intruders, or for a band of image rows only, every sample the same whichever: the renderer
casts a target that fills a large image band by band (``render.py``, *Bounded memory*).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skydodge.sim.shapes import Primitive

MIN_SAMPLES_ACROSS = 24  # rays across a target's bounding diameter, at least
MAX_SUPERSAMPLING = 64  # samples per pixel side, at most (tiny, far targets)


@dataclass(frozen=True)
class Hits:
    """The casts of a batch's intruders (G of them, in frame then scene order).

    Per intruder: ``shown`` (its sample window is in the image), ``samples`` per pixel side
    and the footprint, the pixel rectangle ``[row0:row1, col0:col1]`` that holds the window.
    The footprints' pixels are numbered consecutively, intruder after intruder, from
    ``pixel_start[g]``. Per visible sample ("hit", m of them): its footprint pixel, the cosines
    of its surface normal with the sun and with world down (m, 2), and its albedo (m, 3)."""

    shown: np.ndarray
    samples: np.ndarray
    row0: np.ndarray
    row1: np.ndarray
    col0: np.ndarray
    col1: np.ndarray
    pixel_start: np.ndarray
    pixel: np.ndarray
    cosines: np.ndarray
    albedo: np.ndarray


@dataclass(frozen=True)
class _Primitives:
    """Every primitive of the batch seen from its frame's camera, stacked (P of them):
    ``owner`` (its intruder), the camera→primitive rotation K, the camera position in
    primitive axes, the sun and world-down directions in primitive axes, and the bounds of
    its (bounding) box on the image plane (u0, u1, v0, v1 in units of the focal length)."""

    owner: np.ndarray
    half: np.ndarray
    albedo: np.ndarray
    is_box: np.ndarray
    k: np.ndarray
    origin: np.ndarray
    lights: np.ndarray
    bounds: np.ndarray
    in_front: np.ndarray
    reach: np.ndarray
    centre_norm: np.ndarray


@dataclass(frozen=True)
class Plan:
    """Where the intruders of a batch (G of them) are cast, before any ray is: the sample
    density and window of each, and the K pair boxes (window × primitive, ellipsoids first),
    in sample rows and columns ``box = (row0, row1, col0, col1)``. Planning costs a few NumPy
    calls per batch; :func:`execute` then casts all of it, or only some intruders, or only the
    pixel rows of one band, the same samples seen the same way whichever."""

    prims: _Primitives
    focal_px: float
    width: int
    height: int
    samples: np.ndarray
    shown: np.ndarray
    window: np.ndarray
    window_of: np.ndarray
    primitive: np.ndarray
    rank: np.ndarray
    box: np.ndarray

    def footprint(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each intruder's footprint ``[row0:row1, col0:col1]`` in pixels (empty where not
        shown)."""
        s = self.samples
        row0, row1, col0, col1 = self.window
        return row0 // s, -(-row1 // s), col0 // s, -(-col1 // s)

    def pair_samples(self) -> np.ndarray:
        """The samples each pair box casts (K,)."""
        box = self.box
        return np.maximum(box[1] - box[0], 0) * np.maximum(box[3] - box[2], 0)


def cast(
    intruders: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[Primitive]]],
    focal_px: float,
    sun_world: np.ndarray,
    width: int,
    height: int,
) -> Hits:
    """Ray-cast intruders given as (frame, camera position, camera→world, position,
    body→world, shape), grouped by frame."""
    return execute(plan(intruders, focal_px, sun_world, width, height))


def plan(
    intruders: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[Primitive]]],
    focal_px: float,
    sun_world: np.ndarray,
    width: int,
    height: int,
) -> Plan:
    """The :class:`Plan` of intruders given as in :func:`cast`."""
    frame = np.array([item[0] for item in intruders], np.int64)
    counts = np.array([len(item[5]) for item in intruders], np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)])
    prims = _stack(intruders, counts, sun_world)
    f = focal_px

    # Footprints: the sample density follows the bounding sphere of the whole shape.
    camera = np.array([item[1] for item in intruders])
    rotation = np.array([item[2] for item in intruders])
    position = np.array([item[3] for item in intruders])
    distance = np.einsum("gi,gi->g", rotation[:, :, 0], position - camera)
    radius = np.maximum.reduceat(prims.centre_norm + prims.reach, starts[:-1])
    any_front = np.logical_or.reduceat(prims.in_front, starts[:-1])
    with np.errstate(divide="ignore"):
        diameter = np.where(distance - radius > 1e-3, 2.0 * radius * f / distance, float(width))
    samples = np.where(
        diameter >= 64,
        np.where(diameter >= 160, 2, 3),
        np.clip(np.ceil(MIN_SAMPLES_ACROSS / diameter), 4, MAX_SUPERSAMPLING),
    ).astype(np.int64)
    hidden = np.array([np.inf, -np.inf, np.inf, -np.inf])
    front_bounds = np.where(prims.in_front[:, None], prims.bounds, hidden) * f
    u0, v0 = (np.minimum.reduceat(front_bounds[:, i], starts[:-1]) for i in (0, 2))
    u1, v1 = (np.maximum.reduceat(front_bounds[:, i], starts[:-1]) for i in (1, 3))
    with np.errstate(invalid="ignore"):
        s_col0 = np.floor(np.clip((u0 + width / 2) * samples, 0, width * samples))
        s_col1 = np.ceil(np.clip((u1 + width / 2) * samples, 0, width * samples))
        s_row0 = np.floor(np.clip((v0 + height / 2) * samples, 0, height * samples))
        s_row1 = np.ceil(np.clip((v1 + height / 2) * samples, 0, height * samples))
    shown = (distance + radius > 0.0) & any_front & (s_col0 < s_col1) & (s_row0 < s_row1)
    window = np.where(shown, np.stack([s_row0, s_row1, s_col0, s_col1]), 0).astype(np.int64)

    # Pair boxes: each shown window with every primitive of its frame, its own first.
    members: dict[int, list[int]] = {}
    for g, n in enumerate(frame.tolist()):
        members.setdefault(n, []).append(g)
    window_of, primitive, rank = [], [], []
    start = starts.tolist()
    for g in np.flatnonzero(shown).tolist():
        others = [range(start[o], start[o + 1]) for o in members[int(frame[g])] if o != g]
        order = [*range(start[g], start[g + 1]), *(p for r in others for p in r)]
        window_of += [g] * len(order)
        primitive += order
        rank += range(len(order))
    window_of, primitive = np.array(window_of, np.int64), np.array(primitive, np.int64)
    rank = np.array(rank, np.int64)
    box = sample_boxes(
        prims.bounds[primitive] * f, samples[window_of], window[:, window_of], width, height
    )
    box = np.asarray(box, np.int64)
    size = np.maximum(box[1] - box[0], 0) * np.maximum(box[3] - box[2], 0)
    keep = np.flatnonzero((size > 0) & prims.in_front[primitive])
    keep = keep[np.argsort(prims.is_box[primitive[keep]], kind="stable")]  # ellipsoids first
    return Plan(
        prims,
        f,
        width,
        height,
        samples,
        shown,
        window,
        window_of[keep],
        primitive[keep],
        rank[keep],
        box[:, keep],
    )


def execute(
    plan: Plan, select: np.ndarray | None = None, rows: tuple[int, int] | None = None
) -> Hits:
    """Cast a plan: every intruder, or those ``select`` (G,) marks, and of those only the
    pixel rows ``rows = (first, end)``. Each sample is cast and resolved exactly as in the
    whole plan (a sample's nearest hit involves its own frame's intruders only, and a
    pixel's samples all lie in its row), so casting a frame band by band, or a batch frame
    by frame, gives the same hits, in the same order within each pixel. The footprints are
    then the selected rows only (an intruder outside them is not ``shown``)."""
    prims, f, width, height = plan.prims, plan.focal_px, plan.width, plan.height
    samples, shown, window = plan.samples, plan.shown, plan.window
    window_of, primitive, rank, box = plan.window_of, plan.primitive, plan.rank, plan.box
    if select is not None or rows is not None:
        s_row0, s_row1 = window[0], window[1]
        if select is not None:
            shown = shown & select
        if rows is not None:
            s_row0 = np.maximum(s_row0, rows[0] * samples)
            s_row1 = np.minimum(s_row1, rows[1] * samples)
            shown = shown & (s_row0 < s_row1)
        window = np.where(shown, np.stack([s_row0, s_row1, window[2], window[3]]), 0)
        pairs = shown[window_of]
        window_of, primitive, rank = window_of[pairs], primitive[pairs], rank[pairs]
        box = box[:, pairs].copy()
        box[0] = np.clip(box[0], window[0, window_of], window[1, window_of])
        box[1] = np.clip(box[1], window[0, window_of], window[1, window_of])
    s_row0, s_row1, s_col0, s_col1 = window
    row0, row1 = s_row0 // samples, -(-s_row1 // samples)
    col0, col1 = s_col0 // samples, -(-s_col1 // samples)
    pixel_start = np.concatenate([[0], np.cumsum((row1 - row0) * (col1 - col0))])
    size = np.maximum(box[1] - box[0], 0) * np.maximum(box[3] - box[2], 0)
    if select is not None or rows is not None:  # pair boxes the band leaves empty
        cast_ = np.flatnonzero(size > 0)
        window_of, primitive, rank = window_of[cast_], primitive[cast_], rank[cast_]
        box, size = box[:, cast_], size[cast_]

    # Every sample of every pair box, flattened: pair box, sample row i and column j, (u, v).
    pair = np.repeat(np.arange(len(size)), size)
    local = np.arange(len(pair)) - np.repeat(np.cumsum(size) - size, size)
    i, j = np.divmod(local, np.repeat(box[3] - box[2], size))
    i += np.repeat(box[0], size)
    j += np.repeat(box[2], size)
    per_pair_samples = np.repeat(samples[window_of], size)
    u = (j + 0.5) / per_pair_samples - width / 2
    v = (i + 0.5) / per_pair_samples - height / 2
    ellipsoids = int(np.sum(size[~prims.is_box[primitive]]))
    t = np.concatenate(
        [
            _ellipsoids(prims, primitive, size, u[:ellipsoids], v[:ellipsoids], f),
            _boxes(prims, primitive, size, u[ellipsoids:], v[ellipsoids:], f),
        ]
    )

    # The nearest hit of each window sample (lowest rank on a tie), kept where it is the
    # window's own intruder's.
    hit = np.flatnonzero(np.isfinite(t))
    pair, i, j, t = pair[hit], i[hit], j[hit], t[hit]
    g = window_of[pair]
    window_width = s_col1 - s_col0
    window_start = np.concatenate([[0], np.cumsum((s_row1 - s_row0) * window_width)])
    sample = window_start[g] + (i - s_row0[g]) * window_width[g] + (j - s_col0[g])
    nearest = np.full(window_start[-1], np.inf)
    np.minimum.at(nearest, sample, t)
    front = np.flatnonzero(t == nearest[sample])
    first = np.full(window_start[-1], np.iinfo(np.int64).max)
    np.minimum.at(first, sample[front], rank[pair[front]])
    front = front[rank[pair[front]] == first[sample[front]]]
    own = front[prims.owner[primitive[pair[front]]] == g[front]]
    pair, i, j, t, g = pair[own], i[own], j[own], t[own], g[own]
    hit_primitive = primitive[pair]
    s = samples[g]
    pixel = pixel_start[g] + (i // s - row0[g]) * (col1 - col0)[g] + j // s - col0[g]
    cosines = _shade(
        prims, hit_primitive, (j + 0.5) / s - width / 2, (i + 0.5) / s - height / 2, t, f
    )
    return Hits(
        shown,
        samples,
        row0,
        row1,
        col0,
        col1,
        pixel_start,
        pixel,
        cosines,
        prims.albedo[hit_primitive],
    )


def sample_boxes(
    bounds_px: np.ndarray, samples: np.ndarray, window: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sample rows [row0, row1) and columns [col0, col1) of each window (4, K: its sample rows
    and columns) whose sample centres lie in a primitive's image bounds (K, 4: u0, u1, v0, v1
    in pixels), the only samples that can hit it. Sample j is centred at (j + ½)/s − width/2."""
    row0, row1, col0, col1 = window
    offset = np.array([width, width, height, height]) / 2
    first = np.ceil((bounds_px + offset) * samples[:, None] - 0.5)  # first sample ≥ each bound
    return (
        np.clip(first[:, 2], row0, row1),
        np.clip(first[:, 3], row0, row1),
        np.clip(first[:, 0], col0, col1),
        np.clip(first[:, 1], col0, col1),
    )


def _stack(intruders, counts: np.ndarray, sun_world: np.ndarray) -> _Primitives:
    """The primitives of all intruders in their cameras' frames, as one stack."""
    shapes = [p for item in intruders for p in item[5]]
    owner = np.repeat(np.arange(len(intruders)), counts)
    rotation = np.array([p.rotation for p in shapes])  # primitive → body
    centre = np.array([p.centre for p in shapes])
    half = np.array([p.half_extents for p in shapes])
    albedo = np.array([p.albedo for p in shapes])
    is_box = np.array([p.kind == "box" for p in shapes])
    camera = np.array([item[1] for item in intruders])[owner]
    camera_to_world = np.array([item[2] for item in intruders])[owner]
    position = np.array([item[3] for item in intruders])[owner]
    body_to_world = np.array([item[4] for item in intruders])[owner]
    to_primitive = rotation.transpose(0, 2, 1) @ body_to_world.transpose(0, 2, 1)
    k = to_primitive @ camera_to_world
    offset = np.einsum("pji,pj->pi", body_to_world, camera - position) - centre
    origin = np.einsum("pji,pj->pi", rotation, offset)
    lights = np.stack([to_primitive @ sun_world, to_primitive[:, :, 2]], axis=1)

    # Image bounds: the projections of the corners of the primitive's box (an ellipsoid's
    # bounding box), which contain its image while all of them are in front of the camera.
    corners = half[:, None, :] * np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, 8).T
    seen = np.einsum("pji,pcj->ipc", k, corners - origin[:, None, :])  # camera frame (3, P, 8)
    reach = np.where(is_box, np.linalg.norm(half, axis=1), half.max(axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = seen[1] / seen[0], seen[2] / seen[0]
    bounds = np.stack([u.min(axis=1), u.max(axis=1), v.min(axis=1), v.max(axis=1)], axis=1)
    bounds = np.where((seen[0].min(axis=1) > 1e-3)[:, None], bounds, [-np.inf, np.inf] * 2)
    centre_x = -np.einsum("pj,pj->p", k[:, :, 0], origin)  # the centre's depth, camera frame
    return _Primitives(
        owner,
        half,
        albedo,
        is_box,
        k,
        origin,
        lights,
        bounds,
        centre_x + reach > 0.0,
        reach,
        np.linalg.norm(centre, axis=1),
    )


def _ellipsoids(prims: _Primitives, primitive, size, u, v, f: float) -> np.ndarray:
    """Ray–ellipsoid: in axes scaled so the ellipsoid is the unit sphere, the ray o + t·K r
    meets it where a t² − 2 b t + c = 0, with a = |K r|², b = −o·K r, c = |o|² − 1. The
    coefficients are per pair box (``primitive``, ``size`` samples each)."""
    index = primitive[: np.count_nonzero(~prims.is_box[primitive])]
    k = prims.k[index] / prims.half[index][:, :, None]
    o = prims.origin[index] / prims.half[index]
    m = k.transpose(0, 2, 1) @ k  # a = rᵀ M r
    w = -np.einsum("pji,pj->pi", k, o)  # b = w·r
    c = np.einsum("pi,pi->p", o, o) - 1.0
    terms = np.stack(
        [
            m[:, 0, 0] * f * f,
            2 * m[:, 0, 2] * f,
            m[:, 2, 2],
            2 * m[:, 0, 1] * f,
            m[:, 1, 1],
            2 * m[:, 1, 2],
            w[:, 0] * f,
            w[:, 2],
            w[:, 1],
            c,
        ],
    )
    m00, m02, m22, m01, m11, m12, w0, w2, w1, c = np.repeat(terms, size[: len(index)], axis=1)
    a = m00 + (m02 + m22 * v) * v
    a += (m01 + m11 * u) * u
    a += m12 * (v * u)
    b = w0 + w2 * v + w1 * u
    with np.errstate(invalid="ignore"):  # a miss has a negative discriminant: nan, then inf
        t = (b - np.sqrt(b * b - a * c)) / a
    return np.where(t > 0.0, t, np.inf)


def _boxes(prims: _Primitives, primitive, size, u, v, f: float) -> np.ndarray:
    """Ray–box slab test, slab by slab: the ray is inside the box between the latest slab
    entry and the earliest slab exit. (Rows of (3, M) arrays: reductions along a short last
    axis are slow in NumPy.)"""
    boxes = np.count_nonzero(prims.is_box[primitive])
    index, size = primitive[len(primitive) - boxes :], size[len(primitive) - boxes :]
    k, o, half = prims.k[index], prims.origin[index], prims.half[index]
    terms = np.concatenate(
        [k[:, :, 0].T * f, k[:, :, 2].T, k[:, :, 1].T, (-half - o).T, (half - o).T]
    )
    k0, k2, k1, low, high = np.repeat(terms, size, axis=1).reshape(5, 3, -1)
    t_in, t_out = np.full(len(u), -np.inf), np.full(len(u), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis in range(3):
            inverse = 1.0 / (k0[axis] + k2[axis] * v + k1[axis] * u)
            t1, t2 = low[axis] * inverse, high[axis] * inverse
            np.maximum(t_in, np.minimum(t1, t2), out=t_in)
            np.minimum(t_out, np.maximum(t1, t2), out=t_out)
    return np.where((t_in <= t_out) & (t_in > 0.0), t_in, np.inf)


def _shade(prims: _Primitives, hit, u, v, t, f: float) -> np.ndarray:
    """Cosines of the surface normal with the sun and with world down, (m, 2), at the hits
    on primitives ``hit`` through (u, v) at ray parameter t."""
    ray = np.stack([np.full(len(hit), f), u, v], axis=1) * t[:, None]  # camera to hit
    point = prims.origin[hit] + np.einsum("mij,mj->mi", prims.k[hit], ray)
    half = prims.half[hit]
    scaled = point / half  # on the unit sphere or the surface of the unit cube
    magnitude = np.abs(scaled)
    on_face = magnitude == magnitude.max(axis=1, keepdims=True)
    normal = np.where(
        prims.is_box[hit, None], np.where(on_face, np.sign(scaled), 0.0), scaled / half
    )
    cosines = np.einsum("mi,mki->mk", normal, prims.lights[hit])
    return cosines / np.linalg.norm(normal, axis=1, keepdims=True)
