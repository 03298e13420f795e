"""Compiled (numba) kernel behind :meth:`hrcsafe.robot.model.RobotModel.kinematics`.

Pinocchio computes the joint placements, the local joint velocities and accelerations and the
world-frame joint Jacobian in about a microsecond; reading them through its Python accessors
(an ``SE3`` and two ``Motion`` objects per link) and rotating them with NumPy cost fifty times
that.  This kernel reads Pinocchio's arrays directly (see ``RobotModel._pinocchio_views``) and
fills every output of :class:`~hrcsafe.robot.model.RobotKinematics` in one call, with the
formulas of its docstring.

Layouts (Pinocchio's own storage): ``placements[j]`` holds the joint's rotation column-major
(``R[r, c] = placements[j, r + 3 c]``) and then its translation (``placements[j, 9:12]``);
``velocities[j]`` and ``accelerations[j]`` hold the linear then the angular part in the joint's
local frame.
"""

from __future__ import annotations

from numba import boolean, float64, int64, types, void

from hrcsafe._jit import helper, kernel

_R1 = types.Array(float64, 1, "A", readonly=True)
_R2 = types.Array(float64, 2, "A", readonly=True)
_RI1 = types.Array(int64, 1, "A", readonly=True)
_RB1 = types.Array(boolean, 1, "A", readonly=True)
_RB2 = types.Array(boolean, 2, "A", readonly=True)
_F1 = float64[:]
_F2 = float64[:, :]
_F3 = float64[:, :, :]


@helper
def _rotate(placements, j, x0, x1, x2):
    """``R_j x`` for the rotation of placement ``j``, as three floats."""
    return (
        placements[j, 0] * x0 + placements[j, 3] * x1 + placements[j, 6] * x2,
        placements[j, 1] * x0 + placements[j, 4] * x1 + placements[j, 7] * x2,
        placements[j, 2] * x0 + placements[j, 5] * x1 + placements[j, 8] * x2,
    )


@helper
def _cross(ax, ay, az, bx, by, bz):
    """``a x b`` as three floats."""
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@helper
def _joint_motion(placements, velocities, accelerations, j):
    """World-frame ``(w, v, alpha, a_o)`` of joint ``j`` (each three floats): angular and
    origin velocity, angular acceleration and classical origin acceleration ``R a_l + w x v``."""
    vel = velocities[j]
    acc = accelerations[j]
    w = _rotate(placements, j, vel[3], vel[4], vel[5])
    v = _rotate(placements, j, vel[0], vel[1], vel[2])
    alpha = _rotate(placements, j, acc[3], acc[4], acc[5])
    a = _rotate(placements, j, acc[0], acc[1], acc[2])
    wv = _cross(w[0], w[1], w[2], v[0], v[1], v[2])
    return w, v, alpha, (a[0] + wv[0], a[1] + wv[1], a[2] + wv[2])


@kernel(
    void(
        _R2, _R2, _R2, _R2, _RI1, _RB2, _R2, _R2, int64, _R2, _R1, _RB1,
        _F2, _F2, _F2, _F2, _F2, _F2, _F2, _F3, _F1, _F2, _F2, _F1,
    )
)  # fmt: skip
def kinematics_kernel(
    placements,
    velocities,
    accelerations,
    jacobian,
    joint_ids,
    chain_mask,
    a_local,
    b_local,
    ee_joint,
    ee_rotation_local,
    ee_translation_local,
    ee_mask,
    capsule_a,
    capsule_b,
    link_origin,
    link_omega,
    link_velocity,
    link_drift_origin,
    link_drift_alpha,
    link_jacobian,
    ee_position,
    ee_rotation,
    ee_jacobian,
    ee_drift,
):
    """All outputs of ``RobotModel.kinematics`` from Pinocchio's arrays (module docstring).

    Per capsule ``k`` on joint ``j`` (rotation ``R``, origin ``o``, local twist ``(v_l, w_l)``
    and local acceleration at zero joint acceleration ``(a_l, alpha_l)``):
    ``w = R w_l``, ``v = R v_l``, ``alpha = R alpha_l``, ``a_o = R a_l + w x v`` (the classical
    acceleration of the origin), capsule ends ``R a + o`` and ``R b + o``, and the link Jacobian
    is the world Jacobian with the columns of joints outside the link's chain set to zero.

    The end effector is a point fixed on joint ``ee_joint`` at the local placement
    ``(ee_rotation_local, ee_translation_local)``: position ``p = R p_f + o``, Jacobian
    (world-aligned at ``p``) ``[J_lin + J_ang x p; J_ang]`` over its chain, drift
    ``[a_o + alpha x r + w x (w x r); alpha]`` with ``r = p - o``.
    """
    n = joint_ids.shape[0]
    nv = jacobian.shape[1]
    for k in range(n):
        j = joint_ids[k]
        w, v, alpha, a_o = _joint_motion(placements, velocities, accelerations, j)
        a = _rotate(placements, j, a_local[k, 0], a_local[k, 1], a_local[k, 2])
        b = _rotate(placements, j, b_local[k, 0], b_local[k, 1], b_local[k, 2])
        for r in range(3):
            o = placements[j, 9 + r]
            link_origin[k, r] = o
            link_omega[k, r] = w[r]
            link_velocity[k, r] = v[r]
            link_drift_alpha[k, r] = alpha[r]
            link_drift_origin[k, r] = a_o[r]
            capsule_a[k, r] = a[r] + o
            capsule_b[k, r] = b[r] + o
        for r in range(6):
            for c in range(nv):
                link_jacobian[k, r, c] = jacobian[r, c] if chain_mask[k, c] else 0.0
    # end effector: a point fixed on its parent joint
    j = ee_joint
    for c in range(3):
        col = _rotate(
            placements, j, ee_rotation_local[0, c], ee_rotation_local[1, c], ee_rotation_local[2, c]
        )
        for r in range(3):
            ee_rotation[r, c] = col[r]
    rx, ry, rz = _rotate(
        placements, j, ee_translation_local[0], ee_translation_local[1], ee_translation_local[2]
    )
    px, py, pz = rx + placements[j, 9], ry + placements[j, 10], rz + placements[j, 11]
    ee_position[0], ee_position[1], ee_position[2] = px, py, pz
    for c in range(nv):
        if ee_mask[c]:
            ax, ay, az = jacobian[3, c], jacobian[4, c], jacobian[5, c]
            lin = _cross(ax, ay, az, px, py, pz)
            for r in range(3):
                ee_jacobian[r, c] = jacobian[r, c] + lin[r]
                ee_jacobian[3 + r, c] = jacobian[3 + r, c]
        else:
            for r in range(6):
                ee_jacobian[r, c] = 0.0
    # classical acceleration of the point: a_o + alpha x r + w x (w x r)
    w, _v, alpha, a_o = _joint_motion(placements, velocities, accelerations, j)
    wr = _cross(w[0], w[1], w[2], rx, ry, rz)
    ar = _cross(alpha[0], alpha[1], alpha[2], rx, ry, rz)
    wwr = _cross(w[0], w[1], w[2], wr[0], wr[1], wr[2])
    for r in range(3):
        ee_drift[r] = a_o[r] + ar[r] + wwr[r]
        ee_drift[3 + r] = alpha[r]


@kernel(void(_R2, _RI1, _R2, _R2, _F2, _F2))
def capsules_kernel(placements, joint_ids, a_local, b_local, capsule_a, capsule_b):
    """Capsule end points ``R a + o``, ``R b + o`` from the joint placements."""
    for k in range(joint_ids.shape[0]):
        j = joint_ids[k]
        a = _rotate(placements, j, a_local[k, 0], a_local[k, 1], a_local[k, 2])
        b = _rotate(placements, j, b_local[k, 0], b_local[k, 1], b_local[k, 2])
        for r in range(3):
            capsule_a[k, r] = a[r] + placements[j, 9 + r]
            capsule_b[k, r] = b[r] + placements[j, 9 + r]
