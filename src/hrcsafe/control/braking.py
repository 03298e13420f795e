"""The two ways the safety filter slows the robot down when it cannot use the QP.

``fallback`` (the paper, Section 6.5)
    The QP has no solution: the commanded velocity is scaled by ``fallback_factor`` per
    ``fallback_period`` (the paper: 20 % per 0.04 s; at another optimizer period :math:`T` the
    time-equivalent factor :math:`0.8^{T/0.04}` per step), capped at the deceleration limit.
``brake``
    The human state cannot be used (tracker timeout, non-finite values): the robot brakes to a
    stop at its deceleration limit.

.. math::
   \\ddot q_{fallback} = \\mathrm{clip}\\Big(\\frac{(\\phi - 1)\\,\\dot q}{T}, \\pm a_{max}\\Big),
   \\qquad
   \\ddot q_{brake} = \\mathrm{clip}\\Big(-\\frac{\\dot q}{T}, \\pm a_{max}\\Big)

with :math:`\\phi` the per-step factor and :math:`a_{max}` ``max_deceleration``; below
``stop_speed`` the fallback, too, stops the joints within one step.  Neither ever speeds a joint
up: the command opposes the velocity and is at most :math:`|\\dot q|/T`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hrcsafe.settings import ControllerSettings

FloatArray = NDArray[np.float64]


def fallback_acceleration(qd: FloatArray, settings: ControllerSettings) -> FloatArray:
    """The paper's fallback [rad/s^2] for joint velocities ``qd`` [rad/s] (module docstring)."""
    s = settings
    T = s.period
    if float(np.max(np.abs(qd))) < s.stop_speed:
        qdd = -qd / T
    else:
        qdd = (s.fallback_step_factor - 1.0) * qd / T
    return np.clip(qdd, -s.max_deceleration, s.max_deceleration)


def brake_acceleration(qd: FloatArray, settings: ControllerSettings) -> FloatArray:
    """Braking to a stop at the deceleration limit, without overshooting zero [rad/s^2]."""
    s = settings
    return np.clip(-qd / s.period, -s.max_deceleration, s.max_deceleration)
