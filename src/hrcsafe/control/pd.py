"""The Cartesian PD law of eq. 21, extended to the end-effector orientation.

.. math::
   \\ddot x_{des} = K_P (x_{ref} - x) + K_D (\\dot x_{ref} - \\dot x) \\;[+\\, \\ddot x_{ref}]

The first three rows act on the position; the last three on the orientation error
:math:`\\log(R_{ref} R^T)` (a rotation vector in the world frame) and the angular velocity.  The
reference acceleration is added only when ``feedforward`` is on (the paper's law has none).

Both functions are compiled kernels (:func:`hrcsafe.control._kernels.pd_kernel`, with a port of
Pinocchio's ``log3`` that agrees with it to rounding).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control._kernels import log3_kernel, pd_kernel
from hrcsafe.control.trajectory import Reference

FloatArray = NDArray[np.float64]

# pd_kernel takes the twist as J qd; here J = I and "qd" is the twist itself
_EYE6 = np.eye(6)
_EYE6.flags.writeable = False


def orientation_error(R_ref: FloatArray, R: FloatArray) -> FloatArray:
    """Rotation vector [rad] (world frame) that takes ``R`` to ``R_ref``: ``log3(R_ref R^T)``."""
    out = np.empty(3)
    log3_kernel(np.asarray(R_ref, dtype=float) @ np.asarray(R, dtype=float).T, out)
    return out


def pd_acceleration(
    ref: Reference,
    position: FloatArray,
    rotation: FloatArray,
    twist: FloatArray,
    kp: FloatArray,
    kd: FloatArray,
    feedforward: bool,
) -> FloatArray:
    """Desired end-effector acceleration :math:`\\ddot x_{des}` (6,) of eq. 21.

    Parameters
    ----------
    ref : Reference
        Reference position, velocity, acceleration and orientation.
    position : FloatArray, shape (3,)
        End-effector position [m].
    rotation : FloatArray, shape (3, 3)
        End-effector orientation.
    twist : FloatArray, shape (6,)
        End-effector linear [m/s] and angular [rad/s] velocity.
    kp, kd : FloatArray, shape (6,)
        Diagonals of K_P [1/s^2] and K_D [1/s].
    feedforward : bool
        Add :math:`\\ddot x_{ref}`.

    Returns
    -------
    FloatArray, shape (6,)
        Linear [m/s^2] and angular [rad/s^2] desired accelerations.
    """
    out = np.empty(6)
    twist = np.asarray(twist, dtype=float)
    pd_kernel(
        ref.position,
        ref.velocity,
        ref.acceleration,
        ref.rotation,
        np.asarray(position, dtype=float),
        np.asarray(rotation, dtype=float),
        _EYE6,
        twist,
        np.asarray(kp, dtype=float),
        np.asarray(kd, dtype=float),
        bool(feedforward),
        out,
    )
    return out
