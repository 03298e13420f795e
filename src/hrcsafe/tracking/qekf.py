"""Batched quaternion EKFs of the bone orientations (paper Section 6.2, eq. 19).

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

(Taylor series of :math:`s` and :math:`c` below :math:`\\theta = 10^{-3}` rad).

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
stays symmetric positive definite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrcsafe.config import Settings, number, numbers
from hrcsafe.errors import ConfigError
from hrcsafe.tracking.lkf import (
    PAPER_DT,
    eye_stack,
    innovation_cov,
    inv_batch,
    joseph_update,
    mahalanobis_sq,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Number of states per bone: quaternion (4), angular velocity (3), angular acceleration (3).
STATE_DIM = 10
#: Number of measured components per bone (quaternion).
MEAS_DIM = 4
#: The paper's EKF measurement noise variances R = diag(...) of (w, x, y, z) (Section 7.1.1).
PAPER_EKF_R: tuple[float, float, float, float] = (1.238e-5, 4.756e-5, 2.957e-5, 4.99e-5)
#: The paper's per-step EKF process noise variances of the quaternion components [1],
#: angular velocity [rad^2/s^2] and angular acceleration [rad^2/s^4], at 0.04 s.
PAPER_EKF_Q: tuple[float, float, float] = (1e-5, 1e-4, 1e-2)

# L(p) = p @ _LEFT  and  Rbar(q) = q @ _RIGHT, reshaped to (4, 4):  p ⊗ q = L(p) q = Rbar(q) p
_LEFT = np.zeros((4, 4, 4))
_RIGHT = np.zeros((4, 4, 4))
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
        # right multiplication: same pattern with the sign of the vector-vector terms flipped
        _RIGHT[_k, _i, _j] = _sgn if (_i == 0 or _j == 0 or _i == _j) else -_sgn
_LEFT16 = _LEFT.reshape(4, 16)
_RIGHT16 = _RIGHT.reshape(4, 16)
_I3 = np.eye(3)
_SMALL_ANGLE = 1e-3
# flat indices of the s*I_3 diagonal in a row-major (4, 3) E, and of the dt entries of the
# omega-alpha block in a row-major (10, 10) F
_E_DIAG_FLAT = np.array([3, 7, 11])
_F_DT_FLAT = np.array([(4 + i) * STATE_DIM + 7 + i for i in range(3)])


def left_matrix(p: FloatArray) -> FloatArray:
    """Left multiplication matrices :math:`L(p)` ``(B, 4, 4)``: ``L(p) @ q == p ⊗ q``."""
    return (p @ _LEFT16).reshape(-1, 4, 4)


def right_matrix(q: FloatArray) -> FloatArray:
    """Right multiplication matrices :math:`\\bar R(q)` ``(B, 4, 4)``: ``Rbar(q) @ p == p ⊗ q``."""
    return (q @ _RIGHT16).reshape(-1, 4, 4)


def _delta_quat(phi: FloatArray, jacobian: bool) -> tuple[FloatArray, FloatArray | None]:
    """:math:`\\delta q(\\phi)` ``(B, 4)`` and, if asked, :math:`E = \\partial_\\phi \\delta q`."""
    b = phi.shape[0]
    th2 = np.einsum("bi,bi->b", phi, phi)
    th = np.sqrt(th2)
    half = 0.5 * th
    sin_h = np.sin(half)
    cos_h = np.cos(half)
    small = th < _SMALL_ANGLE
    any_small = bool(small.any())
    if any_small:
        th = np.where(small, 1.0, th)
    s = sin_h / th
    if any_small:
        t2 = th2[small]
        s[small] = 0.5 - t2 / 48.0 + t2 * t2 / 3840.0
    dq = np.empty((b, 4))
    dq[:, 0] = cos_h
    np.multiply(s[:, None], phi, out=dq[:, 1:])
    if not jacobian:
        return dq, None
    c = (half * cos_h - sin_h) / (th * np.where(small, 1.0, th2) if any_small else th * th2)
    if any_small:
        c[small] = -1.0 / 24.0 + th2[small] / 960.0
    E = np.empty((b, 4, 3))
    np.multiply((-0.5 * s)[:, None], phi, out=E[:, 0, :])
    cphi = c[:, None] * phi
    np.multiply(cphi[:, :, None], phi[:, None, :], out=E[:, 1:, :])
    E.reshape(b, 12)[:, _E_DIAG_FLAT] += s[:, None]
    return dq, E


@dataclass(frozen=True)
class EkfSettings(Settings):
    """Process noise and initialisation of the bone-orientation filters.

    Attributes
    ----------
    q_step : tuple of 3 float
        Per-component process noise variances of the quaternion [1], angular velocity
        [rad^2/s^2] and angular acceleration [rad^2/s^4] over one step ``dt_ref``; default the
        paper's :data:`PAPER_EKF_Q`.
    dt_ref : float
        Step [s] that ``q_step`` refers to (paper: 0.04 s).
    init_omega_std, init_alpha_std : float
        Standard deviations [rad/s], [rad/s^2] of the angular velocity and acceleration of a
        bone (re-)initialised from one measurement (both set to 0).
    """

    section = "tracking.process.ekf"

    q_step: tuple[float, float, float] = numbers(
        PAPER_EKF_Q, n=3, lo=0.0, hi=1e3, lo_open=True, unit="1, rad^2/s^2, rad^2/s^4"
    )
    dt_ref: float = number(PAPER_DT, lo=0.0, hi=1.0, lo_open=True, unit="s")
    init_omega_std: float = number(3.0, lo=0.0, hi=1e3, lo_open=True, unit="rad/s")
    init_alpha_std: float = number(10.0, lo=0.0, hi=1e4, lo_open=True, unit="rad/s^2")

    @property
    def q_rate(self) -> FloatArray:
        """Diagonal ``(10,)`` of the spectral density :math:`Q_{ref}/\\Delta t_{ref}`."""
        qq, qw, qa = self.q_step
        return np.array([qq] * 4 + [qw] * 3 + [qa] * 3) / self.dt_ref


def process_model(x: FloatArray, dt: FloatArray) -> FloatArray:
    """Discrete process model :math:`f(\\vartheta, \\Delta t)` ``(B, 10)`` (module docstring).

    ``x`` is not modified; the quaternion is not renormalised (it stays unit if it was).
    ``dt`` ``(B,)`` [s] may be negative (back-extrapolation).
    """
    d = dt[:, None]
    w, a = x[:, 4:7], x[:, 7:10]
    da = d * a
    dq, _ = _delta_quat(d * (w + 0.5 * da), jacobian=False)
    out = np.empty_like(x)
    np.matmul(right_matrix(x[:, 0:4]), dq[..., None], out=out[:, 0:4, None])
    np.add(w, da, out=out[:, 4:7])
    out[:, 7:10] = a
    return out


def process_jacobian(x: FloatArray, dt: FloatArray) -> FloatArray:
    """Analytic Jacobian :math:`F = \\partial f / \\partial \\vartheta` ``(B, 10, 10)``."""
    return _model_and_jacobian(x, dt)[1]


def _model_and_jacobian(x: FloatArray, dt: FloatArray) -> tuple[FloatArray, FloatArray]:
    b = x.shape[0]
    d = dt[:, None]
    q, w, a = x[:, 0:4], x[:, 4:7], x[:, 7:10]
    da = d * a
    dq, E = _delta_quat(d * (w + 0.5 * da), jacobian=True)
    assert E is not None
    Rq = right_matrix(q)
    G = np.matmul(Rq, E)
    F = eye_stack(b, STATE_DIM).copy()
    F[:, 0:4, 0:4] = left_matrix(dq)
    dd = d[:, :, None]
    np.multiply(G, dd, out=F[:, 0:4, 4:7])
    np.multiply(G, 0.5 * dd * dd, out=F[:, 0:4, 7:10])
    F.reshape(b, STATE_DIM * STATE_DIM)[:, _F_DT_FLAT] = d
    fx = np.empty_like(x)
    np.matmul(Rq, dq[..., None], out=fx[:, 0:4, None])
    np.add(w, da, out=fx[:, 4:7])
    fx[:, 7:10] = a
    return fx, F


def normalise_quaternions(x: FloatArray) -> None:
    """Renormalise the quaternion part of states ``x`` ``(B, 10)`` in place."""
    q = x[:, 0:4]
    q /= np.sqrt(np.einsum("bi,bi->b", q, q))[:, None]


def predict(x: FloatArray, P: FloatArray, dt: FloatArray, settings: EkfSettings) -> None:
    """EKF prediction of states ``x`` ``(B, 10)``, covariances ``P`` ``(B, 10, 10)`` in place.

    .. math::

        \\vartheta^- = f(\\vartheta, \\Delta t), \\qquad
        P^- = F P F^T + Q_{ref}\\,\\Delta t / \\Delta t_{ref}

    ``dt`` ``(B,)`` [s] must be >= 0 (``dt = 0`` leaves a bone unchanged).
    """
    fx, F = _model_and_jacobian(x, dt)
    x[...] = fx
    normalise_quaternions(x)
    np.matmul(np.matmul(F, P), F.transpose(0, 2, 1), out=P)
    P.reshape(dt.shape[0], -1)[:, :: STATE_DIM + 1] += dt[:, None] * settings.q_rate


def extrapolate(x: FloatArray, dt: FloatArray) -> FloatArray:
    """Mean-only prediction ``(B, 10)`` over ``dt`` ``(B,)`` [s]; ``x`` is not modified."""
    out = process_model(x, dt)
    normalise_quaternions(out)
    return out


def make_continuous(z: FloatArray, q: FloatArray) -> FloatArray:
    """Measured quaternions ``z`` ``(B, 4)`` with the sign of the predictions ``q`` ``(B, 4)``."""
    return np.where(np.einsum("bi,bi->b", z, q)[:, None] < 0.0, -z, z)


def innovation(
    x: FloatArray, P: FloatArray, z: FloatArray, R: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Innovation ``r = z' - q`` ``(B, 4)`` (``z'`` sign-continuous) and ``S = P_qq + R``."""
    q = x[:, 0:4]
    return make_continuous(z, q) - q, innovation_cov(P, R)


def rotation_angle(r: FloatArray) -> FloatArray:
    """Rotation angle [rad] ``(B,)`` between two unit quaternions from their difference ``r``.

    For unit ``z`` and ``q`` with ``z . q >= 0``, :math:`\\|z - q\\| = 2 \\sin(\\theta/4)`.
    """
    n = np.sqrt(np.einsum("bi,bi->b", r, r))
    return 4.0 * np.arcsin(np.minimum(0.5 * n, 1.0))


def initialise(
    x: FloatArray,
    P: FloatArray,
    z: FloatArray,
    R: FloatArray,
    mask: BoolArray,
    settings: EkfSettings,
) -> None:
    """(Re-)initialise the selected bones from a measured quaternion, in place.

    .. math::

        \\vartheta = [z;\\,0;\\,0], \\qquad
        P = \\operatorname{blkdiag}(R,\\; \\sigma_\\omega^2 I_3,\\; \\sigma_\\alpha^2 I_3)
    """
    if not mask.any():
        return
    P0 = np.zeros((STATE_DIM, STATE_DIM))
    P0[4:7, 4:7] = settings.init_omega_std**2 * _I3
    P0[7:10, 7:10] = settings.init_alpha_std**2 * _I3
    k = int(mask.sum())
    Pm = np.repeat(P0[None], k, axis=0)
    Pm[:, 0:4, 0:4] = R if R.ndim == 2 else R[mask]
    P[mask] = Pm
    xm = np.zeros((k, STATE_DIM))
    zm = z[mask]
    xm[:, 0:4] = zm / np.linalg.norm(zm, axis=1, keepdims=True)
    x[mask] = xm


def update(
    x: FloatArray,
    P: FloatArray,
    r: FloatArray,
    S_inv: FloatArray,
    R: FloatArray,
    mask: BoolArray | None = None,
) -> None:
    """Joseph-form update with innovations ``r`` (from :func:`innovation`), then renormalise."""
    joseph_update(x, P, r, S_inv, R, mask)
    normalise_quaternions(x)


class QuaternionEkfBank:
    """A batch of independent bone-orientation EKFs sharing one :class:`EkfSettings`.

    Attributes
    ----------
    x : FloatArray, shape (n, 10)
        States :math:`[q, \\omega, \\alpha]`.
    P : FloatArray, shape (n, 10, 10)
        Covariances.
    initialised : BoolArray, shape (n,)
        Filters that have received their first measurement.
    """

    def __init__(self, n: int, settings: EkfSettings | None = None) -> None:
        if n < 1:
            raise ConfigError("ekf.n", n, "at least one filter")
        self.settings = settings or EkfSettings()
        self.x = np.zeros((n, STATE_DIM))
        self.x[:, 0] = 1.0
        self.P = eye_stack(n, STATE_DIM).copy()
        self.initialised = np.zeros(n, dtype=bool)

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    def predict(self, dt: float | FloatArray) -> None:
        """Predict every filter over ``dt`` [s] (scalar or ``(n,)``, >= 0)."""
        d = np.broadcast_to(np.asarray(dt, dtype=float), (self.n,))
        predict(self.x, self.P, d, self.settings)

    def update(self, z: FloatArray, R: FloatArray, mask: BoolArray | None = None) -> FloatArray:
        """Update with unit quaternions ``z`` ``(n, 4)``, covariance ``R`` ``(4, 4)``.

        Filters not yet initialised are initialised from ``z`` instead.  Returns the squared
        Mahalanobis distances ``(n,)`` (``nan`` for initialised or unmasked filters).
        """
        m = np.ones(self.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        new = m & ~self.initialised
        upd = m & self.initialised
        initialise(self.x, self.P, z, R, new, self.settings)
        self.initialised |= new
        zz = np.where(upd[:, None], z, self.x[:, 0:4])
        r, S = innovation(self.x, self.P, zz, R)
        S_inv = inv_batch(S)
        d2 = mahalanobis_sq(r, S_inv)
        update(self.x, self.P, r, S_inv, R, upd)
        return np.where(upd, d2, np.nan)
