"""NumPy reference forms of the barrier formulas (eqs. 7-17, 22), for the tests.

The package implements each formula once, in compiled kernels (``hrcsafe.control._kernels``).
These are the same formulas written plainly, vectorised over links: the tests check them
against finite differences and brute force, and the kernels against them (to tolerances).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from hrcsafe.control._kernels import FORM_PAPER, FORM_SEPARATION
from hrcsafe.control.barriers import BarrierRows, CapsuleBarrier
from hrcsafe.geometry.capsules import capsule_pair_distances, closest_point_on_segment
from hrcsafe.geometry.transforms import cross
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotKinematics


def point_motion(x_h, x_a, v_a, a_a, omega, alpha):
    """Eq. 22: velocity and acceleration of the point ``x_h`` of a rigid link whose first
    joint ``J_a`` is at ``x_a`` with ``v_a``, ``a_a``, and whose angular velocity and
    acceleration are ``omega``, ``alpha`` (all ``(..., 3)``)."""
    d = np.asarray(x_h, float) - np.asarray(x_a, float)
    wd = cross(np.asarray(omega, float), d)
    v_h = np.asarray(v_a, float) + wd
    a_h = np.asarray(a_a, float) + cross(np.asarray(omega, float), wd) + cross(alpha, d)
    return v_h, a_h


class BarrierGeometry(NamedTuple):
    """Eq. 9 and its derivatives' ingredients, per link: ``h`` [m], ``hd`` [m/s], the normal
    ``n`` (from the human point to the control point), the curvature term
    :math:`(\\|\\dot r\\|^2 - \\dot h^2)/\\|r\\|` and :math:`n^T\\ddot x_h`."""

    h: np.ndarray
    hd: np.ndarray
    normal: np.ndarray
    curvature: np.ndarray
    human_acc_n: np.ndarray


def barrier_geometry(x_c, v_c, x_h, v_h, a_h, radius_sum, ds) -> BarrierGeometry:
    """:math:`h, \\dot h` and the drift parts of :math:`\\ddot h` for point pairs ``(n, 3)``."""
    r = x_c - x_h
    dist = np.maximum(np.sqrt(np.einsum("ij,ij->i", r, r)), 1e-9)
    n = r / dist[:, None]
    rd = v_c - v_h
    hd = np.einsum("ij,ij->i", n, rd)
    curv = (np.einsum("ij,ij->i", rd, rd) - hd * hd) / dist
    return BarrierGeometry(dist - radius_sum - ds, hd, n, curv, np.einsum("ij,ij->i", n, a_h))


def _slides(x, g, w, horizon):
    """Whether a closest point at parameter ``x`` slides within ``horizon`` (derivations 2b)."""
    inside = (x > 0.0) & (x < 1.0)
    return (
        inside | ((x <= 0.0) & (g + w * horizon <= 0.0)) | ((x >= 1.0) & (g + w * horizon >= 0.0))
    )


def sliding_correction(r, rd, d1, d1dot, d2, d2dot, s, u, point_slides: bool, horizon: float):
    """Derivations 2b: :math:`w_F^TM_{FF}^{-1}w_F/\\|r\\|` per row (``(n, 3)`` inputs)."""
    dot = lambda x, y: np.einsum("ij,ij->i", x, y)  # noqa: E731
    dist = np.maximum(np.sqrt(dot(r, r)), 1e-9)
    m11, m22, m12 = dot(d1, d1), dot(d2, d2), -dot(d1, d2)
    w1 = dot(rd, d1) + dot(r, d1dot)
    w2 = -(dot(rd, d2) + dot(r, d2dot))
    ok1, ok2 = point_slides & (m11 > 1e-20), m22 > 1e-20
    with np.errstate(invalid="ignore", divide="ignore"):
        rate1 = np.where(ok2 & (u > 0) & (u < 1), w1 - m12 * w2 / m22, w1)
        rate2 = np.where(ok1 & (s > 0) & (s < 1), w2 - m12 * w1 / m11, w2)
    free1 = ok1 & _slides(s, dot(r, d1), rate1, horizon)
    free2 = ok2 & _slides(u, -dot(r, d2), rate2, horizon)
    det = m11 * m22 - m12 * m12
    with np.errstate(invalid="ignore", divide="ignore"):
        both = np.where(
            det > 1e-9 * m11 * m22,
            (m22 * w1 * w1 - 2 * m12 * w1 * w2 + m11 * w2 * w2) / det,
            np.maximum(w1 * w1 / m11, w2 * w2 / m22),
        )
        c = np.where(
            free1 & free2, both, np.where(free1, w1 * w1 / m11, np.where(free2, w2 * w2 / m22, 0.0))
        )
    return c / dist


def paper_barrier(h, hd, a_e: float, b_e: float):
    """Eq. 10 (``nan`` where ``h <= 0``, outside its domain)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        hh = np.where(h > 0, h, np.nan)
        return -np.log(hh / (1.0 + hh)) + a_e * b_e * hd * hd / (1.0 + b_e * hd * hd)


def paper_cartesian_terms(g: BarrierGeometry, a_e: float, b_e: float):
    """:math:`a_{Bi}` (eq. 12) and :math:`b_{Bi}` (eq. 13):
    :math:`\\dot B_i = a_{Bi}\\ddot x_{c,i} + b_{Bi}`."""
    h, hd = g.h, g.hd
    dB_dhd = 2.0 * a_e * b_e * hd / (1.0 + b_e * hd * hd) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        hh = np.where(h > 0, h, np.nan)
        dB_dh = -1.0 / (hh * (1.0 + hh))
    return dB_dhd[:, None] * g.normal, dB_dh * hd + dB_dhd * (g.curvature - g.human_acc_n)


def hocbf_cartesian_terms(g: BarrierGeometry, k0: float, k1: float):
    """``(c, e)`` with :math:`\\ddot h + k_1\\dot h + k_0 h = c\\,\\ddot x_{c,i} + e`."""
    return g.normal, g.curvature - g.human_acc_n + k1 * g.hd + k0 * g.h


def separation_terms(g: BarrierGeometry, v_c, v_h, Jn, drift_n, p):
    """Derivations 2c: ``(u_max, upper)`` of the separation rows
    :math:`-\\Delta t\\, n^TJ\\ddot q \\le u_{max} - u + \\Delta t\\, n^T\\dot J\\dot q`."""
    u = -np.einsum("ki,ki->k", g.normal, v_c)
    v = np.maximum(p.human_speed, np.einsum("ki,ki->k", g.normal, v_h))
    a = np.minimum(p.deceleration, p.joint_deceleration * np.abs(Jn).sum(axis=1))
    gap = g.h - v * (p.reaction_time + p.step) - p.step * np.maximum(u, 0.0)
    u_max = np.where(gap > 0, np.sqrt(v * v + 2 * a * np.maximum(gap, 0)) - v, 0.0)
    return u_max, u_max - u + p.step * drift_n


def reference_rows(barrier: CapsuleBarrier, kin: RobotKinematics, human: HumanState) -> BarrierRows:
    """The rows of :meth:`CapsuleBarrier.rows` in plain NumPy (one person)."""
    sk = barrier.skeleton
    links = barrier.links
    ra, rb = kin.capsule_a[links], kin.capsule_b[links]
    rr = barrier.robot.capsules.radius[links]
    ha, hb = sk.capsule_endpoints(human.positions)
    hvalid = sk.capsule_valid(human.joint_valid)
    if not hvalid.any():
        return barrier.empty(kin.qd.shape[0])
    k = np.arange(len(links))
    if barrier.control_point == "closest":
        pairs = capsule_pair_distances(ra, rb, rr, ha, hb, sk.capsule_radius, hvalid)
        j = np.argmin(pairs.distance, axis=1)
        x_c, x_h = pairs.p_robot[k, j], pairs.p_human[k, j]
        s_c, u_h = pairs.s[k, j], pairs.t[k, j]
    else:
        x_mid = 0.5 * (ra + rb)
        off = ~hvalid[:, None]
        ps = closest_point_on_segment(
            x_mid[:, None, :], np.where(off, 0.0, ha)[None], np.where(off, 0.0, hb)[None]
        )
        d = ps.distance - rr[:, None] - sk.capsule_radius[None, :]
        j = np.argmin(np.where(hvalid[None, :], d, np.inf), axis=1)
        x_c, x_h = x_mid, ps.point[k, j]
        s_c, u_h = np.full(len(links), 0.5), ps.t[k, j]
    prox, dist_j = sk.capsule_proximal[j], sk.capsule_distal[j]
    v_h, a_h = point_motion(
        x_h,
        human.positions[prox],
        human.velocities[prox],
        human.accelerations[prox],
        human.omega[dist_j],
        human.alpha[dist_j],
    )
    pts = kin.link_origin.copy()
    pts[links] = x_c
    J = kin.point_jacobians(pts)[links]
    v_c = np.einsum("kij,j->ki", J, kin.qd)
    drift = kin.point_drifts(pts)[links]
    p = barrier.params
    g = barrier_geometry(x_c, v_c, x_h, v_h, a_h, rr + sk.capsule_radius[j], p.ds)
    if barrier.sliding:
        d1, d2 = rb - ra, human.positions[dist_j] - human.positions[prox]
        corr = sliding_correction(
            x_c - x_h, v_c - v_h, d1, cross(kin.link_omega[links], d1), d2,
            cross(human.omega[dist_j], d2), s_c, u_h, barrier.control_point == "closest",
            barrier.horizon,
        )  # fmt: skip
        g = g._replace(curvature=g.curvature - corr)
    Jn = np.einsum("ki,kij->kj", g.normal, J)
    drift_n = np.einsum("ki,ki->k", g.normal, drift)
    if barrier.formulation == FORM_PAPER:
        a_b, b_b = paper_cartesian_terms(g, p.a_e, p.b_e)
        B = paper_barrier(g.h, g.hd, p.a_e, p.b_e)
        dB_dhd = np.einsum("ki,ki->k", a_b, g.normal)
        A = dB_dhd[:, None] * Jn
        upper = p.gamma / B - b_b - dB_dhd * drift_n
    elif barrier.formulation == FORM_SEPARATION:
        B, upper = separation_terms(g, v_c, v_h, Jn, drift_n, p)
        A = -p.step * Jn
    else:
        _, e = hocbf_cartesian_terms(g, p.k0, p.k1)
        A, upper = -Jn, drift_n + e
        B = np.full(len(links), np.nan)
    # a row that is not finite cannot be met: violated (the filter falls back)
    violated = ~(np.isfinite(upper) & np.isfinite(A).all(axis=1))
    upper = np.where(violated, -np.inf, upper)
    return BarrierRows(
        links, A, upper, g.h, g.hd, B, j.astype(np.int64), x_c, x_h, violated,
        int(violated.sum()), p.ds, barrier.row_names,
    )  # fmt: skip
