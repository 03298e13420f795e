"""Compiled (numba) kernels behind :mod:`hrcsafe.geometry.capsules`: the implementation of its
formulas.

The closest points of two segments (Ericson, *Real-Time Collision Detection*, 2005, 5.1.9, in a
branch-free form: :func:`segment_params`) and of a point and a segment
(:func:`closest_on_segment`) are written once, as scalar helpers that every kernel that needs them
calls (LLVM inlines them): the elementwise kernels behind the broadcasting functions
(:func:`segment_pairs_kernel`, :func:`point_segment_kernel`), the all-pairs capsule kernels of
the control cycle (:func:`capsule_pairs_kernel`, :func:`min_pair_distance`) and the occlusion
tests (:func:`segments_hit_kernel`, :func:`line_of_sight_kernel`); the barrier kernels of
:mod:`hrcsafe.control._kernels` import :func:`segment_params` and :func:`clip01`.  The NumPy
reference forms of the same formulas live in the tests (``tests/geometry/capsule_reference.py``);
the kernels agree with them to rounding.  A vectorised NumPy form costs tens of microseconds for
a few dozen capsule pairs, almost all of it interpreter and NumPy call overhead; the loops below
do the same arithmetic in a fraction of a microsecond per pair.

Every kernel is compiled once for the argument types in its signature (float64 arrays of any
layout) and cached on disk (``cache=True``), so that importing the package does not recompile
and no kernel ever compiles inside a control cycle.  LLVM inlines the scalar helpers into the
kernels that call them.

:func:`line_of_sight_kernel` and :func:`transform_rows_kernel` serve the simulated cameras
(:mod:`hrcsafe.sim.cameras`): the occlusion test of a whole skeleton and the frame change
of its joints, one call per camera frame.
"""

from __future__ import annotations

import math

import numpy as np
from numba import boolean, float64, int64, types, void

from hrcsafe._jit import helper, kernel

#: Squared length [m^2] below which a segment is treated as a point (length < 1e-10 m).
ZERO_LENGTH_SQ = 1e-20
#: Squared sine of the angle between two segments below which they are treated as parallel.
PARALLEL_SIN_SQ = 1e-14
#: Axis distance [m] below which two closest points are treated as coincident (normal fallback).
COINCIDENT_DISTANCE = 1e-12

# read-only inputs of any layout (writeable arrays and views convert to them), writeable outputs
_R1 = types.Array(float64, 1, "A", readonly=True)
_R2 = types.Array(float64, 2, "A", readonly=True)
_RB1 = types.Array(boolean, 1, "A", readonly=True)
_F1 = float64[:]
_F2 = float64[:, :]
_F3 = float64[:, :, :]
_B2 = boolean[:, :]


@helper
def clip01(x: float) -> float:
    """``x`` clamped to [0, 1]; ``nan`` stays ``nan`` (as :func:`numpy.clip`)."""
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@helper
def segment_params(
    p0x: float,
    p0y: float,
    p0z: float,
    d1x: float,
    d1y: float,
    d1z: float,
    q0x: float,
    q0y: float,
    q0z: float,
    d2x: float,
    d2y: float,
    d2z: float,
) -> tuple[float, float]:
    """Parameters ``(s, t)`` in [0, 1] of the closest points of ``p0 + s d1`` and ``q0 + t d2``.

    Ericson 5.1.9, branch-free.  With ``r = p0 - q0``, ``a = d1.d1 + ZERO_LENGTH_SQ``,
    ``e = d2.d2 + ZERO_LENGTH_SQ``, ``b = d1.d2``, ``c = d1.r``, ``f = d2.r``:

    * ``s = clamp((b f - c e) / max(a e - b^2, PARALLEL_SIN_SQ a e))``, the clamped closest
      point of the two lines (for parallel lines some ``s`` in [0, 1], exactly 0 when ``p`` has
      zero length, because then ``b = c = 0``; any start works, the next two steps reach a
      minimiser from it);
    * ``t = clamp((b s + f) / e)``, the point of ``q`` closest to ``p(s)`` (0 for a zero-length
      ``q``, where ``b = f = 0``);
    * ``s = clamp((b t - c) / a)``, recomputed for the clamped ``t`` (Ericson does this only when
      ``t`` was clamped; elsewhere it gives the same ``s``; 0 for a zero-length ``p``).

    The case distinctions of Ericson (zero-length, parallel, collinear segments) are folded into
    these safe denominators and clamps; the shift of ``a`` and ``e`` by ``ZERO_LENGTH_SQ``
    changes the result by a relative 1e-20 / |d|^2, far below rounding for any physical segment.
    """
    rx = p0x - q0x
    ry = p0y - q0y
    rz = p0z - q0z
    a_ = d1x * d1x + d1y * d1y + d1z * d1z + ZERO_LENGTH_SQ
    e_ = d2x * d2x + d2y * d2y + d2z * d2z + ZERO_LENGTH_SQ
    b = d1x * d2x + d1y * d2y + d1z * d2z
    c = d1x * rx + d1y * ry + d1z * rz
    f = d2x * rx + d2y * ry + d2z * rz
    ae = a_ * e_
    denom = ae - b * b
    floor = PARALLEL_SIN_SQ * ae
    if denom < floor:
        denom = floor
    s = clip01((b * f - c * e_) / denom)
    t = clip01((b * s + f) / e_)
    s = clip01((b * t - c) / a_)
    return s, t


@helper
def closest_points(
    p0x: float,
    p0y: float,
    p0z: float,
    d1x: float,
    d1y: float,
    d1z: float,
    q0x: float,
    q0y: float,
    q0z: float,
    d2x: float,
    d2y: float,
    d2z: float,
) -> tuple[float, float, float, float, float, float, float, float]:
    """Closest points of the segments ``p0 + s d1`` and ``q0 + t d2``:
    ``(s, t, p0 + s d1, q0 + t d2)`` (:func:`segment_params`), the points as ``x, y, z``."""
    s, t = segment_params(p0x, p0y, p0z, d1x, d1y, d1z, q0x, q0y, q0z, d2x, d2y, d2z)
    px, py, pz = s * d1x + p0x, s * d1y + p0y, s * d1z + p0z
    qx, qy, qz = t * d2x + q0x, t * d2y + q0y, t * d2z + q0z
    return s, t, px, py, pz, qx, qy, qz


@helper
def segment_distance(
    p0x: float,
    p0y: float,
    p0z: float,
    d1x: float,
    d1y: float,
    d1z: float,
    q0x: float,
    q0y: float,
    q0z: float,
    d2x: float,
    d2y: float,
    d2z: float,
) -> float:
    """Distance [m] between the segments ``p0 + s d1`` and ``q0 + t d2``: ``|p - q|`` of
    :func:`closest_points`."""
    _, _, px, py, pz, qx, qy, qz = closest_points(
        p0x, p0y, p0z, d1x, d1y, d1z, q0x, q0y, q0z, d2x, d2y, d2z
    )
    dx, dy, dz = px - qx, py - qy, pz - qz
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@helper
def closest_on_segment(
    xx: float,
    xy: float,
    xz: float,
    ax: float,
    ay: float,
    az: float,
    dx: float,
    dy: float,
    dz: float,
) -> tuple[float, float, float, float]:
    """Closest point of the segment ``a + t d`` to the point ``x``: ``(t, a + t d)``.

    ``t = clamp((x - a).d / (d.d + ZERO_LENGTH_SQ))``; a zero-length segment has
    ``(x - a).d = 0`` exactly, hence ``t = 0`` (the point ``a``).
    """
    wx, wy, wz = xx - ax, xy - ay, xz - az
    e_ = dx * dx + dy * dy + dz * dz + ZERO_LENGTH_SQ
    t = clip01((wx * dx + wy * dy + wz * dz) / e_)
    return t, ax + t * dx, ay + t * dy, az + t * dz


@helper
def _unit_perpendicular(vx: float, vy: float, vz: float) -> tuple[float, float, float]:
    """A unit vector perpendicular to ``v`` (zero when ``v`` is zero): ``v x e_k`` normalised,
    ``k`` the axis of the smallest ``|v_k|`` (the first one on ties)."""
    ax, ay, az = abs(vx), abs(vy), abs(vz)
    if ax <= ay and ax <= az:  # v x e_x
        wx, wy, wz = 0.0, vz, -vy
    elif ay <= az:  # v x e_y
        wx, wy, wz = -vz, 0.0, vx
    else:  # v x e_z
        wx, wy, wz = vy, -vx, 0.0
    n = math.sqrt(wx * wx + wy * wy + wz * wz)
    if n > 0.0:
        return wx / n, wy / n, wz / n
    return wx, wy, wz


@helper
def fallback_normal(
    d1x: float, d1y: float, d1z: float, d2x: float, d2y: float, d2z: float
) -> tuple[float, float, float]:
    """Normal for coincident closest points of axes ``d1`` (robot) and ``d2`` (human).

    The unit common perpendicular ``d1 x d2`` where the axes cross; else a unit vector
    perpendicular to the robot axis, to the human axis if the robot capsule is a sphere, ``+z``
    if both are spheres (``capsules.CapsulePairs.normal``).
    """
    cx = d1y * d2z - d1z * d2y
    cy = d1z * d2x - d1x * d2z
    cz = d1x * d2y - d1y * d2x
    cn = math.sqrt(cx * cx + cy * cy + cz * cz)
    l1 = math.sqrt(d1x * d1x + d1y * d1y + d1z * d1z)
    l2 = math.sqrt(d2x * d2x + d2y * d2y + d2z * d2z)
    if cn > 1e-9 * l1 * l2:
        return cx / cn, cy / cn, cz / cn
    if l1 * l1 > ZERO_LENGTH_SQ:
        return _unit_perpendicular(d1x, d1y, d1z)
    if l2 * l2 > ZERO_LENGTH_SQ:
        return _unit_perpendicular(d2x, d2y, d2z)
    return 0.0, 0.0, 1.0


@kernel(void(_R2, _R2, _R2, _F1, _F2, _F1))
def point_segment_kernel(x, a, b, t_out, point_out, dist):
    """Closest point of segment ``a[k] -> b[k]`` to ``x[k]`` for each row ``k``
    (:func:`closest_on_segment`): parameter ``t_out[k]``, point ``point_out[k]`` and distance
    ``dist[k]`` [m]."""
    for k in range(x.shape[0]):
        xx, xy, xz = x[k, 0], x[k, 1], x[k, 2]
        ax, ay, az = a[k, 0], a[k, 1], a[k, 2]
        dx, dy, dz = b[k, 0] - ax, b[k, 1] - ay, b[k, 2] - az
        t, cx, cy, cz = closest_on_segment(xx, xy, xz, ax, ay, az, dx, dy, dz)
        ex, ey, ez = xx - cx, xy - cy, xz - cz
        t_out[k] = t
        point_out[k, 0], point_out[k, 1], point_out[k, 2] = cx, cy, cz
        dist[k] = math.sqrt(ex * ex + ey * ey + ez * ez)


@kernel(void(_R2, _R2, _R2, _R2, _F1, _F1, _F2, _F2, _F1))
def segment_pairs_kernel(p0, p1, q0, q1, s_out, t_out, p_out, q_out, dist):
    """Closest points of segments ``p0[k] -> p1[k]`` and ``q0[k] -> q1[k]`` for each row ``k``
    (:func:`closest_points`): parameters ``s_out[k]``, ``t_out[k]``, points ``p_out[k]``,
    ``q_out[k]`` and their distance ``dist[k]`` [m]."""
    for k in range(p0.shape[0]):
        p0x, p0y, p0z = p0[k, 0], p0[k, 1], p0[k, 2]
        d1x, d1y, d1z = p1[k, 0] - p0x, p1[k, 1] - p0y, p1[k, 2] - p0z
        q0x, q0y, q0z = q0[k, 0], q0[k, 1], q0[k, 2]
        d2x, d2y, d2z = q1[k, 0] - q0x, q1[k, 1] - q0y, q1[k, 2] - q0z
        s, t, px, py, pz, qx, qy, qz = closest_points(
            p0x, p0y, p0z, d1x, d1y, d1z, q0x, q0y, q0z, d2x, d2y, d2z
        )
        dx, dy, dz = px - qx, py - qy, pz - qz
        s_out[k] = s
        t_out[k] = t
        p_out[k, 0], p_out[k, 1], p_out[k, 2] = px, py, pz
        q_out[k, 0], q_out[k, 1], q_out[k, 2] = qx, qy, qz
        dist[k] = math.sqrt(dx * dx + dy * dy + dz * dz)


@kernel(boolean(_R2, _R2, _R1, _R2, _R2, _R1, _RB1, _F2, _F2, _F2, _F3, _F3, _F3))
def capsule_pairs_kernel(ra, rb, rr, ha, hb, hr, valid, dist, s_out, t_out, p_out, q_out, n_out):
    """All robot-human capsule pairs: distance, parameters, closest points and normals.

    Fills the ``(n, m)`` and ``(n, m, 3)`` outputs (``+inf`` / ``nan`` for invalid human
    capsules, whose inputs are never read).  Returns whether every computed distance is finite.
    """
    n = ra.shape[0]
    m = ha.shape[0]
    finite = True
    nan = math.nan
    for i in range(n):
        p0x, p0y, p0z = ra[i, 0], ra[i, 1], ra[i, 2]
        d1x, d1y, d1z = rb[i, 0] - p0x, rb[i, 1] - p0y, rb[i, 2] - p0z
        for j in range(m):
            if not valid[j]:
                dist[i, j] = math.inf
                s_out[i, j] = nan
                t_out[i, j] = nan
                for k in range(3):
                    p_out[i, j, k] = nan
                    q_out[i, j, k] = nan
                    n_out[i, j, k] = nan
                continue
            q0x, q0y, q0z = ha[j, 0], ha[j, 1], ha[j, 2]
            d2x, d2y, d2z = hb[j, 0] - q0x, hb[j, 1] - q0y, hb[j, 2] - q0z
            s, t, px, py, pz, qx, qy, qz = closest_points(
                p0x, p0y, p0z, d1x, d1y, d1z, q0x, q0y, q0z, d2x, d2y, d2z
            )
            dx, dy, dz = px - qx, py - qy, pz - qz
            axis = math.sqrt(dx * dx + dy * dy + dz * dz)
            d = axis - (rr[i] + hr[j])
            if not math.isfinite(d):
                finite = False
            dist[i, j] = d
            s_out[i, j] = s
            t_out[i, j] = t
            p_out[i, j, 0], p_out[i, j, 1], p_out[i, j, 2] = px, py, pz
            q_out[i, j, 0], q_out[i, j, 1], q_out[i, j, 2] = qx, qy, qz
            if axis > COINCIDENT_DISTANCE:
                nx, ny, nz = dx / axis, dy / axis, dz / axis
            else:
                nx, ny, nz = fallback_normal(d1x, d1y, d1z, d2x, d2y, d2z)
            n_out[i, j, 0], n_out[i, j, 1], n_out[i, j, 2] = nx, ny, nz
    return finite


@kernel(void(_R2, _R2, _R2, _R2, _R1, _B2))
def segments_hit_kernel(p0, p1, a, b, r, out):
    """``out[k, c]``: the axis distance of segment ``p0[k] -> p1[k]`` to capsule ``c`` is
    smaller than its radius ``r[c]``."""
    for k in range(p0.shape[0]):
        p0x, p0y, p0z = p0[k, 0], p0[k, 1], p0[k, 2]
        d1x, d1y, d1z = p1[k, 0] - p0x, p1[k, 1] - p0y, p1[k, 2] - p0z
        for c in range(a.shape[0]):
            q0x, q0y, q0z = a[c, 0], a[c, 1], a[c, 2]
            d2x, d2y, d2z = b[c, 0] - q0x, b[c, 1] - q0y, b[c, 2] - q0z
            axis = segment_distance(p0x, p0y, p0z, d1x, d1y, d1z, q0x, q0y, q0z, d2x, d2y, d2z)
            out[k, c] = axis < r[c]


@kernel(float64(_R2, _R2, _R1, _R2, _R2, _R1, _RB1, int64[:]))
def min_pair_distance(ra, rb, rr, ha, hb, hr, valid, which):
    """Smallest capsule-capsule distance [m] over all robot capsules and valid human capsules.

    ``which`` receives ``(robot capsule, human capsule)`` of the first minimum (``-1`` when no
    human capsule is valid, and the distance is ``+inf``); ``nan`` if a distance is ``nan``.
    """
    best = math.inf
    which[0] = -1
    which[1] = -1
    for i in range(ra.shape[0]):
        p0x, p0y, p0z = ra[i, 0], ra[i, 1], ra[i, 2]
        d1x, d1y, d1z = rb[i, 0] - p0x, rb[i, 1] - p0y, rb[i, 2] - p0z
        for j in range(ha.shape[0]):
            if not valid[j]:
                continue
            q0x, q0y, q0z = ha[j, 0], ha[j, 1], ha[j, 2]
            d2x, d2y, d2z = hb[j, 0] - q0x, hb[j, 1] - q0y, hb[j, 2] - q0z
            axis = segment_distance(p0x, p0y, p0z, d1x, d1y, d1z, q0x, q0y, q0z, d2x, d2y, d2z)
            d = axis - (rr[i] + hr[j])
            if math.isnan(d):
                which[0] = i
                which[1] = j
                return d
            if d < best or which[0] < 0:
                best = d
                which[0] = i
                which[1] = j
    return best


@kernel(
    void(
        types.Array(float64, 3, "A", readonly=True),
        types.Array(float64, 3, "A", readonly=True),
        _R1,
        types.Array(float64, 3, "A", readonly=True),
        types.Array(float64, 3, "A", readonly=True),
        _R1,
        types.Array(boolean, 2, "A", readonly=True),
        float64[:],
        int64[:, :],
    )
)
def min_pair_distance_batch(ra, rb, rr, ha, hb, hr, valid, dist, which):
    """:func:`min_pair_distance` for ``K`` instants at once: ``ra, rb`` (K, n, 3), ``ha, hb``
    (K, m, 3), ``valid`` (K, m); ``dist`` (K,) and ``which`` (K, 2) receive the results."""
    w = np.empty(2, dtype=np.int64)
    for k in range(ra.shape[0]):
        dist[k] = min_pair_distance(ra[k], rb[k], rr, ha[k], hb[k], hr, valid[k], w)
        which[k, 0] = w[0]
        which[k, 1] = w[1]


#: Margin [m] of the bounding-sphere pre-test of :func:`line_of_sight_kernel`: far above the
#: rounding error of the test, so that it only skips pairs the exact test would not count.
BOUNDING_MARGIN = 1e-9


@kernel(
    int64(
        _R1,
        _R2,
        _RB1,
        types.Array(int64, 1, "A", readonly=True),
        types.Array(int64, 1, "A", readonly=True),
        _R1,
        types.Array(boolean, 2, "A", readonly=True),
        _R2,
        _R2,
        _R1,
        boolean[:],
    )
)
def line_of_sight_kernel(origin, points, valid, proximal, distal, radius, own, ra, rb, rr, out):
    """Line-of-sight visibility of the valid joints of a skeleton from ``origin``.

    ``out[j]`` is ``True`` when joint ``j`` is valid and the segment ``origin -> points[j]``
    passes through no capsule that can hide it: a body capsule ``c`` (axis
    ``points[proximal[c]] -> points[distal[c]]``, radius ``radius[c]``, both end joints valid)
    with ``own[j, c]`` false, or a robot capsule ``(ra, rb, rr)``; a capsule that contains the
    joint (surface distance <= 0, from :func:`closest_on_segment`) never hides it.  A hit is an
    axis distance strictly smaller than the radius (:func:`segment_distance`, as in
    :func:`segments_hit_kernel`: bit-identical decisions); pairs whose segment stays
    :data:`BOUNDING_MARGIN` clear of the capsule's bounding sphere are skipped without it.

    Returns the number of visible joints, or ``-1`` if a value read was invalid (a non-finite
    origin, valid joint position or robot capsule, a radius that is not finite and >= 0); the
    visibility is meaningless then.
    """
    n_body = radius.shape[0]
    n_all = n_body + rr.shape[0]
    ok = True
    p0x, p0y, p0z = origin[0], origin[1], origin[2]
    if not (math.isfinite(p0x) and math.isfinite(p0y) and math.isfinite(p0z)):
        ok = False
    for j in range(points.shape[0]):
        if valid[j]:
            for i in range(3):
                if not math.isfinite(points[j, i]):
                    ok = False
    # the capsules that can hide a joint: axis start, axis vector, radius; bounding sphere
    # (centre relative to the origin, radius plus margin)
    active = np.zeros(n_all, dtype=np.bool_)
    cap = np.empty((n_all, 7))
    sph = np.empty((n_all, 4))
    for c in range(n_all):
        if c < n_body:
            ia = proximal[c]
            ib = distal[c]
            rc = radius[c]
            if not (rc >= 0.0 and math.isfinite(rc)):
                ok = False
            if not (valid[ia] and valid[ib]):
                continue
            q0x, q0y, q0z = points[ia, 0], points[ia, 1], points[ia, 2]
            q1x, q1y, q1z = points[ib, 0], points[ib, 1], points[ib, 2]
        else:
            k = c - n_body
            q0x, q0y, q0z = ra[k, 0], ra[k, 1], ra[k, 2]
            q1x, q1y, q1z = rb[k, 0], rb[k, 1], rb[k, 2]
            rc = rr[k]
            if not (rc >= 0.0 and math.isfinite(rc)):
                ok = False
            for i in range(3):
                if not (math.isfinite(ra[k, i]) and math.isfinite(rb[k, i])):
                    ok = False
        active[c] = True
        d2x, d2y, d2z = q1x - q0x, q1y - q0y, q1z - q0z
        cap[c, 0], cap[c, 1], cap[c, 2] = q0x, q0y, q0z
        cap[c, 3], cap[c, 4], cap[c, 5] = d2x, d2y, d2z
        cap[c, 6] = rc
        sph[c, 0] = q0x + 0.5 * d2x - p0x
        sph[c, 1] = q0y + 0.5 * d2y - p0y
        sph[c, 2] = q0z + 0.5 * d2z - p0z
        sph[c, 3] = 0.5 * math.sqrt(d2x * d2x + d2y * d2y + d2z * d2z) + rc + BOUNDING_MARGIN
    if not ok:
        return -1
    n_visible = 0
    for j in range(points.shape[0]):
        out[j] = False
        if not valid[j]:
            continue
        xx, xy, xz = points[j, 0], points[j, 1], points[j, 2]
        d1x, d1y, d1z = xx - p0x, xy - p0y, xz - p0z
        inv1 = 1.0 / (d1x * d1x + d1y * d1y + d1z * d1z + ZERO_LENGTH_SQ)
        seen = True
        for c in range(n_all):
            if not active[c] or (c < n_body and own[j, c]):
                continue
            # pre-test: distance of the sphere centre to the segment, against the sphere radius
            mx, my, mz = sph[c, 0], sph[c, 1], sph[c, 2]
            u = clip01((mx * d1x + my * d1y + mz * d1z) * inv1)
            ex, ey, ez = mx - u * d1x, my - u * d1y, mz - u * d1z
            if ex * ex + ey * ey + ez * ez > sph[c, 3] * sph[c, 3]:
                continue
            q0x, q0y, q0z = cap[c, 0], cap[c, 1], cap[c, 2]
            d2x, d2y, d2z = cap[c, 3], cap[c, 4], cap[c, 5]
            rc = cap[c, 6]
            axis = segment_distance(p0x, p0y, p0z, d1x, d1y, d1z, q0x, q0y, q0z, d2x, d2y, d2z)
            if not axis < rc:
                continue
            # the segment passes through the capsule: it hides the joint unless it contains it
            _, cx, cy, cz = closest_on_segment(xx, xy, xz, q0x, q0y, q0z, d2x, d2y, d2z)
            ex, ey, ez = xx - cx, xy - cy, xz - cz
            if math.sqrt(ex * ex + ey * ey + ez * ez) - rc <= 0.0:
                continue
            seen = False
            break
        out[j] = seen
        if seen:
            n_visible += 1
    return n_visible


@kernel(void(_R2, _R2, _RB1, _R2, _R1, _R1, _R2, _R2, _F2, _F2))
def transform_rows_kernel(points, quats, mask, rot, trans, quat, dp, dq, p_out, q_out):
    """Points and orientations of the rows in ``mask`` in another frame, perturbed.

    ``p_out[j] = rot @ points[j] + trans + dp[j]`` and ``q_out[j]`` the normalised
    ``quat ⊗ quats[j] + dq[j]`` (Hamilton product, as :func:`transforms.quat_multiply`; ``quat``
    the quaternion of ``rot``) where ``mask[j]``; ``nan`` and the identity ``(1, 0, 0, 0)``
    elsewhere (rows whose inputs are never read).
    """
    aw, ax, ay, az = quat[0], quat[1], quat[2], quat[3]
    for j in range(points.shape[0]):
        if not mask[j]:
            for i in range(3):
                p_out[j, i] = math.nan
            q_out[j, 0] = 1.0
            q_out[j, 1] = 0.0
            q_out[j, 2] = 0.0
            q_out[j, 3] = 0.0
            continue
        x, y, z = points[j, 0], points[j, 1], points[j, 2]
        for i in range(3):
            p_out[j, i] = rot[i, 0] * x + rot[i, 1] * y + rot[i, 2] * z + trans[i] + dp[j, i]
        bw, bx, by, bz = quats[j, 0], quats[j, 1], quats[j, 2], quats[j, 3]
        qw = aw * bw - ax * bx - ay * by - az * bz + dq[j, 0]
        qx = aw * bx + ax * bw + ay * bz - az * by + dq[j, 1]
        qy = aw * by - ax * bz + ay * bw + az * bx + dq[j, 2]
        qz = aw * bz + ax * by - ay * bx + az * bw + dq[j, 3]
        n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        q_out[j, 0] = qw / n
        q_out[j, 1] = qx / n
        q_out[j, 2] = qy / n
        q_out[j, 3] = qz / n
