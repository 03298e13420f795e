"""Quaternion EKFs of the bone orientations (paper Section 6.2, eq. 19): model and settings.

Every joint ``i`` has a 10-state filter of the orientation of the bone that ends at it,

.. math::

    \\vartheta_{J_i} = \\begin{bmatrix} q_{J_i} \\\\ \\omega_{J_i} \\\\ \\alpha_{J_i} \\end{bmatrix}
    \\in \\mathbb{R}^{10} \\qquad (19)

(unit quaternion ``(w, x, y, z)``, angular velocity [rad/s] and angular acceleration
[rad/s^2], both in the world (robot base) frame), with the quaternion kinematics
:math:`\\dot q = \\tfrac12\\,[0, \\omega] \\otimes q`, constant angular acceleration
(:math:`\\dot\\omega = \\alpha`, :math:`\\dot\\alpha = 0`), and the measured quaternion
:math:`z = H \\vartheta + n`, :math:`H = [I_4\\; 0\\; 0]`, :math:`n \\sim \\mathcal N(0, R)`.

Discrete process model
----------------------
Over a step :math:`\\Delta t` the rotation vector swept by the linearly varying
:math:`\\omega` is :math:`\\phi = \\omega \\Delta t + \\tfrac12 \\alpha \\Delta t^2` and

.. math::

    q^+ = \\delta q(\\phi) \\otimes q, \\quad
    \\delta q(\\phi) = \\begin{bmatrix} \\cos(\\theta/2) \\\\ s(\\theta)\\,\\phi \\end{bmatrix},
    \\quad \\theta = \\|\\phi\\|,\\; s(\\theta) = \\frac{\\sin(\\theta/2)}{\\theta}, \\qquad
    \\omega^+ = \\omega + \\alpha \\Delta t, \\quad \\alpha^+ = \\alpha

(exact for constant :math:`\\omega`; the neglected commutator term of a varying axis is
:math:`O(\\|\\omega \\times \\alpha\\| \\Delta t^3)`).  :math:`\\delta q` is a unit quaternion, so
:math:`q^+` stays unit; it is renormalised after every step anyway against round-off.

Analytic Jacobian
-----------------
With :math:`L(p)` and :math:`\\bar R(q)` the left and right multiplication matrices
(:math:`p \\otimes q = L(p)\\,q = \\bar R(q)\\,p`) and
:math:`E = \\partial \\delta q / \\partial \\phi \\in \\mathbb R^{4\\times 3}`,

.. math::

    E = \\begin{bmatrix} -\\tfrac12 s\\,\\phi^T \\\\ s I_3 + c\\,\\phi\\phi^T \\end{bmatrix},
    \\quad c(\\theta) = \\frac{s'(\\theta)}{\\theta}
          = \\frac{\\tfrac12\\theta\\cos(\\theta/2) - \\sin(\\theta/2)}{\\theta^3},
    \\qquad
    F = \\begin{bmatrix}
            L(\\delta q) & \\bar R(q) E\\,\\Delta t & \\tfrac12 \\bar R(q) E\\,\\Delta t^2 \\\\
            0 & I_3 & \\Delta t\\, I_3 \\\\
            0 & 0 & I_3 \\end{bmatrix}

(Taylor series of :math:`s` and :math:`c` below :math:`\\theta = 10^{-3}` rad,
:data:`hrcsafe.tracking._kernels.SMALL_ANGLE`).  The EKF prediction is

.. math::

    \\vartheta^- = f(\\vartheta, \\Delta t) \\text{ (its quaternion renormalised)}, \\qquad
    P^- = F P F^T + Q(\\Delta t),

and the mean alone is extrapolated to the controller's time (``TrackerBank.estimate``) with
:math:`f`, renormalised.

Process noise
-------------
The paper's per-step :math:`Q_{ref} = \\operatorname{diag}(10^{-5} I_4, 10^{-4} I_3, 10^{-2} I_3)`
at :math:`\\Delta t_{ref} = 0.04` s is mapped to any step as
:math:`Q(\\Delta t) = Q_{ref}\\,\\Delta t/\\Delta t_{ref}` (independent white noise on every state
component, first-order discretisation; see :mod:`hrcsafe.tracking.lkf` for why).

Normalisation and sign
----------------------
``q`` and ``-q`` are the same rotation.  Before each innovation the measurement is given the
sign of the prediction (:math:`z \\leftarrow -z` when :math:`z \\cdot q^- < 0`), so the
innovation is the small difference of two nearby unit quaternions; its radial component
:math:`(z - q)\\cdot q = \\cos(\\theta_r/2) - 1` is of second order, so the innovation has three
effective degrees of freedom.  After the update the mean quaternion is renormalised; the
covariance is *not* projected onto the tangent space (that would make it singular): its radial
direction keeps a small variance that the unit measurements keep bounded, and the covariance
stays symmetric positive definite.  The update is the Joseph form of
:mod:`hrcsafe.tracking.lkf` with :math:`H = [I_4\\; 0\\; 0]` and the innovation
:math:`r = z - q^-` of the sign-continuous :math:`z`; a bone (re-)initialised from a measured
quaternion ``z`` gets

.. math::

    \\vartheta = [z/\\|z\\|;\\,0;\\,0], \\qquad
    P = \\operatorname{blkdiag}(R,\\; \\sigma_\\omega^2 I_3,\\; \\sigma_\\alpha^2 I_3).

Where it is implemented
-----------------------
This module holds the model's constants, its settings and :func:`left_matrix` (which the bank
uses to rotate camera quaternions and covariances).  The filter is implemented once, per bone,
in the compiled kernels of the tracker bank (:mod:`hrcsafe.tracking._kernels`:
``_ekf_predict``, ``_ekf_extrapolate``, ``_quaternion_innovation``, ``_joseph``,
``_ekf_initialise``); a NumPy reference form of every formula above, vectorised over bones, is
in the tests (``tests/tracking/filter_reference.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrcsafe.config import Settings, number, numbers
from hrcsafe.tracking.lkf import PAPER_DT

FloatArray = NDArray[np.float64]

#: Number of states per bone: quaternion (4), angular velocity (3), angular acceleration (3).
STATE_DIM = 10
#: Number of measured components per bone (quaternion).
MEAS_DIM = 4
#: The paper's EKF measurement noise variances R = diag(...) of (w, x, y, z) (Section 7.1.1).
PAPER_EKF_R: tuple[float, float, float, float] = (1.238e-5, 4.756e-5, 2.957e-5, 4.99e-5)
#: The paper's per-step EKF process noise variances of the quaternion components [1],
#: angular velocity [rad^2/s^2] and angular acceleration [rad^2/s^4], at 0.04 s.
PAPER_EKF_Q: tuple[float, float, float] = (1e-5, 1e-4, 1e-2)
#: The default per-step EKF process noise at 0.04 s, chosen from measurements (``docs/tracking.md``,
#: "Choosing Q"): the paper's quaternion noise, 100 times its angular-velocity and angular-
#: acceleration noise.  On the eight recorded people (Vicon, simulated cameras) it rejects 61 %
#: fewer orientation measurements and re-initialises 47 % fewer bone filters than the paper's Q,
#: and on the Section 7.1.1 PUMA 260 its elbow rates still beat finite differences.
DEFAULT_EKF_Q: tuple[float, float, float] = (1e-5, 1e-2, 1.0)

# L(p) = p @ _LEFT, reshaped to (4, 4):  p ⊗ q = L(p) q
_LEFT = np.zeros((4, 4, 4))
for _k, _rows in enumerate(
    (
        ((0, 0, 1), (1, 1, 1), (2, 2, 1), (3, 3, 1)),  # w
        ((1, 0, 1), (0, 1, -1), (3, 2, 1), (2, 3, -1)),  # x
        ((2, 0, 1), (3, 1, -1), (0, 2, -1), (1, 3, 1)),  # y
        ((3, 0, 1), (2, 1, 1), (1, 2, -1), (0, 3, -1)),  # z
    )
):
    for _i, _j, _sgn in _rows:
        _LEFT[_k, _i, _j] = _sgn
_LEFT16 = _LEFT.reshape(4, 16)


def left_matrix(p: FloatArray) -> FloatArray:
    """Left multiplication matrices :math:`L(p)` ``(B, 4, 4)``: ``L(p) @ q == p ⊗ q``."""
    return (p @ _LEFT16).reshape(-1, 4, 4)


@dataclass(frozen=True)
class EkfSettings(Settings):
    """Process noise and initialisation of the bone-orientation filters.

    Attributes
    ----------
    q_step : tuple of 3 float
        Per-component process noise variances of the quaternion [1], angular velocity
        [rad^2/s^2] and angular acceleration [rad^2/s^4] over one step ``dt_ref``; default
        :data:`DEFAULT_EKF_Q` (the ``paper`` preset: the paper's :data:`PAPER_EKF_Q`).
    dt_ref : float
        Step [s] that ``q_step`` refers to (paper: 0.04 s).
    init_omega_std, init_alpha_std : float
        Standard deviations [rad/s], [rad/s^2] of the angular velocity and acceleration of a
        bone (re-)initialised from one measurement (both set to 0).
    """

    section = "tracking.process.ekf"

    q_step: tuple[float, float, float] = numbers(
        DEFAULT_EKF_Q, n=3, lo=0.0, hi=1e3, lo_open=True, unit="1, rad^2/s^2, rad^2/s^4"
    )
    dt_ref: float = number(PAPER_DT, lo=0.0, hi=1.0, lo_open=True, unit="s")
    init_omega_std: float = number(3.0, lo=0.0, hi=1e3, lo_open=True, unit="rad/s")
    init_alpha_std: float = number(10.0, lo=0.0, hi=1e4, lo_open=True, unit="rad/s^2")

    @property
    def q_rate(self) -> FloatArray:
        """Diagonal ``(10,)`` of the spectral density :math:`Q_{ref}/\\Delta t_{ref}`."""
        qq, qw, qa = self.q_step
        return np.array([qq] * 4 + [qw] * 3 + [qa] * 3) / self.dt_ref
