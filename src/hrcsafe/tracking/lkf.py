"""Batched linear Kalman filters of the joint positions (paper Section 6.2, eq. 19).

Every joint ``i`` has its own 9-state filter of

.. math::

    \\xi_{J_i} = \\begin{bmatrix} x_{J_i} \\\\ \\dot x_{J_i} \\\\ \\ddot x_{J_i} \\end{bmatrix}
    \\in \\mathbb{R}^9 \\qquad (19)

(position [m], velocity [m/s], acceleration [m/s^2], robot base frame), with a
constant-acceleration process model and a position measurement :math:`z = H\\xi + n`,
:math:`H = [I_3\\; 0\\; 0]`, :math:`n \\sim \\mathcal N(0, R)`.  All joints are processed together:
states are arrays of shape ``(B, 9)``, covariances ``(B, 9, 9)``, and the time step ``dt`` is a
``(B,)`` array, so that each joint may be predicted over its own interval (``dt = 0`` leaves a
joint unchanged: :math:`F(0) = I`, :math:`Q(0) = 0`).

Process noise and variable time steps
-------------------------------------
The paper (Section 7.1.1) tunes a diagonal :math:`Q` for its fixed update period
:math:`\\Delta t_{ref} = 0.04` s,
:math:`Q_{ref} = \\operatorname{diag}(10^{-5} I_3, 10^{-2} I_3, 10^{-1} I_3)`.  Camera frames arrive
asynchronously, so the filter needs :math:`Q(\\Delta t)` for any :math:`\\Delta t`.  Two models:

``"scaled"`` (default)
    :math:`Q(\\Delta t) = Q_{ref}\\,\\Delta t / \\Delta t_{ref}`.  This is the first-order
    discretisation of a continuous model in which every state component (position, velocity and
    acceleration) receives independent white noise of spectral density
    :math:`Q_c = Q_{ref} / \\Delta t_{ref}`.  It reproduces the paper's tuned matrix *exactly* at
    its update period, and the variance injected per second does not depend on how often frames
    arrive (two 0.02 s steps inject what one 0.04 s step does), which is what an asynchronous
    two-camera bank needs.
``"white_jerk"``
    The exact discretisation of the white-jerk (Wiener-process acceleration) model
    :math:`\\dddot x = w`, :math:`E[w(t)w(s)^T] = q_j I_3\\,\\delta(t-s)`:

    .. math::

        Q(\\Delta t) = q_j \\begin{bmatrix}
            \\Delta t^5/20 & \\Delta t^4/8 & \\Delta t^3/6 \\\\
            \\Delta t^4/8 & \\Delta t^3/3 & \\Delta t^2/2 \\\\
            \\Delta t^3/6 & \\Delta t^2/2 & \\Delta t \\end{bmatrix} \\otimes I_3 .

    One spectral density cannot match the paper's three diagonal values: matching the
    acceleration entry at 0.04 s (:math:`q_j = 0.1/0.04 = 2.5\\ m^2/s^5`) gives a position entry
    of :math:`1.3\\cdot10^{-8}` (paper :math:`10^{-5}`) and a velocity entry of
    :math:`5.3\\cdot10^{-5}` (paper :math:`10^{-2}`): a much stiffer, laggier filter than the one
    the paper tuned.  It is therefore not the default; it is the model to use when the motion
    really is a white-jerk process (simulation, the NEES consistency test).

Measurement update
------------------
Joseph form, :math:`P^+ = (I - KH) P^- (I - KH)^T + K R K^T` with
:math:`K = P^- H^T S^{-1}`, :math:`S = H P^- H^T + R`, then symmetrised; only the joints selected
by a mask are changed.  :func:`joseph_update` is generic in the state size (any ``H = [I_m 0]``)
and is shared with the quaternion EKF (:mod:`hrcsafe.tracking.qekf`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from hrcsafe.config import Settings, choice, number, numbers
from hrcsafe.errors import ConfigError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Number of states per joint: position, velocity, acceleration (3 each).
STATE_DIM = 9
#: Number of measured components per joint (position).
MEAS_DIM = 3
#: The paper's update period [s] for which its Q was tuned (Table 1, Section 7.1.1).
PAPER_DT = 0.04
#: The paper's LKF measurement noise variances R = diag(...) [m^2] (Section 7.1.1).
PAPER_LKF_R: tuple[float, float, float] = (3.2e-6, 8.4e-7, 1.91e-7)
#: The paper's per-step LKF process noise variances of position [m^2], velocity [m^2/s^2] and
#: acceleration [m^2/s^4] (each for the three axes), at :data:`PAPER_DT`.
PAPER_LKF_Q: tuple[float, float, float] = (1e-5, 1e-2, 1e-1)

# F(dt) (state layout [p, v, a], 3 components each): flat indices into a row-major 9x9 matrix
# of the entries equal to dt and to dt^2/2
_DT_FLAT = np.array([i * STATE_DIM + i + 3 for i in range(6)])
_HALF_DT2_FLAT = np.array([i * STATE_DIM + i + 6 for i in range(3)])
_EYE_CACHE: dict[tuple[int, int], FloatArray] = {}


def eye_stack(b: int, n: int) -> FloatArray:
    """A cached, read-only stack of ``b`` identity matrices ``(b, n, n)`` (copy before writing)."""
    key = (b, n)
    e = _EYE_CACHE.get(key)
    if e is None:
        e = np.broadcast_to(np.eye(n), (b, n, n)).copy()
        e.flags.writeable = False
        _EYE_CACHE[key] = e
    return e


@dataclass(frozen=True)
class LkfSettings(Settings):
    """Process noise and initialisation of the joint-position filters.

    Attributes
    ----------
    q_step : tuple of 3 float
        Per-axis process noise variances of position [m^2], velocity [m^2/s^2] and acceleration
        [m^2/s^4] injected over one reference step ``dt_ref`` (model ``"scaled"``); default the
        paper's :data:`PAPER_LKF_Q`.
    dt_ref : float
        Step [s] that ``q_step`` refers to; default the paper's 0.04 s.
    model : {"scaled", "white_jerk"}
        How Q is mapped to an arbitrary step (module docstring).
    jerk_psd : float
        Jerk spectral density :math:`q_j` [m^2/s^5] of model ``"white_jerk"``; default
        :math:`q_{a} / \\Delta t_{ref} = 2.5`, which matches the paper's acceleration variance at
        0.04 s.
    init_velocity_std, init_acceleration_std : float
        Standard deviations [m/s], [m/s^2] of the velocity and acceleration of a joint that is
        (re-)initialised from a single measurement (its velocity and acceleration are set to 0).
    """

    section = "tracking.process.lkf"

    q_step: tuple[float, float, float] = numbers(
        PAPER_LKF_Q, n=3, lo=0.0, hi=1e3, lo_open=True, unit="m^2, m^2/s^2, m^2/s^4"
    )
    dt_ref: float = number(PAPER_DT, lo=0.0, hi=1.0, lo_open=True, unit="s")
    model: Literal["scaled", "white_jerk"] = choice("scaled", options=("scaled", "white_jerk"))
    jerk_psd: float = number(
        PAPER_LKF_Q[2] / PAPER_DT, lo=0.0, hi=1e4, lo_open=True, unit="m^2/s^5"
    )
    init_velocity_std: float = number(1.0, lo=0.0, hi=100.0, lo_open=True, unit="m/s")
    init_acceleration_std: float = number(5.0, lo=0.0, hi=1e3, lo_open=True, unit="m/s^2")

    @property
    def q_rate(self) -> FloatArray:
        """Diagonal ``(9,)`` of the spectral density :math:`Q_{ref}/\\Delta t_{ref}` ("scaled")."""
        return np.repeat(np.asarray(self.q_step, dtype=float), 3) / self.dt_ref


def transition_matrix(dt: FloatArray) -> FloatArray:
    """Constant-acceleration transition matrices ``(B, 9, 9)`` for steps ``dt`` ``(B,)`` [s].

    .. math::

        F(\\Delta t) = \\begin{bmatrix} I & \\Delta t\\, I & \\tfrac12 \\Delta t^2 I \\\\
                     0 & I & \\Delta t\\, I \\\\ 0 & 0 & I \\end{bmatrix}
    """
    b = dt.shape[0]
    F = eye_stack(b, STATE_DIM).copy()
    flat = F.reshape(b, STATE_DIM * STATE_DIM)
    d = dt[:, None]
    flat[:, _DT_FLAT] = d
    flat[:, _HALF_DT2_FLAT] = 0.5 * d * d
    return F


def process_noise(dt: FloatArray, settings: LkfSettings) -> FloatArray:
    """Discrete process noise ``(B, 9, 9)`` over steps ``dt`` ``(B,)`` [s] (module docstring)."""
    b = dt.shape[0]
    if settings.model == "scaled":
        Q = np.zeros((b, STATE_DIM, STATE_DIM))
        Q.reshape(b, -1)[:, :: STATE_DIM + 1] = dt[:, None] * settings.q_rate
        return Q
    d = dt[:, None, None]
    c = np.empty((b, 3, 3))
    c[:, 0, 0] = dt**5 / 20.0
    c[:, 0, 1] = c[:, 1, 0] = dt**4 / 8.0
    c[:, 0, 2] = c[:, 2, 0] = dt**3 / 6.0
    c[:, 1, 1] = dt**3 / 3.0
    c[:, 1, 2] = c[:, 2, 1] = dt**2 / 2.0
    c[:, 2, 2] = d[:, 0, 0]
    c *= settings.jerk_psd
    # layout [p, v, a] x [x, y, z]: Q[3i + k, 3j + k] = c[i, j]
    return (c[:, :, None, :, None] * np.eye(3)[None, None, :, None, :]).reshape(b, 9, 9)


def predict(x: FloatArray, P: FloatArray, dt: FloatArray, settings: LkfSettings) -> None:
    """Predict states ``x`` ``(B, 9)`` and covariances ``P`` ``(B, 9, 9)`` over ``dt`` in place.

    .. math::

        \\xi^- = F(\\Delta t)\\,\\xi, \\qquad P^- = F P F^T + Q(\\Delta t)

    ``dt`` ``(B,)`` [s] must be >= 0; ``dt = 0`` leaves a joint unchanged.
    """
    F = transition_matrix(dt)
    x[...] = np.matmul(F, x[..., None])[..., 0]
    np.matmul(np.matmul(F, P), F.transpose(0, 2, 1), out=P)
    if settings.model == "scaled":
        P.reshape(dt.shape[0], -1)[:, :: STATE_DIM + 1] += dt[:, None] * settings.q_rate
    else:
        P += process_noise(dt, settings)


def extrapolate(x: FloatArray, dt: FloatArray) -> FloatArray:
    """Mean-only prediction ``F(dt) x`` ``(B, 9)``: no covariance, ``x`` is not modified.

    ``dt`` ``(B,)`` [s] may be negative (back-extrapolation of the polynomial motion).
    """
    d = dt[:, None]
    p, v, a = x[:, 0:3], x[:, 3:6], x[:, 6:9]
    out = np.empty_like(x)
    out[:, 0:3] = p + d * (v + (0.5 * d) * a)
    out[:, 3:6] = v + d * a
    out[:, 6:9] = a
    return out


def initialise(
    x: FloatArray,
    P: FloatArray,
    z: FloatArray,
    R: FloatArray,
    mask: BoolArray,
    settings: LkfSettings,
) -> None:
    """(Re-)initialise the selected joints from a position measurement, in place.

    .. math::

        \\xi = [z;\\,0;\\,0], \\qquad
        P = \\operatorname{blkdiag}(R,\\; \\sigma_v^2 I_3,\\; \\sigma_a^2 I_3)

    Parameters
    ----------
    x, P : FloatArray, shapes (B, 9), (B, 9, 9)
        States and covariances, modified where ``mask``.
    z : FloatArray, shape (B, 3)
        Measured positions [m] (only the masked rows are read).
    R : FloatArray, shape (3, 3) or (B, 3, 3)
        Measurement covariance [m^2].
    mask : BoolArray, shape (B,)
        Joints to initialise.
    """
    if not mask.any():
        return
    P0 = np.zeros((STATE_DIM, STATE_DIM))
    P0[3:6, 3:6] = settings.init_velocity_std**2 * np.eye(3)
    P0[6:9, 6:9] = settings.init_acceleration_std**2 * np.eye(3)
    Pm = np.repeat(P0[None], int(mask.sum()), axis=0)
    Rm = R if R.ndim == 2 else R[mask]
    Pm[:, 0:3, 0:3] = Rm
    P[mask] = Pm
    xm = np.zeros((Pm.shape[0], STATE_DIM))
    xm[:, 0:3] = z[mask]
    x[mask] = xm


def innovation_cov(P: FloatArray, R: FloatArray) -> FloatArray:
    """Innovation covariances :math:`S = H P H^T + R` ``(B, m, m)`` for :math:`H = [I_m\\; 0]`.

    ``m`` is taken from ``R`` (``(m, m)`` or ``(B, m, m)``).
    """
    m = R.shape[-1]
    return P[:, :m, :m] + R


def innovation(
    x: FloatArray, P: FloatArray, z: FloatArray, R: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Innovation ``r = z - H x`` ``(B, 3)`` [m] and its covariance ``S`` ``(B, 3, 3)`` [m^2]."""
    return z - x[:, 0:3], innovation_cov(P, R)


def inv_batch(S: FloatArray) -> FloatArray:
    """Inverses ``(B, m, m)`` of a batch of (innovation covariance) matrices ``(B, m, m)``."""
    return np.asarray(np.linalg.inv(S), dtype=np.float64)


def mahalanobis_sq(r: FloatArray, S_inv: FloatArray) -> FloatArray:
    """Squared Mahalanobis distances :math:`d^2 = r^T S^{-1} r` ``(B,)`` of innovations ``r``."""
    return np.einsum("bi,bij,bj->b", r, S_inv, r)


def joseph_update(
    x: FloatArray,
    P: FloatArray,
    r: FloatArray,
    S_inv: FloatArray,
    R: FloatArray,
    mask: BoolArray | None = None,
) -> None:
    """Kalman measurement update, Joseph form, of the joints in ``mask``, in place.

    Generic in the state size ``n`` for a measurement of the first ``m`` states,
    :math:`H = [I_m\\; 0]`:

    .. math::

        K = P H^T S^{-1}, \\quad x^+ = x + K r, \\quad
        P^+ = \\tfrac12 (A + A^T), \\; A = (I - KH) P (I - KH)^T + K R K^T

    Parameters
    ----------
    x, P : FloatArray, shapes (B, n), (B, n, n)
        States and covariances, updated in place where ``mask``.
    r : FloatArray, shape (B, m)
        Innovations (measurement minus predicted measurement).
    S_inv : FloatArray, shape (B, m, m)
        Inverses of the innovation covariances.
    R : FloatArray, shape (m, m) or (B, m, m)
        Measurement covariances.
    mask : BoolArray, shape (B,), optional
        Joints to update (all when ``None``).
    """
    b, n = x.shape
    m = r.shape[1]
    K = np.matmul(P[:, :, :m], S_inv)
    dx = np.matmul(K, r[..., None])[..., 0]
    A = eye_stack(b, n).copy()
    A[:, :, :m] -= K
    Pn = np.matmul(np.matmul(A, P), A.transpose(0, 2, 1))
    Pn += np.matmul(np.matmul(K, R), K.transpose(0, 2, 1))
    if mask is None or mask.all():
        x += dx
        np.add(Pn, Pn.transpose(0, 2, 1), out=P)
        P *= 0.5
    else:
        Pn += Pn.transpose(0, 2, 1)
        Pn *= 0.5
        np.add(x, dx, out=x, where=mask[:, None])
        np.copyto(P, Pn, where=mask[:, None, None])


class LinearKalmanBank:
    """A batch of independent joint-position LKFs sharing one :class:`LkfSettings`.

    A convenience wrapper over the functions of this module (the tracker bank calls the
    functions on its own arrays).

    Parameters
    ----------
    n : int
        Number of filters (joints).
    settings : LkfSettings
        Process noise and initialisation.

    Attributes
    ----------
    x : FloatArray, shape (n, 9)
        States :math:`[x, \\dot x, \\ddot x]`.
    P : FloatArray, shape (n, 9, 9)
        Covariances.
    initialised : BoolArray, shape (n,)
        Filters that have received their first measurement.
    """

    def __init__(self, n: int, settings: LkfSettings | None = None) -> None:
        if n < 1:
            raise ConfigError("lkf.n", n, "at least one filter")
        self.settings = settings or LkfSettings()
        self.x = np.zeros((n, STATE_DIM))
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
        """Update with positions ``z`` ``(n, 3)`` [m], covariance ``R`` ``(3, 3)`` [m^2].

        Filters not yet initialised are initialised from ``z`` instead.  Returns the squared
        Mahalanobis distances ``(n,)`` of the innovations (``nan`` for initialised or unmasked
        filters).
        """
        m = np.ones(self.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        new = m & ~self.initialised
        upd = m & self.initialised
        initialise(self.x, self.P, z, R, new, self.settings)
        self.initialised |= new
        r, S = innovation(self.x, self.P, np.where(upd[:, None], z, self.x[:, 0:3]), R)
        S_inv = inv_batch(S)
        d2 = mahalanobis_sq(r, S_inv)
        joseph_update(self.x, self.P, r, S_inv, R, upd)
        return np.where(upd, d2, np.nan)
