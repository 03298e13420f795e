"""Compiled (numba) kernels of the safety cycle: barrier rows, QP terms, PD law.

Profiling the NumPy cycle showed more than 95 % of its time in interpreter and NumPy call
overhead on arrays of 3 to 72 elements.  These kernels do the same arithmetic in loops, one call
per stage of the cycle, writing into arrays the caller allocates (the results stay fresh,
immutable-by-convention objects; nothing inside a kernel allocates).  The formulas, and their
order of operations, are those of the NumPy functions they replace and whose docstrings state
them (:mod:`hrcsafe.control.barriers`, :mod:`hrcsafe.control.qp`,
:mod:`hrcsafe.control.solver`, :mod:`hrcsafe.control.pd`); results agree to rounding.

Every kernel has an explicit signature (float64 inputs of any layout, read-only or not): it is
compiled when this module is first imported and loaded from the on-disk cache afterwards, so no
compilation ever happens inside a control cycle.
"""

from __future__ import annotations

import math

from numba import boolean, float64, int64, types, void

from hrcsafe._jit import helper, kernel
from hrcsafe.geometry._kernels import ZERO_LENGTH_SQ, clip01, segment_params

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

#: ``BarrierBuilder`` kernel codes: control point, barrier, and the kernel's outcomes.
CLOSEST, MIDPOINT = 0, 1
HOCBF, PAPER = 0, 1
ROWS_OK, ROWS_NO_HUMAN, ROWS_NON_FINITE = 0, 1, 2
#: Layout of the ``params`` array of :func:`barrier_rows_kernel`.
P_DS, P_A_E, P_B_E, P_GAMMA, P_K0, P_K1 = range(6)
N_PARAMS = 6


@kernel(boolean(_R2, _R2, _R2, _R2, _R2, _RB1))
def human_is_finite(positions, velocities, accelerations, omega, alpha, joint_valid):
    """:meth:`HumanState.is_finite`: every value of every valid joint is finite."""
    for i in range(joint_valid.shape[0]):
        if not joint_valid[i]:
            continue
        for k in range(3):
            if not (
                math.isfinite(positions[i, k])
                and math.isfinite(velocities[i, k])
                and math.isfinite(accelerations[i, k])
                and math.isfinite(omega[i, k])
                and math.isfinite(alpha[i, k])
            ):
                return False
    return True


@kernel(
    int64(
        # robot: capsules, barrier links, radii, link motion, link Jacobians, joint velocity
        _R2, _R2, _RI1, _R1, _R2, _R2, _R2, _R2, _R3, _R1,
        # human: joint motion, validity, capsule joints and radii
        _R2, _R2, _R2, _R2, _R2, _RB1, _RI1, _RI1, _R1,
        # settings
        int64, int64, _R1,
        # outputs
        _F2, _F1, _F1, _F1, _F1, _F1, _I1, _F2, _F2, _B1,
    )
)  # fmt: skip
def barrier_rows_kernel(
    capsule_a,
    capsule_b,
    links,
    robot_radius,
    link_origin,
    link_omega,
    link_drift_origin,
    link_drift_alpha,
    link_jacobian,
    qd,
    positions,
    velocities,
    accelerations,
    omega,
    alpha,
    joint_valid,
    proximal,
    distal,
    human_radius,
    control_point_kind,
    barrier_kind,
    params,
    A,
    upper,
    distance,
    h_out,
    hd_out,
    barrier,
    human_capsule,
    control_point,
    human_point,
    violated,
):
    """The barrier rows of :meth:`hrcsafe.control.barriers.BarrierBuilder.rows`, link by link.

    For each barrier link: the closest valid human capsule (eq. 8; the first on ties, as
    :func:`numpy.argmin`) and the control and human points, the human point's motion (eq. 22),
    the control point's Jacobian :math:`J_p = J_{lin} - [p]_\\times J_{ang}` and drift
    :math:`a_o + \\alpha\\times r + \\omega\\times(\\omega\\times r)`, the geometry of eq. 9
    (:func:`~hrcsafe.control.barriers.barrier_geometry`) and the row of the ``hocbf`` or
    ``paper`` barrier.  Returns :data:`ROWS_OK`, :data:`ROWS_NO_HUMAN` (no valid human capsule:
    nothing written) or :data:`ROWS_NON_FINITE` (a robot or valid human value is not finite).
    """
    nb_links = links.shape[0]
    m = proximal.shape[0]
    nv = qd.shape[0]
    any_valid = False
    for j in range(m):
        if joint_valid[proximal[j]] and joint_valid[distal[j]]:
            any_valid = True
            break
    if not any_valid:
        return ROWS_NO_HUMAN
    ds = params[P_DS]
    for k in range(nb_links):
        i = links[k]
        p0x, p0y, p0z = capsule_a[i, 0], capsule_a[i, 1], capsule_a[i, 2]
        d1x, d1y, d1z = capsule_b[i, 0] - p0x, capsule_b[i, 1] - p0y, capsule_b[i, 2] - p0z
        if control_point_kind == MIDPOINT:
            mx = 0.5 * (p0x + capsule_b[i, 0])
            my = 0.5 * (p0y + capsule_b[i, 1])
            mz = 0.5 * (p0z + capsule_b[i, 2])
        else:
            mx, my, mz = 0.0, 0.0, 0.0
        # eq. 8: the closest valid human capsule
        best = math.inf
        jbest = -1
        xc = (0.0, 0.0, 0.0)
        xh = (0.0, 0.0, 0.0)
        for j in range(m):
            ja, jb = proximal[j], distal[j]
            if not (joint_valid[ja] and joint_valid[jb]):
                continue
            q0x, q0y, q0z = positions[ja, 0], positions[ja, 1], positions[ja, 2]
            d2x = positions[jb, 0] - q0x
            d2y = positions[jb, 1] - q0y
            d2z = positions[jb, 2] - q0z
            if control_point_kind == MIDPOINT:
                # closest point of the human axis to the link's midpoint
                wx, wy, wz = mx - q0x, my - q0y, mz - q0z
                t = clip01(
                    (wx * d2x + wy * d2y + wz * d2z)
                    / (d2x * d2x + d2y * d2y + d2z * d2z + ZERO_LENGTH_SQ)
                )
                cx, cy, cz = mx, my, mz
            else:
                s, t = segment_params(p0x, p0y, p0z, d1x, d1y, d1z, q0x, q0y, q0z, d2x, d2y, d2z)
                cx, cy, cz = s * d1x + p0x, s * d1y + p0y, s * d1z + p0z
            hx, hy, hz = t * d2x + q0x, t * d2y + q0y, t * d2z + q0z
            ex, ey, ez = cx - hx, cy - hy, cz - hz
            axis = math.sqrt(ex * ex + ey * ey + ez * ez)
            if control_point_kind == MIDPOINT:
                d = axis - robot_radius[i] - human_radius[j]
            else:
                d = axis - (robot_radius[i] + human_radius[j])
            if not math.isfinite(d):
                return ROWS_NON_FINITE
            if d < best or jbest < 0:
                best = d
                jbest = j
                xc = (cx, cy, cz)
                xh = (hx, hy, hz)
        j = jbest
        ja, jb = proximal[j], distal[j]
        # eq. 22: motion of the human point on the link J_a -> J_a+1
        rx, ry, rz = xh[0] - positions[ja, 0], xh[1] - positions[ja, 1], xh[2] - positions[ja, 2]
        wx, wy, wz = omega[jb, 0], omega[jb, 1], omega[jb, 2]
        ax, ay, az = alpha[jb, 0], alpha[jb, 1], alpha[jb, 2]
        wdx, wdy, wdz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        vhx = velocities[ja, 0] + wdx
        vhy = velocities[ja, 1] + wdy
        vhz = velocities[ja, 2] + wdz
        ahx = accelerations[ja, 0] + (wy * wdz - wz * wdy) + (ay * rz - az * ry)
        ahy = accelerations[ja, 1] + (wz * wdx - wx * wdz) + (az * rx - ax * rz)
        ahz = accelerations[ja, 2] + (wx * wdy - wy * wdx) + (ax * ry - ay * rx)
        # the control point fixed on its link: velocity J_p qd and drift
        px, py, pz = xc
        vcx, vcy, vcz = 0.0, 0.0, 0.0
        for c in range(nv):
            jl0, jl1, jl2 = link_jacobian[i, 0, c], link_jacobian[i, 1, c], link_jacobian[i, 2, c]
            ja0, ja1, ja2 = link_jacobian[i, 3, c], link_jacobian[i, 4, c], link_jacobian[i, 5, c]
            # J_p = J_lin - [p]x J_ang
            vcx += (jl0 - (-pz * ja1 + py * ja2)) * qd[c]
            vcy += (jl1 - (pz * ja0 - px * ja2)) * qd[c]
            vcz += (jl2 - (-py * ja0 + px * ja1)) * qd[c]
        ox, oy, oz = px - link_origin[i, 0], py - link_origin[i, 1], pz - link_origin[i, 2]
        lwx, lwy, lwz = link_omega[i, 0], link_omega[i, 1], link_omega[i, 2]
        lax, lay, laz = link_drift_alpha[i, 0], link_drift_alpha[i, 1], link_drift_alpha[i, 2]
        wox, woy, woz = lwy * oz - lwz * oy, lwz * ox - lwx * oz, lwx * oy - lwy * ox
        drx = link_drift_origin[i, 0] + (lay * oz - laz * oy) + (lwy * woz - lwz * woy)
        dry = link_drift_origin[i, 1] + (laz * ox - lax * oz) + (lwz * wox - lwx * woz)
        drz = link_drift_origin[i, 2] + (lax * oy - lay * ox) + (lwx * woy - lwy * wox)
        # eq. 9 and its derivatives (barrier_geometry)
        ex, ey, ez = px - xh[0], py - xh[1], pz - xh[2]
        dist = math.sqrt(ex * ex + ey * ey + ez * ez)
        if dist < 1e-9:
            dist = 1e-9
        nx, ny, nz = ex / dist, ey / dist, ez / dist
        rdx, rdy, rdz = vcx - vhx, vcy - vhy, vcz - vhz
        hd = nx * rdx + ny * rdy + nz * rdz
        curv = ((rdx * rdx + rdy * rdy + rdz * rdz) - hd * hd) / dist
        h = dist - (robot_radius[i] + human_radius[j]) - ds
        acc_n = nx * ahx + ny * ahy + nz * ahz
        drift_n = nx * drx + ny * dry + nz * drz
        if barrier_kind == HOCBF:
            # n^T (J q̈ + drift) + e >= 0  <=>  -n^T J q̈ <= n^T drift + e
            e = curv - acc_n + params[P_K1] * hd + params[P_K0] * h
            gain = -1.0
            up = drift_n + e
            B = math.nan
        else:
            a_e, b_e = params[P_A_E], params[P_B_E]
            dB_dhd = 2.0 * a_e * b_e * hd / (1.0 + b_e * hd * hd) ** 2
            if h > 0:
                dB_dh = -1.0 / (h * (1.0 + h))
                B = -math.log(h / (1.0 + h)) + a_e * b_e * hd * hd / (1.0 + b_e * hd * hd)
            else:
                dB_dh = math.nan
                B = math.nan
            b_b = dB_dh * hd + dB_dhd * (curv - acc_n)
            # a_B . n, with a_B = dB_dhd n (eq. 12)
            gain = (dB_dhd * nx) * nx + (dB_dhd * ny) * ny + (dB_dhd * nz) * nz
            up = params[P_GAMMA] / B - b_b - gain * drift_n
        for c in range(nv):
            jl0, jl1, jl2 = link_jacobian[i, 0, c], link_jacobian[i, 1, c], link_jacobian[i, 2, c]
            ja0, ja1, ja2 = link_jacobian[i, 3, c], link_jacobian[i, 4, c], link_jacobian[i, 5, c]
            jn = (
                nx * (jl0 - (-pz * ja1 + py * ja2))
                + ny * (jl1 - (pz * ja0 - px * ja2))
                + nz * (jl2 - (-py * ja0 + px * ja1))
            )
            A[k, c] = gain * jn
        bad = not math.isfinite(up)
        violated[k] = bad and barrier_kind == PAPER
        upper[k] = -math.inf if violated[k] else up
        distance[k] = h + ds
        h_out[k] = h
        hd_out[k] = hd
        barrier[k] = B
        human_capsule[k] = j
        control_point[k, 0], control_point[k, 1], control_point[k, 2] = px, py, pz
        human_point[k, 0], human_point[k, 1], human_point[k, 2] = xh
    return ROWS_OK


@kernel(void(_R2, _R1, _R1, _R1, float64, float64, float64, float64, _F2, _F1, _F1, _F1))
def qp_terms_kernel(jacobian, xdd_des, drift, qd, alpha, beta, dt, damping, H, f, lb, ub):
    """Cost and bounds of eq. 17 (:func:`hrcsafe.control.qp.assemble` and
    :func:`~hrcsafe.control.qp.joint_bounds`).

    :math:`H = J^TJ + \\lambda I`, :math:`f = -J^T(\\ddot x_{des} - \\dot J\\dot q)`,
    ``lb = max(-alpha, (-beta - qd)/dt)``, ``ub = min(alpha, (beta - qd)/dt)``.
    """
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
        lo = (-beta - qd[a]) / dt
        hi = (beta - qd[a]) / dt
        # nan propagates, as through numpy.maximum / numpy.minimum
        lb[a] = lo if (lo > -alpha or math.isnan(lo)) else -alpha
        ub[a] = hi if (hi < alpha or math.isnan(hi)) else alpha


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
    active bounds (``|x - b| <= bound_tol (1 + |b|)``) and rows (``row_tol``).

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


@helper(inline=False)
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


@kernel(
    void(_R2, float64, float64, float64, float64, _R2, _R1, _R2, _R2, _R1, _R1, _R1, boolean,
         _F1, _F1, _F1, _F1)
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
    """The reference of a tabulated path at path time ``tau`` (``CartesianPath.reference``:
    linear interpolation in its table of ``[p, v, a]`` rows, velocity times ``rate``,
    acceleration times ``rate^2``) and the PD law of eq. 21 on it (:func:`pd_kernel`)."""
    x = min(max(tau, 0.0), duration) / grid_step
    k = min(int(x), table.shape[0] - 2)
    w = x - k
    for c in range(3):
        ref_position[c] = (1.0 - w) * table[k, c] + w * table[k + 1, c]
        ref_velocity[c] = ((1.0 - w) * table[k, 3 + c] + w * table[k + 1, 3 + c]) * rate
        ref_acceleration[c] = ((1.0 - w) * table[k, 6 + c] + w * table[k + 1, 6 + c]) * (
            rate * rate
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
