"""Tests of hrcsafe.geometry.capsules: segment and capsule distances, occlusion.

The functions (compiled kernels) and their NumPy reference forms (capsule_reference.py) are
both checked against independent references (dense sampling, golden-section search, exact
values of degenerate cases), and against each other.
"""

from __future__ import annotations

import warnings

import capsule_reference as R
import numpy as np
import pytest

from hrcsafe.errors import GeometryError
from hrcsafe.geometry._kernels import line_of_sight_kernel
from hrcsafe.geometry.capsules import (
    SegmentPair,
    capsule_pair_distances,
    closest_point_on_segment,
    closest_points_segment_segment,
    point_capsule_distance,
    segment_hits_capsules,
)

# --------------------------------------------------------------------------------------------
# independent references
# --------------------------------------------------------------------------------------------


def _point_segment_ref(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points x (..., 3) to segments a->b, by clamped projection (reference)."""
    d = b - a
    dd = np.sum(d * d, axis=-1)
    t = np.where(dd > 0, np.sum((x - a) * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(x - (a + t[..., None] * d), axis=-1)


def _brute_force(p0, p1, q0, q1, n: int = 201) -> np.ndarray:
    """Min distance over a dense n x n sampling of both segments, for a batch (k, 3)."""
    u = np.linspace(0.0, 1.0, n)
    out = np.empty(p0.shape[0])
    for k in range(p0.shape[0]):  # the reference may loop; the code under test may not
        ps = p0[k] + u[:, None] * (p1[k] - p0[k])
        qs = q0[k] + u[:, None] * (q1[k] - q0[k])
        out[k] = np.sqrt(((ps[:, None, :] - qs[None, :, :]) ** 2).sum(-1).min())
    return out


def _golden_reference(p0, p1, q0, q1, iters: int = 200) -> np.ndarray:
    """Segment distance to ~1e-12: golden-section search of the convex function
    g(s) = dist(p(s), segment q) over s in [0, 1] (batch (k, 3))."""
    lo = np.zeros(p0.shape[0])
    hi = np.ones(p0.shape[0])
    phi = (np.sqrt(5.0) - 1.0) / 2.0

    def g(s: np.ndarray) -> np.ndarray:
        return _point_segment_ref(p0 + s[:, None] * (p1 - p0), q0, q1)

    for _ in range(iters):
        m1 = hi - phi * (hi - lo)
        m2 = lo + phi * (hi - lo)
        left = g(m1) <= g(m2)
        hi = np.where(left, m2, hi)
        lo = np.where(left, lo, m1)
    cand = np.stack([g(lo), g(hi), g(np.zeros_like(lo)), g(np.ones_like(lo))])
    return cand.min(axis=0)


def _reference_pair(p0, p1, q0, q1) -> SegmentPair:
    """The NumPy reference form of closest_points_segment_segment."""
    return SegmentPair(*R.closest_points_segment_segment(p0, p1, q0, q1))


def _same_pair(a: SegmentPair, b: SegmentPair, atol: float) -> None:
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=atol)


def _check_pair_result(res, p0, p1, q0, q1, ref, atol):
    """Closest points lie on their segments, achieve the distance, and it equals ref."""
    s, t = np.asarray(res.s), np.asarray(res.t)
    assert np.all((s >= 0.0) & (s <= 1.0)) and np.all((t >= 0.0) & (t <= 1.0))
    np.testing.assert_allclose(res.p, p0 + s[..., None] * (p1 - p0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.q, q0 + t[..., None] * (q1 - q0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        res.distance, np.linalg.norm(res.p - res.q, axis=-1), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(res.distance, ref, rtol=0, atol=atol)


# --------------------------------------------------------------------------------------------
# closest_points_segment_segment
# --------------------------------------------------------------------------------------------


def test_random_segments_match_dense_sampling_and_golden_search() -> None:
    rng = np.random.default_rng(20200601)
    k = 300
    p0, p1, q0, q1 = (rng.normal(scale=0.6, size=(k, 3)) for _ in range(4))
    res = closest_points_segment_segment(p0, p1, q0, q1)
    n = 201
    brute = _brute_force(p0, p1, q0, q1, n)
    # the exact minimum is never above a sampled distance ...
    assert np.all(res.distance <= brute + 1e-12)
    # ... and a grid point lies within h/2 (in s and t) of the minimiser: Lipschitz bound
    lip = 0.5 / (n - 1) * (np.linalg.norm(p1 - p0, axis=1) + np.linalg.norm(q1 - q0, axis=1))
    assert np.all(brute - res.distance <= lip)
    golden = _golden_reference(p0, p1, q0, q1)
    _check_pair_result(res, p0, p1, q0, q1, golden, atol=1e-9)
    numpy_form = _reference_pair(p0, p1, q0, q1)
    _check_pair_result(numpy_form, p0, p1, q0, q1, golden, atol=1e-9)
    _same_pair(res, numpy_form, atol=1e-9)


def _adversarial_cases() -> dict[str, tuple[list[list[float]], float]]:
    """name -> ([p0, p1, q0, q1], exact distance)."""
    return {
        "parallel_overlapping": ([[0, 0, 0], [2, 0, 0], [1, 1, 0], [3, 1, 0]], 1.0),
        "parallel_disjoint": ([[0, 0, 0], [1, 0, 0], [3, 1, 0], [4, 1, 0]], np.hypot(2.0, 1.0)),
        "antiparallel_overlapping": ([[0, 0, 0], [2, 0, 0], [3, 0, 0.5], [1, 0, 0.5]], 0.5),
        "collinear_overlapping": ([[0, 0, 0], [2, 0, 0], [1, 0, 0], [3, 0, 0]], 0.0),
        "collinear_contained": ([[0, 0, 0], [4, 0, 0], [1, 0, 0], [2, 0, 0]], 0.0),
        "collinear_disjoint": ([[0, 0, 0], [1, 0, 0], [2.5, 0, 0], [4, 0, 0]], 1.5),
        "collinear_disjoint_reversed": ([[1, 0, 0], [0, 0, 0], [4, 0, 0], [2.5, 0, 0]], 1.5),
        "collinear_touching": ([[0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0]], 0.0),
        "identical": ([[0, 0, 0], [1, 2, 3], [0, 0, 0], [1, 2, 3]], 0.0),
        "zero_length_p": ([[1, 1, 0], [1, 1, 0], [0, 0, 0], [2, 0, 0]], 1.0),
        "zero_length_p_beyond_end": ([[3, 1, 0], [3, 1, 0], [0, 0, 0], [2, 0, 0]], np.sqrt(2)),
        "zero_length_q": ([[0, 0, 0], [0, 2, 0], [0.5, 3, 0], [0.5, 3, 0]], np.hypot(0.5, 1.0)),
        "zero_length_both": ([[1, 2, 3], [1, 2, 3], [1, 2, 5], [1, 2, 5]], 2.0),
        "zero_length_both_coincident": ([[1, 2, 3], [1, 2, 3], [1, 2, 3], [1, 2, 3]], 0.0),
        "intersecting_x": ([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0]], 0.0),
        "t_junction": ([[-1, 0, 0], [1, 0, 0], [0.3, 0, 0], [0.3, 2, 0]], 0.0),
        "perpendicular_skew": ([[-1, 0, 0], [1, 0, 0], [0, -1, 0.7], [0, 1, 0.7]], 0.7),
        "perpendicular_endpoint_region": (
            [[0, 0, 0], [1, 0, 0], [2, -1, 0.5], [2, 1, 0.5]],
            np.hypot(1.0, 0.5),
        ),
        "nearly_parallel": ([[0, 0, 0], [1, 0, 0], [0.5, 1e-9, 0.2], [1.5, 0, 0.2]], None),
        "nearly_parallel_1e-16": (
            [[0, 0, 0], [1, 0, 0], [-3.0, 1e-16, 0.3], [-2.0, 0, 0.3]],
            np.hypot(2.0, 0.3),
        ),
        "tiny_segment_far": ([[0, 0, 0], [1e-13, 0, 0], [0, -1, 1], [0, 1, 1]], 1.0),
    }


@pytest.mark.parametrize("name", list(_adversarial_cases()))
def test_adversarial_cases_exact(name: str) -> None:
    pts, expected = _adversarial_cases()[name]
    p0, p1, q0, q1 = (np.array(v, dtype=float)[None, :] for v in pts)
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")  # no 0/0 or overflow anywhere in the degenerate cases
        res = closest_points_segment_segment(p0, p1, q0, q1)
        swapped = closest_points_segment_segment(q0, q1, p0, p1)
        numpy_form = _reference_pair(p0, p1, q0, q1)
    ref = _golden_reference(p0, p1, q0, q1) if expected is None else np.array([expected])
    _check_pair_result(res, p0, p1, q0, q1, ref, atol=1e-12)
    _check_pair_result(swapped, q0, q1, p0, p1, ref, atol=1e-12)
    _check_pair_result(numpy_form, p0, p1, q0, q1, ref, atol=1e-12)
    _same_pair(res, numpy_form, atol=1e-12)


@pytest.mark.parametrize(
    ("p0", "p1", "q0", "q1", "s", "t"),
    [
        ([1, 1, 0], [1, 1, 0], [0, 0, 0], [2, 0, 0], 0.0, 0.5),  # zero-length p: s == 0
        ([0, 0, 0], [0, 2, 0], [0.5, 3, 0], [0.5, 3, 0], 1.0, 0.0),  # zero-length q: t == 0
        ([1, 2, 3], [1, 2, 3], [1, 2, 5], [1, 2, 5], 0.0, 0.0),  # both points
        ([-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], 0.5, 0.5),  # crossing
        ([0, 0, 0], [1, 0, 0], [2.5, 0, 0], [4, 0, 0], 1.0, 0.0),  # collinear disjoint
    ],
)
def test_degenerate_parameters_are_exact(p0, p1, q0, q1, s, t) -> None:
    res = closest_points_segment_segment(p0, p1, q0, q1)
    np.testing.assert_allclose([float(res.s), float(res.t)], [s, t], rtol=0, atol=1e-15)
    ref = _reference_pair(p0, p1, q0, q1)
    np.testing.assert_allclose([float(ref.s), float(ref.t)], [s, t], rtol=0, atol=1e-15)


def test_symmetry_and_batched_degenerate_mix() -> None:
    rng = np.random.default_rng(7)
    k = 400
    p0, p1, q0, q1 = (rng.normal(size=(k, 3)) for _ in range(4))
    # make a quarter parallel, a quarter collinear, some zero-length
    p1[:100] = p0[:100] + 0.8 * (q1[:100] - q0[:100])
    q0[100:200] = p0[100:200] + 2.0 * (p1[100:200] - p0[100:200])
    q1[100:200] = p0[100:200] - 0.5 * (p1[100:200] - p0[100:200])
    p1[200:250] = p0[200:250]
    q1[225:300] = q0[225:300]
    with np.errstate(all="raise"):
        a = closest_points_segment_segment(p0, p1, q0, q1)
        b = closest_points_segment_segment(q0, q1, p0, p1)
    np.testing.assert_allclose(a.distance, b.distance, rtol=0, atol=1e-12)
    golden = _golden_reference(p0, p1, q0, q1)
    _check_pair_result(a, p0, p1, q0, q1, golden, atol=1e-9)
    brute = _brute_force(p0, p1, q0, q1, 101)
    assert np.all(a.distance <= brute + 1e-12)
    with np.errstate(all="raise"):
        numpy_form = _reference_pair(p0, p1, q0, q1)
    _check_pair_result(numpy_form, p0, p1, q0, q1, golden, atol=1e-9)
    _same_pair(a, numpy_form, atol=1e-9)


def test_broadcasting_over_leading_dims() -> None:
    rng = np.random.default_rng(3)
    p0, p1 = rng.normal(size=(4, 1, 3)), rng.normal(size=(4, 1, 3))
    q0, q1 = rng.normal(size=(1, 5, 3)), rng.normal(size=(1, 5, 3))
    res = closest_points_segment_segment(p0, p1, q0, q1)
    assert res.distance.shape == (4, 5) and res.p.shape == (4, 5, 3)
    for i in range(4):
        for j in range(5):
            one = closest_points_segment_segment(p0[i, 0], p1[i, 0], q0[0, j], q1[0, j])
            np.testing.assert_allclose(res.distance[i, j], one.distance, rtol=0, atol=1e-14)
    single = closest_points_segment_segment([0, 0, 0], [1, 0, 0], [0, 1, 1], [1, 1, 1])
    assert np.shape(single.distance) == () and single.p.shape == (3,)
    np.testing.assert_allclose(single.distance, np.sqrt(2.0), rtol=0, atol=1e-15)


def test_segment_segment_validation() -> None:
    good = np.zeros((2, 3))
    with pytest.raises(GeometryError, match="3-vectors"):
        closest_points_segment_segment(np.zeros((2, 2)), good, good, good)
    with pytest.raises(GeometryError, match="non-finite"):
        closest_points_segment_segment(good, good, np.array([[0, 0, np.nan], [0, 0, 0]]), good)
    with pytest.raises(GeometryError, match="non-finite"):
        closest_points_segment_segment(good, np.array([[np.inf, 0, 0], [0, 0, 0]]), good, good)
    with pytest.raises(GeometryError, match="broadcast"):
        closest_points_segment_segment(np.zeros((2, 3)), np.zeros((3, 3)), good, good)
    assert issubclass(GeometryError, ValueError)


# --------------------------------------------------------------------------------------------
# point - segment / capsule
# --------------------------------------------------------------------------------------------


def test_closest_point_on_segment() -> None:
    rng = np.random.default_rng(11)
    x, a, b = (rng.normal(size=(200, 3)) for _ in range(3))
    res = closest_point_on_segment(x, a, b)
    np.testing.assert_allclose(res.distance, _point_segment_ref(x, a, b), rtol=0, atol=1e-12)
    for got, want in zip(res, R.closest_point_on_segment(x, a, b), strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.point, a + res.t[:, None] * (b - a), rtol=0, atol=1e-12)
    assert np.all((res.t >= 0) & (res.t <= 1))
    # dense sampling: no segment point is closer
    u = np.linspace(0, 1, 501)
    samples = a[:, None, :] + u[None, :, None] * (b - a)[:, None, :]
    dense = np.linalg.norm(samples - x[:, None, :], axis=-1).min(axis=1)
    assert np.all(res.distance <= dense + 1e-12)
    # zero-length segment: exactly the point a
    z = closest_point_on_segment([1.0, 2.0, 3.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0])
    assert float(z.t) == 0.0
    np.testing.assert_allclose(z.point, [0.0, 0.0, 1.0], rtol=0, atol=0)
    np.testing.assert_allclose(z.distance, np.sqrt(1 + 4 + 4), rtol=0, atol=1e-15)
    # beyond the ends: clamped
    e = closest_point_on_segment([[-2.0, 1, 0], [5.0, 0, 0]], [0.0, 0, 0], [1.0, 0, 0])
    np.testing.assert_allclose(e.t, [0.0, 1.0], rtol=0, atol=0)
    np.testing.assert_allclose(e.distance, [np.sqrt(5.0), 4.0], rtol=0, atol=1e-15)


def test_point_capsule_distance() -> None:
    a, b = np.array([0.0, 0, 0]), np.array([0.0, 0, 1])
    x = np.array([[0.3, 0, 0.5], [0.05, 0, 0.5], [0, 0, 1.5], [0, 0, 0.5]])
    d = point_capsule_distance(x, a, b, 0.1)
    np.testing.assert_allclose(d, [0.2, -0.05, 0.4, -0.1], rtol=0, atol=1e-15)
    # broadcasting radii over capsules
    d2 = point_capsule_distance(x[:, None, :], a, b, np.array([0.1, 0.2]))
    assert d2.shape == (4, 2)
    np.testing.assert_allclose(d2[:, 1], d - 0.1, rtol=0, atol=1e-15)
    with pytest.raises(GeometryError, match=">= 0"):
        point_capsule_distance(x, a, b, -0.1)
    with pytest.raises(GeometryError, match=">= 0"):
        point_capsule_distance(x, a, b, np.nan)
    with pytest.raises(GeometryError, match="broadcast"):
        point_capsule_distance(x, a, b, np.ones(3))


# --------------------------------------------------------------------------------------------
# capsule_pair_distances
# --------------------------------------------------------------------------------------------


def _random_capsules(rng: np.random.Generator, n: int, m: int):
    ra, rb = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    ha, hb = rng.normal(size=(m, 3)), rng.normal(size=(m, 3))
    rr, hr = rng.uniform(0.02, 0.1, n), rng.uniform(0.03, 0.12, m)
    return ra, rb, rr, ha, hb, hr


def test_capsule_pairs_match_loop_over_pairs() -> None:
    rng = np.random.default_rng(42)
    ra, rb, rr, ha, hb, hr = _random_capsules(rng, 6, 12)
    hb[3] = ha[3]  # a human sphere
    rb[2] = ra[2] + (hb[5] - ha[5])  # a robot link parallel to a limb
    res = capsule_pair_distances(ra, rb, rr, ha, hb, hr)
    assert res.distance.shape == (6, 12) and res.normal.shape == (6, 12, 3)
    for i in range(6):
        for j in range(12):
            one = closest_points_segment_segment(ra[i], rb[i], ha[j], hb[j])
            np.testing.assert_allclose(
                res.distance[i, j], one.distance - rr[i] - hr[j], rtol=0, atol=1e-12
            )
            np.testing.assert_allclose(res.s[i, j], one.s, rtol=0, atol=1e-9)
            np.testing.assert_allclose(res.t[i, j], one.t, rtol=0, atol=1e-9)
            np.testing.assert_allclose(res.p_robot[i, j], one.p, rtol=0, atol=1e-9)
            np.testing.assert_allclose(res.p_human[i, j], one.q, rtol=0, atol=1e-9)
            gap = one.p - one.q
            np.testing.assert_allclose(
                res.normal[i, j], gap / np.linalg.norm(gap), rtol=0, atol=1e-9
            )
    # against the independent reference too
    P0, P1 = np.repeat(ra, 12, 0), np.repeat(rb, 12, 0)
    Q0, Q1 = np.tile(ha, (6, 1)), np.tile(hb, (6, 1))
    ref = _golden_reference(P0, P1, Q0, Q1).reshape(6, 12) - rr[:, None] - hr[None, :]
    np.testing.assert_allclose(res.distance, ref, rtol=0, atol=1e-9)
    # ... and against the NumPy reference form, normals included
    for got, want in zip(res, R.capsule_pairs(ra, rb, rr, ha, hb, hr), strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


def test_capsule_pairs_penetration_and_normal_fallbacks() -> None:
    ra = np.array([[-1.0, 0, 0], [0.0, 0, 0], [0.0, 0, 2]])
    rb = np.array([[1.0, 0, 0], [2.0, 0, 0], [0.0, 0, 2]])  # last robot capsule is a sphere
    rr = np.array([0.05, 0.05, 0.1])
    ha = np.array([[0.0, -1, 0], [1.0, 0, 0], [0.0, 0, 2]])
    hb = np.array([[0.0, 1, 0], [3.0, 0, 0], [0.0, 0, 2]])  # last human capsule is a sphere
    hr = np.array([0.1, 0.1, 0.1])
    with np.errstate(all="raise"):
        res = capsule_pair_distances(ra, rb, rr, ha, hb, hr)
    np.testing.assert_allclose(np.linalg.norm(res.normal, axis=-1), 1.0, rtol=0, atol=1e-12)
    # crossing axes: penetration depth = both radii, normal = common perpendicular (+-z)
    np.testing.assert_allclose(res.distance[0, 0], -0.15, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.abs(res.normal[0, 0]), [0, 0, 1], rtol=0, atol=1e-12)
    # collinear overlapping axes: normal perpendicular to the robot axis (x)
    np.testing.assert_allclose(res.distance[1, 1], -0.15, rtol=0, atol=1e-15)
    np.testing.assert_allclose(res.normal[1, 1, 0], 0.0, rtol=0, atol=1e-12)
    # two coincident spheres: some unit vector
    np.testing.assert_allclose(res.distance[2, 2], -0.2, rtol=0, atol=1e-15)
    # robot sphere centred on a human axis: perpendicular to the human axis
    up = np.array([0.0, 0.0, 2.0])
    res2 = capsule_pair_distances(ra[2:], rb[2:], rr[2:], ha[:1] + up, hb[:1] + up, hr[:1])
    np.testing.assert_allclose(res2.normal[0, 0] @ np.array([0.0, 1.0, 0.0]), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(res2.normal[0, 0]), 1.0, rtol=0, atol=1e-12)
    # away from contact the normal points from the human point to the robot point
    ok = res.distance > 0
    gap = res.p_robot - res.p_human
    np.testing.assert_allclose(
        res.normal[ok], gap[ok] / np.linalg.norm(gap[ok], axis=-1, keepdims=True), atol=1e-12
    )


def test_capsule_pairs_valid_mask() -> None:
    rng = np.random.default_rng(5)
    ra, rb, rr, ha, hb, hr = _random_capsules(rng, 4, 7)
    valid = np.array([True, False, True, True, False, True, True])
    ha_nan, hb_nan, hr_nan = ha.copy(), hb.copy(), hr.copy()
    ha_nan[1] = np.nan
    hb_nan[4] = np.inf
    hr_nan[1] = np.nan
    with np.errstate(all="raise"):
        res = capsule_pair_distances(ra, rb, rr, ha_nan, hb_nan, hr_nan, valid=valid)
    full = capsule_pair_distances(ra, rb, rr, ha, hb, hr)
    assert np.all(np.isposinf(res.distance[:, ~valid]))
    np.testing.assert_allclose(res.distance[:, valid], full.distance[:, valid], rtol=0, atol=0)
    np.testing.assert_allclose(res.normal[:, valid], full.normal[:, valid], rtol=0, atol=0)
    for field in (res.s, res.t, res.p_robot, res.p_human, res.normal):
        assert np.all(np.isnan(field[:, ~valid]))
    assert float(res.distance.min()) == float(full.distance[:, valid].min())
    all_valid = capsule_pair_distances(ra, rb, rr, ha, hb, hr, valid=np.ones(7, bool))
    np.testing.assert_allclose(all_valid.distance, full.distance, rtol=0, atol=0)


def test_capsule_pairs_empty_sets() -> None:
    res = capsule_pair_distances(
        np.zeros((3, 3)), np.ones((3, 3)), np.full(3, 0.1), np.zeros((0, 3)), np.zeros((0, 3)), []
    )
    assert res.distance.shape == (3, 0) and res.normal.shape == (3, 0, 3)


def test_capsule_pairs_validation_errors() -> None:
    rng = np.random.default_rng(9)
    ra, rb, rr, ha, hb, hr = _random_capsules(rng, 3, 4)
    with pytest.raises(GeometryError, match=r"robot capsule .*shapes"):
        capsule_pair_distances(ra[:, :2], rb, rr, ha, hb, hr)
    with pytest.raises(GeometryError, match=r"robot capsule .*shapes"):
        capsule_pair_distances(ra, rb[:2], rr, ha, hb, hr)
    with pytest.raises(GeometryError, match=r"human capsule .*shapes"):
        capsule_pair_distances(ra, rb, rr, ha, hb, hr[:3])
    with pytest.raises(GeometryError, match=r"human capsule .*shapes"):
        capsule_pair_distances(ra, rb, rr, ha[0], hb[0], hr[0])
    with pytest.raises(GeometryError, match=">= 0"):
        capsule_pair_distances(ra, rb, -rr, ha, hb, hr)
    with pytest.raises(GeometryError, match=">= 0"):
        capsule_pair_distances(ra, rb, rr, ha, hb, np.array([0.1, np.nan, 0.1, 0.1]))
    bad = ra.copy()
    bad[1, 2] = np.nan
    with pytest.raises(GeometryError, match=r"robot capsule input ra .*rows \[1\]"):
        capsule_pair_distances(bad, rb, rr, ha, hb, hr)
    bad_h = hb.copy()
    bad_h[3, 0] = np.nan
    with pytest.raises(GeometryError, match=r"human capsule input hb .*rows \[3\].*valid"):
        capsule_pair_distances(ra, rb, rr, ha, bad_h, hr)
    with pytest.raises(GeometryError, match="rr"):
        capsule_pair_distances(ra, rb, np.array([0.1, np.inf, 0.1]), ha, hb, hr)
    with pytest.raises(GeometryError, match="valid must be a boolean"):
        capsule_pair_distances(ra, rb, rr, ha, hb, hr, valid=np.ones(4))
    with pytest.raises(GeometryError, match="valid must be a boolean"):
        capsule_pair_distances(ra, rb, rr, ha, hb, hr, valid=np.ones(3, bool))


# --------------------------------------------------------------------------------------------
# occlusion
# --------------------------------------------------------------------------------------------


def test_segment_hits_capsules_line_of_sight() -> None:
    camera = np.array([0.0, 0.0, 0.0])
    joints = np.array([[2.0, 0, 0], [0.0, 2, 0], [2.0, 0.15, 0]])
    a = np.array(
        [
            [1.0, 0, -1],  # crosses ray 0 at x = 1
            [1.0, 0.2, -1],  # parallel to the first, 0.2 m off ray 0
            [3.0, 0, -1],  # beyond joint 0
            [-1.0, 0, -1],  # behind the camera
            [0.0, 1.0, -1],  # crosses ray 1
            [1.0, 0.1, -1],  # exactly grazing ray 0 (distance == radius)
        ]
    )
    b = a + np.array([0.0, 0.0, 2.0])
    r = np.array([0.1, 0.1, 0.1, 0.1, 0.05, 0.1])
    hits = segment_hits_capsules(camera, joints, a, b, r)
    assert hits.shape == (3, 6) and hits.dtype == np.bool_
    expected = np.array(
        [
            [True, False, False, False, False, False],
            [False, False, False, False, True, False],
            [True, False, False, False, False, True],  # 0.125 m from capsule 1: no hit
        ]
    )
    np.testing.assert_array_equal(hits, expected)
    # per-ray starts give the same answer; a joint inside a capsule is occluded by it
    hits_k = segment_hits_capsules(np.zeros((3, 3)), joints, a, b, r)
    np.testing.assert_array_equal(hits_k, expected)
    inside = segment_hits_capsules(camera, [[1.0, 0.0, 0.5]], a[:1], b[:1], r[:1])
    np.testing.assert_array_equal(inside, [[True]])


def test_segment_hits_capsules_matches_distance_definition() -> None:
    rng = np.random.default_rng(17)
    p0, p1 = rng.normal(size=(10, 3)), rng.normal(size=(10, 3))
    a, b = rng.normal(size=(8, 3)), rng.normal(size=(8, 3))
    r = rng.uniform(0.05, 0.6, 8)
    hits = segment_hits_capsules(p0, p1, a, b, r)
    d = closest_points_segment_segment(p0[:, None], p1[:, None], a[None], b[None]).distance
    np.testing.assert_array_equal(hits, d < r[None, :])
    assert hits.any() and not hits.all()  # the data exercise both outcomes


def test_segment_hits_capsules_validation() -> None:
    a, b, r = np.zeros((2, 3)), np.ones((2, 3)), np.full(2, 0.1)
    with pytest.raises(GeometryError, match="p1"):
        segment_hits_capsules(np.zeros(3), np.zeros(3), a, b, r)
    with pytest.raises(GeometryError, match="same shape"):
        segment_hits_capsules(np.zeros((2, 3)), np.zeros((3, 3)), a, b, r)
    with pytest.raises(GeometryError, match="non-finite"):
        segment_hits_capsules(np.zeros(3), np.full((1, 3), np.nan), a, b, r)
    with pytest.raises(GeometryError, match="radii"):
        segment_hits_capsules(np.zeros(3), np.ones((1, 3)), a, b, np.full(3, 0.1))
    with pytest.raises(GeometryError, match=">= 0"):
        segment_hits_capsules(np.zeros(3), np.ones((1, 3)), a, b, np.array([0.1, -1.0]))


# --------------------------------------------------------------------------------------------
# line of sight of a whole skeleton (the simulated cameras' kernel)
# --------------------------------------------------------------------------------------------


def _line_of_sight_ref(
    origin: np.ndarray,
    points: np.ndarray,
    valid: np.ndarray,
    proximal: np.ndarray,
    distal: np.ndarray,
    radius: np.ndarray,
    own: np.ndarray,
    ra: np.ndarray,
    rb: np.ndarray,
    rr: np.ndarray,
) -> tuple[np.ndarray, int]:
    """The NumPy formulation of line_of_sight_kernel (segment_hits_capsules and
    point_capsule_distance), and the number of hits a contained joint ignored."""
    vis = valid.copy()
    idx = np.flatnonzero(vis)
    cap_ok = valid[proximal] & valid[distal]
    a = np.concatenate([points[proximal][cap_ok], ra])
    b = np.concatenate([points[distal][cap_ok], rb])
    r = np.concatenate([radius[cap_ok], rr])
    own_ = np.concatenate([own[idx][:, cap_ok], np.zeros((len(idx), len(rr)), bool)], axis=1)
    if r.size == 0 or idx.size == 0:
        return vis, 0
    pts = points[idx]
    hits = segment_hits_capsules(origin, pts, a, b, r)
    inside = point_capsule_distance(pts[:, None, :], a[None], b[None], r[None]) <= 0.0
    vis[idx] = ~(hits & ~own_ & ~inside).any(axis=1)
    return vis, int((hits & ~own_ & inside).sum())


def test_line_of_sight_kernel_matches_the_numpy_formulation() -> None:
    rng = np.random.default_rng(2024)
    J, C = 17, 12
    hidden = inside_ignored = visible = 0
    for _ in range(400):
        origin = rng.normal(size=3)
        origin *= rng.uniform(1.5, 3.5) / np.linalg.norm(origin)
        points = rng.uniform(-0.4, 0.4, (J, 3))
        valid = rng.random(J) < 0.85
        points[~valid] = np.nan  # invalid joints may hold anything
        proximal = rng.integers(0, J, C)
        distal = rng.integers(0, J, C)
        radius = rng.uniform(0.0, 0.15, C)
        own = rng.random((J, C)) < 0.2
        n_robot = int(rng.integers(0, 7))
        ra = rng.uniform(-0.6, 0.6, (n_robot, 3))
        rb = ra + rng.normal(scale=0.3, size=(n_robot, 3))
        rr = rng.uniform(0.0, 0.12, n_robot)
        if n_robot and rng.random() < 0.3:  # a joint at a robot capsule's axis: contained
            j = int(rng.choice(np.flatnonzero(valid)))
            points[j] = ra[0] + 0.5 * (rb[0] - ra[0])
        ref, ignored = _line_of_sight_ref(
            origin, points, valid, proximal, distal, radius, own, ra, rb, rr
        )
        out = np.empty(J, dtype=bool)
        n = line_of_sight_kernel(
            origin, points, valid, proximal, distal, radius, own, ra, rb, rr, out
        )
        np.testing.assert_array_equal(out, ref)
        assert n == ref.sum()
        hidden += int((valid & ~ref).sum())
        visible += int(ref.sum())
        inside_ignored += ignored
    # the data exercise every outcome: hidden, visible, hits ignored because of containment
    assert hidden > 300 and visible > 1000 and inside_ignored > 20


def test_line_of_sight_kernel_reports_invalid_input() -> None:
    origin = np.array([-2.0, 0.0, 1.0])
    points = np.zeros((3, 3))
    points[2] = [0.5, 0.0, 1.0]
    valid = np.ones(3, dtype=bool)
    prox, dist = np.array([0]), np.array([1])
    radius, own = np.array([0.1]), np.zeros((3, 1), dtype=bool)
    ra, rb, rr = np.zeros((1, 3)), np.ones((1, 3)), np.array([0.05])
    out = np.empty(3, dtype=bool)
    args = (origin, points, valid, prox, dist, radius, own, ra, rb, rr, out)
    assert line_of_sight_kernel(*args) >= 0
    bad_robot = ra.copy()
    bad_robot[0, 1] = np.nan
    assert line_of_sight_kernel(*args[:7], bad_robot, rb, rr, out) == -1
    assert line_of_sight_kernel(*args[:7], ra, rb, np.array([-0.1]), out) == -1
    assert line_of_sight_kernel(*args[:5], np.array([np.inf]), *args[6:]) == -1
    bad_points = points.copy()
    bad_points[2, 0] = np.nan
    assert line_of_sight_kernel(origin, bad_points, *args[2:]) == -1
    # ... unless the joint is invalid: invalid joints may hold anything
    valid[2] = False
    assert line_of_sight_kernel(origin, bad_points, *args[2:]) == 2
