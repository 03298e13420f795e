"""Closest points between points, segments and capsules, vectorised over leading dimensions.

Robot links and human limbs are modelled as capsules (sphere-swept segments): the set of points
within radius ``r`` [m] of the axis segment ``a -> b``.  The distance between two capsules is the
distance between their axis segments minus both radii, so everything reduces to the closest
points of two segments (Ericson, *Real-Time Collision Detection*, 2005, section 5.1.9).

Segments are parametrised as :math:`p(s) = p_0 + s\\,(p_1 - p_0)`, :math:`s \\in [0, 1]`.  The
degenerate cases (zero-length segments, parallel, collinear and overlapping segments) are handled
exactly and without per-element Python branches: Ericson's case distinctions are folded into
safe denominators and clamps that give the right answer in every case (see :func:`_solve_st`
and ``docs/geometry.md``).

:func:`capsule_pair_distances` runs every control cycle, :func:`segment_hits_capsules` on every
line-of-sight query (the simulated cameras use the fused ``line_of_sight_kernel``): their pair
loops are compiled kernels (:mod:`hrcsafe.geometry._kernels`, the same formulas per pair; about
3 us for 6 x 12 capsules instead of 40 us of NumPy calls), and the
values are validated once, on the result.  The broadcasting functions
(:func:`closest_point_on_segment`, :func:`closest_points_segment_segment`) stay in NumPy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.errors import GeometryError
from hrcsafe.geometry import _kernels
from hrcsafe.geometry._kernels import (
    capsule_pairs_kernel,
    min_pair_distance_batch,
    segments_hit_kernel,
)
from hrcsafe.geometry.transforms import cross

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "CapsulePairs",
    "PointSegment",
    "SegmentPair",
    "capsule_pair_distances",
    "closest_point_on_segment",
    "closest_points_segment_segment",
    "min_capsule_distances",
    "point_capsule_distance",
    "segment_hits_capsules",
]

# (defined with the kernels, which use them too)
#: Squared length [m^2] below which a segment is treated as a point (length < 1e-10 m).
ZERO_LENGTH_SQ = _kernels.ZERO_LENGTH_SQ
#: Squared sine of the angle between two segments below which they are treated as parallel.
PARALLEL_SIN_SQ = _kernels.PARALLEL_SIN_SQ
#: Axis distance [m] below which two closest points are treated as coincident (normal fallback).
COINCIDENT_DISTANCE = _kernels.COINCIDENT_DISTANCE


class PointSegment(NamedTuple):
    """Closest point of a segment to a point.

    Attributes
    ----------
    t : FloatArray, shape (...,)
        Segment parameter in [0, 1] of the closest point.
    point : FloatArray, shape (..., 3)
        The closest point [m] on the segment.
    distance : FloatArray, shape (...,)
        Euclidean distance [m] from the query point to ``point``.
    """

    t: FloatArray
    point: FloatArray
    distance: FloatArray


class SegmentPair(NamedTuple):
    """Closest points of two segments ``p0 -> p1`` and ``q0 -> q1``.

    Attributes
    ----------
    s : FloatArray, shape (...,)
        Parameter in [0, 1] of the closest point on segment ``p``.
    t : FloatArray, shape (...,)
        Parameter in [0, 1] of the closest point on segment ``q``.
    p : FloatArray, shape (..., 3)
        Closest point [m] on segment ``p``: ``p0 + s (p1 - p0)``.
    q : FloatArray, shape (..., 3)
        Closest point [m] on segment ``q``: ``q0 + t (q1 - q0)``.
    distance : FloatArray, shape (...,)
        ``|p - q|`` [m], the distance between the two segments.
    """

    s: FloatArray
    t: FloatArray
    p: FloatArray
    q: FloatArray
    distance: FloatArray


class CapsulePairs(NamedTuple):
    """Distances between every robot capsule and every human capsule.

    Attributes
    ----------
    distance : FloatArray, shape (n, m)
        Surface-to-surface distance [m]: axis distance minus both radii, negative when the
        capsules interpenetrate, ``+inf`` for pairs with an invalid human capsule.
    s : FloatArray, shape (n, m)
        Parameter in [0, 1] of the closest point on the robot capsule axis.
    t : FloatArray, shape (n, m)
        Parameter in [0, 1] of the closest point on the human capsule axis.
    p_robot : FloatArray, shape (n, m, 3)
        Closest point [m] on the robot capsule axis.
    p_human : FloatArray, shape (n, m, 3)
        Closest point [m] on the human capsule axis.
    normal : FloatArray, shape (n, m, 3)
        Unit vector from ``p_human`` to ``p_robot``: the direction in which moving the robot point
        increases the distance.  Where the two axis points coincide (intersecting axes) it is the
        unit common perpendicular of the two axes, or, for parallel axes, a unit vector
        perpendicular to the robot axis (to the human axis if the robot capsule is a sphere;
        ``+z`` if both are spheres).

    For pairs with an invalid human capsule every field except ``distance`` is ``nan``.
    """

    distance: FloatArray
    s: FloatArray
    t: FloatArray
    p_robot: FloatArray
    p_human: FloatArray
    normal: FloatArray


# --------------------------------------------------------------------------------------------
# validation helpers (where data enter)
# --------------------------------------------------------------------------------------------


def _points(name: str, x: ArrayLike, ndim: int | None = None) -> FloatArray:
    """``x`` as a float array of 3-vectors, finite; ``ndim`` fixes the number of dimensions."""
    arr = np.asarray(x, dtype=float)
    if arr.shape[-1:] != (3,) or (ndim is not None and arr.ndim != ndim):
        want = "(..., 3)" if ndim is None else ("(3,)" if ndim == 1 else "(k, 3)")
        raise GeometryError(f"{name} must be an array of 3-vectors {want} [m], got {arr.shape}")
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr).all(axis=-1))
        raise GeometryError(
            f"{name} has non-finite coordinates at index {bad[:5].tolist()}: all must be finite"
        )
    return arr


def _radii(name: str, r: ArrayLike, n: int | None = None) -> FloatArray:
    """Radii [m] as a float array, finite and non-negative; ``n`` fixes the shape to ``(n,)``."""
    arr = np.asarray(r, dtype=float)
    if n is not None and arr.shape != (n,):
        raise GeometryError(
            f"{name} must have shape ({n},) (one radius per capsule), got {arr.shape}"
        )
    if not (arr >= 0.0).all() or not np.isfinite(arr).all():
        raise GeometryError(f"{name} must be finite and >= 0 [m], got {arr.tolist()}")
    return arr


def _same_count(names: str, a: FloatArray, b: FloatArray) -> None:
    if a.shape != b.shape:
        raise GeometryError(
            f"{names} must have the same shape (one start and one end per segment), "
            f"got {a.shape} and {b.shape}"
        )


# --------------------------------------------------------------------------------------------
# kernels
# --------------------------------------------------------------------------------------------


def _vecdot_einsum(x: FloatArray, y: FloatArray) -> FloatArray:
    return np.einsum("...k,...k->...", x, y)


#: Row-wise dot product over the last axis (the ``np.vecdot`` ufunc of NumPy >= 2, which costs a
#: third of ``einsum`` on small arrays).
_vecdot: Callable[[FloatArray, FloatArray], FloatArray] = getattr(np, "vecdot", _vecdot_einsum)


def _solve_st(
    a_: FloatArray, e_: FloatArray, b: FloatArray, c: FloatArray, f: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Segment parameters ``(s, t)`` of the closest points, Ericson 5.1.9, branch-free.

    With ``d1 = p1 - p0``, ``d2 = q1 - q0``, ``r = p0 - q0``: ``a_ = d1.d1 + ZERO_LENGTH_SQ``,
    ``e_ = d2.d2 + ZERO_LENGTH_SQ``, ``b = d1.d2``, ``c = d1.r``, ``f = d2.r`` (broadcastable).

    Ericson's branches are folded into safe denominators, so that no per-case selection is
    needed (the shift of ``a`` and ``e`` by ``ZERO_LENGTH_SQ`` changes the result by a relative
    1e-20 / |d|^2, far below rounding for any physical segment):

    * ``s`` is the clamped closest point of the two lines.  For parallel lines the denominator
      ``a e - b^2`` is floored at ``PARALLEL_SIN_SQ a e``, which gives some ``s`` in [0, 1]
      (exactly 0 when ``p`` has zero length, because then ``b = c = 0``); for parallel segments
      any start works, because the next two steps reach a minimiser from it.
    * ``t = clamp((b s + f) / e)``, the point of ``q`` closest to ``p(s)``; a zero-length ``q``
      has ``b = f = 0``, hence ``t = 0``.
    * ``s = clamp((b t - c) / a)``, recomputed for the clamped ``t`` (Ericson does this only
      when ``t`` was clamped; elsewhere it gives the same ``s``).  A zero-length ``p`` gives 0.
    """
    ae = a_ * e_
    denom = np.maximum(ae - b * b, PARALLEL_SIN_SQ * ae)
    s = ((b * f - c * e_) / denom).clip(0.0, 1.0)
    t = ((b * s + f) / e_).clip(0.0, 1.0)
    s = ((b * t - c) / a_).clip(0.0, 1.0)
    return s, t


def _pair_core(
    p0: FloatArray, d1: FloatArray, q0: FloatArray, d2: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """All-pairs closest points of segments ``p0 + s d1`` (n) and ``q0 + t d2`` (m).

    Returns ``s, t`` (n, m), ``p, q, diff = p - q`` (n, m, 3) and the axis distance (n, m).
    """
    a_ = (_vecdot(d1, d1) + ZERO_LENGTH_SQ)[:, None]
    e_ = _vecdot(d2, d2) + ZERO_LENGTH_SQ
    r = p0[:, None, :] - q0
    s, t = _solve_st(a_, e_, d1 @ d2.T, _vecdot(d1[:, None, :], r), _vecdot(r, d2))
    p = s[..., None] * d1[:, None, :]
    p += p0[:, None, :]
    q = t[..., None] * d2
    q += q0
    diff = p - q
    return s, t, p, q, diff, np.sqrt(_vecdot(diff, diff))


def _unit_perpendicular(v: FloatArray) -> FloatArray:
    """A unit vector perpendicular to each ``v`` (..., 3); zero where ``v`` is zero."""
    k = np.argmin(np.abs(v), axis=-1)
    w = cross(v, np.eye(3)[k])
    n = np.sqrt(_vecdot(w, w))[..., None]
    return w / np.where(n > 0.0, n, 1.0)


def _fallback_normals(d1: FloatArray, d2: FloatArray) -> FloatArray:
    """Normals (n, m, 3) for coincident closest points of robot axes d1 and human axes d2."""
    common = cross(d1[:, None, :], d2[None, :, :])
    cn = np.sqrt(_vecdot(common, common))
    l1 = np.sqrt(_vecdot(d1, d1))
    l2 = np.sqrt(_vecdot(d2, d2))
    crossing = cn > 1e-9 * l1[:, None] * l2[None, :]
    fb = np.where(
        (l1 * l1 > ZERO_LENGTH_SQ)[:, None, None],
        _unit_perpendicular(d1)[:, None, :],
        np.where(
            (l2 * l2 > ZERO_LENGTH_SQ)[None, :, None],
            _unit_perpendicular(d2)[None, :, :],
            np.array([0.0, 0.0, 1.0]),
        ),
    )
    return np.where(crossing[:, :, None], common / np.where(crossing, cn, 1.0)[:, :, None], fb)


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------


def closest_point_on_segment(x: ArrayLike, a: ArrayLike, b: ArrayLike) -> PointSegment:
    """Closest point of the segment ``a -> b`` to the point ``x`` (broadcasting).

    .. math::

        t^\\star = \\operatorname{clamp}_{[0,1]}
            \\frac{(x - a)\\cdot(b - a)}{\\lVert b - a \\rVert^2}, \\qquad
        p^\\star = a + t^\\star (b - a)

    A zero-length segment (``a == b``) is the point ``a`` (``t = 0``); the squared length in the
    denominator is shifted by ``ZERO_LENGTH_SQ`` [m^2] to allow it.

    Parameters
    ----------
    x : ArrayLike, shape (..., 3)
        Query point(s) [m].
    a, b : ArrayLike, shape (..., 3)
        Segment start and end [m]; all three broadcast against each other.

    Returns
    -------
    PointSegment
        ``t`` (...,), ``point`` (..., 3) [m], ``distance`` (...,) [m].

    Raises
    ------
    GeometryError
        If an input is not an array of 3-vectors, has non-finite values, or the shapes do not
        broadcast.
    """
    xa = _points("x", x)
    aa = _points("a", a)
    ba = _points("b", b)
    try:
        d = ba - aa
        w = xa - aa
    except ValueError as exc:
        raise GeometryError(
            f"x, a, b must broadcast, got {xa.shape}, {aa.shape}, {ba.shape}"
        ) from exc
    # a zero-length segment has w.d == 0 exactly, hence t == 0
    t = np.asarray(_vecdot(w, d) / (_vecdot(d, d) + ZERO_LENGTH_SQ)).clip(0.0, 1.0)
    point = aa + t[..., None] * d
    diff = xa - point
    dist = np.sqrt(_vecdot(diff, diff))
    return PointSegment(t=t, point=point, distance=dist)


def closest_points_segment_segment(
    p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike
) -> SegmentPair:
    """Closest points of the segments ``p0 -> p1`` and ``q0 -> q1`` (broadcasting).

    Minimises :math:`\\lVert p_0 + s\\,d_1 - q_0 - t\\,d_2 \\rVert^2` over
    :math:`(s, t) \\in [0, 1]^2` with Ericson's algorithm (5.1.9).  With :math:`d_1 = p_1 - p_0`,
    :math:`d_2 = q_1 - q_0`, :math:`r = p_0 - q_0`, :math:`a = d_1\\cdot d_1`,
    :math:`e = d_2\\cdot d_2`, :math:`b = d_1\\cdot d_2`, :math:`c = d_1\\cdot r`,
    :math:`f = d_2\\cdot r`:

    .. math::

        s = \\operatorname{clamp}\\frac{b f - c e}{a e - b^2}, \\qquad
        t = \\frac{b s + f}{e},

    then, if :math:`t \\notin [0, 1]`, :math:`t` is clamped and
    :math:`s = \\operatorname{clamp}\\,(b t - c)/a` recomputed.  For parallel segments
    (:math:`a e - b^2 \\le 10^{-14} a e`) any start :math:`s` leads to a minimiser; a zero-length
    segment is a point (parameter 0).  All cases are exact: the returned points lie on the
    segments and achieve the minimum distance (for parallel overlapping segments the minimiser is
    not unique; one of them is returned).

    Parameters
    ----------
    p0, p1 : ArrayLike, shape (..., 3)
        Start and end [m] of the first segment(s).
    q0, q1 : ArrayLike, shape (..., 3)
        Start and end [m] of the second segment(s); all four broadcast against each other.

    Returns
    -------
    SegmentPair
        ``s``, ``t`` (...,), ``p``, ``q`` (..., 3) [m], ``distance`` (...,) [m].

    Raises
    ------
    GeometryError
        If an input is not an array of 3-vectors, has non-finite values, or the shapes do not
        broadcast.
    """
    p0a = _points("p0", p0)
    p1a = _points("p1", p1)
    q0a = _points("q0", q0)
    q1a = _points("q1", q1)
    try:
        d1 = p1a - p0a
        d2 = q1a - q0a
        r = p0a - q0a
        np.broadcast_shapes(d1.shape, d2.shape)
    except ValueError as exc:
        raise GeometryError(
            f"p0, p1, q0, q1 must broadcast, got {p0a.shape}, {p1a.shape}, {q0a.shape}, {q1a.shape}"
        ) from exc
    a_ = _vecdot(d1, d1) + ZERO_LENGTH_SQ
    e_ = _vecdot(d2, d2) + ZERO_LENGTH_SQ
    s, t = _solve_st(a_, e_, _vecdot(d1, d2), _vecdot(d1, r), _vecdot(d2, r))
    s, t = np.asarray(s), np.asarray(t)
    p = p0a + s[..., None] * d1
    q = q0a + t[..., None] * d2
    diff = p - q
    dist = np.sqrt(_vecdot(diff, diff))
    return SegmentPair(s=s, t=t, p=p, q=q, distance=dist)


def capsule_pair_distances(
    ra: ArrayLike,
    rb: ArrayLike,
    rr: ArrayLike,
    ha: ArrayLike,
    hb: ArrayLike,
    hr: ArrayLike,
    valid: ArrayLike | None = None,
) -> CapsulePairs:
    """Distances, closest points and normals of all robot-human capsule pairs.

    .. math::

        d_{ij} = \\min_{s, t \\in [0,1]}
            \\lVert r_{a,i} + s\\,(r_{b,i} - r_{a,i}) - h_{a,j} - t\\,(h_{b,j} - h_{a,j}) \\rVert
            - \\rho_i - \\eta_j

    (robot radius :math:`\\rho_i`, human radius :math:`\\eta_j`), computed as in
    :func:`closest_points_segment_segment` for all :math:`n \\times m` pairs at once.  This
    generalises eq. 8 of the paper, :math:`d_{ij} = \\lVert x_{c,i} - x_{h_j}\\rVert - r_{c,i}`
    (a fixed control point :math:`x_{c,i}` of link :math:`i` against human capsule :math:`j`),
    from the fixed point to the closest point of the whole link axis.

    Parameters
    ----------
    ra, rb : ArrayLike, shape (n, 3)
        Robot capsule axis start and end points [m].
    rr : ArrayLike, shape (n,)
        Robot capsule radii [m], >= 0.
    ha, hb : ArrayLike, shape (m, 3)
        Human capsule axis start and end points [m].
    hr : ArrayLike, shape (m,)
        Human capsule radii [m], >= 0.
    valid : ArrayLike of bool, shape (m,), optional
        Human capsules that exist now (e.g. both joints tracked).  Invalid capsules may hold any
        value (``nan`` included); their pairs get distance ``+inf`` and ``nan`` elsewhere.

    Returns
    -------
    CapsulePairs
        ``distance``, ``s``, ``t`` (n, m); ``p_robot``, ``p_human``, ``normal`` (n, m, 3).

    Raises
    ------
    GeometryError
        If a shape is wrong, a radius is negative, a value of a robot capsule or of a valid human
        capsule is non-finite, or ``valid`` is not a boolean ``(m,)`` array.
    """
    ra_, rb_, rr_ = _capsule_set("robot capsule", ra, rb, rr)
    ha_, hb_, hr_ = _capsule_set("human capsule", ha, hb, hr)
    n, m = ra_.shape[0], ha_.shape[0]
    if valid is None:
        mask = np.ones(m, dtype=bool)
        hr_valid = hr_
    else:
        mask = np.asarray(valid)
        if mask.dtype != np.bool_ or mask.shape != (m,):
            raise GeometryError(
                f"valid must be a boolean array of shape ({m},) (one flag per human capsule), "
                f"got dtype {mask.dtype} and shape {mask.shape}"
            )
        # invalid capsules may hold anything (nan included): the kernel never reads them
        hr_valid = hr_ if mask.all() else np.where(mask, hr_, 0.0)
    # min(0, radii...) >= 0 holds iff all radii are >= 0 (and no radius is nan); fine when empty
    if not (
        np.minimum.reduce(rr_, initial=0.0) >= 0.0
        and np.minimum.reduce(hr_valid, initial=0.0) >= 0.0
    ):
        raise GeometryError(
            f"capsule radii must be finite and >= 0 [m], got robot {rr_.tolist()} and human "
            f"{hr_valid.tolist()}"
        )
    dist = np.empty((n, m))
    s = np.empty((n, m))
    t = np.empty((n, m))
    p = np.empty((n, m, 3))
    q = np.empty((n, m, 3))
    normal = np.empty((n, m, 3))
    # The values are validated once, on the result: a nan or inf in any input (or an overflow)
    # makes the distances of the affected pairs non-finite.  Only then are the inputs examined,
    # to say which one was wrong.
    if not capsule_pairs_kernel(ra_, rb_, rr_, ha_, hb_, hr_, mask, dist, s, t, p, q, normal):
        off = ~mask[:, None]
        _raise_non_finite(ra_, rb_, rr_, np.where(off, 0.0, ha_), np.where(off, 0.0, hb_), hr_valid)
    return CapsulePairs(distance=dist, s=s, t=t, p_robot=p, p_human=q, normal=normal)


def _capsule_set(
    what: str, a: ArrayLike, b: ArrayLike, r: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Shape checks of ``(k, 3), (k, 3), (k,)`` capsule arrays (their values are checked later)."""
    a_ = np.asarray(a, dtype=float)
    b_ = np.asarray(b, dtype=float)
    r_ = np.asarray(r, dtype=float)
    k = a_.shape[0] if a_.ndim == 2 else -1
    if a_.ndim != 2 or a_.shape[1] != 3 or b_.shape != a_.shape or r_.shape != (k,):
        raise GeometryError(
            f"{what} axis starts, ends and radii must have shapes (k, 3), (k, 3), (k,), "
            f"got {a_.shape}, {b_.shape}, {r_.shape}"
        )
    return a_, b_, r_


def _raise_non_finite(*arrays: FloatArray) -> NoReturn:
    """Raise the :class:`GeometryError` that names the first input with non-finite values."""
    names = ("ra", "rb", "rr", "ha", "hb", "hr")
    for name, arr in zip(names, arrays, strict=True):
        finite = np.isfinite(arr)
        if not finite.all():
            rows = np.flatnonzero(~finite.reshape(arr.shape[0], -1).all(axis=1))
            what = "robot" if name[0] == "r" else "human"
            hint = " or mark untracked human capsules with `valid`" if what == "human" else ""
            raise GeometryError(
                f"{what} capsule input {name} has non-finite values in rows {rows.tolist()}: "
                f"give finite values [m]{hint}"
            )
    raise GeometryError(
        "capsule distances overflowed: coordinates must be finite and of physical size [m]"
    )


def point_capsule_distance(x: ArrayLike, a: ArrayLike, b: ArrayLike, r: ArrayLike) -> FloatArray:
    """Signed distance [m] from point(s) ``x`` to the surface of capsule(s) ``(a, b, r)``.

    .. math::

        d = \\lVert x - p^\\star(x) \\rVert - r

    with :math:`p^\\star` the closest axis point (:func:`closest_point_on_segment`); negative
    inside the capsule.  With ``x`` the control point of a robot link and ``(a, b, r)`` a human
    capsule, subtracting the link radius gives eq. 8 of the paper.

    Parameters
    ----------
    x : ArrayLike, shape (..., 3)
        Query point(s) [m].
    a, b : ArrayLike, shape (..., 3)
        Capsule axis start and end [m].
    r : ArrayLike, shape (...,)
        Capsule radius [m], >= 0; all inputs broadcast (over the leading dimensions).

    Returns
    -------
    FloatArray, shape (...,)
        Surface distance [m].

    Raises
    ------
    GeometryError
        For malformed, non-finite or non-broadcasting input or a negative radius.
    """
    ra = _radii("capsule radius r", r)
    d = closest_point_on_segment(x, a, b).distance
    try:
        return d - ra
    except ValueError as exc:
        raise GeometryError(
            f"radius r of shape {ra.shape} does not broadcast against the points' {d.shape}"
        ) from exc


def segment_hits_capsules(
    p0: ArrayLike, p1: ArrayLike, a: ArrayLike, b: ArrayLike, r: ArrayLike
) -> BoolArray:
    """Whether each segment ``p0 -> p1`` passes through each capsule (line-of-sight occlusion).

    Segment ``k`` hits capsule ``c`` when the distance between the segment and the capsule axis
    is strictly smaller than the radius (grazing the surface is not a hit).  A segment that ends
    inside a capsule hits it: to test the line of sight from a camera to a joint, leave out the
    capsules that contain the joint (its own limbs) or stop the segment short of the joint.

    Parameters
    ----------
    p0 : ArrayLike, shape (k, 3) or (3,)
        Segment starts [m] (e.g. the camera centre, one point for all rays).
    p1 : ArrayLike, shape (k, 3)
        Segment ends [m] (e.g. the joints).
    a, b : ArrayLike, shape (c, 3)
        Capsule axis start and end points [m].
    r : ArrayLike, shape (c,)
        Capsule radii [m], >= 0.

    Returns
    -------
    BoolArray, shape (k, c)
        ``True`` where segment ``k`` passes through capsule ``c``.

    Raises
    ------
    GeometryError
        For wrong shapes, non-finite values or negative radii.
    """
    p1_ = _points("segment ends p1", p1, ndim=2)
    p0_ = _points("segment starts p0", p0)
    if p0_.shape == (3,):
        p0_ = np.broadcast_to(p0_, p1_.shape)
    _same_count("p0 and p1", p0_, p1_)
    a_ = _points("capsule starts a", a, ndim=2)
    b_ = _points("capsule ends b", b, ndim=2)
    _same_count("a and b", a_, b_)
    r_ = _radii("capsule radii r", r, a_.shape[0])
    out = np.empty((p1_.shape[0], a_.shape[0]), dtype=bool)
    segments_hit_kernel(p0_, p1_, a_, b_, r_, out)
    return out


def min_capsule_distances(
    ra: ArrayLike,
    rb: ArrayLike,
    rr: ArrayLike,
    ha: ArrayLike,
    hb: ArrayLike,
    hr: ArrayLike,
    valid: ArrayLike,
) -> tuple[FloatArray, NDArray[np.int64], NDArray[np.int64]]:
    """The smallest robot-human capsule distance at each of ``K`` instants, in one call.

    The minimum over all pairs of :func:`capsule_pair_distances` (the first on ties), for
    scoring a whole run (or a block of steps) at once: ``ra, rb`` (K, n, 3) robot capsules,
    ``rr`` (n,), ``ha, hb`` (K, m, 3) human capsules, ``hr`` (m,), ``valid`` (K, m) bool.

    Returns
    -------
    distance : FloatArray, shape (K,)
        Surface distance [m] (``+inf`` at instants without a valid human capsule).
    robot_capsule, human_capsule : IntArray, shape (K,)
        The closest pair (``-1`` where there is none).

    Raises
    ------
    GeometryError
        For wrong shapes, negative radii, or a non-finite distance (robot or valid human
        capsule values that are not finite).
    """
    ra_ = np.asarray(ra, dtype=float)
    rb_ = np.asarray(rb, dtype=float)
    ha_ = np.asarray(ha, dtype=float)
    hb_ = np.asarray(hb, dtype=float)
    rr_ = _radii("robot capsule radii rr", rr)
    hr_ = _radii("human capsule radii hr", hr)
    mask = np.asarray(valid)
    K = ra_.shape[0] if ra_.ndim == 3 else -1
    n, m = rr_.shape[0], hr_.shape[0]
    if (
        ra_.shape != (K, n, 3)
        or rb_.shape != ra_.shape
        or ha_.shape != (K, m, 3)
        or hb_.shape != ha_.shape
        or mask.shape != (K, m)
        or mask.dtype != np.bool_
    ):
        raise GeometryError(
            "min_capsule_distances takes ra, rb (K, n, 3), rr (n,), ha, hb (K, m, 3), hr (m,) and "
            f"a boolean valid (K, m); got {ra_.shape}, {rb_.shape}, {rr_.shape}, {ha_.shape}, "
            f"{hb_.shape}, {hr_.shape}, {mask.shape} {mask.dtype}"
        )
    dist = np.empty(K)
    which = np.empty((K, 2), dtype=np.int64)
    min_pair_distance_batch(ra_, rb_, rr_, ha_, hb_, hr_, mask, dist, which)
    if np.isnan(dist).any():
        k = int(np.flatnonzero(np.isnan(dist))[0])
        raise GeometryError(
            f"capsule distances at instant {k} are not finite: robot capsules and valid human "
            "capsules must have finite coordinates [m]"
        )
    return dist, which[:, 0].copy(), which[:, 1].copy()
