"""Closest points between points, segments and capsules, vectorised over leading dimensions.

Robot links and human limbs are modelled as capsules (sphere-swept segments): the set of points
within radius ``r`` [m] of the axis segment ``a -> b``.  The distance between two capsules is the
distance between their axis segments minus both radii, so everything reduces to the closest
points of two segments (Ericson, *Real-Time Collision Detection*, 2005, section 5.1.9).

Segments are parametrised as :math:`p(s) = p_0 + s\\,(p_1 - p_0)`, :math:`s \\in [0, 1]`.  The
degenerate cases (zero-length segments, parallel, collinear and overlapping segments) are handled
exactly and without per-case branches: Ericson's case distinctions are folded into safe
denominators and clamps that give the right answer in every case
(:func:`hrcsafe.geometry._kernels.segment_params` and ``docs/geometry.md``).

This module checks the input and shapes the output; the formulas are implemented once, in the
compiled kernels of :mod:`hrcsafe.geometry._kernels` (their NumPy reference forms live in the
tests): the broadcasting functions (:func:`closest_point_on_segment`,
:func:`closest_points_segment_segment`) run an elementwise kernel over the broadcast rows,
:func:`capsule_pair_distances` (every control cycle) and :func:`segment_hits_capsules` (every
line-of-sight query; the simulated cameras use the fused ``line_of_sight_kernel``) a pair loop
(about 3 us for 6 x 12 capsules instead of 40 us of NumPy calls).  Values are validated once,
on the result, where that is cheaper than checking the input.
"""

from __future__ import annotations

from typing import NamedTuple, NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.errors import GeometryError
from hrcsafe.geometry import _kernels
from hrcsafe.geometry._kernels import (
    capsule_pairs_kernel,
    min_pair_distance,
    min_pair_distance_batch,
    point_segment_kernel,
    segment_pairs_kernel,
    segments_hit_kernel,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "CapsulePairs",
    "PointSegment",
    "SegmentPair",
    "capsule_pair_distances",
    "closest_point_on_segment",
    "closest_points_segment_segment",
    "min_capsule_distance",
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


def _broadcast_rows(names: str, *arrays: FloatArray) -> tuple[tuple[int, ...], list[FloatArray]]:
    """The broadcast shape ``(..., 3)`` of ``arrays`` and each of them broadcast to it, as rows
    ``(k, 3)`` for the elementwise kernels."""
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
    except ValueError as exc:
        got = ", ".join(str(a.shape) for a in arrays)
        raise GeometryError(f"{names} must broadcast, got {got}") from exc
    return shape, [np.broadcast_to(a, shape).reshape(-1, 3) for a in arrays]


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
    denominator is shifted by ``ZERO_LENGTH_SQ`` [m^2] to allow it.  Computed row by row over
    the broadcast inputs (:func:`~hrcsafe.geometry._kernels.point_segment_kernel`).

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
    shape, (xr, ar, br) = _broadcast_rows(
        "x, a, b", _points("x", x), _points("a", a), _points("b", b)
    )
    k = xr.shape[0]
    t, point, dist = np.empty(k), np.empty((k, 3)), np.empty(k)
    point_segment_kernel(xr, ar, br, t, point, dist)
    lead = shape[:-1]
    # (scalars, not 0-d arrays, for a single point, as NumPy's reductions give)
    t, point, dist = t.reshape(lead)[()], point.reshape(shape), dist.reshape(lead)[()]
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
    not unique; one of them is returned).  Computed row by row over the broadcast inputs
    (:func:`~hrcsafe.geometry._kernels.segment_pairs_kernel`; the branch-free form of the
    algorithm: :func:`~hrcsafe.geometry._kernels.segment_params`).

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
    shape, (p0r, p1r, q0r, q1r) = _broadcast_rows(
        "p0, p1, q0, q1",
        _points("p0", p0),
        _points("p1", p1),
        _points("q0", q0),
        _points("q1", q1),
    )
    k = p0r.shape[0]
    s, t, dist = np.empty(k), np.empty(k), np.empty(k)
    p, q = np.empty((k, 3)), np.empty((k, 3))
    segment_pairs_kernel(p0r, p1r, q0r, q1r, s, t, p, q, dist)
    lead = shape[:-1]
    s, t, dist = s.reshape(lead), t.reshape(lead), dist.reshape(lead)[()]
    p, q = p.reshape(shape), q.reshape(shape)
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


def min_capsule_distance(
    ra: FloatArray,
    rb: FloatArray,
    rr: FloatArray,
    ha: FloatArray,
    hb: FloatArray,
    hr: FloatArray,
    valid: NDArray[np.bool_],
) -> tuple[float, int, int]:
    """The smallest robot-human capsule distance at one instant: :func:`min_capsule_distances`
    for ``K = 1`` without its checks, for a caller that calls it every cycle with arrays it
    built itself (float64 ``ra, rb`` (n, 3), ``rr`` (n,), ``ha, hb`` (m, 3), ``hr`` (m,), bool
    ``valid`` (m,): the braking check).

    Returns ``(distance [m], robot capsule, human capsule)``: ``(+inf, -1, -1)`` without a
    valid human capsule, a ``nan`` distance when a value read is not finite (never a number
    that looks safe).
    """
    which = np.empty(2, dtype=np.int64)
    d = min_pair_distance(ra, rb, rr, ha, hb, hr, valid, which)
    return float(d), int(which[0]), int(which[1])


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
