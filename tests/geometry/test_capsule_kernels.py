"""The compiled capsule-pair kernels against the NumPy form of the same formulas."""

from __future__ import annotations

import numpy as np

from hrcsafe.geometry import capsules as C

TOL = 1e-9


def _close(a: np.ndarray, b: np.ndarray, tol: float = TOL) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_array_equal(np.isinf(a), np.isinf(b))
    fin = np.isfinite(a)
    np.testing.assert_allclose(a[fin], b[fin], rtol=tol, atol=tol)


def _numpy_pairs(ra, rb, rr, ha, hb, hr, valid):  # the NumPy version the kernel replaced
    off = ~valid
    ha = np.where(off[:, None], 0.0, ha)
    hb = np.where(off[:, None], 0.0, hb)
    hr = np.where(off, 0.0, hr)
    d1, d2 = rb - ra, hb - ha
    s, t, p, q, diff, axis = C._pair_core(ra, d1, ha, d2)
    dist = axis - (rr[:, None] + hr)
    co = axis <= C.COINCIDENT_DISTANCE
    normal = np.where(
        co[..., None],
        C._fallback_normals(d1, d2),
        diff / np.where(co, 1.0, axis)[..., None],
    )
    for arr in (s, t):
        arr[:, off] = np.nan
    for arr in (p, q, normal):
        arr[:, off] = np.nan
    dist[:, off] = np.inf
    return dist, s, t, p, q, normal


def test_capsule_pairs_match_numpy_including_degenerate_cases() -> None:
    rng = np.random.default_rng(0)
    for _ in range(40):
        n, m = 6, 12
        ra, rb = rng.normal(0, 0.5, (n, 3)), rng.normal(0, 0.5, (n, 3))
        ha, hb = rng.normal(0, 0.5, (m, 3)), rng.normal(0, 0.5, (m, 3))
        rb[0] = ra[0]  # a robot sphere
        hb[1] = ha[1]  # a human sphere
        ha[2], hb[2] = ra[1] + 0.3 * (rb[1] - ra[1]), rb[1] + 0.3 * (rb[1] - ra[1])  # collinear
        hb[3] = ha[3] + (rb[2] - ra[2])  # parallel
        ha[4] = 0.5 * (ra[3] + rb[3])  # axes that touch
        hb[4] = ha[4] + np.cross(rb[3] - ra[3], [0.0, 0.0, 1.0])
        rr, hr = rng.uniform(0.02, 0.1, n), rng.uniform(0.02, 0.1, m)
        valid = rng.uniform(size=m) > 0.2
        ha[~valid] = np.nan  # invalid capsules may hold anything
        got = C.capsule_pair_distances(ra, rb, rr, ha, hb, hr, valid)
        want = _numpy_pairs(ra, rb, rr, ha, hb, hr, valid)
        for g, w in zip(got, want, strict=True):
            _close(g, w)


def test_segment_hits_match_numpy() -> None:
    rng = np.random.default_rng(1)
    p0 = rng.normal(0, 1, 3)
    p1 = rng.normal(0, 1, (30, 3))
    a, b, r = rng.normal(0, 1, (9, 3)), rng.normal(0, 1, (9, 3)), rng.uniform(0.05, 0.5, 9)
    got = C.segment_hits_capsules(p0, p1, a, b, r)
    p0b = np.broadcast_to(p0, p1.shape)
    want = C._pair_core(p0b, p1 - p0b, a, b - a)[5] < r[None, :]
    np.testing.assert_array_equal(got, want)
