"""Compiled (numba) kernels of the tracker bank (:mod:`hrcsafe.tracking.bank`).

One camera frame predicts, gates and updates a 9-state LKF and a 10-state EKF per joint.  The
batched NumPy version (:mod:`~hrcsafe.tracking.lkf`, :mod:`~hrcsafe.tracking.qekf`, the bank's
``_apply``) spends almost all of its ~300 us per frame in call overhead on ``(17, 9, 9)``
arrays; :func:`apply_frame` does the same per joint in one call, using the structure of the
matrices instead of dense products:

* the transition matrices are identity plus a few blocks (``F = I + dt N + ...``), so
  :math:`F P F^T` is a few row and column operations;
* with :math:`H = [I_m\\;0]` the Joseph form :math:`(I - KH) P (I - KH)^T + K R K^T` is
  :math:`P - K P_{m:} - (\\cdot)_{:m} K^T + K R K^T`, never a dense ``(n, n)`` product.

The formulas are those of the docstrings of :mod:`~hrcsafe.tracking.lkf`,
:mod:`~hrcsafe.tracking.qekf` and ``TrackerBank._apply``; the results agree with them to
rounding (the tests compare both on a recorded camera run).  Kernels have explicit signatures:
compiled on first import, then loaded from the on-disk cache.
"""

from __future__ import annotations

import math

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

#: Layout of the ``params`` array of :func:`apply_frame`.
(
    P_REINIT,
    P_MIN_INTERVAL,
    P_WARMUP,
    P_CHI2,
    P_V_MAX_P,
    P_V_MAX_Q,
    P_A_MAX_P,
    P_A_MAX_Q,
    P_ALLOW_P,
    P_ALLOW_Q,
    P_LKF_WHITE_JERK,
    P_JERK_PSD,
    P_INIT_V,
    P_INIT_A,
    P_INIT_W,
    P_INIT_ALPHA,
) = range(16)
N_PARAMS = 16
#: Rows of the per-frame count table ``(8, 2)`` (as the bank's ``_R_*``).
R_INI, R_ACC, R_GV, R_GA, R_GM, R_REJ, R_BOTH, R_ANY = range(8)

_SMALL_ANGLE = 1e-3


@kernel(boolean(_R2, _R2, _RB1, float64))
def frame_values_ok(positions, quaternions, valid, tolerance):
    """The value checks of :func:`hrcsafe.tracking.frames.validate_frame`: valid joints have
    finite positions and quaternions of norm ``1 +- tolerance``."""
    for i in range(valid.shape[0]):
        if not valid[i]:
            continue
        for k in range(3):
            if not math.isfinite(positions[i, k]):
                return False
        s = 0.0
        for k in range(4):
            s += quaternions[i, k] * quaternions[i, k]
        norm = math.sqrt(s)
        if not (math.isfinite(norm) and abs(norm - 1.0) <= tolerance):
            return False
    return True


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
        s = 0.0
        for c in range(4):
            v = q0 * quat_t[0, c] + q1 * quat_t[1, c] + q2 * quat_t[2, c] + q3 * quat_t[3, c]
            out_q[i, c] = v
            s += v * v
        n = math.sqrt(s)
        for c in range(4):
            out_q[i, c] /= n


# ------------------------------------------------------------------------------- helpers


@helper
def _normalise_quaternion(x):
    """``x[0:4] /= |x[0:4]|`` (``qekf.normalise_quaternions``)."""
    n = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3])
    for k in range(4):
        x[k] /= n


@helper
def _inverse(S, out, work, m):
    """Inverse of a small ``(m, m)`` matrix (Gauss-Jordan, partial pivoting) into ``out``
    (``m`` a literal at the call sites, for unrolled loops)."""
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
def _joseph(x, P, r, S_inv, R, K, KR, T, n, m):
    """Joseph-form update of one joint (``lkf.joseph_update``) with ``H = [I_m 0]``.

    ``K = P[:, :m] S^-1``, ``x += K r``, ``P = sym((I - KH) P (I - KH)^T + K R K^T)``;
    ``K``, ``KR`` (n, m) and ``T`` (n, n) are work arrays.  The callers pass the sizes ``n``,
    ``m`` as literals: with constant loop bounds the compiler unrolls and vectorises the loops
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


@helper
def _lkf_predict(x, P, dt, q_rate, white_jerk, jerk_psd, T):
    """``lkf.predict`` of one joint: ``x = F x``, ``P = F P F^T + Q(dt)``."""
    d = dt
    h = 0.5 * d * d
    for i in range(3):
        x[i] = x[i] + d * x[i + 3] + h * x[i + 6]
        x[i + 3] = x[i + 3] + d * x[i + 6]
    # T = F P (rows), then P = T F^T (columns)
    for j in range(9):
        for i in range(3):
            T[i, j] = P[i, j] + d * P[i + 3, j] + h * P[i + 6, j]
            T[i + 3, j] = P[i + 3, j] + d * P[i + 6, j]
            T[i + 6, j] = P[i + 6, j]
    for i in range(9):
        for j in range(3):
            P[i, j] = T[i, j] + d * T[i, j + 3] + h * T[i, j + 6]
            P[i, j + 3] = T[i, j + 3] + d * T[i, j + 6]
            P[i, j + 6] = T[i, j + 6]
    if white_jerk:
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
    else:
        for i in range(9):
            P[i, i] += dt * q_rate[i]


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
def _ekf_predict(x, P, dt, q_rate, dq, E, Rb, Fq, T):
    """``qekf.predict`` of one bone: ``x = f(x, dt)`` renormalised, ``P = F P F^T + Q(dt)``.

    ``dq`` (4,), ``E`` (4, 3), ``Rb`` (4, 4), ``Fq`` (4, 10), ``T`` (10, 10) are work arrays.
    """
    d = dt
    # phi = d (w + 0.5 d a), and delta q(phi) with E = d delta q / d phi (qekf._delta_quat)
    p0 = d * (x[4] + 0.5 * (d * x[7]))
    p1 = d * (x[5] + 0.5 * (d * x[8]))
    p2 = d * (x[6] + 0.5 * (d * x[9]))
    th2 = p0 * p0 + p1 * p1 + p2 * p2
    th = math.sqrt(th2)
    half = 0.5 * th
    sin_h = math.sin(half)
    cos_h = math.cos(half)
    if th < _SMALL_ANGLE:
        s = 0.5 - th2 / 48.0 + th2 * th2 / 3840.0
        c = -1.0 / 24.0 + th2 / 960.0
    else:
        s = sin_h / th
        c = (half * cos_h - sin_h) / (th * th2)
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
    # state: q = Rbar(q) dq, w += d a, then renormalised
    for i in range(4):
        x[i] = Rb[i, 0] * dq[0] + Rb[i, 1] * dq[1] + Rb[i, 2] * dq[2] + Rb[i, 3] * dq[3]
    for k in range(3):
        x[4 + k] = x[4 + k] + d * x[7 + k]
    _normalise_quaternion(x)
    # T = F P: rows 0-3 dense (Fq), rows 4-6 P[4+k] + d P[7+k], rows 7-9 unchanged
    for j in range(10):
        for i in range(4):
            v = 0.0
            for k in range(10):
                v += Fq[i, k] * P[k, j]
            T[i, j] = v
        for k in range(3):
            T[4 + k, j] = P[4 + k, j] + d * P[7 + k, j]
            T[7 + k, j] = P[7 + k, j]
    # P = T F^T
    for i in range(10):
        for j in range(4):
            v = 0.0
            for k in range(10):
                v += T[i, k] * Fq[j, k]
            P[i, j] = v
        for k in range(3):
            P[i, 4 + k] = T[i, 4 + k] + d * T[i, 7 + k]
            P[i, 7 + k] = T[i, 7 + k]
    for i in range(10):
        P[i, i] += dt * q_rate[i]


@kernel(
    void(
        _F2, _F3, _F2, _F3, _F1, _F2, _F2, _F1,
        _R2, _R2, _RB1, float64,
        _R2, _R2, _R1, _R1, _R1,
        _I2,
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
    params,
    counts,
):
    """``TrackerBank._apply``: predict, gate and update the joints valid in one base-frame
    measurement (positions ``z_p`` (J, 3), quaternions ``z_q`` (J, 4), ``valid`` (J,)) at
    stamp ``t``, in place; ``counts[row, pair]`` (rows ``R_*``, pair 0 position, 1
    orientation) receives the per-frame tallies."""
    nj = valid.shape[0]
    for r in range(8):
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
    reinit = params[P_REINIT]
    min_interval = params[P_MIN_INTERVAL]
    warmup = params[P_WARMUP]
    chi2 = params[P_CHI2]
    white_jerk = params[P_LKF_WHITE_JERK] != 0.0
    T9 = np.empty((9, 9))
    K9 = np.empty((9, 3))
    KR9 = np.empty((9, 3))
    KR10 = np.empty((10, 4))
    T10 = np.empty((10, 10))
    K10 = np.empty((10, 4))
    dq = np.empty(4)
    E = np.empty((4, 3))
    Rb = np.empty((4, 4))
    Fq = np.empty((4, 10))
    S3 = np.empty((3, 3))
    S4 = np.empty((4, 4))
    Si3 = np.empty((3, 3))
    Si4 = np.empty((4, 4))
    W3 = np.empty((3, 3))
    W4 = np.empty((4, 4))
    rp = np.empty(3)
    rq = np.empty(4)
    for b in range(nj):
        vis = valid[b]
        since0 = t - t_acc[0, b]
        since1 = t - t_acc[1, b]
        ini0 = vis and since0 > reinit
        ini1 = vis and since1 > reinit
        gated0 = vis and not ini0
        gated1 = vis and not ini1
        dt0 = t - t_f[b] if gated0 else 0.0
        dt1 = t - t_f[b] if gated1 else 0.0
        _lkf_predict(lx[b], lP[b], dt0, lkf_q_rate, white_jerk, params[P_JERK_PSD], T9)
        _ekf_predict(ex[b], eP[b], dt1, ekf_q_rate, dq, E, Rb, Fq, T10)
        if not vis:
            # occluded: predicted over dt = 0 (the quaternion renormalised), nothing else
            _normalise_quaternion(ex[b])
            counts[R_ANY, 1] += 1
            continue
        t_f[b] = t
        # innovations and their covariances
        for k in range(3):
            rp[k] = z_p[b, k] - lx[b, k]
        dot = 0.0
        for k in range(4):
            dot += z_q[b, k] * ex[b, k]
        sign = -1.0 if dot < 0.0 else 1.0
        for k in range(4):
            rq[k] = sign * z_q[b, k] - ex[b, k]
        for i in range(3):
            for j in range(3):
                S3[i, j] = lP[b, i, j] + Rp[i, j]
        for i in range(4):
            for j in range(4):
                S4[i, j] = eP[b, i, j] + Rq[i, j]
        _inverse(S3, Si3, W3, 3)
        _inverse(S4, Si4, W4, 4)
        # gates: Table 1 plausibility (beyond the noise allowance) and chi-square
        jump0 = math.sqrt(rp[0] * rp[0] + rp[1] * rp[1] + rp[2] * rp[2])
        nq = math.sqrt(rq[0] * rq[0] + rq[1] * rq[1] + rq[2] * rq[2] + rq[3] * rq[3])
        jump1 = 4.0 * math.asin(min(0.5 * nq, 1.0))
        d2_0 = 0.0
        for i in range(3):
            for j in range(3):
                d2_0 += rp[i] * Si3[i, j] * rp[j]
        d2_1 = 0.0
        for i in range(4):
            for j in range(4):
                d2_1 += rq[i] * Si4[i, j] * rq[j]
        tau0 = since0 if since0 > min_interval else min_interval
        tau1 = since1 if since1 > min_interval else min_interval
        warm0 = gated0 and n_acc[0, b] >= warmup
        warm1 = gated1 and n_acc[1, b] >= warmup
        ex0 = jump0 - params[P_ALLOW_P]
        ex1 = jump1 - params[P_ALLOW_Q]
        gv0 = warm0 and ex0 > params[P_V_MAX_P] * tau0
        gv1 = warm1 and ex1 > params[P_V_MAX_Q] * tau1
        ga0 = warm0 and ex0 > params[P_A_MAX_P] * (tau0 * tau0)
        ga1 = warm1 and ex1 > params[P_A_MAX_Q] * (tau1 * tau1)
        gm0 = gated0 and d2_0 > chi2
        gm1 = gated1 and d2_1 > chi2
        rej0 = gv0 or ga0 or gm0
        rej1 = gv1 or ga1 or gm1
        acc0 = gated0 and not rej0
        acc1 = gated1 and not rej1
        # updates, then (re-)initialisations
        if acc0:
            _joseph(lx[b], lP[b], rp, Si3, Rp, K9, KR9, T9, 9, 3)
        if acc1:
            _joseph(ex[b], eP[b], rq, Si4, Rq, K10, KR10, T10, 10, 4)
        _normalise_quaternion(ex[b])
        if ini0:
            for i in range(9):
                lx[b, i] = 0.0
                for j in range(9):
                    lP[b, i, j] = 0.0
            for i in range(3):
                lx[b, i] = z_p[b, i]
                lP[b, 3 + i, 3 + i] = params[P_INIT_V] ** 2
                lP[b, 6 + i, 6 + i] = params[P_INIT_A] ** 2
                for j in range(3):
                    lP[b, i, j] = Rp[i, j]
        if ini1:
            nz = math.sqrt(z_q[b, 0] ** 2 + z_q[b, 1] ** 2 + z_q[b, 2] ** 2 + z_q[b, 3] ** 2)
            for i in range(10):
                ex[b, i] = 0.0
                for j in range(10):
                    eP[b, i, j] = 0.0
            for i in range(4):
                ex[b, i] = z_q[b, i] / nz
                for j in range(4):
                    eP[b, i, j] = Rq[i, j]
            for i in range(3):
                eP[b, 4 + i, 4 + i] = params[P_INIT_W] ** 2
                eP[b, 7 + i, 7 + i] = params[P_INIT_ALPHA] ** 2
        used0 = acc0 or ini0
        used1 = acc1 or ini1
        if used0:
            t_acc[0, b] = t
        if used1:
            t_acc[1, b] = t
        if ini0:
            n_acc[0, b] = 1.0
        elif acc0:
            n_acc[0, b] += 1.0
        if ini1:
            n_acc[1, b] = 1.0
        elif acc1:
            n_acc[1, b] += 1.0
        counts[R_INI, 0] += ini0
        counts[R_INI, 1] += ini1
        counts[R_ACC, 0] += acc0
        counts[R_ACC, 1] += acc1
        counts[R_GV, 0] += gv0
        counts[R_GV, 1] += gv1
        counts[R_GA, 0] += ga0
        counts[R_GA, 1] += ga1
        counts[R_GM, 0] += gm0
        counts[R_GM, 1] += gm1
        counts[R_REJ, 0] += rej0
        counts[R_REJ, 1] += rej1
        counts[R_BOTH, 0] += used0 and used1
        counts[R_BOTH, 1] += rej0 or rej1
        counts[R_ANY, 0] += ini0 or ini1


@kernel(boolean(_R2, _R2, _R1, _R2, float64, float64, _F2, _F2, boolean[:]))
def estimate_kernel(lx, ex, t_f, t_acc, t, timeout, xl, xe, joint_valid):
    """``TrackerBank.estimate``: every joint's mean extrapolated from its filter time to ``t``
    (``lkf.extrapolate``, ``qekf.extrapolate``) into ``xl`` (J, 9), ``xe`` (J, 10), and
    ``joint_valid`` (an accepted position and orientation within ``timeout``).  Returns whether
    any joint is valid; invalid joints are not written (the caller fills them)."""
    any_valid = False
    for b in range(lx.shape[0]):
        joint_valid[b] = t - t_acc[0, b] <= timeout and t - t_acc[1, b] <= timeout
        any_valid = any_valid or joint_valid[b]
        d = t - t_f[b]
        for k in range(3):
            p, v, a = lx[b, k], lx[b, 3 + k], lx[b, 6 + k]
            xl[b, k] = p + d * (v + (0.5 * d) * a)
            xl[b, 3 + k] = v + d * a
            xl[b, 6 + k] = a
        # phi = d (w + 0.5 d a); q = Rbar(q) delta q(phi), renormalised; w + d a; a
        p0 = d * (ex[b, 4] + 0.5 * (d * ex[b, 7]))
        p1 = d * (ex[b, 5] + 0.5 * (d * ex[b, 8]))
        p2 = d * (ex[b, 6] + 0.5 * (d * ex[b, 9]))
        th2 = p0 * p0 + p1 * p1 + p2 * p2
        th = math.sqrt(th2)
        if th < _SMALL_ANGLE:
            s = 0.5 - th2 / 48.0 + th2 * th2 / 3840.0
        else:
            s = math.sin(0.5 * th) / th
        c0, c1, c2, c3 = math.cos(0.5 * th), s * p0, s * p1, s * p2
        w, x, y, z = ex[b, 0], ex[b, 1], ex[b, 2], ex[b, 3]
        q0 = w * c0 + -x * c1 + -y * c2 + -z * c3
        q1 = x * c0 + w * c1 + z * c2 + -y * c3
        q2 = y * c0 + -z * c1 + w * c2 + x * c3
        q3 = z * c0 + y * c1 + -x * c2 + w * c3
        n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        xe[b, 0], xe[b, 1], xe[b, 2], xe[b, 3] = q0 / n, q1 / n, q2 / n, q3 / n
        for k in range(3):
            xe[b, 4 + k] = ex[b, 4 + k] + d * ex[b, 7 + k]
            xe[b, 7 + k] = ex[b, 7 + k]
    return any_valid
