"""Compiled (numba) kernels of :mod:`hrcsafe.human`.

:func:`correct_bones_kernel` is behind :func:`hrcsafe.human.bones.correct_bones`.  The tracking
chain corrects one skeleton per controller tick.  The NumPy form of the correction (one pass per
tree depth over the bones of that depth) costs about 80 us of call overhead for 17 joints; this
kernel walks the joints once, parents first, with the same formulas in the same order (no
fast-math), so it returns the NumPy form's numbers bit for bit (tested).

:func:`bone_pose_kernel`, :func:`bone_frames_kernel`, :func:`body_axes_kernel` and
:func:`root_rates_kernel` are behind the bone frames, quaternions and rates of
:mod:`hrcsafe.human.bone_frames` (``bone_frames``, ``bone_orientations``) and
:mod:`hrcsafe.human.motion` (``HumanMotion.state``): the walk down the tree of the module
docstring of ``bone_frames``, bone by bone in floats, in the order of operations of the
plain-Python form they replace, so that they give its numbers bit for bit (tested against it,
kept in ``tests/human/test_motion_kernels.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import boolean, float64, int64, types, void

from hrcsafe._jit import helper, kernel

_R1 = types.Array(float64, 1, "A", readonly=True)
_R3 = types.Array(float64, 3, "A", readonly=True)
_RB2 = types.Array(boolean, 2, "A", readonly=True)
_RI1 = types.Array(int64, 1, "A", readonly=True)


@kernel(int64(_R3, _RB2, _RI1, _R1, float64, float64[:, :, :]))
def correct_bones_kernel(p, valid, parents, ref, epsilon, out):
    """Skeleton Bones on a batch ``p`` (B, J, 3) [m]; writes ``out`` and returns the number of
    bones corrected.

    ``parents`` must list parents before children (the root, ``-1``, first).  For each bone
    ``parents[j] -> j`` with both joints valid, a finite reference ``ref[j]`` [m] and a finite
    positive length ``l`` differing from it by more than ``epsilon`` [m], the subtree of ``j``
    moves by ``(ref[j] / l - 1) (p[j] - p[parent])``; shifts add up along the path from the root.
    """
    nb_, nj = p.shape[0], p.shape[1]
    fixed = 0
    for b in range(nb_):
        for j in range(nj):
            pj = parents[j]
            if pj < 0:
                for c in range(3):
                    out[b, j, c] = 0.0  # the root's offset
                continue
            dx = p[b, j, 0] - p[b, pj, 0]
            dy = p[b, j, 1] - p[b, pj, 1]
            dz = p[b, j, 2] - p[b, pj, 2]
            length = math.sqrt(dx * dx + dy * dy + dz * dz)
            r = ref[j]
            fix = (
                valid[b, j]
                and valid[b, pj]
                and math.isfinite(r)
                and math.isfinite(length)
                and length > 0.0
                and abs(length - r) > epsilon
            )
            if fix:
                fixed += 1
                scale = r / length - 1.0
                out[b, j, 0] = out[b, pj, 0] + scale * dx
                out[b, j, 1] = out[b, pj, 1] + scale * dy
                out[b, j, 2] = out[b, pj, 2] + scale * dz
            else:
                out[b, j, 0] = out[b, pj, 0] + 0.0
                out[b, j, 1] = out[b, pj, 1] + 0.0
                out[b, j, 2] = out[b, pj, 2] + 0.0
        for j in range(nj):  # offsets -> positions
            for c in range(3):
                out[b, j, c] = p[b, j, c] + out[b, j, c]
    return fixed


# --------------------------------------------------------------------------------------------
# bone frames, quaternions and swing rates (hrcsafe.human.bone_frames)
# --------------------------------------------------------------------------------------------

_R2 = types.Array(float64, 2, "A", readonly=True)
_RB1 = types.Array(boolean, 1, "A", readonly=True)
_RI2 = types.Array(int64, 2, "A", readonly=True)
_F2 = float64[:, :]
_F3 = float64[:, :, :]
_B1 = boolean[:]
_B2 = boolean[:, :]

#: Bones shorter than this [m] have no direction (``bone_frames.MIN_BONE_LENGTH``).
MIN_BONE_LENGTH = 1e-9
#: Weight of the transported twist reference against the limb-plane normal
#: (``bone_frames.PLANE_FALLBACK_WEIGHT``).
PLANE_FALLBACK_WEIGHT = 0.25


@helper
def _perp_unit(vx, vy, vz, ux, uy, uz):
    """The component of ``v`` perpendicular to the unit vector ``u``, normalised (zero if not
    longer than MIN_BONE_LENGTH), and its length: four floats."""
    a = vx * ux + vy * uy + vz * uz
    px, py, pz = vx - a * ux, vy - a * uy, vz - a * uz
    n = math.sqrt(px * px + py * py + pz * pz)
    if n > MIN_BONE_LENGTH:
        return px / n, py / n, pz / n, n
    return 0.0, 0.0, 0.0, n


@helper
def _quat(m00, m10, m20, m01, m11, m21, m02, m12, m22, reference, j):
    """Quaternion (w, x, y, z) of the rotation matrix with columns ``(m00, m10, m20)``, ...

    Shepperd's method as :func:`~hrcsafe.geometry.transforms.matrix_to_quat` (the row of
    :math:`4 q q^T` with the largest diagonal term, normalised; ``w >= 0``); then the sign
    flipped to agree with ``reference[j]`` (unless ``reference`` is empty).
    """
    k0, k1 = 1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22
    k2, k3 = 1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22
    if k0 >= k1 and k0 >= k2 and k0 >= k3:
        w, a, b, c = k0, m21 - m12, m02 - m20, m10 - m01
    elif k1 >= k2 and k1 >= k3:
        w, a, b, c = m21 - m12, k1, m01 + m10, m02 + m20
    elif k2 >= k3:
        w, a, b, c = m02 - m20, m01 + m10, k2, m12 + m21
    else:
        w, a, b, c = m10 - m01, m02 + m20, m12 + m21, k3
    s = 1.0 / math.sqrt(w * w + a * a + b * b + c * c)
    if w < 0.0:
        s = -s
    if reference.shape[0] > 0:
        r = reference[j]
        if (w * r[0] + a * r[1] + b * r[2] + c * r[3]) * s < 0.0:
            s = -s
    return w * s, a * s, b * s, c * s


@helper
def _axis_pair(p, valid, axis_a, axis_b, axis_known, k):
    """``(usable, ux, uy, uz)``: the unit vector of ``p[axis_a[k]] - p[axis_b[k]]``, usable
    where ``axis_known[k]``, both joints are valid and the length is finite and above
    MIN_BONE_LENGTH."""
    a, b = axis_a[k], axis_b[k]
    if axis_known[k] and valid[a] and valid[b]:
        dx, dy, dz = p[a, 0] - p[b, 0], p[a, 1] - p[b, 1], p[a, 2] - p[b, 2]
        n = math.sqrt(dx * dx + dy * dy + dz * dz)
        if MIN_BONE_LENGTH < n < math.inf:
            return True, dx / n, dy / n, dz / n
    return False, 0.0, 0.0, 0.0


@helper
def _body_axes(p, valid, axis_a, axis_b, axis_known):
    """Root frame axes ``(left, up)`` (two 3-tuples, orthonormal) of one pose ``p`` (J, 3).

    Left: pair 0 of :func:`_axis_pair` (the hips), else pair 1 (the shoulders), else world +y.
    Up: pair 2 (neck - root), else world +z, made perpendicular to left (world +z made
    perpendicular instead, if that leaves no more than 1e-6 of it).
    """
    lx, ly, lz = 0.0, 1.0, 0.0
    ok, ux, uy, uz = _axis_pair(p, valid, axis_a, axis_b, axis_known, 0)
    if not ok:
        ok, ux, uy, uz = _axis_pair(p, valid, axis_a, axis_b, axis_known, 1)
    if ok:
        lx, ly, lz = ux, uy, uz
    hx, hy, hz = 0.0, 0.0, 1.0
    ok, ux, uy, uz = _axis_pair(p, valid, axis_a, axis_b, axis_known, 2)
    if ok:
        hx, hy, hz = ux, uy, uz
    yx, yy, yz, n = _perp_unit(hx, hy, hz, lx, ly, lz)
    if n <= 1e-6:  # a torso along the hip line cannot happen; keep world +z if it does
        yx, yy, yz, n = _perp_unit(0.0, 0.0, 1.0, lx, ly, lz)
    return (lx, ly, lz), (yx, yy, yz)


@helper
def _pose_root(valid, root, left, up, reference, x, y, q, defined, omega, alpha):
    """Start a pose: every bone undefined (x, y zero, the identity quaternion, NaN rates where
    ``omega`` and ``alpha`` are not empty), then the root's frame ``(left, up)``."""
    x[:, :] = 0.0
    y[:, :] = 0.0
    q[:, :] = 0.0
    q[:, 0] = 1.0
    defined[:] = False
    omega[:, :] = math.nan
    alpha[:, :] = math.nan
    lx, ly, lz = left
    hx, hy, hz = up
    x[root, 0], x[root, 1], x[root, 2] = lx, ly, lz
    y[root, 0], y[root, 1], y[root, 2] = hx, hy, hz
    defined[root] = valid[root]
    if valid[root]:
        zx, zy, zz = ly * hz - lz * hy, lz * hx - lx * hz, lx * hy - ly * hx
        w, a, b, c = _quat(lx, ly, lz, hx, hy, hz, zx, zy, zz, reference, root)
        q[root, 0], q[root, 1], q[root, 2], q[root, 3] = w, a, b, c
    elif reference.shape[0] > 0 and reference[root, 0] < 0.0:
        q[root, 0] = -1.0


@helper
def _pose_walk(
    p, valid, steps, signs, left, up, vel, acc, reference, x, y, q, defined, omega, alpha
):
    """The bones ``steps`` of one pose, parents first (see :func:`bone_pose_kernel`)."""
    rates = vel.shape[0] > 0
    lx, ly, lz = left
    hx, hy, hz = up
    shortest, e = MIN_BONE_LENGTH, PLANE_FALLBACK_WEIGHT
    for i in range(steps.shape[0]):
        j, pj, ref_kind, c = steps[i, 0], steps[i, 1], steps[i, 2], steps[i, 3]
        dx, dy, dz = p[j, 0] - p[pj, 0], p[j, 1] - p[pj, 1], p[j, 2] - p[pj, 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        both = valid[j] and valid[pj]
        if both and shortest < length < math.inf:
            inv = 1.0 / length
            ux, uy, uz = dx * inv, dy * inv, dz * inv
        else:
            inv = ux = uy = uz = 0.0
        x[j, 0], x[j, 1], x[j, 2] = ux, uy, uz
        if rates and both:
            # swing rates: omega = u x d' / r, alpha = (u x d'' - 2 (u . d') omega) / r
            ex, ey, ez = vel[j, 0] - vel[pj, 0], vel[j, 1] - vel[pj, 1], vel[j, 2] - vel[pj, 2]
            fx, fy, fz = acc[j, 0] - acc[pj, 0], acc[j, 1] - acc[pj, 1], acc[j, 2] - acc[pj, 2]
            ox = (uy * ez - uz * ey) * inv
            oy = (uz * ex - ux * ez) * inv
            oz = (ux * ey - uy * ex) * inv
            g = 2.0 * (ux * ex + uy * ey + uz * ez)
            omega[j, 0], omega[j, 1], omega[j, 2] = ox, oy, oz
            alpha[j, 0] = (uy * fz - uz * fy - g * ox) * inv
            alpha[j, 1] = (uz * fx - ux * fz - g * oy) * inv
            alpha[j, 2] = (ux * fy - uy * fx - g * oz) * inv
        if inv == 0.0:  # undefined: the identity (its sign agreeing with the reference's w)
            defined[j] = False
            q[j, 0] = -1.0 if reference.shape[0] > 0 and reference[j, 0] < 0.0 else 1.0
            continue
        defined[j] = True
        # the twist reference r
        rx = ry = rz = 0.0
        usable = carried = False
        if ref_kind != 0:  # a child of the root: U (1) or L (2)
            rx, ry, rz = (hx, hy, hz) if ref_kind == 1 else (lx, ly, lz)
            usable = abs(rx * ux + ry * uy + rz * uz) < 0.999
        elif defined[pj]:
            # the parent's y-axis b carried by the minimal rotation from the parent's direction
            # a to this one, u: R b = b - (s . b) s / (1 + a . u) + 2 (a . b) u with s = a + u;
            # it does not exist for a bone folded back (1 + a . u <= 1e-6)
            ax, ay, az = x[pj, 0], x[pj, 1], x[pj, 2]
            c1 = 1.0 + ax * ux + ay * uy + az * uz
            usable = carried = c1 > 1e-6
            if carried:
                bx, by, bz = y[pj, 0], y[pj, 1], y[pj, 2]
                sx, sy, sz = ax + ux, ay + uy, az + uz
                f = (sx * bx + sy * by + sz * bz) / c1
                g = 2.0 * (ax * bx + ay * by + az * bz)
                rx, ry, rz = bx - f * sx + g * ux, by - f * sy + g * uy, bz - f * sz + g * uz
        if not usable:  # the fallback: up, or left for a vertical bone
            vertical = abs(hx * ux + hy * uy + hz * uz) >= 0.95
            rx, ry, rz = (lx, ly, lz) if vertical else (hx, hy, hz)
        if not carried:  # make it perpendicular (the carried one is: R a = u)
            a = rx * ux + ry * uy + rz * uz
            rx, ry, rz = rx - a * ux, ry - a * uy, rz - a * uz
            m = math.sqrt(rx * rx + ry * ry + rz * rz)  # > 0.04 by the limits above
            rx, ry, rz = rx / m, ry / m, rz / m
        if c >= 0 and valid[c]:
            # the limb-plane normal sign u x u_next (weight 1) + PLANE_FALLBACK_WEIGHT r
            cx, cy, cz = p[c, 0] - p[j, 0], p[c, 1] - p[j, 1], p[c, 2] - p[j, 2]
            m = math.sqrt(cx * cx + cy * cy + cz * cz)
            if shortest < m < math.inf:  # the next bone has a direction
                w = signs[i] / m
                rx = w * (uy * cz - uz * cy) + e * rx
                ry = w * (uz * cx - ux * cz) + e * ry
                rz = w * (ux * cy - uy * cx) + e * rz
                m = math.sqrt(rx * rx + ry * ry + rz * rz)
                if m > 1e-9:
                    rx, ry, rz = rx / m, ry / m, rz / m
                else:  # the normal cancels the reference (only possible through the fallbacks)
                    vertical = abs(hx * ux + hy * uy + hz * uz) >= 0.7
                    vx, vy, vz = (lx, ly, lz) if vertical else (hx, hy, hz)
                    rx, ry, rz, _ = _perp_unit(vx, vy, vz, ux, uy, uz)
        y[j, 0], y[j, 1], y[j, 2] = rx, ry, rz
        zx, zy, zz = uy * rz - uz * ry, uz * rx - ux * rz, ux * ry - uy * rx
        qw, qx, qy, qz = _quat(ux, uy, uz, rx, ry, rz, zx, zy, zz, reference, j)
        q[j, 0], q[j, 1], q[j, 2], q[j, 3] = qw, qx, qy, qz


@kernel(
    void(_R2, _RB1, _RI2, _R1, int64, boolean, _R2, _R2, _R2, _R2, _F2, _F2, _F2, _B1, _F2, _F2)
)
def bone_pose_kernel(
    p, valid, steps, signs, root, fresh, axes, vel, acc, reference, x, y, q, defined, omega, alpha
):
    """Bone frames, quaternions and swing rates of one pose (``motion`` module docstring).

    Layout (J joints, S bones): ``p``, ``vel``, ``acc`` (J, 3) joint positions [m], velocities
    [m/s], accelerations [m/s^2] (anything where not ``valid`` (J,)); ``steps`` (S, 4) the
    bones parents first, a row ``(j, parent, reference kind, next)`` per bone ``parent -> j``:
    reference kind 1 U, 2 L (the root's children), 0 the parent's y-axis carried; ``next`` the
    joint beyond ``j`` of its limb plane or -1, ``signs`` (S,) the plane's sign; ``axes`` (2, 3)
    the root frame's x (L) and y (U) axes (:func:`_body_axes`).  ``reference`` (J, 4):
    quaternions to agree in sign with, or empty (0, 4) for ``w >= 0``.  Outputs: ``x``, ``y``
    (J, 3) frame axes (x the unit bone direction, zero without one), ``q`` (J, 4) quaternions
    (w, x, y, z), the identity where undefined, ``defined`` (J,), and with non-empty ``vel``:
    ``omega``, ``alpha`` (J, 3) the swing rates (NaN where a joint or its parent is invalid;
    the root's left to the caller).  ``fresh``: start from an empty pose and the root's frame;
    else the outputs hold a pose and only the bones of ``steps`` are redone (as before the port,
    a redone bone that turns undefined gets only its ``q[j, 0]`` and ``defined[j]`` reset, and
    its rates only where both joints are valid: the rest keeps the earlier pose's values).

    Per bone, with :math:`d = p_j - p_{parent}`, :math:`r = |d|` (a direction where both joints
    are valid and MIN_BONE_LENGTH < r < inf), :math:`u = d / r`:

    * rates :math:`\\omega = u \\times \\dot d / r`, :math:`\\alpha = (u \\times \\ddot d -
      2 (u \\cdot \\dot d) \\omega) / r`;
    * twist reference: U or L for a root child (if :math:`|u \\cdot ref| < 0.999`), else the
      parent's y-axis :math:`b` carried from the parent's direction :math:`a`:
      :math:`b - \\frac{(a + u) \\cdot b}{1 + a \\cdot u}(a + u) + 2 (a \\cdot b) u` (if
      :math:`1 + a \\cdot u > 10^{-6}`); failing those L for a vertical bone
      (:math:`|u \\cdot U| \\ge 0.95`), else U; but for the carried one, made perpendicular to
      :math:`u` and normalised;
    * limb planes (``next`` valid, the next bone longer than MIN_BONE_LENGTH):
      :math:`y \\propto \\pm u \\times u_{next} + w\\,ref` with :math:`w` =
      PLANE_FALLBACK_WEIGHT (should that be no longer than 1e-9: L if
      :math:`|u \\cdot U| \\ge 0.7`, else U, made perpendicular to :math:`u`);
    * :math:`z = u \\times y`; the quaternion of :math:`[u, y, z]` by Shepperd's method,
      ``w >= 0`` or agreeing in sign with ``reference``.
    """
    left = (axes[0, 0], axes[0, 1], axes[0, 2])
    up = (axes[1, 0], axes[1, 1], axes[1, 2])
    if fresh:
        _pose_root(valid, root, left, up, reference, x, y, q, defined, omega, alpha)
    _pose_walk(
        p, valid, steps, signs, left, up, vel, acc, reference, x, y, q, defined, omega, alpha
    )


@kernel(void(_R3, _RB2, _RI2, _R1, int64, _RI1, _RI1, _RB1, _R2, _F2, _F3, _F3, _F3, _B2))
def bone_frames_kernel(
    p, valid, steps, signs, root, axis_a, axis_b, axis_known, none_in, none_out, x, y, q, defined
):
    """:func:`bone_pose_kernel` (fresh, without rates or reference) of each pose of a batch
    ``p`` (B, J, 3), ``valid`` (B, J), with its root frame from :func:`_body_axes`; outputs
    ``x``, ``y`` (B, J, 3), ``q`` (B, J, 4), ``defined`` (B, J).  ``none_in``, ``none_out``:
    empty arrays (0, 3) or (0, 4) for the rates and the reference, of the types
    :func:`bone_pose_kernel` passes, so that both kernels share one compiled
    :func:`_pose_root` and :func:`_pose_walk`."""
    for b in range(p.shape[0]):
        pb, vb = p[b], valid[b]
        left, up = _body_axes(pb, vb, axis_a, axis_b, axis_known)
        _pose_root(vb, root, left, up, none_in, x[b], y[b], q[b], defined[b], none_out, none_out)
        _pose_walk(
            pb, vb, steps, signs, left, up, none_in, none_in, none_in, x[b], y[b], q[b],
            defined[b], none_out, none_out,
        )  # fmt: skip


@kernel(void(_R3, _RB2, _RI1, _RI1, _RB1, _F3))
def body_axes_kernel(p, valid, axis_a, axis_b, axis_known, out):
    """:func:`_body_axes` of each pose of ``p`` (B, J, 3) into ``out`` (B, 2, 3) (rows left,
    up); ``valid`` is (B, J), or (1, J) for all the poses."""
    for b in range(p.shape[0]):
        vb = valid[min(b, valid.shape[0] - 1)]
        left, up = _body_axes(p[b], vb, axis_a, axis_b, axis_known)
        for k in range(3):
            out[b, 0, k] = left[k]
            out[b, 1, k] = up[k]


@kernel(void(_R3, float64, _F2))
def root_rates_kernel(axes, h, out):
    """Angular velocity (``out[0]``) and acceleration (``out[1]``) of the root frame from its
    axes ``(left, up)`` (3, 2, 3) at ``t - h``, ``t``, ``t + h``.

    With the columns :math:`c_k` (left, up, left x up) and :math:`\\mathrm{vee}(a b^T) =
    (b \\times a) / 2`: :math:`\\omega = \\sum_k c_k \\times (c_k^+ - c_k^-) / (4h)`,
    :math:`\\alpha = \\sum_k c_k \\times (c_k^+ + c_k^-) / (2h^2)`.
    """
    cols = np.empty((3, 3, 3))  # (time, column, coordinate)
    for i in range(3):
        lx, ly, lz = axes[i, 0, 0], axes[i, 0, 1], axes[i, 0, 2]
        ux, uy, uz = axes[i, 1, 0], axes[i, 1, 1], axes[i, 1, 2]
        cols[i, 0, 0], cols[i, 0, 1], cols[i, 0, 2] = lx, ly, lz
        cols[i, 1, 0], cols[i, 1, 1], cols[i, 1, 2] = ux, uy, uz
        cols[i, 2, 0] = ly * uz - lz * uy
        cols[i, 2, 1] = lz * ux - lx * uz
        cols[i, 2, 2] = lx * uy - ly * ux
    wx = wy = wz = ax = ay = az = 0.0
    for k in range(3):
        mx, my, mz = cols[0, k, 0], cols[0, k, 1], cols[0, k, 2]
        px, py, pz = cols[2, k, 0], cols[2, k, 1], cols[2, k, 2]
        cx, cy, cz = cols[1, k, 0], cols[1, k, 1], cols[1, k, 2]
        dx, dy, dz = px - mx, py - my, pz - mz
        sx, sy, sz = px + mx, py + my, pz + mz
        wx += cy * dz - cz * dy
        wy += cz * dx - cx * dz
        wz += cx * dy - cy * dx
        ax += cy * sz - cz * sy
        ay += cz * sx - cx * sz
        az += cx * sy - cy * sx
    fw, fa = 0.25 / h, 0.5 / (h * h)
    out[0, 0], out[0, 1], out[0, 2] = wx * fw, wy * fw, wz * fw
    out[1, 0], out[1, 1], out[1, 2] = ax * fa, ay * fa, az * fa


# --------------------------------------------------------------------------------------------
# joint cubics (hrcsafe.human.motion.SampledMotion)
# --------------------------------------------------------------------------------------------


@helper
def _bisect_right(a, x):
    """:func:`bisect.bisect_right` of ``x`` in the sorted ``a`` (the same algorithm)."""
    lo, hi = 0, a.shape[0]
    while lo < hi:
        m = (lo + hi) // 2
        if x < a[m]:
            hi = m
        else:
            lo = m + 1
    return lo


@kernel(void(_R3, _R1, _RI2, _RI1, _R1, int64, _F3, _F2, _F2))
def cubics_kernel(coefs, times, bounds, stretches, ts, mid, pos, vel, acc):
    """Each joint's cubic at the times ``ts`` (n,) [s]: ``pos`` (J, n, 3) and, unless ``mid``
    is -1, the velocities and accelerations ``vel``, ``acc`` (J, 3) at ``ts[mid]``.

    Layout (``SampledMotion``): ``coefs`` (8, R, 3) the rows ``c0 .. c3`` of the cubics
    :math:`c_0 s^3 + c_1 s^2 + c_2 s + c_3` in :math:`s = t - t_i` on sample interval ``i`` and
    ``3 c0, 6 c0, 2 c1, 2 c1``; ``times`` (T,) the sample times; ``bounds`` (S, 3) per stretch
    its first and last interval and the offset of its rows; ``stretches`` (J,) each joint's
    stretch (-1: the last, a zero cubic).  At ``t`` the interval is that of ``t`` in ``times``
    (the first / last beyond the ends) clamped to the stretch's, and

    .. math::

        p = ((c_3 + c_2 s) + c_1 s^2) + c_0 (s^2 s), \\quad
        v = (3 c_0 s + 2 c_1) s + c_2, \\quad a = 6 c_0 s + 2 c_1.
    """
    end = max(times.shape[0] - 2, 0)
    for k in range(ts.shape[0]):
        tk = ts[k]
        i0 = min(max(_bisect_right(times, tk) - 1, 0), end)
        for j in range(stretches.shape[0]):
            first, last, offset = (
                bounds[stretches[j], 0],
                bounds[stretches[j], 1],
                bounds[stretches[j], 2],
            )
            i = min(max(i0, first), last)
            r = i + offset
            s = tk - times[i]
            s2 = s * s
            s3 = s2 * s
            for d in range(3):
                pos[j, k, d] = ((coefs[3, r, d] + coefs[2, r, d] * s) + coefs[1, r, d] * s2) + (
                    coefs[0, r, d] * s3
                )
            if k == mid:
                for d in range(3):
                    vel[j, d] = (coefs[4, r, d] * s + coefs[6, r, d]) * s + coefs[2, r, d]
                    acc[j, d] = coefs[5, r, d] * s + coefs[7, r, d]
