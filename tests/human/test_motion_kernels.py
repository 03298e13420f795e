"""The compiled bone-frame kernels (hrcsafe.human._kernels) against the plain-Python form they
replaced, bit for bit.

The reference functions below (``_body_axes``, ``_perp_unit``, ``_Pose``, ``_pose``, ``_quat``,
``_root_rates`` and ``SampledMotion._evaluate``) are the code of ``hrcsafe.human.motion`` before
the port (whose bone frames are now ``hrcsafe.human.bone_frames``), verbatim: flattened lists of
Python floats, bone by bone.  The kernels must give the
same bits (same formulas, same order of operations, same branches), so the comparisons look at
the float64 bit patterns, NaN and signed zeros included.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np
import pytest

from hrcsafe.human import bone_frames as M
from hrcsafe.human.bone_frames import (
    MIN_BONE_LENGTH,
    PLANE_FALLBACK_WEIGHT,
    BoolArray,
    FloatArray,
    IntArray,
    _Step,
    _Tree,
)
from hrcsafe.human.motion import SampledMotion
from hrcsafe.human.scripted import StandingHuman
from hrcsafe.human.skeleton import default_skeleton

SK = default_skeleton()
J = SK.n_joints
TREE = M._tree(SK)
REST = StandingHuman().positions


def idx(name: str) -> int:
    return SK.joint_index(name)


# ---- the plain-Python reference (hrcsafe.human.motion before the port) ---------------------


def _body_axes(pairs: list[list[float]], known: list[bool]) -> tuple[list[float], list[float]]:
    """Root frame axes (x = left, y = up) of one pose, orthonormal (module docstring).

    ``pairs``: the differences ``p[axis_a] - p[axis_b]`` [m] of :class:`_Tree` (hips,
    shoulders, neck - root), usable where ``known``.
    """
    left, up = [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]
    for k in (0, 1):  # the hips, else the shoulders, else world +y
        if known[k]:
            dx, dy, dz = pairs[k]
            n = math.sqrt(dx * dx + dy * dy + dz * dz)
            if MIN_BONE_LENGTH < n < math.inf:
                left = [dx / n, dy / n, dz / n]
                break
    if known[2]:  # toward the neck, else world +z
        dx, dy, dz = pairs[2]
        n = math.sqrt(dx * dx + dy * dy + dz * dz)
        if MIN_BONE_LENGTH < n < math.inf:
            up = [dx / n, dy / n, dz / n]
    y, n = _perp_unit(up, left)
    if n <= 1e-6:  # a torso lying along the hip line cannot happen; keep world +z if it does
        y, _ = _perp_unit([0.0, 0.0, 1.0], left)
    return left, y


def _perp_unit(v: list[float], u: list[float]) -> tuple[list[float], float]:
    """The component of ``v`` perpendicular to the unit vector ``u``, normalised (zero if not
    longer than MIN_BONE_LENGTH), and its length."""
    ux, uy, uz = u
    a = v[0] * ux + v[1] * uy + v[2] * uz
    px, py, pz = v[0] - a * ux, v[1] - a * uy, v[2] - a * uz
    n = math.sqrt(px * px + py * py + pz * pz)
    return ([px / n, py / n, pz / n] if n > MIN_BONE_LENGTH else [0.0, 0.0, 0.0]), n


@dataclass(eq=False)
class _Pose:
    """Bone frames of one pose, flattened Python lists (the output of :func:`_pose`).

    ``x``, ``y`` (3 J): frame axes (x: unit bone direction, zero without one; root: left, up);
    ``q`` (4 J): quaternions (w, x, y, z), the identity where undefined; ``defined`` (J);
    ``omega``, ``alpha`` (3 J): swing rates (NaN where the state is undefined; the root's are
    left to the caller), empty unless asked for.
    """

    x: list[float]
    y: list[float]
    q: list[float]
    defined: list[bool]
    omega: list[float]
    alpha: list[float]

    def copy(self) -> _Pose:
        return _Pose(
            self.x.copy(),
            self.y.copy(),
            self.q.copy(),
            self.defined.copy(),
            self.omega.copy(),
            self.alpha.copy(),
        )


def _pose(
    p: list[float],
    valid: list[bool],
    tree: _Tree,
    axes: tuple[list[float], list[float]],
    vel: list[float] | None = None,
    acc: list[float] | None = None,
    reference: list[float] | None = None,
    start: _Pose | None = None,
    steps: tuple[_Step, ...] | None = None,
) -> _Pose:
    """Bone frames (module docstring), quaternions and swing rates of one pose, bone by bone.

    Plain Python floats.  The frames are a walk down the tree (each bone's y-axis is its
    parent's carried along), and on arrays of a few joints every NumPy call costs about a
    microsecond whatever its size: the vectorised form of these steps (depth by depth, some
    60 calls) costs as much as this loop over all 17 bones (about 2.5 us each with the rates),
    while the loop pays only for the bones it visits, the defined ones (no legs in the Vicon
    data) or those that moved (:class:`_PartlyMoving`).

    Parameters
    ----------
    p : list of float, length 3 J
        Joint positions [m], flattened; anything where not ``valid``.
    valid : list of bool, length J
        Known joints.
    tree : _Tree
        :func:`_tree` of the skeleton.
    axes : tuple of list of float
        The root frame's x- and y-axes (:func:`_body_axes`).
    vel, acc : list of float, optional
        Joint velocities [m/s] and accelerations [m/s^2], flattened: compute the swing rates.
    reference : list of float, length 4 J, optional
        Quaternions to agree in sign with (else ``w >= 0``).
    start, steps : optional
        Redo only these :attr:`_Tree.steps` (:meth:`_Tree.moved`) of the pose ``start``, which
        is updated: for a pose of which only some joints move.

    Returns
    -------
    _Pose
    """
    n = len(valid)
    rates = vel is not None and acc is not None
    vel, acc = vel or [], acc or []
    lx, ly, lz = left = axes[0]
    hx, hy, hz = up = axes[1]
    if start is None:
        nan = math.nan
        out = _Pose(
            [0.0] * 3 * n,
            [0.0] * 3 * n,
            [1.0, 0.0, 0.0, 0.0] * n,
            [False] * n,
            [nan] * 3 * n if rates else [],
            [nan] * 3 * n if rates else [],
        )
        r = tree.root
        out.x[3 * r : 3 * r + 3], out.y[3 * r : 3 * r + 3] = left, up
        out.defined[r] = valid[r]
        if valid[r]:
            zx, zy, zz = ly * hz - lz * hy, lz * hx - lx * hz, lx * hy - ly * hx
            out.q[4 * r : 4 * r + 4] = _quat(lx, ly, lz, hx, hy, hz, zx, zy, zz, reference, r)
        elif reference is not None and reference[4 * r] < 0.0:
            out.q[4 * r] = -1.0
    else:
        out = start
    x, y, q, defined, omega, alpha = out.x, out.y, out.q, out.defined, out.omega, out.alpha
    sqrt, inf, shortest, e = math.sqrt, math.inf, MIN_BONE_LENGTH, PLANE_FALLBACK_WEIGHT
    for j, pj, ref_kind, c, sign in tree.steps if steps is None else steps:
        k, kp = 3 * j, 3 * pj
        dx, dy, dz = p[k] - p[kp], p[k + 1] - p[kp + 1], p[k + 2] - p[kp + 2]
        length = sqrt(dx * dx + dy * dy + dz * dz)
        both = valid[j] and valid[pj]
        if both and shortest < length < inf:
            inv = 1.0 / length
            ux, uy, uz = dx * inv, dy * inv, dz * inv
        else:
            inv = ux = uy = uz = 0.0
        x[k] = ux
        x[k + 1] = uy
        x[k + 2] = uz
        if rates and both:
            # swing rates: omega = u x d' / r, alpha = (u x d'' - 2 (u . d') omega) / r
            ex, ey, ez = vel[k] - vel[kp], vel[k + 1] - vel[kp + 1], vel[k + 2] - vel[kp + 2]
            fx, fy, fz = acc[k] - acc[kp], acc[k + 1] - acc[kp + 1], acc[k + 2] - acc[kp + 2]
            ox = (uy * ez - uz * ey) * inv
            oy = (uz * ex - ux * ez) * inv
            oz = (ux * ey - uy * ex) * inv
            g = 2.0 * (ux * ex + uy * ey + uz * ez)
            omega[k] = ox
            omega[k + 1] = oy
            omega[k + 2] = oz
            alpha[k] = (uy * fz - uz * fy - g * ox) * inv
            alpha[k + 1] = (uz * fx - ux * fz - g * oy) * inv
            alpha[k + 2] = (ux * fy - uy * fx - g * oz) * inv
        if inv == 0.0:  # undefined: the identity
            defined[j] = False
            q[4 * j] = -1.0 if reference is not None and reference[4 * j] < 0.0 else 1.0
            continue
        defined[j] = True
        # the twist reference (module docstring)
        carried = False
        if ref_kind:  # a child of the root: U (1) or L (2)
            rx, ry, rz = (hx, hy, hz) if ref_kind == 1 else (lx, ly, lz)
            usable = abs(rx * ux + ry * uy + rz * uz) < 0.999
        elif defined[pj]:
            # the parent's y-axis carried by the minimal rotation R from the parent's direction
            # a to this one, u: R = I + [w]x + [w]x^2 / (1 + c) = I - s s^T / (1 + c) + 2 u a^T
            # (w = a x u, c = a . u, s = a + u); it does not exist for a bone folded back
            ax, ay, az = x[kp], x[kp + 1], x[kp + 2]
            c1 = 1.0 + ax * ux + ay * uy + az * uz
            usable = carried = c1 > 1e-6
            if carried:
                bx, by, bz = y[kp], y[kp + 1], y[kp + 2]
                sx, sy, sz = ax + ux, ay + uy, az + uz
                f = (sx * bx + sy * by + sz * bz) / c1
                g = 2.0 * (ax * bx + ay * by + az * bz)
                rx, ry, rz = bx - f * sx + g * ux, by - f * sy + g * uy, bz - f * sz + g * uz
        else:
            usable = False
        if not usable:  # the fallback: up, or left for a vertical bone
            vertical = abs(hx * ux + hy * uy + hz * uz) >= 0.95
            rx, ry, rz = (lx, ly, lz) if vertical else (hx, hy, hz)
        if not carried:  # make it perpendicular (the carried one is: R a = u)
            a = rx * ux + ry * uy + rz * uz
            rx, ry, rz = rx - a * ux, ry - a * uy, rz - a * uz
            m = sqrt(rx * rx + ry * ry + rz * rz)  # > 0.04 by the limits above
            rx, ry, rz = rx / m, ry / m, rz / m
        if c >= 0 and valid[c]:
            # the limb-plane normal u x u_next (weight 1; the reference PLANE_FALLBACK_WEIGHT)
            kc = 3 * c
            cx, cy, cz = p[kc] - p[k], p[kc + 1] - p[k + 1], p[kc + 2] - p[k + 2]
            m = sqrt(cx * cx + cy * cy + cz * cz)
            if shortest < m < inf:  # the next bone has a direction
                w = sign / m
                rx = w * (uy * cz - uz * cy) + e * rx
                ry = w * (uz * cx - ux * cz) + e * ry
                rz = w * (ux * cy - uy * cx) + e * rz
                m = sqrt(rx * rx + ry * ry + rz * rz)
                if m > 1e-9:
                    rx, ry, rz = rx / m, ry / m, rz / m
                else:  # the normal cancels the reference (only possible through the fallbacks)
                    vertical = abs(hx * ux + hy * uy + hz * uz) >= 0.7
                    rx, ry, rz = _perp_unit(left if vertical else up, [ux, uy, uz])[0]
        y[k] = rx
        y[k + 1] = ry
        y[k + 2] = rz
        zx, zy, zz = uy * rz - uz * ry, uz * rx - ux * rz, ux * ry - uy * rx
        q[4 * j : 4 * j + 4] = _quat(ux, uy, uz, rx, ry, rz, zx, zy, zz, reference, j)
    return out


def _quat(
    m00: float,
    m10: float,
    m20: float,
    m01: float,
    m11: float,
    m21: float,
    m02: float,
    m12: float,
    m22: float,
    reference: list[float] | None,
    j: int,
) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of the rotation matrix with columns ``(m00, m10, m20)``, ...

    Shepperd's method as :func:`~hrcsafe.geometry.transforms.matrix_to_quat` (the row of
    :math:`4 q q^T` with the largest diagonal term, normalised; ``w >= 0``); then the sign
    flipped to agree with quaternion ``j`` of ``reference``, if given.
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
    if reference is not None:
        i = 4 * j
        if (
            w * reference[i] + a * reference[i + 1] + b * reference[i + 2] + c * reference[i + 3]
        ) * s < 0.0:
            s = -s
    return w * s, a * s, b * s, c * s


def _root_axes(p: FloatArray, v: BoolArray, tree: _Tree) -> list[tuple[list[float], list[float]]]:
    """:func:`_body_axes` of poses ``p`` (B, J, 3) with the validity ``v`` (J,) or (B, J)."""
    pairs = (p.take(tree.axis_a, -2) - p.take(tree.axis_b, -2)).tolist()
    known = v.take(tree.axis_a, -1) & v.take(tree.axis_b, -1) & tree.axis_known
    kb = known.tolist() if known.ndim == 2 else [known.tolist()] * len(pairs)
    return [_body_axes(d, k) for d, k in zip(pairs, kb, strict=True)]


def _root_rates(
    frames: list[tuple[list[float], list[float]]], h: float
) -> tuple[FloatArray, FloatArray]:
    """:func:`frame_rates` of the root frames (left, up) at ``t - h, t, t + h``.

    With the axes :math:`c_k` (left, up, left x up) and :math:`\\mathrm{vee}(a b^T) =
    (b \\times a) / 2`: :math:`\\omega = \\sum_k c_k \\times (c_k^+ - c_k^-) / (4h)`,
    :math:`\\alpha = \\sum_k c_k \\times (c_k^+ + c_k^-) / (2h^2)`, in plain floats (three
    frames: cheaper than NumPy calls).
    """
    cols = []
    for (lx, ly, lz), (ux, uy, uz) in frames:
        cols.append(
            ((lx, ly, lz), (ux, uy, uz), (ly * uz - lz * uy, lz * ux - lx * uz, lx * uy - ly * ux))
        )
    w, a = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    for (mx, my, mz), (px, py, pz), (cx, cy, cz) in zip(cols[0], cols[2], cols[1], strict=True):
        dx, dy, dz = px - mx, py - my, pz - mz
        sx, sy, sz = px + mx, py + my, pz + mz
        w[0] += cy * dz - cz * dy
        w[1] += cz * dx - cx * dz
        w[2] += cx * dy - cy * dx
        a[0] += cy * sz - cz * sy
        a[1] += cz * sx - cx * sz
        a[2] += cx * sy - cy * sx
    return np.array(w) * (0.25 / h), np.array(a) * (0.5 / (h * h))


def _evaluate(
    self: SampledMotion, stretches: IntArray, ts: list[float], mid: int | None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The joints' cubics at times ``ts`` [s], extrapolated beyond their stretches' ends.

    Returns the positions ``(J, len(ts), 3)`` [m] at ``ts`` (bit for bit those of
    :class:`scipy.interpolate.CubicSpline`) and the velocities and accelerations ``(J, 3)``
    at ``ts[mid]`` (empty for ``mid=None``); garbage for joints without a stretch.
    """
    first, last, offset = self._bounds.take(stretches, 0).T
    tl, end = self._time_list, max(len(self._time_list) - 2, 0)
    i = np.array([min(max(bisect_right(tl, tk) - 1, 0), end) for tk in ts])  # _interval
    i = np.minimum(np.maximum(i, first[:, None]), last[:, None])  # (J, n): in the stretch
    c = self._coefs.take(i + offset[:, None], 1)  # (8, J, n, 3)
    s = (np.array(ts) - self.times.take(i))[..., None]
    s2 = s * s
    pos = ((c[3] + c[2] * s) + c[1] * s2) + c[0] * (s2 * s)
    if mid is None:
        return pos, pos[:, 0], pos[:, 0]
    c, s = c[:, :, mid], s[:, mid]
    va = c[4:6] * s + c[6:]  # 3 c0 s + 2 c1 and the acceleration 6 c0 s + 2 c1
    return pos, va[0] * s + c[2], va[1]


# ---- helpers --------------------------------------------------------------------------------


def assert_same_bits(new: np.ndarray, old: np.ndarray) -> None:
    """Equal shapes, dtypes and bits (NaN payloads and signed zeros included)."""
    new, old = np.ascontiguousarray(new), np.ascontiguousarray(old)
    assert new.shape == old.shape and new.dtype == old.dtype, (new.shape, old.shape)
    if new.dtype == np.float64:
        np.testing.assert_array_equal(new.view(np.int64), old.view(np.int64))
    else:
        np.testing.assert_array_equal(new, old)


def assert_same_pose(new: M._Pose, old: _Pose) -> None:
    assert_same_bits(new.x, np.array(old.x).reshape(J, 3))
    assert_same_bits(new.y, np.array(old.y).reshape(J, 3))
    assert_same_bits(new.q, np.array(old.q).reshape(J, 4))
    assert_same_bits(new.defined, np.array(old.defined, dtype=bool))
    if old.omega:
        assert_same_bits(new.omega, np.array(old.omega).reshape(J, 3))
        assert_same_bits(new.alpha, np.array(old.alpha).reshape(J, 3))
    else:
        assert new.omega.shape == new.alpha.shape == (0, 3)


def old_pose(
    p: np.ndarray,
    v: np.ndarray,
    axes: tuple[list[float], list[float]],
    vel: np.ndarray | None = None,
    acc: np.ndarray | None = None,
    ref: np.ndarray | None = None,
    start: _Pose | None = None,
    steps: tuple[_Step, ...] | None = None,
) -> _Pose:
    """The reference ``_pose`` on arrays (flattened to lists as its callers did)."""
    return _pose(
        p.reshape(-1).tolist(),
        v.tolist(),
        TREE,
        axes,
        None if vel is None else vel.reshape(-1).tolist(),
        None if acc is None else acc.reshape(-1).tolist(),
        None if ref is None else ref.reshape(-1).tolist(),
        start,
        steps,
    )


def _odd_poses(seed: int = 0, n: int = 144) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random poses that take the branches of the frame rules: invalid joints (garbage
    positions), folded-back and straight limbs, zero-length and overflowing bones, vertical
    bones, degenerate body axes, a limb-plane normal that cancels the reference."""
    rng = np.random.default_rng(seed)
    pel, lh, rh, ne = idx("pelvis"), idx("l_hip"), idx("r_hip"), idx("neck")
    ls, le, lw, lha = idx("l_shoulder"), idx("l_elbow"), idx("l_wrist"), idx("l_hand")
    rs, re, rw, rha = idx("r_shoulder"), idx("r_elbow"), idx("r_wrist"), idx("r_hand")
    lk, la, rk, ra = idx("l_knee"), idx("l_ankle"), idx("r_knee"), idx("r_ankle")
    out = []
    for k in range(n):
        p = REST + rng.normal(scale=0.08, size=(J, 3))
        v = rng.random(J) > 0.2 if k % 3 else np.ones(J, bool)
        case = k % 12
        if case == 0:  # the forearm folded back onto the upper arm: no transport
            p[rw] = p[re] - rng.uniform(0.2, 0.9) * (p[re] - p[rs])
            v[[rs, re, rw]] = True
        elif case == 1:  # straight limbs: the plane normal vanishes
            p[lw] = p[le] + 0.8 * (p[le] - p[ls])
            p[ra] = p[rk] + 1.1 * (p[rk] - p[rh])
            v[[ls, le, lw, rh, rk, ra]] = True
        elif case == 2:  # zero-length bones: undefined
            p[lha] = p[lw]
            p[rk] = p[rh]
        elif case == 3:  # a hip straight below the pelvis, no neck: the root-child fallback
            p[lh] = p[pel] + [0.0, 0.0, -0.1]
            p[rh] = p[pel] + [0.0, -0.2, -0.1]
            v[[pel, lh, rh]] = True
            v[ne] = False
        elif case == 4:  # the neck along the left axis (hips): the root child's L fails
            p[ne] = p[pel] + 0.5 * (p[lh] - p[rh])
            v[[pel, lh, rh, ne]] = True
        elif case == 5:  # no hips, the torso along the shoulder line: world +z for up
            v[[lh, rh]] = False
            v[[pel, ne, ls, rs]] = True
            p[ne] = p[pel] + 2.0 * (p[ls] - p[rs])
        elif case == 6:  # no body axes at all, no root
            v[[pel, lh, rh, ls, rs, ne]] = False
        elif case == 7:  # huge coordinates: a bone length that overflows to inf
            p[lha] = p[lw] + 1e200
            v[[lw, lha]] = True
        elif case == 8:  # a vertical forearm below a missing elbow: the left fallback
            p[rha] = p[rw] + [0.0, 0.0, -0.08]
            v[re] = False
            v[[rw, rha]] = True
        elif case == 9:  # the knees: a leg with sign -1, folded
            p[ra] = p[rk] - 0.7 * (p[rk] - p[rh])
            v[[rh, rk, ra, lh, lk, la]] = True
        elif case == 10:  # a limb-plane normal that cancels the reference (the last fallback)
            v[:] = True
            v[lw] = False
            pose = M._pose(p, v, TREE, M._root_axes(p[None], v, TREE)[0])
            u, r = pose.x[le], pose.y[le]  # the upper arm's direction and reference, no plane
            c = math.sqrt(1.0 - PLANE_FALLBACK_WEIGHT**2) * u - PLANE_FALLBACK_WEIGHT * np.cross(
                r, u
            )
            p[lw] = p[le] + 0.25 * c
            v[lw] = True
        # case 11: just random gaps
        garbage = np.where(rng.random((J, 3)) < 0.5, np.nan, rng.normal(size=(J, 3)))
        out.append((np.where(v[:, None], p, garbage), v))
    return out


POSES = _odd_poses()


# ---- the tests ------------------------------------------------------------------------------


def test_the_odd_poses_reach_the_last_limb_plane_fallback() -> None:
    """Case 10 of the poses cancels the plane normal against the reference: the upper arm's
    y-axis is then the fallback (up or left) made perpendicular to the bone."""
    le = idx("l_elbow")
    hit = 0
    for p, v in POSES[10::12]:
        axes = M._root_axes(p[None], v, TREE)[0]
        pose = M._pose(p, v, TREE, axes)
        u, up, left = pose.x[le], axes[1], axes[0]
        fallback = left if abs(up @ u) >= 0.7 else up
        expected = fallback - (fallback @ u) * u
        hit += bool(np.allclose(pose.y[le], expected / np.linalg.norm(expected), atol=1e-12))
    assert hit == len(POSES[10::12])


@pytest.mark.parametrize("reference", [None, "random", "negative"])
@pytest.mark.parametrize("rates", [False, True])
def test_pose_kernel_matches_the_python_form(rates: bool, reference: str | None) -> None:
    rng = np.random.default_rng(1)
    for p, v in POSES:
        new_axes = M._root_axes(p[None], v, TREE)[0]
        old_axes = _root_axes(p[None], v, TREE)[0]
        assert_same_bits(new_axes, np.array(old_axes))
        vel = rng.normal(size=(J, 3)) if rates else None
        acc = rng.normal(size=(J, 3)) if rates else None
        ref = None
        if reference == "random":
            ref = rng.normal(size=(J, 4))
        elif reference == "negative":  # signs flip everywhere, identities included
            ref = -np.abs(rng.normal(size=(J, 4)))
        new = M._pose(p, v, TREE, new_axes, vel, acc, ref)
        assert_same_pose(new, old_pose(p, v, old_axes, vel, acc, ref))


@pytest.mark.parametrize(
    "moving",
    [("r_elbow", "r_wrist", "r_hand"), ("l_knee",), ("neck", "l_hand"), ("pelvis",), ()],
)
def test_partial_recomputation_matches_the_python_form(moving: tuple[str, ...]) -> None:
    """``_PartlyMoving``: a rest pose computed once, then only the bones that moved."""
    rng = np.random.default_rng(2)
    joints = [idx(n) for n in moving]
    bones = TREE.moved(set(joints))
    steps = tuple(
        (int(j), int(p), int(k), int(c), float(s))
        for (j, p, k, c), s in zip(bones.index.tolist(), bones.sign.tolist(), strict=True)
    )
    assert set(steps) <= set(TREE.steps)
    if "pelvis" in moving:
        assert steps == TREE.steps
    valid = np.ones(J, bool)
    axes = M._root_axes(REST[None], valid, TREE)[0]
    old_axes = (axes[0].tolist(), axes[1].tolist())
    ref = M.bone_orientations(REST, SK)
    zero = np.zeros_like(REST)
    new_rest = M._pose(REST, valid, TREE, axes, zero, zero, ref)
    old_rest = old_pose(REST, valid, old_axes, zero, zero, ref)
    assert_same_pose(new_rest, old_rest)
    for k in range(30):
        p = REST.copy()
        p[joints] += rng.normal(scale=0.1, size=(len(joints), 3))
        v = valid.copy()
        if k % 5 == 4 and joints:  # a moving joint lost (the quaternion keeps its rest x, y, z)
            v[joints[0]] = False
            p[joints[0]] = np.nan
        if k % 7 == 6 and joints:  # a moving joint folded onto its parent: zero length
            p[joints[0]] = p[TREE.par[joints[0]]]
        vel, acc = rng.normal(size=(J, 3)), rng.normal(size=(J, 3))
        new = M._pose(p, v, TREE, axes, vel, acc, ref, new_rest.copy(), bones)
        old = old_pose(p, v, old_axes, vel, acc, ref, old_rest.copy(), steps)
        assert_same_pose(new, old)


def test_root_axes_and_rates_match_the_python_form() -> None:
    rng = np.random.default_rng(3)
    p = np.stack([p for p, _ in POSES])
    v = np.stack([v for _, v in POSES])
    assert_same_bits(M._root_axes(p, v, TREE), np.array(_root_axes(p, v, TREE)))
    assert_same_bits(M._root_axes(p, v[0], TREE), np.array(_root_axes(p, v[0], TREE)))
    for k in range(50):  # three frames h apart, as SampledMotion.state takes them
        p3 = REST + np.cumsum(rng.normal(scale=0.01, size=(3, J, 3)), axis=0)
        v3 = rng.random(J) > 0.3
        h = M.ROOT_RATE_STEP_S * (1 + k % 3)
        new_frames, old_frames = M._root_axes(p3, v3, TREE), _root_axes(p3, v3, TREE)
        assert_same_bits(new_frames, np.array(old_frames))
        for new, old in zip(M._root_rates(new_frames, h), _root_rates(old_frames, h), strict=True):
            assert_same_bits(new, old)


def test_batch_frames_match_the_python_form() -> None:
    """``bone_frames`` / ``bone_orientations``: the batch kernel is the reference pose by pose."""
    p = np.stack([p for p, _ in POSES]).reshape(12, -1, J, 3)
    v = np.stack([v for _, v in POSES]).reshape(12, -1, J)
    x, y, q, defined = M._frames(p, SK, v)
    flat_p, flat_v = p.reshape(-1, J, 3), v.reshape(-1, J)
    for b, axes in enumerate(_root_axes(flat_p, flat_v, TREE)):
        old = old_pose(flat_p[b], flat_v[b], axes)
        i = np.unravel_index(b, p.shape[:2])
        assert_same_bits(x[i], np.array(old.x).reshape(J, 3))
        assert_same_bits(y[i], np.array(old.y).reshape(J, 3))
        assert_same_bits(q[i], np.array(old.q).reshape(J, 4))
        assert_same_bits(defined[i], np.array(old.defined))


def test_cubics_kernel_matches_the_numpy_form() -> None:
    rng = np.random.default_rng(4)
    t = np.arange(50) * 0.01
    p = REST + 0.05 * np.sin(t[:, None, None] * [3.0, 5.0, 7.0] + np.arange(J)[None, :, None])
    v = np.ones((50, J), bool)
    v[10:17, 3] = v[30:34, 9] = v[40:, 0] = v[:3, 12] = False
    v[:, 15] = False  # a joint without any stretch
    v[21, 6] = v[25, 6] = False  # samples 22-24 of joint 6: a stretch too short to fit
    m = SampledMotion(t, p, v, SK)
    for k in range(300):
        tk = float(rng.uniform(-0.2, 0.7))
        sid = m._stretches_at(min(max(tk, 0.0), 0.49))
        if k % 4 == 3:  # any stretch at any time: extrapolated cubics
            sid = rng.integers(-1, len(m._bounds), J)
        h = 10 ** rng.uniform(-4, -1)
        for ts, mid in (([tk], None), ([tk], 0), ([tk - h, tk, tk + h], 1)):
            for new, old in zip(m._evaluate(sid, ts, mid), _evaluate(m, sid, ts, mid), strict=True):
                assert_same_bits(new, old)
