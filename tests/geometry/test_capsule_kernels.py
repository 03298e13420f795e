"""The compiled capsule kernels (through hrcsafe.geometry.capsules) against the NumPy reference
forms of the same formulas (capsule_reference.py), degenerate cases included."""

from __future__ import annotations

import capsule_reference as R
import numpy as np
import pytest

from assertions import assert_close
from hrcsafe.geometry import capsules as C


def _unique(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Where the closest points of segments along ``d1`` and ``d2`` (broadcasting) are unique:
    not parallel, or one of them a point.  (Parallel overlapping segments have a continuum of
    minimisers; which one is found depends on the rounding.  The reference sums in the
    kernels' order, so that they agree there too, but only the distance is compared.)"""
    c = np.cross(d1, d2)
    l1, l2 = np.linalg.norm(d1, axis=-1), np.linalg.norm(d2, axis=-1)
    return (np.linalg.norm(c, axis=-1) > 1e-6 * l1 * l2) | (l1 == 0.0) | (l2 == 0.0)


def _degenerate_capsules(rng: np.random.Generator, n: int = 6, m: int = 12):
    """Random robot (n) and human (m) capsules with a sphere each, collinear, parallel and
    touching axes."""
    ra, rb = rng.normal(0, 0.5, (n, 3)), rng.normal(0, 0.5, (n, 3))
    ha, hb = rng.normal(0, 0.5, (m, 3)), rng.normal(0, 0.5, (m, 3))
    rb[0] = ra[0]  # a robot sphere
    hb[1] = ha[1]  # a human sphere
    ha[2], hb[2] = ra[1] + 0.3 * (rb[1] - ra[1]), rb[1] + 0.3 * (rb[1] - ra[1])  # collinear
    hb[3] = ha[3] + (rb[2] - ra[2])  # parallel
    ha[4] = 0.5 * (ra[3] + rb[3])  # axes that touch
    hb[4] = ha[4] + np.cross(rb[3] - ra[3], [0.0, 0.0, 1.0])
    ha[5], hb[5] = ra[0], ra[0] + [0.0, 0.2, 0.0]  # a human axis from the robot sphere's centre
    ha[6], hb[6] = ra[4], rb[4]  # identical axes
    rr, hr = rng.uniform(0.02, 0.1, n), rng.uniform(0.02, 0.1, m)
    return ra, rb, rr, ha, hb, hr


def _degenerate_segments(rng: np.random.Generator, k: int = 400):
    """A batch of segment pairs, a quarter parallel, a quarter collinear, some zero-length."""
    p0, p1, q0, q1 = (rng.normal(size=(k, 3)) for _ in range(4))
    p1[:100] = p0[:100] + 0.8 * (q1[:100] - q0[:100])
    q0[100:200] = p0[100:200] + 2.0 * (p1[100:200] - p0[100:200])
    q1[100:200] = p0[100:200] - 0.5 * (p1[100:200] - p0[100:200])
    p1[200:250] = p0[200:250]
    q1[225:300] = q0[225:300]
    q0[300:320], q1[300:320] = p0[300:320], p1[300:320]  # identical
    q0[320:340] = p0[320:340] + 0.5 * (p1[320:340] - p0[320:340])  # touching: T-junction
    return p0, p1, q0, q1


# --------------------------------------------------------------------------------------------
# capsule pairs (capsule_pairs_kernel, min_pair_distance_batch)
# --------------------------------------------------------------------------------------------


def test_capsule_pairs_match_the_reference_including_degenerate_cases() -> None:
    rng = np.random.default_rng(0)
    for _ in range(40):
        ra, rb, rr, ha, hb, hr = _degenerate_capsules(rng)
        valid = rng.uniform(size=len(hr)) > 0.2
        ha[~valid] = np.nan  # invalid capsules may hold anything
        got = C.capsule_pair_distances(ra, rb, rr, ha, hb, hr, valid)
        want = R.capsule_pairs(ra, rb, rr, ha, hb, hr, valid)
        assert_close(got.distance, want[0])
        assert_close(got.normal, want[5])
        unique = _unique((rb - ra)[:, None], (hb - ha)[None]) | ~valid
        for g, w in zip(got[1:5], want[1:5], strict=True):
            assert_close(g[unique], w[unique])


def test_capsule_pair_normal_fallbacks_match_the_reference_exactly() -> None:
    """Coincident closest points take the fallback normal: the same unit vector in both forms
    (common perpendicular, perpendicular to the robot axis, to the human axis, +z)."""
    ra = np.array([[-1.0, 0, 0], [0.0, 0, 0], [0.0, 0, 2], [0.5, 0.5, 0.5]])
    rb = np.array([[1.0, 0, 0], [2.0, 0, 0], [0.0, 0, 2], [0.5, 0.5, 0.5]])
    ha = np.array([[0.0, -1, 0], [1.0, 0, 0], [0.0, -1, 2], [0.5, 0.5, 0.5]])
    hb = np.array([[0.0, 1, 0], [3.0, 0, 0], [0.0, 1, 2], [0.5, 0.5, 0.5]])
    rr, hr = np.full(4, 0.05), np.full(4, 0.1)
    got = C.capsule_pair_distances(ra, rb, rr, ha, hb, hr)
    want = R.capsule_pairs(ra, rb, rr, ha, hb, hr)
    for g, w in zip(got, want, strict=True):
        assert_close(g, w)
    for i in range(4):  # the coincident pairs
        np.testing.assert_allclose(got.distance[i, i], -0.15, rtol=0, atol=1e-15)
        np.testing.assert_allclose(got.normal[i, i], want[5][i, i], rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.abs(got.normal[0, 0]), [0.0, 0.0, 1.0], rtol=0, atol=1e-15)
    assert got.normal[1, 1, 0] == 0.0 and got.normal[2, 2, 1] == 0.0  # perpendicular to x, y
    np.testing.assert_array_equal(got.normal[3, 3], [0.0, 0.0, 1.0])  # two spheres: +z


def test_min_capsule_distances_match_the_reference() -> None:
    rng = np.random.default_rng(6)
    K, n, m = 30, 6, 12
    caps = [_degenerate_capsules(rng, n, m) for _ in range(K)]
    ra, rb, _, ha, hb, _ = (np.stack(x) for x in zip(*caps, strict=True))
    rr, hr = caps[0][2], caps[0][5]
    valid = rng.uniform(size=(K, m)) > 0.3
    valid[3] = False  # an instant without a human capsule
    ha[~valid] = np.nan
    got = C.min_capsule_distances(ra, rb, rr, ha, hb, hr, valid)
    want = R.min_capsule_distances(ra, rb, rr, ha, hb, hr, valid)
    assert_close(got[0], want[0])
    for g, w in zip(got[1:], want[1:], strict=True):
        np.testing.assert_array_equal(g, w)
    assert got[0][3] == np.inf and got[1][3] == got[2][3] == -1


def test_the_one_instant_distance_is_the_reference_and_never_looks_safe_on_nan() -> None:
    """``min_capsule_distance`` (the braking check's, without checks) is the reference's
    minimum at each instant; a non-finite robot capsule gives nan, not a number."""
    rng = np.random.default_rng(16)
    n, m = 6, 12
    for _ in range(40):
        ra, rb, rr, ha, hb, hr = _degenerate_capsules(rng, n, m)
        valid = rng.uniform(size=m) > 0.3
        got = C.min_capsule_distance(ra, rb, rr, ha, hb, hr, valid)
        want = R.min_capsule_distances(ra[None], rb[None], rr, ha[None], hb[None], hr, valid[None])
        assert_close(np.array([got[0]]), want[0])
        assert (got[1], got[2]) == (int(want[1][0]), int(want[2][0]))
    assert C.min_capsule_distance(ra, rb, rr, ha, hb, hr, np.zeros(m, bool)) == (np.inf, -1, -1)
    ra[2, 1] = np.nan
    assert np.isnan(C.min_capsule_distance(ra, rb, rr, ha, hb, hr, np.ones(m, bool))[0])


# --------------------------------------------------------------------------------------------
# occlusion (segments_hit_kernel)
# --------------------------------------------------------------------------------------------


def test_segment_hits_match_the_reference() -> None:
    rng = np.random.default_rng(1)
    p0 = rng.normal(0, 1, 3)
    p1 = rng.normal(0, 1, (30, 3))
    a, b, r = rng.normal(0, 1, (9, 3)), rng.normal(0, 1, (9, 3)), rng.uniform(0.05, 0.5, 9)
    got = C.segment_hits_capsules(p0, p1, a, b, r)
    np.testing.assert_array_equal(got, R.segment_hits(p0, p1, a, b, r))
    assert got.any() and not got.all()


# --------------------------------------------------------------------------------------------
# the broadcasting functions (segment_pairs_kernel, point_segment_kernel)
# --------------------------------------------------------------------------------------------


def test_segment_segment_matches_the_reference_including_degenerate_cases() -> None:
    rng = np.random.default_rng(2)
    p0, p1, q0, q1 = _degenerate_segments(rng)
    unique = _unique(p1 - p0, q1 - q0)
    assert 150 < (~unique).sum() < 250  # parallel and collinear rows
    for args in ((p0, p1, q0, q1), (q0, q1, p0, p1)):
        got = C.closest_points_segment_segment(*args)
        want = R.closest_points_segment_segment(*args)
        assert_close(got.distance, want[4])
        for g, w in zip(got[:4], want[:4], strict=True):
            assert_close(g[unique], w[unique])


@pytest.mark.parametrize(
    "shapes",
    [
        ((3,), (3,), (3,), (3,)),
        ((4, 1, 3), (4, 1, 3), (1, 5, 3), (1, 5, 3)),
        ((2, 3, 3), (3,), (3, 3), (2, 1, 3)),
        ((0, 3), (3,), (0, 3), (3,)),
    ],
)
def test_segment_segment_broadcasts_as_the_reference(shapes) -> None:
    rng = np.random.default_rng(3)
    args = [rng.normal(size=s) for s in shapes]
    got = C.closest_points_segment_segment(*args)
    for g, w in zip(got, R.closest_points_segment_segment(*args), strict=True):
        assert np.shape(g) == np.shape(w)
        assert_close(g, w)


def test_point_segment_matches_the_reference() -> None:
    rng = np.random.default_rng(4)
    x, a, b = (rng.normal(size=(300, 3)) for _ in range(3))
    b[:40] = a[:40]  # zero-length segments
    x[40:80] = a[40:80] - 0.5 * (b[40:80] - a[40:80])  # beyond the ends, on the line
    x[80:120] = b[80:120] + 0.5 * (b[80:120] - a[80:120])
    x[120:140] = a[120:140] + 0.3 * (b[120:140] - a[120:140])  # on the segment
    got = C.closest_point_on_segment(x, a, b)
    for g, w in zip(got, R.closest_point_on_segment(x, a, b), strict=True):
        assert_close(g, w)
    np.testing.assert_array_equal(got.t[:40], 0.0)
    np.testing.assert_array_equal(got.point[:40], a[:40])
    np.testing.assert_array_equal(got.t[40:80], 0.0)
    np.testing.assert_array_equal(got.t[80:120], 1.0)
    # broadcasting, and the surface distance of point_capsule_distance
    xs, ab = rng.normal(size=(5, 1, 3)), rng.normal(size=(2, 4, 3))
    r = rng.uniform(0.0, 0.3, 4)
    got = C.closest_point_on_segment(xs, ab[0], ab[1])
    for g, w in zip(got, R.closest_point_on_segment(xs, ab[0], ab[1]), strict=True):
        assert_close(g, w)
    assert_close(C.point_capsule_distance(xs, ab[0], ab[1], r), got.distance - r)
