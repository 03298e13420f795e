"""Compiled (numba) kernels of the safety cycle: barrier rows, QP cost, solution checks, PD law.

These are the implementations of the cycle's formulas (their NumPy reference forms live in the
tests): one entry point per stage, writing into arrays the caller allocates, built from one
helper per equation (:func:`hrcsafe._jit.helper`).  Settings come in as typed values
(:class:`BarrierParams`), never as index-coded arrays.  Every entry
point has an explicit signature (float64 inputs of any layout, read-only or not): it is compiled
when this module is imported and loaded from the on-disk cache afterwards
(:mod:`hrcsafe._jit`), so no compilation ever happens inside a control cycle.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from numba import boolean, float64, int64, types, void

from hrcsafe._jit import helper, kernel
from hrcsafe.geometry._kernels import ZERO_LENGTH_SQ, closest_on_segment, closest_points

_R1 = types.Array(float64, 1, "A", readonly=True)
_R2 = types.Array(float64, 2, "A", readonly=True)
_R3 = types.Array(float64, 3, "A", readonly=True)
_RI1 = types.Array(int64, 1, "A", readonly=True)
_RB1 = types.Array(boolean, 1, "A", readonly=True)
_F1 = float64[:]
_F2 = float64[:, :]
_I1 = int64[:]
_B1 = boolean[:]
_I32 = types.Array(types.int32, 1, "C")

#: Outcomes of the barrier kernel other than a count of violated rows (>= 0).
ROWS_NO_HUMAN, ROWS_NON_FINITE = -1, -2
#: Distance [m] below which the control point and the human point count as coincident (the
#: normal of eq. 9 is then taken along the current offset, floored at this length).
MIN_POINT_DISTANCE = 1e-9


class BarrierParams(NamedTuple):
    """Settings of the barrier kernel: :math:`D_s` [m], and the formulation's own (the paper's
    barrier, eqs. 10-13: :math:`\\gamma` [1/s], :math:`a_E` [-], :math:`b_E` [s^2/m^2]; the
    exponential barrier :math:`\\ddot h + k_1\\dot h + k_0 h \\ge 0`: :math:`k_0` [1/s^2],
    :math:`k_1` [1/s]); ``horizon`` [s]: a closest point at an axis end that starts sliding
    within it counts as sliding (the optimizer period: :func:`_slides`); the separation rows'
    (:func:`_separation_row`) ``human_speed`` [m/s], ``reaction_time`` [s], ``deceleration``
    [m/s^2] (a cap), ``step`` [s] and ``joint_deceleration`` [rad/s^2] (the share of the joint
    acceleration bound the rows may ask for)."""

    ds: float
    gamma: float = math.nan
    a_e: float = math.nan
    b_e: float = math.nan
    k0: float = math.nan
    k1: float = math.nan
    horizon: float = 0.0
    human_speed: float = math.nan
    reaction_time: float = math.nan
    deceleration: float = math.nan
    step: float = math.nan
    joint_deceleration: float = math.nan


_PARAMS = types.NamedUniTuple(float64, 12, BarrierParams)

#: The barrier kernel's formulations: the exponential barrier, the paper's (eqs. 10-13), the
#: separation (approach-speed) rows.
FORM_EXPONENTIAL, FORM_PAPER, FORM_SEPARATION = 0, 1, 2


class HumanLimits(NamedTuple):
    """The largest magnitude of each component of a valid joint's motion that the safety filter
    takes as a measurement of a person (beyond it the human state is refused and the robot
    brakes): position [m] in the robot base frame, velocity [m/s], acceleration [m/s^2],
    angular velocity [rad/s], angular acceleration [rad/s^2], and the largest inflation of a
    joint's capsules [m] (hidden body parts; an inflation is never negative)."""

    position: float
    velocity: float
    acceleration: float
    omega: float
    alpha: float
    inflation: float


_HUMAN_LIMITS = types.NamedUniTuple(float64, 6, HumanLimits)
#: Outcomes of :func:`human_check`.
HUMAN_OK, HUMAN_NON_FINITE, HUMAN_OUT_OF_RANGE, HUMAN_SHAPE = 0, 1, 2, 3


@helper
def _beyond(x, limit):
    """0 for a finite ``|x| <= limit``, :data:`HUMAN_NON_FINITE` or :data:`HUMAN_OUT_OF_RANGE`."""
    if not math.isfinite(x):
        return HUMAN_NON_FINITE
    return HUMAN_OUT_OF_RANGE if abs(x) > limit else HUMAN_OK


@kernel(int64(_R2, _R2, _R2, _R2, _R2, _R2, _RB1, _R1, int64, _HUMAN_LIMITS))
def human_check(
    positions, velocities, accelerations, quaternions, omega, alpha, joint_valid, inflation,
    joints_per_person, limits,
):  # fmt: skip
    """A human state's arrays: ``n`` joints, a positive multiple of ``joints_per_person``,
    ``(n, 3)`` arrays (``(n, 4)`` quaternions), ``n`` or no inflations, else
    :data:`HUMAN_SHAPE`; then every value of every valid joint finite and within ``limits``
    (:class:`HumanLimits`) and every inflation within ``[0, limits.inflation]``:
    :data:`HUMAN_OK`, else the first problem found (:data:`HUMAN_NON_FINITE` or
    :data:`HUMAN_OUT_OF_RANGE`)."""
    n = joint_valid.shape[0]
    if n < 1 or n % joints_per_person != 0:
        return HUMAN_SHAPE
    for a in (positions, velocities, accelerations, omega, alpha):
        if a.shape[0] != n or a.shape[1] != 3:
            return HUMAN_SHAPE
    if quaternions.shape[0] != n or quaternions.shape[1] != 4:
        return HUMAN_SHAPE
    if inflation.shape[0] != 0 and inflation.shape[0] != n:
        return HUMAN_SHAPE
    for i in range(inflation.shape[0]):
        code = _beyond(inflation[i], limits.inflation)
        if code != HUMAN_OK:
            return code
        if inflation[i] < 0.0:
            return HUMAN_OUT_OF_RANGE
    for i in range(joint_valid.shape[0]):
        if not joint_valid[i]:
            continue
        for k in range(3):
            for code in (
                _beyond(positions[i, k], limits.position),
                _beyond(velocities[i, k], limits.velocity),
                _beyond(accelerations[i, k], limits.acceleration),
                _beyond(omega[i, k], limits.omega),
                _beyond(alpha[i, k], limits.alpha),
            ):
                if code != HUMAN_OK:
                    return code
    return HUMAN_OK


#: Outcomes of :func:`bounded`.
BOUNDED_OK, BOUNDED_NON_FINITE, BOUNDED_OUT_OF_RANGE = 0, 1, 2


@kernel(int64(_R1, _R1, _R1))
def bounded(x, lo, hi):
    """Every ``x[i]`` finite and within ``[lo[i], hi[i]]``: :data:`BOUNDED_OK`, else the first
    problem found (:data:`BOUNDED_NON_FINITE` or :data:`BOUNDED_OUT_OF_RANGE`; the latter also
    when ``x`` is longer than a bound: bounds may be longer than ``x``)."""
    if x.shape[0] > lo.shape[0] or x.shape[0] > hi.shape[0]:
        return BOUNDED_OUT_OF_RANGE
    for i in range(x.shape[0]):
        v = x[i]
        if not math.isfinite(v):
            return BOUNDED_NON_FINITE
        if v < lo[i] or v > hi[i]:
            return BOUNDED_OUT_OF_RANGE
    return BOUNDED_OK


# ------------------------------------------------------------------- barrier rows (eqs. 7-17)


@helper
def _closest_human_capsule(
    capsule_a, capsule_b, i, robot_radius, positions, joint_valid, proximal, distal,
    human_radius, closest,
):  # fmt: skip
    """Eq. 8: the valid human capsule closest to robot capsule ``i`` (the first on ties, as
    :func:`numpy.argmin`), with the control point on the link's axis (its midpoint, or with
    ``closest`` the point of the axis closest to the human axis) and the human axis point.

    Returns ``(j, xc, xh, finite, s, u)`` with ``s``, ``u`` the parameters of ``xc`` on the
    link's axis and of ``xh`` on the human axis (``s = 0.5`` for the midpoint); ``j = -1`` when no
    human capsule is valid.
    """
    p0x, p0y, p0z = capsule_a[i, 0], capsule_a[i, 1], capsule_a[i, 2]
    d1x, d1y, d1z = capsule_b[i, 0] - p0x, capsule_b[i, 1] - p0y, capsule_b[i, 2] - p0z
    if closest:
        mx, my, mz = 0.0, 0.0, 0.0
    else:
        mx = 0.5 * (p0x + capsule_b[i, 0])
        my = 0.5 * (p0y + capsule_b[i, 1])
        mz = 0.5 * (p0z + capsule_b[i, 2])
    best = math.inf
    jbest = -1
    xc = (0.0, 0.0, 0.0)
    xh = (0.0, 0.0, 0.0)
    sbest, ubest = 0.5, 0.0
    for j in range(proximal.shape[0]):
        ja, jb = proximal[j], distal[j]
        if not (joint_valid[ja] and joint_valid[jb]):
            continue
        q0x, q0y, q0z = positions[ja, 0], positions[ja, 1], positions[ja, 2]
        d2x = positions[jb, 0] - q0x
        d2y = positions[jb, 1] - q0y
        d2z = positions[jb, 2] - q0z
        if closest:
            s, u, cx, cy, cz, hx, hy, hz = closest_points(
                p0x, p0y, p0z, d1x, d1y, d1z, q0x, q0y, q0z, d2x, d2y, d2z
            )
        else:
            # the point of the human axis closest to the link's midpoint
            u, hx, hy, hz = closest_on_segment(mx, my, mz, q0x, q0y, q0z, d2x, d2y, d2z)
            s, cx, cy, cz = 0.5, mx, my, mz
        ex, ey, ez = cx - hx, cy - hy, cz - hz
        axis = math.sqrt(ex * ex + ey * ey + ez * ez)
        if closest:
            d = axis - (robot_radius[i] + human_radius[j])
        else:
            d = axis - robot_radius[i] - human_radius[j]
        if not math.isfinite(d):
            return -1, xc, xh, False, sbest, ubest
        if d < best or jbest < 0:
            best = d
            jbest = j
            xc = (cx, cy, cz)
            xh = (hx, hy, hz)
            sbest, ubest = s, u
    return jbest, xc, xh, True, sbest, ubest


@helper
def _human_point_motion(xh, positions, velocities, accelerations, omega, alpha, ja, jb):
    """Eq. 22: velocity and acceleration of the point ``xh`` on the human link
    :math:`J_a \\to J_{a+1}` (rigid motion with the bone's angular velocity and acceleration)."""
    rx, ry, rz = xh[0] - positions[ja, 0], xh[1] - positions[ja, 1], xh[2] - positions[ja, 2]
    wx, wy, wz = omega[jb, 0], omega[jb, 1], omega[jb, 2]
    ax, ay, az = alpha[jb, 0], alpha[jb, 1], alpha[jb, 2]
    wdx, wdy, wdz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
    v = (velocities[ja, 0] + wdx, velocities[ja, 1] + wdy, velocities[ja, 2] + wdz)
    a = (
        accelerations[ja, 0] + (wy * wdz - wz * wdy) + (ay * rz - az * ry),
        accelerations[ja, 1] + (wz * wdx - wx * wdz) + (az * rx - ax * rz),
        accelerations[ja, 2] + (wx * wdy - wy * wdx) + (ax * ry - ay * rx),
    )
    return v, a


@helper
def _jacobian_column(link_jacobian, i, c, p):
    """Column ``c`` of the position Jacobian of point ``p`` fixed on link ``i`` (eq. 7):
    :math:`J_p = J_{lin} - [p]_\\times J_{ang}`."""
    px, py, pz = p
    jl0, jl1, jl2 = link_jacobian[i, 0, c], link_jacobian[i, 1, c], link_jacobian[i, 2, c]
    ja0, ja1, ja2 = link_jacobian[i, 3, c], link_jacobian[i, 4, c], link_jacobian[i, 5, c]
    return (
        jl0 - (-pz * ja1 + py * ja2),
        jl1 - (pz * ja0 - px * ja2),
        jl2 - (-py * ja0 + px * ja1),
    )


@helper
def _control_point_motion(
    link_jacobian, link_origin, link_omega, link_drift_origin, link_drift_alpha, i, p, qd
):
    """Velocity :math:`J_p\\dot q` and drift :math:`\\dot J_p\\dot q = a_o + \\alpha\\times r +
    \\omega\\times(\\omega\\times r)` of the control point ``p`` on link ``i`` (eq. 7)."""
    vcx, vcy, vcz = 0.0, 0.0, 0.0
    for c in range(qd.shape[0]):
        jx, jy, jz = _jacobian_column(link_jacobian, i, c, p)
        vcx += jx * qd[c]
        vcy += jy * qd[c]
        vcz += jz * qd[c]
    ox, oy, oz = p[0] - link_origin[i, 0], p[1] - link_origin[i, 1], p[2] - link_origin[i, 2]
    lwx, lwy, lwz = link_omega[i, 0], link_omega[i, 1], link_omega[i, 2]
    lax, lay, laz = link_drift_alpha[i, 0], link_drift_alpha[i, 1], link_drift_alpha[i, 2]
    wox, woy, woz = lwy * oz - lwz * oy, lwz * ox - lwx * oz, lwx * oy - lwy * ox
    drift = (
        link_drift_origin[i, 0] + (lay * oz - laz * oy) + (lwy * woz - lwz * woy),
        link_drift_origin[i, 1] + (laz * ox - lax * oz) + (lwz * wox - lwx * woz),
        link_drift_origin[i, 2] + (lax * oy - lay * ox) + (lwx * woy - lwy * wox),
    )
    return (vcx, vcy, vcz), drift


@helper
def _distance_terms(p, xh, vc, vh, ah, drift, radius_sum, ds):
    """Eq. 9 and the parts of its derivatives that do not depend on :math:`\\ddot q`:
    :math:`h = \\|r\\| - \\rho - D_s`, :math:`\\dot h = n^T\\dot r`, the curvature term
    :math:`(\\|\\dot r\\|^2 - \\dot h^2)/\\|r\\|`, :math:`n^T\\ddot x_h` and :math:`n^T\\dot J_p
    \\dot q`, with :math:`r = x_c - x_h`, :math:`n = r/\\|r\\|`.

    Returns ``(h, hd, curvature, human_acc_n, drift_n, n)``.
    """
    ex, ey, ez = p[0] - xh[0], p[1] - xh[1], p[2] - xh[2]
    dist = math.sqrt(ex * ex + ey * ey + ez * ez)
    if dist < MIN_POINT_DISTANCE:
        dist = MIN_POINT_DISTANCE
    nx, ny, nz = ex / dist, ey / dist, ez / dist
    rdx, rdy, rdz = vc[0] - vh[0], vc[1] - vh[1], vc[2] - vh[2]
    hd = nx * rdx + ny * rdy + nz * rdz
    curv = ((rdx * rdx + rdy * rdy + rdz * rdz) - hd * hd) / dist
    h = dist - radius_sum - ds
    acc_n = nx * ah[0] + ny * ah[1] + nz * ah[2]
    drift_n = nx * drift[0] + ny * drift[1] + nz * drift[2]
    return h, hd, curv, acc_n, drift_n, (nx, ny, nz)


#: Relative size of the Gram determinant :math:`|d_1|^2|d_2|^2 - (d_1^T d_2)^2` below which two
#: axes count as parallel (their closest pairs form a segment; see :func:`_sliding_correction`).
PARALLEL_AXES = 1e-9


@helper
def _slides(x, g, w, horizon):
    """Whether the closest point at parameter ``x`` of its axis slides along it within
    ``horizon`` [s]: inside the axis, or at an end whose half-gradient ``g`` of the squared
    distance, changing at the rate ``w``, reaches the sign that lets it in (``g + w T <= 0``
    at ``x = 0``, ``>= 0`` at ``x = 1``)."""
    if 0.0 < x < 1.0:
        return True
    if x <= 0.0:
        return g + w * horizon <= 0.0
    return g + w * horizon >= 0.0


@helper
def _sliding_correction(p, xh, a0, a1, b0, b1, rd, wl, wh, s, u, point_slides, horizon):
    r"""What the closest points' sliding takes off the fixed-pair :math:`\ddot d` (derivations,
    section 2b): :math:`c = \hat w_F^T M_{FF}^{-1}\hat w_F/\|r\|` over the free parameters
    ``F`` (those that slide, :func:`_slides`), with :math:`d_1 = a_1 - a_0` (robot axis, turning
    at ``wl``), :math:`d_2 = b_1 - b_0` (human axis, turning at ``wh``), :math:`r = p - x_h`,
    :math:`\dot r` = ``rd``, :math:`M = [[d_1^Td_1, -d_1^Td_2], [-d_1^Td_2, d_2^Td_2]]`,
    :math:`\hat w = (\dot r^Td_1 + r^T\dot d_1,\; -(\dot r^Td_2 + r^T\dot d_2))`.  The robot's
    parameter is free only with ``point_slides`` (closest-point control point).  For parallel
    axes (:data:`PARALLEL_AXES`) the larger of the two one-parameter corrections.  Returns
    :math:`c \ge 0` [m/s^2]."""
    rx, ry, rz = p[0] - xh[0], p[1] - xh[1], p[2] - xh[2]
    dist = math.sqrt(rx * rx + ry * ry + rz * rz)
    if dist < MIN_POINT_DISTANCE:
        dist = MIN_POINT_DISTANCE
    d1x, d1y, d1z = a1[0] - a0[0], a1[1] - a0[1], a1[2] - a0[2]
    d2x, d2y, d2z = b1[0] - b0[0], b1[1] - b0[1], b1[2] - b0[2]
    # the axes' rates: rigid rotation with the link's and the bone's angular velocity
    e1x, e1y, e1z = wl[1] * d1z - wl[2] * d1y, wl[2] * d1x - wl[0] * d1z, wl[0] * d1y - wl[1] * d1x
    e2x, e2y, e2z = wh[1] * d2z - wh[2] * d2y, wh[2] * d2x - wh[0] * d2z, wh[0] * d2y - wh[1] * d2x
    m11 = d1x * d1x + d1y * d1y + d1z * d1z
    m22 = d2x * d2x + d2y * d2y + d2z * d2z
    m12 = -(d1x * d2x + d1y * d2y + d1z * d2z)
    w1 = rd[0] * d1x + rd[1] * d1y + rd[2] * d1z + rx * e1x + ry * e1y + rz * e1z
    w2 = -(rd[0] * d2x + rd[1] * d2y + rd[2] * d2z + rx * e2x + ry * e2y + rz * e2z)
    g1 = rx * d1x + ry * d1y + rz * d1z
    g2 = -(rx * d2x + ry * d2y + rz * d2z)
    ok1 = point_slides and m11 > ZERO_LENGTH_SQ
    ok2 = m22 > ZERO_LENGTH_SQ
    # the half-gradient's rate at an end: its own w, plus the other point's sliding
    rate1 = w1 - m12 * w2 / m22 if ok2 and 0.0 < u < 1.0 else w1
    rate2 = w2 - m12 * w1 / m11 if ok1 and 0.0 < s < 1.0 else w2
    free1 = ok1 and _slides(s, g1, rate1, horizon)
    free2 = ok2 and _slides(u, g2, rate2, horizon)
    c = 0.0
    if free1 and free2:
        det = m11 * m22 - m12 * m12
        if det > PARALLEL_AXES * m11 * m22:
            c = (m22 * w1 * w1 - 2.0 * m12 * w1 * w2 + m11 * w2 * w2) / det
        else:
            c = max(w1 * w1 / m11, w2 * w2 / m22)
    elif free1:
        c = w1 * w1 / m11
    elif free2:
        c = w2 * w2 / m22
    return c / dist


@helper
def _paper_row(h, hd, curv, acc_n, drift_n, n, params):
    """Eqs. 10-13 and 17: the row :math:`a_{Bi} J_p \\ddot q \\le \\gamma/B_i - b_{Bi} - a_{Bi}
    \\dot J_p\\dot q` as ``(gain, upper, B, violated)``, with :math:`a_{Bi} = \\partial B/\\partial
    \\dot h\\, n^T` and gain :math:`= a_{Bi}\\cdot n`; violated (no row: ``upper`` is not finite)
    where :math:`h \\le 0`."""
    a_e, b_e = params.a_e, params.b_e
    dB_dhd = 2.0 * a_e * b_e * hd / (1.0 + b_e * hd * hd) ** 2
    if h > 0:
        dB_dh = -1.0 / (h * (1.0 + h))
        B = -math.log(h / (1.0 + h)) + a_e * b_e * hd * hd / (1.0 + b_e * hd * hd)
    else:
        dB_dh = math.nan
        B = math.nan
    b_b = dB_dh * hd + dB_dhd * (curv - acc_n)
    nx, ny, nz = n
    gain = (dB_dhd * nx) * nx + (dB_dhd * ny) * ny + (dB_dhd * nz) * nz
    up = params.gamma / B - b_b - gain * drift_n
    return gain, up, B, not math.isfinite(up)


@helper
def _exponential_row(h, hd, curv, acc_n, drift_n, n, params):
    """:math:`\\ddot h + k_1\\dot h + k_0 h \\ge 0` with :math:`\\ddot h = n^T(J_p\\ddot q +
    \\dot J_p\\dot q) + e - k_1\\dot h - k_0 h`, where :math:`e = \\text{curvature} -
    n^T\\ddot x_h + k_1\\dot h + k_0 h`: the row :math:`-n^T J_p\\ddot q \\le n^T\\dot J_p\\dot q +
    e` as ``(gain, upper, B, violated)``."""
    e = curv - acc_n + params.k1 * hd + params.k0 * h
    return -1.0, drift_n + e, math.nan, False


@helper
def _separation_row(h, vc_n, vh_n, drift_n, reach, params):
    r"""The separation row (derivations, section 2c): the robot's approach speed toward the
    person after one step, :math:`u' = u - \Delta t\, n^T(J_p\ddot q + \dot J_p\dot q)` with
    :math:`u = -n^T\dot x_c`, at most what it can still shed before the gap closes with the
    person approaching at :math:`v = \max(v_H, n^T\dot x_h)`:

    .. math:: u' \le u_{max}(g) = \sqrt{v^2 + 2 a g} - v \;(g > 0), \quad 0 \;(g \le 0),
              \qquad g = h - v\,(T_r + \Delta t) - \Delta t\max(u, 0)

    with :math:`a = \min(a_{cap}, \ddot q_{share}\|n^TJ_p\|_1)`, the deceleration of the
    approach the joints can give with ``joint_deceleration`` each (``reach`` =
    :math:`\|n^TJ_p\|_1` [m/rad]), at most ``deceleration``.  Returns ``(gain, upper, u_max,
    violated)``: the row :math:`-\Delta t\, n^TJ_p\ddot q \le u_{max} - u + \Delta t\,
    n^T\dot J_p\dot q`.
    """
    u = -vc_n
    v = max(params.human_speed, vh_n)
    dt = params.step
    a = min(params.deceleration, params.joint_deceleration * reach)
    g = h - v * (params.reaction_time + dt) - dt * max(u, 0.0)
    u_max = math.sqrt(v * v + 2.0 * a * g) - v if g > 0.0 else 0.0
    return -dt, u_max - u + dt * drift_n, u_max, False


_ROWS_SIGNATURE = int64(
    # robot: capsules, barrier links, radii, link motion, link Jacobians, joint velocity
    _R2, _R2, _RI1, _R1, _R2, _R2, _R2, _R2, _R3, _R1,
    # human: joint motion, validity, capsule joints and radii
    _R2, _R2, _R2, _R2, _R2, _RB1, _RI1, _RI1, _R1,
    # settings: closest axis point (else the midpoint), the formulation (FORM_*), sliding
    # closest points (else the fixed pair)
    boolean, int64, boolean, _PARAMS,
    # outputs: A, upper, h, hd, B, human capsule, control point, human point, violated
    _F2, _F1, _F1, _F1, _F1, _I1, _F2, _F2, _B1,
)  # fmt: skip


@kernel(_ROWS_SIGNATURE)
def barrier_rows_kernel(
    capsule_a, capsule_b, links, robot_radius, link_origin, link_omega, link_drift_origin,
    link_drift_alpha, link_jacobian, qd, positions, velocities, accelerations, omega, alpha,
    joint_valid, proximal, distal, human_radius, closest, formulation, sliding, params,
    A, upper, h_out, hd_out, barrier, human_capsule, control_point, human_point, violated,
):  # fmt: skip
    """One barrier row per barrier link (:class:`hrcsafe.control.barriers.CapsuleBarrier`):
    eq. 8, eq. 22, eq. 7, eq. 9 (with ``sliding`` the closest points' sliding taken off the
    curvature: :func:`_sliding_correction`), then the row of the ``formulation``: the paper's
    barrier (eqs. 10-13, 17), the exponential one, or the separation row.

    Returns the number of violated rows (>= 0), :data:`ROWS_NO_HUMAN` (no valid human capsule:
    nothing written) or :data:`ROWS_NON_FINITE` (a robot or valid human coordinate is not
    finite).
    """
    any_valid = False
    for j in range(proximal.shape[0]):
        if joint_valid[proximal[j]] and joint_valid[distal[j]]:
            any_valid = True
            break
    if not any_valid:
        return ROWS_NO_HUMAN
    n_violated = 0
    for k in range(links.shape[0]):
        i = links[k]
        j, p, xh, finite, s, u = _closest_human_capsule(
            capsule_a, capsule_b, i, robot_radius, positions, joint_valid, proximal, distal,
            human_radius, closest,
        )  # fmt: skip
        if not finite:
            return ROWS_NON_FINITE
        vh, ah = _human_point_motion(
            xh, positions, velocities, accelerations, omega, alpha, proximal[j], distal[j]
        )
        vc, drift = _control_point_motion(
            link_jacobian, link_origin, link_omega, link_drift_origin, link_drift_alpha, i, p, qd
        )
        h, hd, curv, acc_n, drift_n, n = _distance_terms(
            p, xh, vc, vh, ah, drift, robot_radius[i] + human_radius[j], params.ds
        )
        if sliding:
            # the true distance's curvature: the closest points slide (derivations, 2b)
            ja, jb = proximal[j], distal[j]
            curv -= _sliding_correction(
                p, xh, capsule_a[i], capsule_b[i], positions[ja], positions[jb],
                (vc[0] - vh[0], vc[1] - vh[1], vc[2] - vh[2]), link_omega[i], omega[jb], s, u,
                closest, params.horizon,
            )  # fmt: skip
        if formulation == FORM_PAPER:
            gain, up, B, bad = _paper_row(h, hd, curv, acc_n, drift_n, n, params)
        elif formulation == FORM_SEPARATION:
            vc_n = n[0] * vc[0] + n[1] * vc[1] + n[2] * vc[2]
            vh_n = n[0] * vh[0] + n[1] * vh[1] + n[2] * vh[2]
            reach = 0.0
            for c in range(qd.shape[0]):
                jx, jy, jz = _jacobian_column(link_jacobian, i, c, p)
                reach += abs(n[0] * jx + n[1] * jy + n[2] * jz)
            gain, up, B, bad = _separation_row(h, vc_n, vh_n, drift_n, reach, params)
        else:
            gain, up, B, bad = _exponential_row(h, hd, curv, acc_n, drift_n, n, params)
        # eqs. 15-16: the row's coefficients gain n^T J_p (zero for joints that do not move it)
        for c in range(qd.shape[0]):
            jx, jy, jz = _jacobian_column(link_jacobian, i, c, p)
            A[k, c] = gain * (n[0] * jx + n[1] * jy + n[2] * jz)
            bad = bad or not math.isfinite(A[k, c])
        # a row that is not finite cannot be met: it counts as violated (the QP then falls back)
        bad = bad or not math.isfinite(up)
        upper[k] = -math.inf if bad else up
        violated[k] = bad
        n_violated += bad
        h_out[k] = h
        hd_out[k] = hd
        barrier[k] = B
        human_capsule[k] = j
        control_point[k, 0], control_point[k, 1], control_point[k, 2] = p
        human_point[k, 0], human_point[k, 1], human_point[k, 2] = xh
    return n_violated


# ---------------------------------------------------------------------- QP terms (eq. 17)


@helper
def stop_speed(d, a, T):
    """The largest speed [rad/s] that a joint ``d >= 0`` [rad] from a position limit may have
    after a step ``T`` [s] and still stop before it, braking at ``a`` [rad/s^2]:
    :math:`v T + v^2/(2a) \\le d`, i.e. :math:`v = 2d/(T + \\sqrt{T^2 + 2d/a})`
    (``d / T`` for an infinite ``a``, infinite for an infinite ``d``)."""
    if d <= 0.0:
        return 0.0
    if math.isinf(d):
        return math.inf
    return 2.0 * d / (T + math.sqrt(T * T + 2.0 * d / a))


@kernel(void(_R1, _R1, float64, _R1, _R1, _R1, float64, float64, _F1, _F1))
def joint_bounds_kernel(q, qd, alpha, beta, q_lower, q_upper, a_stop, dt, lb, ub):
    """The joint limits of eq. 17 and the position limits at once (:class:`JointLimits`).

    Per joint: :math:`\\max(-\\alpha, (-\\beta - \\dot q)/\\Delta t, p_{lo}) \\le \\ddot q \\le
    \\min(\\alpha, (\\beta - \\dot q)/\\Delta t, p_{hi})` with the position bounds
    :math:`p_{hi} = \\max((v_{hi} - \\dot q)/\\Delta t, -b)`,
    :math:`p_{lo} = \\min((-v_{lo} - \\dot q)/\\Delta t, b)`, :math:`v` the
    :func:`stop_speed` at the distance to each limit braking at :math:`a` = ``a_stop``, and
    :math:`b = \\min(a, \\alpha)` (a joint too fast for its limit brakes at :math:`b`: the
    position bounds alone never empty the box).
    ``nan`` propagates (a non-finite joint state gives non-finite bounds).
    """
    brake = a_stop if a_stop < alpha else alpha
    for j in range(qd.shape[0]):
        v = qd[j]
        lo = (-beta[j] - v) / dt
        hi = (beta[j] - v) / dt
        p_hi = (stop_speed(q_upper[j] - q[j], a_stop, dt) - v) / dt
        p_lo = (-stop_speed(q[j] - q_lower[j], a_stop, dt) - v) / dt
        p_hi = p_hi if (p_hi > -brake or math.isnan(p_hi)) else -brake
        p_lo = p_lo if (p_lo < brake or math.isnan(p_lo)) else brake
        if p_hi < hi or math.isnan(p_hi):
            hi = p_hi
        if p_lo > lo or math.isnan(p_lo):
            lo = p_lo
        if math.isnan(q[j]) or math.isnan(v):
            lo = hi = math.nan
        lb[j] = lo if (lo > -alpha or math.isnan(lo)) else -alpha
        ub[j] = hi if (hi < alpha or math.isnan(hi)) else alpha


@kernel(void(_R1, _R1, _R1, _R1, _F1, _F1))
def intersect_bounds_kernel(lb1, ub1, lb2, ub2, lb, ub):
    """The intersection of two boxes: ``lb = max(lb1, lb2)``, ``ub = min(ub1, ub2)``
    (``nan`` propagates, as through :func:`numpy.maximum`)."""
    for a in range(lb.shape[0]):
        x, y = lb1[a], lb2[a]
        lb[a] = x if (x > y or math.isnan(x)) else y
        x, y = ub1[a], ub2[a]
        ub[a] = x if (x < y or math.isnan(x)) else y


@kernel(void(_R2, _R1, _R1, float64, _F2, _F1))
def cartesian_cost_kernel(jacobian, xdd_des, drift, damping, H, f):
    """The cost of eq. 17 for a Cartesian nominal acceleration:
    :math:`H = J^TJ + \\lambda I`, :math:`f = -J^T(\\ddot x_{des} - \\dot J\\dot q)`."""
    rows, n = jacobian.shape
    for a in range(n):
        acc = 0.0
        for r in range(rows):
            acc += jacobian[r, a] * (xdd_des[r] - drift[r])
        f[a] = -acc
        for b in range(a, n):
            s = 0.0
            for r in range(rows):
                s += jacobian[r, a] * jacobian[r, b]
            H[a, b] = s
            H[b, a] = s
        H[a, a] += damping


@kernel(boolean(_R1, _R1, _R1, _F1, _F1, _I32))
def pack_bounds(lb, ub, upper, bu, bl, sense):
    """DAQP's ``blower <= [x; A x] <= bupper`` (bounds first, rows unbounded below), and a reset
    ``sense``.  Returns ``False`` when a simple bound interval is empty (``lb > ub``)."""
    n = lb.shape[0]
    ok = True
    for a in range(n):
        bu[a] = ub[a]
        bl[a] = lb[a]
        if lb[a] > ub[a]:
            ok = False
    for r in range(upper.shape[0]):
        bu[n + r] = upper[r]
        bl[n + r] = -1e30
    for a in range(sense.shape[0]):
        sense[a] = 0
    return ok


@kernel(
    types.UniTuple(float64, 2)(_R2, _R1, _R1, _R1, _R2, _R1, _R1, _R1, float64, float64, _B1, _B1)
)
def finish_kernel(H, f, lb, ub, A, upper, x, lam, bound_tol, row_tol, active_bounds, active_rows):
    """Checks of a solution (``solver._finish``): ``(max_violation, kkt_residual)`` and the
    active bounds (``|x - b| <= bound_tol (1 + |b|)``) and rows (``row_tol``).  A non-finite
    solution, bound or row gives an infinite violation (never counted as met).

    The KKT residual is :math:`\\|Hx + f + \\lambda_b + A^T\\lambda_r\\|_\\infty` (``nan`` when a
    multiplier is not finite).
    """
    n = x.shape[0]
    m = upper.shape[0]
    viol = 0.0
    finite_lam = True
    for a in range(lam.shape[0]):
        if not math.isfinite(lam[a]):
            finite_lam = False
    for a in range(n):
        lo = lb[a] - x[a]
        hi = x[a] - ub[a]
        if not (math.isfinite(x[a]) and lo == lo and hi == hi):
            viol = math.inf  # a non-finite solution or bound is never "met"
        if lo > viol:
            viol = lo
        if hi > viol:
            viol = hi
        active_bounds[a] = abs(x[a] - lb[a]) <= bound_tol * (1 + abs(lb[a])) or abs(
            x[a] - ub[a]
        ) <= bound_tol * (1 + abs(ub[a]))
    for r in range(m):
        ax = 0.0
        for a in range(n):
            ax += A[r, a] * x[a]
        v = ax - upper[r]
        if not (v == v) or (math.isinf(v) and v > 0):
            viol = math.inf  # a non-finite row is never "met"
        if v > viol:
            viol = v
        active_rows[r] = abs(v) <= row_tol * (1 + abs(upper[r]))
    if not finite_lam:
        return viol, math.nan
    kkt = 0.0
    for a in range(n):
        g = 0.0
        for b in range(n):
            g += H[a, b] * x[b]
        g = g + f[a] + lam[a]
        if m:
            ga = 0.0
            for r in range(m):
                ga += A[r, a] * lam[n + r]
            g += ga
        if abs(g) > kkt:
            kkt = abs(g)
    return viol, kkt


# --------------------------------------------------------------------------- PD law (eq. 21)


@helper
def _theta_axis(i0, val, R):
    """Pinocchio's ``compute_theta_axis<i0>``: angle and unit axis of a rotation near pi from
    the largest diagonal term (``R`` a tuple of rows)."""
    eps = 2.220446049250313e-16
    i1 = (i0 + 1) % 3
    i2 = (i0 + 2) % 3
    s = math.sqrt(val + eps + eps * eps) * (1.0 if R[i2][i1] >= R[i1][i2] else -1.0)
    u0 = s / 2.0
    u1 = 1.0 / (2.0 * s) * (R[i1][i0] + R[i0][i1])
    u2 = 1.0 / (2.0 * s) * (R[i2][i0] + R[i0][i2])
    w = 1.0 / (2.0 * s) * (R[i2][i1] - R[i1][i2])
    norm = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    angle = 2.0 * math.atan2(norm, w)
    # components (i0, i1, i2) back in x, y, z order
    if i0 == 0:
        x, y, z = u0, u1, u2
    elif i0 == 1:
        x, y, z = u2, u0, u1
    else:
        x, y, z = u1, u2, u0
    return angle, x / norm, y / norm, z / norm


@helper
def _cross3(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@helper
def log3(M):
    """Rotation vector ``(x, y, z)`` [rad] of a rotation matrix ``M`` (a tuple of its rows):
    Pinocchio's ``log3`` (``spatial/log.hxx``), with its renormalisation, Taylor branches and
    singular case at pi."""
    eps = 2.220446049250313e-16
    prec = eps ** (1.0 / 3.0)  # TaylorSeriesExpansion<double>::precision<2>()
    # renormalize_rotation_matrix: columns 0, 1 normalised, then c2 = c0 x c1, c0 = c1 x c2
    n0 = math.sqrt(M[0][0] * M[0][0] + M[1][0] * M[1][0] + M[2][0] * M[2][0])
    n1 = math.sqrt(M[0][1] * M[0][1] + M[1][1] * M[1][1] + M[2][1] * M[2][1])
    c0 = (M[0][0] / n0, M[1][0] / n0, M[2][0] / n0)
    c1 = (M[0][1] / n1, M[1][1] / n1, M[2][1] / n1)
    c2 = _cross3(c0, c1)
    c0 = _cross3(c1, c2)
    R = ((c0[0], c1[0], c2[0]), (c0[1], c1[1], c2[1]), (c0[2], c1[2], c2[2]))
    tr = R[0][0] + R[1][1] + R[2][2]
    cos_value = (tr - 1.0) / 2.0
    if cos_value >= -1.0 + prec:
        acos_expansion = math.sqrt(2.0 * (1.0 - cos_value) + eps * eps)
        if tr <= 3.0 - prec:
            theta = math.acos(cos_value) if tr >= -1.0 + prec else math.pi - acos_expansion
        else:
            theta = acos_expansion
        ux = 0.5 * (R[2][1] - R[1][2])
        uy = 0.5 * (R[0][2] - R[2][0])
        uz = 0.5 * (R[1][0] - R[0][1])
        nsq = ux * ux + uy * uy + uz * uz
        if theta >= prec:
            t = theta / math.sin(theta)
        else:
            t = 1.0 + nsq / 6.0 + nsq * nsq * 3.0 / 40.0
        return t * ux, t * uy, t * uz
    v0 = 2.0 * R[0][0] - tr + 1.0
    v1 = 2.0 * R[1][1] - tr + 1.0
    v2 = 2.0 * R[2][2] - tr + 1.0
    if v0 >= v1:
        i0, val = (0, v0) if v0 >= v2 else (2, v2)
    else:
        i0, val = (1, v1) if v1 >= v2 else (2, v2)
    angle, x, y, z = _theta_axis(i0, val, R)
    return angle * x, angle * y, angle * z


@kernel(void(_R2, _F1))
def log3_kernel(R, out):
    """:func:`log3` of a ``(3, 3)`` array into ``out`` (3,)."""
    M = ((R[0, 0], R[0, 1], R[0, 2]), (R[1, 0], R[1, 1], R[1, 2]), (R[2, 0], R[2, 1], R[2, 2]))
    out[0], out[1], out[2] = log3(M)


@helper
def _row_times_rt(A, r, B):
    """Row ``r`` of ``A @ B.T`` for ``(3, 3)`` arrays, as a tuple."""
    return (
        A[r, 0] * B[0, 0] + A[r, 1] * B[0, 1] + A[r, 2] * B[0, 2],
        A[r, 0] * B[1, 0] + A[r, 1] * B[1, 1] + A[r, 2] * B[1, 2],
        A[r, 0] * B[2, 0] + A[r, 1] * B[2, 1] + A[r, 2] * B[2, 2],
    )


@kernel(void(_R1, _R1, _R1, _R2, _R1, _R2, _R2, _R1, _R1, _R1, boolean, _F1))
def pd_kernel(
    ref_position,
    ref_velocity,
    ref_acceleration,
    ref_rotation,
    position,
    rotation,
    jacobian,
    qd,
    kp,
    kd,
    feedforward,
    out,
):
    """Eq. 21 (:func:`hrcsafe.control.pd.pd_acceleration`) with the twist ``J qd``.

    ``out = kp * [x_ref - x; log3(R_ref R^T)] + kd * ([v_ref; 0] - J qd)`` (+ ``[a_ref; 0]``).
    """
    err_rot = log3(
        (
            _row_times_rt(ref_rotation, 0, rotation),
            _row_times_rt(ref_rotation, 1, rotation),
            _row_times_rt(ref_rotation, 2, rotation),
        )
    )
    nv = qd.shape[0]
    for r in range(6):
        tw = 0.0
        for c in range(nv):
            tw += jacobian[r, c] * qd[c]
        if r < 3:
            e = ref_position[r] - position[r]
            de = -tw + ref_velocity[r]
        else:
            e = err_rot[r - 3]
            de = -tw
        out[r] = kp[r] * e + kd[r] * de
        if feedforward and r < 3:
            out[r] += ref_acceleration[r]


@helper
def _table_reference(table, grid_step, duration, tau, rate, position, velocity, acceleration):
    """A tabulated path's reference at path time ``tau``: linear interpolation in its table of
    ``[p, v, a]`` rows (1-ms grid), velocity times ``rate``, acceleration times ``rate^2``."""
    x = min(max(tau, 0.0), duration) / grid_step
    k = min(int(x), table.shape[0] - 2)
    w = x - k
    for c in range(3):
        position[c] = (1.0 - w) * table[k, c] + w * table[k + 1, c]
        velocity[c] = ((1.0 - w) * table[k, 3 + c] + w * table[k + 1, 3 + c]) * rate
        acceleration[c] = ((1.0 - w) * table[k, 6 + c] + w * table[k + 1, 6 + c]) * (rate * rate)


@kernel(void(_R2, float64, float64, float64, float64, _F1, _F1, _F1))
def table_reference_kernel(table, grid_step, duration, tau, rate, position, velocity, acceleration):
    """:meth:`hrcsafe.control.trajectory.CartesianPath.reference` (:func:`_table_reference`)."""
    _table_reference(table, grid_step, duration, tau, rate, position, velocity, acceleration)


@kernel(
    void(_R2, float64, float64, float64, float64, _R2, _R1, _R2, _R2, _R1, _R1, _R1, boolean,
         _F1, _F1, _F1, _F1),
)  # fmt: skip
def reference_pd_kernel(
    table,
    grid_step,
    duration,
    tau,
    rate,
    ref_rotation,
    position,
    rotation,
    jacobian,
    qd,
    kp,
    kd,
    feedforward,
    ref_position,
    ref_velocity,
    ref_acceleration,
    out,
):
    """The path's reference at ``tau`` (:func:`_table_reference`) and the PD law of eq. 21 on
    it (:func:`pd_kernel`), in one call."""
    _table_reference(
        table, grid_step, duration, tau, rate, ref_position, ref_velocity, ref_acceleration
    )
    pd_kernel(
        ref_position,
        ref_velocity,
        ref_acceleration,
        ref_rotation,
        position,
        rotation,
        jacobian,
        qd,
        kp,
        kd,
        feedforward,
        out,
    )
