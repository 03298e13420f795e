"""Compiled (numba) kernels of the tracker bank (:mod:`hrcsafe.tracking.bank`).

These are the implementations of the bank's filter formulas: the position LKF of
:mod:`hrcsafe.tracking.lkf`, the orientation EKF of :mod:`hrcsafe.tracking.qekf` (their module
docstrings give the models) and the gating and (re-)initialisation rules of
:mod:`hrcsafe.tracking.bank`.  :func:`apply_frame` predicts, gates and updates a 9-state LKF and
a 10-state EKF per joint for one camera frame, in one call, built from one helper per equation or
rule (:func:`hrcsafe._jit.helper`); it uses the structure of the matrices instead of dense products:

* the transition matrices are identity plus a few blocks (``F = I + dt N + ...``), so
  :math:`F P F^T` is a few row and column operations;
* with :math:`H = [I_m\\;0]` the Joseph form :math:`(I - KH) P (I - KH)^T + K R K^T` is
  :math:`P - K P_{m:} - (\\cdot)_{:m} K^T + K R K^T`, never a dense ``(n, n)`` product.

Settings come in as typed values (:class:`GateParams`, :class:`ProcessParams`), never as
index-coded arrays.  The NumPy reference forms of these formulas, written plainly and vectorised
over the joints, live in the tests (``tests/tracking/filter_reference.py``): the tests check them
against ground truth, finite differences and consistency statistics, and these kernels against
them (to rounding).  Kernels have explicit signatures: compiled on first import, then loaded from
the on-disk cache (:mod:`hrcsafe._jit`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import boolean, float64, int64, types, void

from hrcsafe._jit import helper, kernel

_R1 = types.Array(float64, 1, "A", readonly=True)
_R2 = types.Array(float64, 2, "A", readonly=True)
_RB1 = types.Array(boolean, 1, "A", readonly=True)
_F1 = float64[:]
_F2 = float64[:, :]
_F3 = float64[:, :, :]
_I2 = int64[:, :]

#: State size of a joint's position LKF ([p, v, a]) and its measurement size (position).
LKF_DIM, POSITION_DIM = 9, 3
#: State size of a bone's orientation EKF ([q, omega, alpha]) and its measurement size (q).
EKF_DIM, QUATERNION_DIM = 10, 4
#: Rotation angle [rad] below which :math:`s(\\theta)` and :math:`c(\\theta)` of the EKF's
#: :math:`\\delta q(\\phi)` and its Jacobian are evaluated by their Taylor series.
SMALL_ANGLE = 1e-3
#: Rows of the per-frame count table ``counts[row, pair]`` of :func:`apply_frame` (pair 0:
#: position, 1: orientation): (re-)initialised, accepted by the gates, rejected by the velocity,
#: acceleration and chi-square gates, rejected by any gate; row ``R_BOTH`` holds [joints with
#: both measurements used, joints with one rejected], row ``R_ANY`` [joints (re-)initialised,
#: joints occluded].
R_INI, R_ACC, R_GV, R_GA, R_GM, R_REJ, R_BOTH, R_ANY = range(8)
#: Number of rows of the count table.
N_COUNT_ROWS = 8


class GateParams(NamedTuple):
    """The gating rules of :func:`apply_frame` for one camera (``GateSettings`` and the
    camera's noise allowances).

    ``reinit_after_s`` [s]: a joint without an accepted measurement for longer is
    (re-)initialised; ``min_interval_s`` [s]: :math:`\\tau_{min}`; ``warmup_updates``: accepted
    measurements before the plausibility gates apply; ``chi2_threshold``: gate on the squared
    Mahalanobis distance; ``max_linear_velocity`` [m/s], ``max_angular_velocity`` [rad/s],
    ``max_linear_acceleration`` [m/s^2], ``max_angular_acceleration`` [rad/s^2]: the Table 1
    thresholds; ``allowance_position`` [m], ``allowance_orientation`` [rad]: the part of a
    jump the plausibility gates ignore (the camera's noise).
    """

    reinit_after_s: float
    min_interval_s: float
    warmup_updates: float
    chi2_threshold: float
    max_linear_velocity: float
    max_angular_velocity: float
    max_linear_acceleration: float
    max_angular_acceleration: float
    allowance_position: float
    allowance_orientation: float


class ProcessParams(NamedTuple):
    """The scalar process settings of :func:`apply_frame` (``LkfSettings``, ``EkfSettings``).

    ``jerk_psd`` [m^2/s^5]: :math:`q_j` of the white-jerk LKF model; ``init_velocity_std``
    [m/s], ``init_acceleration_std`` [m/s^2], ``init_omega_std`` [rad/s], ``init_alpha_std``
    [rad/s^2]: standard deviations of the rates of a (re-)initialised joint;
    ``level_max_log``, ``level_rate``, ``level_rise``, ``level_dead_zone``, ``level_nis_cap``:
    the LKF's noise-level adaptation
    (:mod:`hrcsafe.tracking.lkf`; ``level_max_log = 0``: off).
    """

    jerk_psd: float
    init_velocity_std: float
    init_acceleration_std: float
    init_omega_std: float
    init_alpha_std: float
    level_max_log: float
    level_rate: float
    level_rise: float
    level_dead_zone: float
    level_nis_cap: float


_GATE = types.NamedUniTuple(float64, len(GateParams._fields), GateParams)
_PROCESS = types.NamedUniTuple(float64, len(ProcessParams._fields), ProcessParams)


@kernel(boolean(_R2, _R2, _RB1, float64, float64))
def frame_values_ok(positions, quaternions, valid, tolerance, max_range):
    """The value checks of :func:`hrcsafe.tracking.frames.validate_frame`: valid joints have
    finite positions within ``max_range`` of the camera (per coordinate) and quaternions of
    norm ``1 +- tolerance``."""
    for i in range(valid.shape[0]):
        if not valid[i]:
            continue
        for k in range(3):
            if not abs(positions[i, k]) <= max_range:
                return False
        s = 0.0
        for k in range(4):
            s += quaternions[i, k] * quaternions[i, k]
        norm = math.sqrt(s)
        if not (math.isfinite(norm) and abs(norm - 1.0) <= tolerance):
            return False
    return True


# ----------------------------------------------------------------- quaternion algebra


@helper
def _normalise_quaternion(x):
    """``x[0:4] /= |x[0:4]|``."""
    n = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3])
    for k in range(4):
        x[k] /= n


@helper
def _left_into(p, out):
    """:math:`L(p)` into ``out`` (4, 4): ``p ⊗ q = L(p) q``."""
    w, x, y, z = p[0], p[1], p[2], p[3]
    out[0, 0], out[0, 1], out[0, 2], out[0, 3] = w, -x, -y, -z
    out[1, 0], out[1, 1], out[1, 2], out[1, 3] = x, w, -z, y
    out[2, 0], out[2, 1], out[2, 2], out[2, 3] = y, z, w, -x
    out[3, 0], out[3, 1], out[3, 2], out[3, 3] = z, -y, x, w


@helper
def _right_into(q, out):
    """:math:`\\bar R(q)` into ``out`` (4, 4): ``p ⊗ q = \\bar R(q) p``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out[0, 0], out[0, 1], out[0, 2], out[0, 3] = w, -x, -y, -z
    out[1, 0], out[1, 1], out[1, 2], out[1, 3] = x, w, z, -y
    out[2, 0], out[2, 1], out[2, 2], out[2, 3] = y, -z, w, x
    out[3, 0], out[3, 1], out[3, 2], out[3, 3] = z, y, -x, w


@helper
def _times_quaternion(p0, p1, p2, p3, q):
    """:math:`p \\otimes q = \\bar R(q)\\,p` for ``q = q[0:4]`` (the rows of
    :func:`_right_into`)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return (
        w * p0 + -x * p1 + -y * p2 + -z * p3,
        x * p0 + w * p1 + z * p2 + -y * p3,
        y * p0 + -z * p1 + w * p2 + x * p3,
        z * p0 + y * p1 + -x * p2 + w * p3,
    )


@kernel(void(_R2, _R2, _RB1, _R2, _R1, _R2, _F2, _F2))
def measurement_kernel(positions, quaternions, valid, rot_t, trans, quat_t, out_p, out_q):
    """A camera frame in the base frame: ``p @ rot_t + trans`` and ``q @ quat_t`` renormalised,
    with placeholders (0, identity) for invalid joints (``TrackerBank._ingest``)."""
    for i in range(valid.shape[0]):
        if valid[i]:
            p0, p1, p2 = positions[i, 0], positions[i, 1], positions[i, 2]
            q0, q1, q2, q3 = (
                quaternions[i, 0],
                quaternions[i, 1],
                quaternions[i, 2],
                quaternions[i, 3],
            )
        else:
            p0, p1, p2 = 0.0, 0.0, 0.0
            q0, q1, q2, q3 = 1.0, 0.0, 0.0, 0.0
        for c in range(3):
            out_p[i, c] = (p0 * rot_t[0, c] + p1 * rot_t[1, c] + p2 * rot_t[2, c]) + trans[c]
        for c in range(4):
            out_q[i, c] = (
                q0 * quat_t[0, c] + q1 * quat_t[1, c] + q2 * quat_t[2, c] + q3 * quat_t[3, c]
            )
        _normalise_quaternion(out_q[i])


# ---------------------------------------------------------------- linear algebra


@helper
def _inverse(S, out, work, m):
    """Inverse of a small ``(m, m)`` matrix (Gauss-Jordan, partial pivoting) into ``out``
    (``m`` a constant at the call sites, for unrolled loops)."""
    for i in range(m):
        for j in range(m):
            work[i, j] = S[i, j]
            out[i, j] = 1.0 if i == j else 0.0
    for c in range(m):
        p = c
        big = abs(work[c, c])
        for r in range(c + 1, m):
            if abs(work[r, c]) > big:
                big = abs(work[r, c])
                p = r
        if p != c:
            for j in range(m):
                work[c, j], work[p, j] = work[p, j], work[c, j]
                out[c, j], out[p, j] = out[p, j], out[c, j]
        d = work[c, c]
        for j in range(m):
            work[c, j] /= d
            out[c, j] /= d
        for r in range(m):
            if r != c:
                f = work[r, c]
                if f != 0.0:
                    for j in range(m):
                        work[r, j] -= f * work[c, j]
                        out[r, j] -= f * out[c, j]


@helper
def _add_scaled_noise(P, dt, q_rate, n):
    """``P += dt diag(q_rate)``: the process noise :math:`Q_{ref}\\,\\Delta t/\\Delta t_{ref}`
    (``q_rate`` the diagonal of :math:`Q_{ref}/\\Delta t_{ref}`)."""
    for i in range(n):
        P[i, i] += dt * q_rate[i]


# ----------------------------------------------------------------- position LKF (lkf)


@helper
def _lkf_transition(x, P, d, T):
    """``x = F x``, ``P = F P F^T`` with the constant-acceleration
    :math:`F(d) = [[I, dI, d^2/2 I], [0, I, dI], [0, 0, I]]`; ``T`` (9, 9) is a work array."""
    h = 0.5 * d * d
    for i in range(3):
        x[i] = x[i] + d * x[i + 3] + h * x[i + 6]
        x[i + 3] = x[i + 3] + d * x[i + 6]
    # T = F P (rows), then P = T F^T (columns)
    for j in range(LKF_DIM):
        for i in range(3):
            T[i, j] = P[i, j] + d * P[i + 3, j] + h * P[i + 6, j]
            T[i + 3, j] = P[i + 3, j] + d * P[i + 6, j]
            T[i + 6, j] = P[i + 6, j]
    for i in range(LKF_DIM):
        for j in range(3):
            P[i, j] = T[i, j] + d * T[i, j + 3] + h * T[i, j + 6]
            P[i, j + 3] = T[i, j + 3] + d * T[i, j + 6]
            P[i, j + 6] = T[i, j + 6]


@helper
def _add_white_jerk_noise(P, dt, jerk_psd):
    """``P += Q(dt)`` of the white-jerk model,
    :math:`q_j [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]]
    \\otimes I_3`."""
    c00 = dt**5 / 20.0 * jerk_psd
    c01 = dt**4 / 8.0 * jerk_psd
    c02 = dt**3 / 6.0 * jerk_psd
    c11 = dt**3 / 3.0 * jerk_psd
    c12 = dt**2 / 2.0 * jerk_psd
    c22 = dt * jerk_psd
    for k in range(3):
        P[k, k] += c00
        P[k, 3 + k] += c01
        P[3 + k, k] += c01
        P[k, 6 + k] += c02
        P[6 + k, k] += c02
        P[3 + k, 3 + k] += c11
        P[3 + k, 6 + k] += c12
        P[6 + k, 3 + k] += c12
        P[6 + k, 6 + k] += c22


@helper
def _lkf_add_noise(P, dt, q_rate, white_jerk, jerk_psd, m):
    """``P += m Q(dt)`` (model ``"scaled"`` or, with ``white_jerk``, ``"white_jerk"``)."""
    if white_jerk:
        _add_white_jerk_noise(P, dt, jerk_psd * m)
    else:
        _add_scaled_noise(P, dt * m, q_rate, LKF_DIM)


@helper
def _lkf_predict(x, P, dt, q_rate, white_jerk, jerk_psd, level, T):
    """LKF prediction of one joint: ``x = F x``, ``P = F P F^T + e^{level} Q(dt)`` (``level``
    the joint's log noise level, 0 without adaptation)."""
    _lkf_transition(x, P, dt, T)
    _lkf_add_noise(P, dt, q_rate, white_jerk, jerk_psd, math.exp(level))


@helper
def _noise_level_step(level, d2, max_log, rate, rise, dead_zone, cap):
    r"""The log noise level after a gated position innovation of squared Mahalanobis distance
    ``d2`` (:mod:`hrcsafe.tracking.lkf`, noise-level adaptation): above the dead zone
    :math:`d_z^2` it rises by :math:`\kappa_r(\min(d^2, c)/d_z^2 - 1)`, else it moves by
    :math:`\kappa(d^2/3 - 1)`; clipped to :math:`[0, \ell_{max}]`."""
    if d2 > dead_zone:
        nxt = level + rise * (min(d2, cap) / dead_zone - 1.0)
    else:
        nxt = level + rate * (d2 / POSITION_DIM - 1.0)
    return min(max(nxt, 0.0), max_log)


@helper
def _lkf_extrapolate(x, d, out):
    """Mean-only LKF prediction ``out = F(d) x`` (as ``p + d (v + d/2 a)``, ``v + d a``)."""
    for k in range(3):
        p, v, a = x[k], x[3 + k], x[6 + k]
        out[k] = p + d * (v + (0.5 * d) * a)
        out[3 + k] = v + d * a
        out[6 + k] = a


@helper
def _lkf_initialise(x, P, z, R, init_velocity_std, init_acceleration_std):
    """(Re-)initialisation from a position ``z``: ``x = [z, 0, 0]``,
    ``P = blkdiag(R, sigma_v^2 I_3, sigma_a^2 I_3)``."""
    for i in range(LKF_DIM):
        x[i] = 0.0
        for j in range(LKF_DIM):
            P[i, j] = 0.0
    for i in range(3):
        x[i] = z[i]
        P[3 + i, 3 + i] = init_velocity_std**2
        P[6 + i, 6 + i] = init_acceleration_std**2
        for j in range(3):
            P[i, j] = R[i, j]


# -------------------------------------------------------------- orientation EKF (qekf)


@helper
def _swept_rotation(x, d):
    """The rotation vector :math:`\\phi = d\\,(\\omega + \\tfrac12 d\\,\\alpha)` of an EKF
    state ``x`` over a step ``d``."""
    return (
        d * (x[4] + 0.5 * (d * x[7])),
        d * (x[5] + 0.5 * (d * x[8])),
        d * (x[6] + 0.5 * (d * x[9])),
    )


@helper
def _delta_quaternion(p0, p1, p2):
    """:math:`\\delta q(\\phi) = [\\cos(\\theta/2),\\; s(\\theta)\\,\\phi]`,
    :math:`s = \\sin(\\theta/2)/\\theta` (Taylor series below :data:`SMALL_ANGLE`).

    Returns ``theta, theta^2, theta/2, sin(theta/2), cos(theta/2), s``.
    """
    th2 = p0 * p0 + p1 * p1 + p2 * p2
    th = math.sqrt(th2)
    half = 0.5 * th
    sin_h = math.sin(half)
    cos_h = math.cos(half)
    if th < SMALL_ANGLE:
        s = 0.5 - th2 / 48.0 + th2 * th2 / 3840.0
    else:
        s = sin_h / th
    return th, th2, half, sin_h, cos_h, s


@helper
def _delta_quaternion_c(th, th2, half, sin_h, cos_h):
    """:math:`c(\\theta) = s'(\\theta)/\\theta = (\\tfrac12\\theta\\cos(\\theta/2) -
    \\sin(\\theta/2))/\\theta^3` of the Jacobian :math:`E = \\partial\\delta q/\\partial\\phi`
    (Taylor series below :data:`SMALL_ANGLE`)."""
    if th < SMALL_ANGLE:
        return -1.0 / 24.0 + th2 / 960.0
    return (half * cos_h - sin_h) / (th * th2)


@helper
def _angular_rates_step(x, d, out):
    """``omega + d alpha``, ``alpha`` of an EKF state ``x`` into ``out[4:10]``."""
    for k in range(3):
        out[4 + k] = x[4 + k] + d * x[7 + k]
        out[7 + k] = x[7 + k]


@helper
def _ekf_predict(x, P, dt, q_rate, dq, E, Rb, Fq, T):
    """EKF prediction of one bone: ``x = f(x, dt)`` renormalised, ``P = F P F^T + Q(dt)``.

    ``dq`` (4,), ``E`` (4, 3), ``Rb`` (4, 4), ``Fq`` (4, 10), ``T`` (10, 10) are work arrays.
    """
    d = dt
    # delta q(phi) and E = d delta q / d phi = [-s phi^T / 2; s I + c phi phi^T]
    p0, p1, p2 = _swept_rotation(x, d)
    th, th2, half, sin_h, cos_h, s = _delta_quaternion(p0, p1, p2)
    c = _delta_quaternion_c(th, th2, half, sin_h, cos_h)
    dq[0], dq[1], dq[2], dq[3] = cos_h, s * p0, s * p1, s * p2
    phi = (p0, p1, p2)
    for k in range(3):
        E[0, k] = (-0.5 * s) * phi[k]
        for i in range(3):
            E[1 + i, k] = (c * phi[i]) * phi[k]
        E[1 + k, k] += s
    # Fq: the first four rows of F, [L(dq), G d, G d^2/2] with G = Rbar(q) E
    _right_into(x, Rb)
    for i in range(4):
        for k in range(3):
            g = 0.0
            for j in range(4):
                g += Rb[i, j] * E[j, k]
            Fq[i, 4 + k] = g * d
            Fq[i, 7 + k] = g * (0.5 * d * d)
    _left_into(dq, Fq)
    # state: q = dq ⊗ q = Rbar(q) dq, w += d a, then renormalised
    x[0], x[1], x[2], x[3] = _times_quaternion(dq[0], dq[1], dq[2], dq[3], x)
    _angular_rates_step(x, d, x)
    _normalise_quaternion(x)
    # T = F P: rows 0-3 dense (Fq), rows 4-6 P[4+k] + d P[7+k], rows 7-9 unchanged
    for j in range(EKF_DIM):
        for i in range(4):
            v = 0.0
            for k in range(EKF_DIM):
                v += Fq[i, k] * P[k, j]
            T[i, j] = v
        for k in range(3):
            T[4 + k, j] = P[4 + k, j] + d * P[7 + k, j]
            T[7 + k, j] = P[7 + k, j]
    # P = T F^T
    for i in range(EKF_DIM):
        for j in range(4):
            v = 0.0
            for k in range(EKF_DIM):
                v += T[i, k] * Fq[j, k]
            P[i, j] = v
        for k in range(3):
            P[i, 4 + k] = T[i, 4 + k] + d * T[i, 7 + k]
            P[i, 7 + k] = T[i, 7 + k]
    _add_scaled_noise(P, dt, q_rate, EKF_DIM)


@helper
def _ekf_extrapolate(x, d, out):
    """Mean-only EKF prediction ``out = f(x, d)``, its quaternion renormalised."""
    p0, p1, p2 = _swept_rotation(x, d)
    _, _, _, _, cos_h, s = _delta_quaternion(p0, p1, p2)
    out[0], out[1], out[2], out[3] = _times_quaternion(cos_h, s * p0, s * p1, s * p2, x)
    _normalise_quaternion(out)
    _angular_rates_step(x, d, out)


@helper
def _ekf_initialise(x, P, z, R, init_omega_std, init_alpha_std):
    """(Re-)initialisation from a quaternion ``z``: ``x = [z / |z|, 0, 0]``,
    ``P = blkdiag(R, sigma_w^2 I_3, sigma_alpha^2 I_3)``."""
    nz = math.sqrt(z[0] ** 2 + z[1] ** 2 + z[2] ** 2 + z[3] ** 2)
    for i in range(EKF_DIM):
        x[i] = 0.0
        for j in range(EKF_DIM):
            P[i, j] = 0.0
    for i in range(4):
        x[i] = z[i] / nz
        for j in range(4):
            P[i, j] = R[i, j]
    for i in range(3):
        P[4 + i, 4 + i] = init_omega_std**2
        P[7 + i, 7 + i] = init_alpha_std**2


# ------------------------------------------------------------- measurement update


@helper
def _position_innovation(z, x, r):
    """``r = z - H x = z - x[0:3]``."""
    for k in range(3):
        r[k] = z[k] - x[k]


@helper
def _quaternion_innovation(z, x, r):
    """``r = z' - q`` with ``z' = -z`` when ``z . q < 0`` (the sign of the prediction)."""
    dot = 0.0
    for k in range(4):
        dot += z[k] * x[k]
    sign = -1.0 if dot < 0.0 else 1.0
    for k in range(4):
        r[k] = sign * z[k] - x[k]


@helper
def _innovation_cov_inverse(P, R, S, S_inv, work, m):
    """:math:`S^{-1}` of the innovation covariance :math:`S = H P H^T + R = P_{:m,:m} + R`
    into ``S_inv`` (``S``, ``work`` are work arrays)."""
    for i in range(m):
        for j in range(m):
            S[i, j] = P[i, j] + R[i, j]
    _inverse(S, S_inv, work, m)


@helper
def _mahalanobis_sq(r, S_inv, m):
    """:math:`d^2 = r^T S^{-1} r`."""
    d2 = 0.0
    for i in range(m):
        for j in range(m):
            d2 += r[i] * S_inv[i, j] * r[j]
    return d2


@helper
def _joseph(x, P, r, S_inv, R, K, KR, T, n, m):
    """Joseph-form update of one joint with ``H = [I_m 0]``.

    ``K = P[:, :m] S^-1``, ``x += K r``, ``P = sym((I - KH) P (I - KH)^T + K R K^T)``;
    ``K``, ``KR`` (n, m) and ``T`` (n, n) are work arrays.  The callers pass the sizes ``n``,
    ``m`` as constants: with constant loop bounds the compiler unrolls and vectorises the loops
    (measured: 35 us -> 8 us for the 2 x 17 updates of a frame).
    """
    for i in range(n):
        for j in range(m):
            s = 0.0
            for k in range(m):
                s += P[i, k] * S_inv[k, j]
            K[i, j] = s
    for i in range(n):
        s = 0.0
        for k in range(m):
            s += K[i, k] * r[k]
        x[i] += s
        for j in range(m):
            v = 0.0
            for k in range(m):
                v += K[i, k] * R[k, j]
            KR[i, j] = v
    # T = (I - KH) P = P - K P[:m, :]
    for i in range(n):
        for j in range(n):
            s = P[i, j]
            for k in range(m):
                s -= K[i, k] * P[k, j]
            T[i, j] = s
    # P = T (I - KH)^T + K R K^T = T - T[:, :m] K^T + (K R) K^T, then symmetrised
    for i in range(n):
        for j in range(n):
            s = T[i, j]
            for k in range(m):
                s -= T[i, k] * K[j, k]
            v = 0.0
            for k in range(m):
                v += KR[i, k] * K[j, k]
            P[i, j] = s + v
    for i in range(n):
        for j in range(i + 1, n):
            v = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = v
            P[j, i] = v


# -------------------------------------------------------------------- bank rules (bank)


@helper
def _position_jump(r):
    """Length :math:`\\|r\\|` [m] of a position innovation."""
    return math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])


@helper
def _rotation_angle(r):
    """Angle [rad] between two unit quaternions ``z``, ``q`` (``z . q >= 0``) from their
    difference ``r``: :math:`\\|z - q\\| = 2 \\sin(\\theta/4)`."""
    n = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3])
    return 4.0 * math.asin(min(0.5 * n, 1.0))


@helper
def _gate_interval(since, min_interval):
    """:math:`\\tau = \\max(t - t_{acc}, \\tau_{min})`."""
    return since if since > min_interval else min_interval


@helper
def _plausibility_gates(warm, jump, allowance, max_velocity, max_acceleration, tau):
    """Table 1 gates of a warmed-up filter: the jump beyond the noise allowance implies a
    velocity error above ``max_velocity`` (``jump / tau``) or an acceleration error above
    ``max_acceleration`` (``jump / tau^2``).  Returns ``(velocity, acceleration)`` failed."""
    excess = jump - allowance
    return (
        warm and excess > max_velocity * tau,
        warm and excess > max_acceleration * (tau * tau),
    )


@helper
def _chi2_gate(gated, d2, threshold):
    """The statistical gate: the squared Mahalanobis distance exceeds the chi-square
    quantile."""
    return gated and d2 > threshold


@helper
def _record_use(t_acc, n_acc, pair, b, t, ini, acc):
    """Stamp of the last used measurement, and the count of accepted measurements since the
    (re-)initialisation (the initialising one included)."""
    if acc or ini:
        t_acc[pair, b] = t
    if ini:
        n_acc[pair, b] = 1.0
    elif acc:
        n_acc[pair, b] += 1.0


@helper
def _count_pair(counts, pair, ini, acc, gv, ga, gm, rej):
    """The tallies of one joint's position (``pair`` 0) or orientation (1) measurement."""
    counts[R_INI, pair] += ini
    counts[R_ACC, pair] += acc
    counts[R_GV, pair] += gv
    counts[R_GA, pair] += ga
    counts[R_GM, pair] += gm
    counts[R_REJ, pair] += rej


@kernel(
    void(
        _F2, _F3, _F2, _F3, _F1, _F2, _F2, _F1,
        _R2, _R2, _RB1, float64,
        _R2, _R2, _R1, _R1, boolean, _GATE, _PROCESS,
        _I2, _F1,
    )
)  # fmt: skip
def apply_frame(
    lx,
    lP,
    ex,
    eP,
    t_f,
    t_acc,
    n_acc,
    scalars,
    z_p,
    z_q,
    valid,
    t,
    Rp,
    Rq,
    lkf_q_rate,
    ekf_q_rate,
    white_jerk,
    gate,
    process,
    counts,
    level,
):
    """``TrackerBank._apply``: predict, gate and update the joints valid in one base-frame
    measurement (positions ``z_p`` (J, 3), quaternions ``z_q`` (J, 4), ``valid`` (J,)) at
    stamp ``t``, in place, with the camera's covariances ``Rp``, ``Rq``, the process noise
    rates ``lkf_q_rate`` (9,), ``ekf_q_rate`` (10,) (the LKF's model ``"white_jerk"`` when
    ``white_jerk``) and the settings ``gate``, ``process``; ``counts[row, pair]`` (rows
    ``R_*``, pair 0 position, 1 orientation) receives the per-frame tallies; ``level`` (J,)
    holds each joint's LKF log noise level (updated after each gated position innovation when
    ``process.level_max_log > 0``; 0 at a (re-)initialisation)."""
    nj = valid.shape[0]
    for r in range(N_COUNT_ROWS):
        counts[r, 0] = 0
        counts[r, 1] = 0
    any_vis = False
    for b in range(nj):
        if valid[b]:
            any_vis = True
    if not any_vis:
        counts[R_ANY, 1] = nj
        return
    if t > scalars[0]:
        scalars[0] = t
    T9 = np.empty((LKF_DIM, LKF_DIM))
    K9 = np.empty((LKF_DIM, POSITION_DIM))
    KR9 = np.empty((LKF_DIM, POSITION_DIM))
    KR10 = np.empty((EKF_DIM, QUATERNION_DIM))
    T10 = np.empty((EKF_DIM, EKF_DIM))
    K10 = np.empty((EKF_DIM, QUATERNION_DIM))
    dq = np.empty(4)
    E = np.empty((4, 3))
    Rb = np.empty((4, 4))
    Fq = np.empty((4, EKF_DIM))
    S3 = np.empty((POSITION_DIM, POSITION_DIM))
    S4 = np.empty((QUATERNION_DIM, QUATERNION_DIM))
    Si3 = np.empty((POSITION_DIM, POSITION_DIM))
    Si4 = np.empty((QUATERNION_DIM, QUATERNION_DIM))
    W3 = np.empty((POSITION_DIM, POSITION_DIM))
    W4 = np.empty((QUATERNION_DIM, QUATERNION_DIM))
    rp = np.empty(POSITION_DIM)
    rq = np.empty(QUATERNION_DIM)
    for b in range(nj):
        vis = valid[b]
        # (re-)initialised without gating after reinit_after_s without an accepted measurement
        since0 = t - t_acc[0, b]
        since1 = t - t_acc[1, b]
        ini0 = vis and since0 > gate.reinit_after_s
        ini1 = vis and since1 > gate.reinit_after_s
        gated0 = vis and not ini0
        gated1 = vis and not ini1
        dt0 = t - t_f[b] if gated0 else 0.0
        dt1 = t - t_f[b] if gated1 else 0.0
        _lkf_predict(lx[b], lP[b], dt0, lkf_q_rate, white_jerk, process.jerk_psd, level[b], T9)
        _ekf_predict(ex[b], eP[b], dt1, ekf_q_rate, dq, E, Rb, Fq, T10)
        if not vis:
            # occluded: predicted over dt = 0 (the quaternion renormalised), nothing else
            _normalise_quaternion(ex[b])
            counts[R_ANY, 1] += 1
            continue
        t_f[b] = t
        # innovations and their covariances
        _position_innovation(z_p[b], lx[b], rp)
        _quaternion_innovation(z_q[b], ex[b], rq)
        _innovation_cov_inverse(lP[b], Rp, S3, Si3, W3, POSITION_DIM)
        _innovation_cov_inverse(eP[b], Rq, S4, Si4, W4, QUATERNION_DIM)
        # gates: Table 1 plausibility (beyond the noise allowance) and chi-square
        tau0 = _gate_interval(since0, gate.min_interval_s)
        tau1 = _gate_interval(since1, gate.min_interval_s)
        warm0 = gated0 and n_acc[0, b] >= gate.warmup_updates
        warm1 = gated1 and n_acc[1, b] >= gate.warmup_updates
        gv0, ga0 = _plausibility_gates(
            warm0, _position_jump(rp), gate.allowance_position,
            gate.max_linear_velocity, gate.max_linear_acceleration, tau0,
        )  # fmt: skip
        gv1, ga1 = _plausibility_gates(
            warm1, _rotation_angle(rq), gate.allowance_orientation,
            gate.max_angular_velocity, gate.max_angular_acceleration, tau1,
        )  # fmt: skip
        d2p = _mahalanobis_sq(rp, Si3, POSITION_DIM)
        if gated0 and process.level_max_log > 0.0:
            # noise-level adaptation; a level that rises with this innovation gives the
            # prediction its extra noise now, and the gate and the update judge the
            # measurement with it (a filter too stiff for a quick move sees it first)
            lv = _noise_level_step(
                level[b], d2p, process.level_max_log, process.level_rate,
                process.level_rise, process.level_dead_zone, process.level_nis_cap,
            )  # fmt: skip
            if lv > level[b]:
                extra = math.exp(lv) - math.exp(level[b])
                _lkf_add_noise(lP[b], dt0, lkf_q_rate, white_jerk, process.jerk_psd, extra)
                _innovation_cov_inverse(lP[b], Rp, S3, Si3, W3, POSITION_DIM)
                d2p = _mahalanobis_sq(rp, Si3, POSITION_DIM)
            level[b] = lv
        gm0 = _chi2_gate(gated0, d2p, gate.chi2_threshold)
        gm1 = _chi2_gate(gated1, _mahalanobis_sq(rq, Si4, QUATERNION_DIM), gate.chi2_threshold)
        rej0 = gv0 or ga0 or gm0
        rej1 = gv1 or ga1 or gm1
        acc0 = gated0 and not rej0
        acc1 = gated1 and not rej1
        # updates, then (re-)initialisations
        if acc0:
            _joseph(lx[b], lP[b], rp, Si3, Rp, K9, KR9, T9, LKF_DIM, POSITION_DIM)
        if acc1:
            _joseph(ex[b], eP[b], rq, Si4, Rq, K10, KR10, T10, EKF_DIM, QUATERNION_DIM)
        _normalise_quaternion(ex[b])
        if ini0:
            _lkf_initialise(
                lx[b], lP[b], z_p[b], Rp, process.init_velocity_std, process.init_acceleration_std
            )
            level[b] = 0.0
        if ini1:
            _ekf_initialise(
                ex[b], eP[b], z_q[b], Rq, process.init_omega_std, process.init_alpha_std
            )
        _record_use(t_acc, n_acc, 0, b, t, ini0, acc0)
        _record_use(t_acc, n_acc, 1, b, t, ini1, acc1)
        _count_pair(counts, 0, ini0, acc0, gv0, ga0, gm0, rej0)
        _count_pair(counts, 1, ini1, acc1, gv1, ga1, gm1, rej1)
        counts[R_BOTH, 0] += (acc0 or ini0) and (acc1 or ini1)
        counts[R_BOTH, 1] += rej0 or rej1
        counts[R_ANY, 0] += ini0 or ini1


@kernel(boolean(_R2, _R2, _R1, _R2, float64, float64, _F2, _F2, boolean[:]))
def estimate_kernel(lx, ex, t_f, t_acc, t, timeout, xl, xe, joint_valid):
    """``TrackerBank.estimate``: every joint's mean extrapolated from its filter time to ``t``
    into ``xl`` (J, 9), ``xe`` (J, 10), and ``joint_valid`` (an accepted position and
    orientation within ``timeout``).  Returns whether any joint is valid; the caller overwrites
    the rows of the invalid joints."""
    any_valid = False
    for b in range(lx.shape[0]):
        joint_valid[b] = t - t_acc[0, b] <= timeout and t - t_acc[1, b] <= timeout
        any_valid = any_valid or joint_valid[b]
        d = t - t_f[b]
        _lkf_extrapolate(lx[b], d, xl[b])
        _ekf_extrapolate(ex[b], d, xe[b])
    return any_valid
