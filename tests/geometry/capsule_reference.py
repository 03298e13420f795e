"""NumPy reference forms of the capsule formulas, for the tests.

The package implements each formula once, in compiled kernels (``hrcsafe.geometry._kernels``,
called by ``hrcsafe.geometry.capsules``).  These are the same formulas written plainly with
NumPy, vectorised over leading dimensions: the tests check them against independent references
(dense sampling, golden-section search) and the kernels against them (to about 1e-9; the dot
products here are summed in index order, as the kernels sum them, so that the two round alike).

Closest points of two segments (Ericson, *Real-Time Collision Detection*, 2005, 5.1.9)
--------------------------------------------------------------------------------------
Segments ``p(s) = p0 + s d1`` and ``q(t) = q0 + t d2``, ``s, t`` in [0, 1].  With
``r = p0 - q0``, ``a = d1.d1``, ``e = d2.d2``, ``b = d1.d2``, ``c = d1.r``, ``f = d2.r``, the
squared distance ``|r + s d1 - t d2|^2`` is minimised by

.. math::

    s = \\operatorname{clamp}\\frac{b f - c e}{a e - b^2}, \\qquad
    t = \\operatorname{clamp}\\frac{b s + f}{e}, \\qquad
    s = \\operatorname{clamp}\\frac{b t - c}{a}

(Ericson recomputes ``s`` only when ``t`` was clamped; elsewhere the last step gives the same
``s``).  The degenerate cases are folded into safe denominators instead of branches:
``a`` and ``e`` are shifted by ``ZERO_LENGTH_SQ`` (a zero-length segment has ``b = c = 0`` or
``b = f = 0``, hence parameter 0), and ``a e - b^2`` is floored at ``PARALLEL_SIN_SQ a e``
(parallel segments: some ``s`` in [0, 1], from which the next two steps reach a minimiser).

Closest point of a segment ``a -> b`` to a point ``x``
------------------------------------------------------
.. math::

    t = \\operatorname{clamp}\\frac{(x - a)\\cdot(b - a)}{\\lVert b - a\\rVert^2
        + \\mathrm{ZERO\\_LENGTH\\_SQ}}, \\qquad p = a + t\\,(b - a).
"""

from __future__ import annotations

import numpy as np

from hrcsafe.geometry._kernels import COINCIDENT_DISTANCE, PARALLEL_SIN_SQ, ZERO_LENGTH_SQ
from hrcsafe.geometry.transforms import cross


def vecdot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Row-wise dot product over the last axis (broadcasting), summed in index order."""
    return x[..., 0] * y[..., 0] + x[..., 1] * y[..., 1] + x[..., 2] * y[..., 2]


def solve_st(
    a_: np.ndarray, e_: np.ndarray, b: np.ndarray, c: np.ndarray, f: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Segment parameters ``(s, t)`` of the closest points, Ericson 5.1.9, branch-free.

    ``a_ = d1.d1 + ZERO_LENGTH_SQ``, ``e_ = d2.d2 + ZERO_LENGTH_SQ``, ``b = d1.d2``,
    ``c = d1.r``, ``f = d2.r`` (broadcastable; module docstring).
    """
    ae = a_ * e_
    denom = np.maximum(ae - b * b, PARALLEL_SIN_SQ * ae)
    s = ((b * f - c * e_) / denom).clip(0.0, 1.0)
    t = ((b * s + f) / e_).clip(0.0, 1.0)
    s = ((b * t - c) / a_).clip(0.0, 1.0)
    return s, t


def closest_points_segment_segment(
    p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closest points of segments ``p0 -> p1`` and ``q0 -> q1`` (broadcasting ``(..., 3)``):
    ``s, t`` (...,), ``p, q`` (..., 3) and the distance ``|p - q|`` (...,)."""
    p0, p1, q0, q1 = (np.asarray(v, dtype=float) for v in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    s, t = solve_st(
        vecdot(d1, d1) + ZERO_LENGTH_SQ,
        vecdot(d2, d2) + ZERO_LENGTH_SQ,
        vecdot(d1, d2),
        vecdot(d1, r),
        vecdot(d2, r),
    )
    s, t = np.asarray(s), np.asarray(t)
    p = p0 + s[..., None] * d1
    q = q0 + t[..., None] * d2
    diff = p - q
    return s, t, p, q, np.sqrt(vecdot(diff, diff))


def closest_point_on_segment(
    x: np.ndarray, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest point of segment ``a -> b`` to ``x`` (broadcasting ``(..., 3)``): ``t`` (...,),
    the point (..., 3) and its distance to ``x`` (...,)."""
    x, a, b = (np.asarray(v, dtype=float) for v in (x, a, b))
    d = b - a
    t = np.asarray(vecdot(x - a, d) / (vecdot(d, d) + ZERO_LENGTH_SQ)).clip(0.0, 1.0)
    point = a + t[..., None] * d
    diff = x - point
    return t, point, np.sqrt(vecdot(diff, diff))


def pair_core(
    p0: np.ndarray, d1: np.ndarray, q0: np.ndarray, d2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All-pairs closest points of segments ``p0 + s d1`` (n) and ``q0 + t d2`` (m).

    Returns ``s, t`` (n, m), ``p, q, diff = p - q`` (n, m, 3) and the axis distance (n, m).
    """
    a_ = (vecdot(d1, d1) + ZERO_LENGTH_SQ)[:, None]
    e_ = vecdot(d2, d2) + ZERO_LENGTH_SQ
    r = p0[:, None, :] - q0
    s, t = solve_st(a_, e_, vecdot(d1[:, None, :], d2), vecdot(d1[:, None, :], r), vecdot(r, d2))
    p = s[..., None] * d1[:, None, :] + p0[:, None, :]
    q = t[..., None] * d2 + q0
    diff = p - q
    return s, t, p, q, diff, np.sqrt(vecdot(diff, diff))


def unit_perpendicular(v: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each ``v`` (..., 3): ``v x e_k`` normalised, ``k`` the
    axis of the smallest ``|v_k|`` (the first on ties); zero where ``v`` is zero."""
    k = np.argmin(np.abs(v), axis=-1)
    w = cross(v, np.eye(3)[k])
    n = np.sqrt(vecdot(w, w))[..., None]
    return w / np.where(n > 0.0, n, 1.0)


def fallback_normals(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Normals (n, m, 3) for coincident closest points of robot axes d1 (n, 3) and human axes
    d2 (m, 3): the unit common perpendicular ``d1 x d2`` where the axes cross, else a unit
    vector perpendicular to the robot axis, to the human axis if the robot capsule is a sphere,
    ``+z`` if both are spheres."""
    common = cross(d1[:, None, :], d2[None, :, :])
    cn = np.sqrt(vecdot(common, common))
    l1 = np.sqrt(vecdot(d1, d1))
    l2 = np.sqrt(vecdot(d2, d2))
    crossing = cn > 1e-9 * l1[:, None] * l2[None, :]
    fb = np.where(
        (l1 * l1 > ZERO_LENGTH_SQ)[:, None, None],
        unit_perpendicular(d1)[:, None, :],
        np.where(
            (l2 * l2 > ZERO_LENGTH_SQ)[None, :, None],
            unit_perpendicular(d2)[None, :, :],
            np.array([0.0, 0.0, 1.0]),
        ),
    )
    return np.where(crossing[:, :, None], common / np.where(crossing, cn, 1.0)[:, :, None], fb)


def capsule_pairs(
    ra: np.ndarray,
    rb: np.ndarray,
    rr: np.ndarray,
    ha: np.ndarray,
    hb: np.ndarray,
    hr: np.ndarray,
    valid: np.ndarray | None = None,
) -> tuple[np.ndarray, ...]:
    """``capsule_pair_distances``: distance, s, t (n, m), p_robot, p_human, normal (n, m, 3).

    Surface distance = axis distance minus both radii; the normal is ``(p - q) / |p - q|``, or
    :func:`fallback_normals` where the axis points coincide (``<= COINCIDENT_DISTANCE``).  Pairs
    with an invalid human capsule: distance ``+inf``, ``nan`` elsewhere.
    """
    valid = np.ones(len(ha), dtype=bool) if valid is None else np.asarray(valid)
    off = ~valid
    ha = np.where(off[:, None], 0.0, ha)
    hb = np.where(off[:, None], 0.0, hb)
    hr = np.where(off, 0.0, hr)
    d1, d2 = rb - ra, hb - ha
    s, t, p, q, diff, axis = pair_core(ra, d1, ha, d2)
    dist = axis - (rr[:, None] + hr)
    co = axis <= COINCIDENT_DISTANCE
    normal = np.where(
        co[..., None], fallback_normals(d1, d2), diff / np.where(co, 1.0, axis)[..., None]
    )
    for arr in (s, t, p, q, normal):
        arr[:, off] = np.nan
    dist[:, off] = np.inf
    return dist, s, t, p, q, normal


def segment_hits(
    p0: np.ndarray, p1: np.ndarray, a: np.ndarray, b: np.ndarray, r: np.ndarray
) -> np.ndarray:
    """``segment_hits_capsules``: the axis distance of segment ``k`` (``p0`` (3,) or (k, 3) ->
    ``p1`` (k, 3)) to capsule ``c`` is strictly smaller than its radius ``r[c]``: (k, c)."""
    p0 = np.broadcast_to(np.asarray(p0, dtype=float), np.shape(p1))
    return pair_core(p0, p1 - p0, a, b - a)[5] < np.asarray(r)[None, :]


def min_capsule_distances(
    ra: np.ndarray,
    rb: np.ndarray,
    rr: np.ndarray,
    ha: np.ndarray,
    hb: np.ndarray,
    hr: np.ndarray,
    valid: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``min_capsule_distances``: per instant (K) the smallest pair distance of
    :func:`capsule_pairs` and its pair (the first on ties; ``+inf`` and ``-1`` without a
    valid human capsule)."""
    K = len(ra)
    dist, ri, hj = np.full(K, np.inf), np.full(K, -1), np.full(K, -1)
    for k in range(K):  # the reference may loop over instants
        d = capsule_pairs(ra[k], rb[k], rr, ha[k], hb[k], hr, valid[k])[0]
        if valid[k].any() and d.size:
            i, j = np.unravel_index(int(np.argmin(d)), d.shape)
            dist[k], ri[k], hj[k] = d[i, j], i, j
    return dist, ri, hj
