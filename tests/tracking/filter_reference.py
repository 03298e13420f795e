"""NumPy reference forms of the tracker bank's filter formulas, for the tests.

The package implements each formula once, in the compiled kernels of the bank
(``hrcsafe.tracking._kernels``), one joint at a time.  These are the same formulas written
plainly and vectorised over a batch of ``B`` joints (states ``(B, n)``, covariances
``(B, n, n)``, steps ``(B,)``): the position LKF of ``hrcsafe.tracking.lkf``, the orientation
EKF of ``hrcsafe.tracking.qekf`` (their module docstrings give the models) and the rules of one
frame of ``TrackerBank`` (:func:`apply_frame`).  The tests check these forms against ground
truth, finite differences and NEES/NIS consistency, and the kernels against them (to rounding).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import ConfigError
from hrcsafe.tracking import _kernels, lkf
from hrcsafe.tracking.bank import TrackerBank
from hrcsafe.tracking.lkf import STATE_DIM as LKF_DIM
from hrcsafe.tracking.lkf import LkfSettings
from hrcsafe.tracking.qekf import STATE_DIM as EKF_DIM
from hrcsafe.tracking.qekf import EkfSettings, left_matrix

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

I3 = np.eye(3)


def eye_stack(b: int, n: int) -> FloatArray:
    """``b`` identity matrices ``(b, n, n)``."""
    return np.tile(np.eye(n), (b, 1, 1))


# ----------------------------------------------------------- shared measurement update


def innovation_cov(P: FloatArray, R: FloatArray) -> FloatArray:
    """Innovation covariances :math:`S = H P H^T + R = P_{:m,:m} + R` ``(B, m, m)`` for
    :math:`H = [I_m\\; 0]` (``m`` from ``R``, ``(m, m)`` or ``(B, m, m)``)."""
    m = R.shape[-1]
    return P[:, :m, :m] + R


def inv_batch(S: FloatArray) -> FloatArray:
    """Inverses ``(B, m, m)`` of a batch of matrices."""
    return np.asarray(np.linalg.inv(S), dtype=np.float64)


def mahalanobis_sq(r: FloatArray, S_inv: FloatArray) -> FloatArray:
    """Squared Mahalanobis distances :math:`d^2 = r^T S^{-1} r` ``(B,)``."""
    return np.einsum("bi,bij,bj->b", r, S_inv, r)


def joseph_update(
    x: FloatArray,
    P: FloatArray,
    r: FloatArray,
    S_inv: FloatArray,
    R: FloatArray,
    mask: BoolArray | None = None,
) -> None:
    """Kalman measurement update in Joseph form of the filters in ``mask`` (all when
    ``None``), in place, for a measurement of the first ``m`` states, :math:`H = [I_m\\; 0]`:

    .. math::

        K = P H^T S^{-1}, \\quad x^+ = x + K r, \\quad
        P^+ = \\tfrac12 (A + A^T), \\; A = (I - KH) P (I - KH)^T + K R K^T

    ``r`` ``(B, m)`` are the innovations, ``S_inv`` ``(B, m, m)`` the inverses of their
    covariances, ``R`` ``(m, m)`` or ``(B, m, m)`` the measurement covariances.
    """
    b, n = x.shape
    m = r.shape[1]
    sel = np.ones(b, dtype=bool) if mask is None else mask
    K = P[:, :, :m] @ S_inv
    A = eye_stack(b, n)
    A[:, :, :m] -= K
    Pn = A @ P @ A.transpose(0, 2, 1) + K @ R @ K.transpose(0, 2, 1)
    x[sel] += (K @ r[..., None])[sel, :, 0]
    P[sel] = 0.5 * (Pn + Pn.transpose(0, 2, 1))[sel]


# --------------------------------------------------------------------- position LKF


def transition_matrix(dt: FloatArray) -> FloatArray:
    """Constant-acceleration transition matrices ``(B, 9, 9)`` for steps ``dt`` ``(B,)`` [s]:

    .. math::

        F(\\Delta t) = \\begin{bmatrix} I & \\Delta t\\, I & \\tfrac12 \\Delta t^2 I \\\\
                     0 & I & \\Delta t\\, I \\\\ 0 & 0 & I \\end{bmatrix}
    """
    d = dt[:, None, None]
    F = eye_stack(dt.shape[0], LKF_DIM)
    F[:, 0:3, 3:6] = d * I3
    F[:, 3:6, 6:9] = d * I3
    F[:, 0:3, 6:9] = 0.5 * d * d * I3
    return F


def lkf_process_noise(dt: FloatArray, settings: LkfSettings) -> FloatArray:
    """Discrete process noise ``Q(dt)`` ``(B, 9, 9)``: ``dt diag(q_rate)`` (model
    ``"scaled"``) or the white-jerk

    .. math::

        Q(\\Delta t) = q_j \\begin{bmatrix}
            \\Delta t^5/20 & \\Delta t^4/8 & \\Delta t^3/6 \\\\
            \\Delta t^4/8 & \\Delta t^3/3 & \\Delta t^2/2 \\\\
            \\Delta t^3/6 & \\Delta t^2/2 & \\Delta t \\end{bmatrix} \\otimes I_3 .
    """
    if settings.model == "scaled":
        return dt[:, None, None] * np.diag(settings.q_rate)[None]
    c = np.empty((dt.shape[0], 3, 3))
    c[:, 0, 0] = dt**5 / 20.0
    c[:, 0, 1] = c[:, 1, 0] = dt**4 / 8.0
    c[:, 0, 2] = c[:, 2, 0] = dt**3 / 6.0
    c[:, 1, 1] = dt**3 / 3.0
    c[:, 1, 2] = c[:, 2, 1] = dt**2 / 2.0
    c[:, 2, 2] = dt
    # layout [p, v, a] x [x, y, z]: Q[3i + k, 3j + k] = q_j c[i, j]
    return settings.jerk_psd * np.stack([np.kron(ci, I3) for ci in c])


def lkf_predict(
    x: FloatArray,
    P: FloatArray,
    dt: FloatArray,
    settings: LkfSettings,
    level: FloatArray | None = None,
) -> None:
    """:math:`\\xi^- = F(\\Delta t)\\,\\xi`, :math:`P^- = F P F^T + e^{\\ell} Q(\\Delta t)` in
    place (``dt`` >= 0; ``dt = 0`` leaves a joint unchanged; ``level`` :math:`\\ell` the joints'
    log noise levels, default 0)."""
    F = transition_matrix(dt)
    x[...] = (F @ x[..., None])[..., 0]
    Q = lkf_process_noise(dt, settings)
    if level is not None:
        Q = np.exp(level)[:, None, None] * Q
    P[...] = F @ P @ F.transpose(0, 2, 1) + Q


def noise_level_step(level: FloatArray, d2: FloatArray, settings: LkfSettings) -> FloatArray:
    """The log noise levels after gated position innovations of squared Mahalanobis distances
    ``d2``: :math:`\\mathrm{clip}(\\ell + \\kappa(\\min(d^2, c)/3 - 1), 0, \\ln m_{max})`."""
    dz = lkf.NOISE_LEVEL_DEAD_ZONE
    up = settings.noise_level_rise * (np.minimum(d2, lkf.NOISE_LEVEL_NIS_CAP) / dz - 1.0)
    nxt = level + np.where(d2 > dz, up, settings.noise_level_rate * (d2 / 3.0 - 1.0))
    return np.clip(nxt, 0.0, np.log(settings.noise_level_max))


def lkf_extrapolate(x: FloatArray, dt: FloatArray) -> FloatArray:
    """Mean-only prediction :math:`F(\\Delta t)\\,\\xi` ``(B, 9)``; ``x`` is not modified and
    ``dt`` may be negative."""
    return (transition_matrix(dt) @ x[..., None])[..., 0]


def lkf_innovation(
    x: FloatArray, P: FloatArray, z: FloatArray, R: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Innovation :math:`r = z - H\\xi` ``(B, 3)`` [m] and its covariance ``S`` ``(B, 3, 3)``."""
    return z - x[:, 0:3], innovation_cov(P, R)


def lkf_initialise(
    x: FloatArray,
    P: FloatArray,
    z: FloatArray,
    R: FloatArray,
    mask: BoolArray,
    settings: LkfSettings,
) -> None:
    """(Re-)initialise the joints in ``mask`` from positions ``z`` ``(B, 3)``, in place:

    .. math::

        \\xi = [z;\\,0;\\,0], \\qquad
        P = \\operatorname{blkdiag}(R,\\; \\sigma_v^2 I_3,\\; \\sigma_a^2 I_3)
    """
    P0 = np.zeros((LKF_DIM, LKF_DIM))
    P0[3:6, 3:6] = settings.init_velocity_std**2 * I3
    P0[6:9, 6:9] = settings.init_acceleration_std**2 * I3
    for i in np.flatnonzero(mask):
        P[i] = P0
        P[i, 0:3, 0:3] = R if R.ndim == 2 else R[i]
        x[i] = 0.0
        x[i, 0:3] = z[i]


class LinearKalmanBank:
    """A batch of ``n`` independent joint-position LKFs sharing one ``LkfSettings``, built
    from the functions above (``x`` ``(n, 9)``, ``P`` ``(n, 9, 9)``, ``initialised``
    ``(n,)``)."""

    def __init__(self, n: int, settings: LkfSettings | None = None) -> None:
        if n < 1:
            raise ConfigError("lkf.n", n, "at least one filter")
        self.settings = settings or LkfSettings()
        self.x = np.zeros((n, LKF_DIM))
        self.P = eye_stack(n, LKF_DIM)
        self.initialised = np.zeros(n, dtype=bool)

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    def predict(self, dt: float | FloatArray) -> None:
        """Predict every filter over ``dt`` [s] (scalar or ``(n,)``, >= 0)."""
        lkf_predict(
            self.x, self.P, np.broadcast_to(np.asarray(dt, float), (self.n,)), self.settings
        )

    def update(self, z: FloatArray, R: FloatArray, mask: BoolArray | None = None) -> FloatArray:
        """Update with positions ``z`` ``(n, 3)``, covariance ``R`` ``(3, 3)``; filters not yet
        initialised are initialised from ``z`` instead.  Returns the squared Mahalanobis
        distances ``(n,)`` (``nan`` for initialised or unmasked filters)."""
        m = np.ones(self.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        new = m & ~self.initialised
        upd = m & self.initialised
        lkf_initialise(self.x, self.P, z, R, new, self.settings)
        self.initialised |= new
        r, S = lkf_innovation(self.x, self.P, z, R)
        S_inv = inv_batch(S)
        d2 = mahalanobis_sq(r, S_inv)
        joseph_update(self.x, self.P, r, S_inv, R, upd)
        return np.where(upd, d2, np.nan)


# ------------------------------------------------------------------ orientation EKF


def right_matrix(q: FloatArray) -> FloatArray:
    """Right multiplication matrices :math:`\\bar R(q)` ``(B, 4, 4)``: ``Rbar(q) @ p == p ⊗ q``
    (``left_matrix`` is ``hrcsafe.tracking.qekf``'s)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    rows = [[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=1)


def delta_quat(phi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """:math:`\\delta q(\\phi)` ``(B, 4)`` and :math:`E = \\partial \\delta q/\\partial \\phi`
    ``(B, 4, 3)`` of rotation vectors ``phi`` ``(B, 3)``:

    .. math::

        \\delta q = \\begin{bmatrix} \\cos(\\theta/2) \\\\ s\\,\\phi \\end{bmatrix}, \\quad
        E = \\begin{bmatrix} -\\tfrac12 s\\,\\phi^T \\\\ s I_3 + c\\,\\phi\\phi^T \\end{bmatrix},
        \\quad s = \\frac{\\sin(\\theta/2)}{\\theta}, \\quad
        c = \\frac{\\tfrac12\\theta\\cos(\\theta/2) - \\sin(\\theta/2)}{\\theta^3}

    (Taylor series of ``s`` and ``c`` below ``SMALL_ANGLE``).
    """
    th2 = np.einsum("bi,bi->b", phi, phi)
    th = np.sqrt(th2)
    small = th < _kernels.SMALL_ANGLE
    safe = np.where(small, 1.0, th)
    s = np.where(small, 0.5 - th2 / 48.0 + th2 * th2 / 3840.0, np.sin(0.5 * th) / safe)
    c = np.where(
        small,
        -1.0 / 24.0 + th2 / 960.0,
        (0.5 * th * np.cos(0.5 * th) - np.sin(0.5 * th)) / safe**3,
    )
    dq = np.concatenate([np.cos(0.5 * th)[:, None], s[:, None] * phi], axis=1)
    E = np.empty((phi.shape[0], 4, 3))
    E[:, 0, :] = -0.5 * s[:, None] * phi
    E[:, 1:, :] = s[:, None, None] * I3 + c[:, None, None] * phi[:, :, None] * phi[:, None, :]
    return dq, E


def model_and_jacobian(x: FloatArray, dt: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The process model :math:`f(\\vartheta, \\Delta t)` ``(B, 10)`` (quaternion not
    renormalised) and its Jacobian ``(B, 10, 10)``:

    .. math::

        f = \\begin{bmatrix} \\delta q(\\phi) \\otimes q \\\\ \\omega + \\alpha \\Delta t \\\\
        \\alpha \\end{bmatrix}, \\quad \\phi = \\omega \\Delta t + \\tfrac12 \\alpha \\Delta t^2,
        \\qquad
        F = \\begin{bmatrix}
            L(\\delta q) & \\bar R(q) E\\,\\Delta t & \\tfrac12 \\bar R(q) E\\,\\Delta t^2 \\\\
            0 & I_3 & \\Delta t\\, I_3 \\\\
            0 & 0 & I_3 \\end{bmatrix}
    """
    d = dt[:, None]
    q, w, a = x[:, 0:4], x[:, 4:7], x[:, 7:10]
    dq, E = delta_quat(d * (w + 0.5 * d * a))
    Rq = right_matrix(q)
    fx = np.concatenate([(Rq @ dq[..., None])[..., 0], w + d * a, a], axis=1)
    G = Rq @ E
    dd = dt[:, None, None]
    F = eye_stack(x.shape[0], EKF_DIM)
    F[:, 0:4, 0:4] = left_matrix(dq)
    F[:, 0:4, 4:7] = G * dd
    F[:, 0:4, 7:10] = G * (0.5 * dd * dd)
    F[:, 4:7, 7:10] = dd * I3
    return fx, F


def process_model(x: FloatArray, dt: FloatArray) -> FloatArray:
    """:math:`f(\\vartheta, \\Delta t)` ``(B, 10)`` (``dt`` may be negative)."""
    return model_and_jacobian(x, dt)[0]


def process_jacobian(x: FloatArray, dt: FloatArray) -> FloatArray:
    """Analytic Jacobian :math:`F = \\partial f / \\partial \\vartheta` ``(B, 10, 10)``."""
    return model_and_jacobian(x, dt)[1]


def normalise_quaternions(x: FloatArray) -> None:
    """Renormalise the quaternion part ``x[:, 0:4]`` in place."""
    x[:, 0:4] /= np.linalg.norm(x[:, 0:4], axis=1, keepdims=True)


def ekf_process_noise(dt: FloatArray, settings: EkfSettings) -> FloatArray:
    """:math:`Q(\\Delta t) = Q_{ref}\\,\\Delta t / \\Delta t_{ref}` ``(B, 10, 10)``."""
    return dt[:, None, None] * np.diag(settings.q_rate)[None]


def ekf_predict(x: FloatArray, P: FloatArray, dt: FloatArray, settings: EkfSettings) -> None:
    """:math:`\\vartheta^- = f(\\vartheta, \\Delta t)` renormalised,
    :math:`P^- = F P F^T + Q(\\Delta t)`, in place (``dt`` >= 0)."""
    fx, F = model_and_jacobian(x, dt)
    x[...] = fx
    normalise_quaternions(x)
    P[...] = F @ P @ F.transpose(0, 2, 1) + ekf_process_noise(dt, settings)


def ekf_extrapolate(x: FloatArray, dt: FloatArray) -> FloatArray:
    """Mean-only prediction ``(B, 10)``, renormalised; ``x`` is not modified."""
    out = process_model(x, dt)
    normalise_quaternions(out)
    return out


def make_continuous(z: FloatArray, q: FloatArray) -> FloatArray:
    """Measured quaternions ``z`` with the sign of the predictions ``q``:
    :math:`z \\leftarrow -z` where :math:`z \\cdot q < 0`."""
    return np.where(np.einsum("bi,bi->b", z, q)[:, None] < 0.0, -z, z)


def ekf_innovation(
    x: FloatArray, P: FloatArray, z: FloatArray, R: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Innovation :math:`r = z' - q` ``(B, 4)`` (``z'`` sign-continuous) and
    :math:`S = P_{qq} + R`."""
    q = x[:, 0:4]
    return make_continuous(z, q) - q, innovation_cov(P, R)


def rotation_angle(r: FloatArray) -> FloatArray:
    """Angle [rad] ``(B,)`` between unit quaternions ``z``, ``q`` (``z . q >= 0``) from their
    difference ``r = z - q``: :math:`\\|r\\| = 2 \\sin(\\theta/4)`."""
    return 4.0 * np.arcsin(np.minimum(0.5 * np.linalg.norm(r, axis=1), 1.0))


def ekf_initialise(
    x: FloatArray,
    P: FloatArray,
    z: FloatArray,
    R: FloatArray,
    mask: BoolArray,
    settings: EkfSettings,
) -> None:
    """(Re-)initialise the bones in ``mask`` from quaternions ``z`` ``(B, 4)``, in place:

    .. math::

        \\vartheta = [z/\\|z\\|;\\,0;\\,0], \\qquad
        P = \\operatorname{blkdiag}(R,\\; \\sigma_\\omega^2 I_3,\\; \\sigma_\\alpha^2 I_3)
    """
    P0 = np.zeros((EKF_DIM, EKF_DIM))
    P0[4:7, 4:7] = settings.init_omega_std**2 * I3
    P0[7:10, 7:10] = settings.init_alpha_std**2 * I3
    for i in np.flatnonzero(mask):
        P[i] = P0
        P[i, 0:4, 0:4] = R if R.ndim == 2 else R[i]
        x[i] = 0.0
        x[i, 0:4] = z[i] / np.linalg.norm(z[i])


def ekf_update(
    x: FloatArray,
    P: FloatArray,
    r: FloatArray,
    S_inv: FloatArray,
    R: FloatArray,
    mask: BoolArray | None = None,
) -> None:
    """:func:`joseph_update` with the innovations of :func:`ekf_innovation`, then every
    quaternion renormalised."""
    joseph_update(x, P, r, S_inv, R, mask)
    normalise_quaternions(x)


class QuaternionEkfBank:
    """A batch of ``n`` independent bone-orientation EKFs sharing one ``EkfSettings``, built
    from the functions above (``x`` ``(n, 10)``, ``P`` ``(n, 10, 10)``, ``initialised``
    ``(n,)``)."""

    def __init__(self, n: int, settings: EkfSettings | None = None) -> None:
        if n < 1:
            raise ConfigError("ekf.n", n, "at least one filter")
        self.settings = settings or EkfSettings()
        self.x = np.zeros((n, EKF_DIM))
        self.x[:, 0] = 1.0
        self.P = eye_stack(n, EKF_DIM)
        self.initialised = np.zeros(n, dtype=bool)

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    def predict(self, dt: float | FloatArray) -> None:
        """Predict every filter over ``dt`` [s] (scalar or ``(n,)``, >= 0)."""
        ekf_predict(
            self.x, self.P, np.broadcast_to(np.asarray(dt, float), (self.n,)), self.settings
        )

    def update(self, z: FloatArray, R: FloatArray, mask: BoolArray | None = None) -> FloatArray:
        """Update with unit quaternions ``z`` ``(n, 4)``, covariance ``R`` ``(4, 4)``; filters
        not yet initialised are initialised from ``z`` instead.  Returns the squared
        Mahalanobis distances ``(n,)`` (``nan`` for initialised or unmasked filters)."""
        m = np.ones(self.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        new = m & ~self.initialised
        upd = m & self.initialised
        ekf_initialise(self.x, self.P, z, R, new, self.settings)
        self.initialised |= new
        r, S = ekf_innovation(self.x, self.P, z, R)
        S_inv = inv_batch(S)
        d2 = mahalanobis_sq(r, S_inv)
        ekf_update(self.x, self.P, r, S_inv, R, upd)
        return np.where(upd, d2, np.nan)


# ------------------------------------------------------------------- one bank frame


def apply_frame(bank: TrackerBank, t: float, meas: Any) -> list[list[int]]:
    """``TrackerBank._apply`` (the kernel ``apply_frame``): predict, gate and update, in
    place, the joints of ``bank`` valid in one base-frame measurement ``meas`` (the bank's
    ``_Measurement``) at stamp ``t``.  Returns the counts ``counts[row][pair]`` (rows
    ``_kernels.R_*``, pair 0 position, 1 orientation).

    Per joint and separately for position (LKF) and orientation (EKF), with
    :math:`\\tau = \\max(t - t_{acc}, \\tau_{min})`:

    * a valid joint without an accepted measurement for more than ``reinit_after_s`` is
      (re-)initialised from its measurement, ungated; the other valid joints are predicted
      from their filter time to ``t`` (occluded joints over 0 s) and gated;
    * the plausibility gates (once ``warmup_updates`` measurements were accepted since the
      (re-)initialisation) reject a jump :math:`\\|r\\|` (the angle
      :math:`4 \\arcsin(\\|r\\|/2)` for quaternions) whose excess over the camera's noise
      allowance exceeds ``v_max`` :math:`\\tau` or ``a_max`` :math:`\\tau^2`; the chi-square gate
      rejects :math:`r^T S^{-1} r` above ``chi2_threshold``;
    * accepted measurements update the filters (Joseph form, quaternions renormalised).
    """
    s = bank._state
    g = bank.gate_settings
    ps = bank.process_settings
    k = _kernels
    M = np.zeros((k.N_COUNT_ROWS, 2, bank.n_joints), dtype=bool)
    c = bank._cams[meas.camera]
    vis = meas.valid
    if not vis.any():
        M[k.R_ANY, 1] = ~vis
        return np.count_nonzero(M, axis=2).tolist()
    if t > s.scalars[0]:
        s.scalars[0] = t
    v_max = np.array([[g.max_linear_velocity], [g.max_angular_velocity]])
    a_max = np.array([[g.max_linear_acceleration], [g.max_angular_acceleration]])
    allowance = np.array(c.allowance)[:, None]
    # rows: 0 position (LKF), 1 orientation (EKF)
    since = t - s.t_acc
    ini = vis & (since > g.reinit_after_s)
    gated = vis & ~ini
    dt = np.where(gated, t - s.t_f, 0.0)
    lkf_predict(s.lx, s.lP, dt[0], ps.lkf, s.level)
    ekf_predict(s.ex, s.eP, dt[1], ps.ekf)
    s.t_f[vis] = t
    # innovations; occluded joints carry placeholder measurements (finite, never used)
    r_p, S_p = lkf_innovation(s.lx, s.lP, meas.positions, c.Rp)
    r_q, S_q = ekf_innovation(s.ex, s.eP, meas.quaternions, c.Rq)
    Si_p, Si_q = inv_batch(S_p), inv_batch(S_q)
    # gates (Table 1 plausibility, chi-square)
    jump = np.stack([np.linalg.norm(r_p, axis=1), rotation_angle(r_q)])
    d2 = np.stack([mahalanobis_sq(r_p, Si_p), mahalanobis_sq(r_q, Si_q)])
    tau = np.maximum(since, g.min_interval_s)
    warm = gated & (s.n_acc >= g.warmup_updates)
    excess = jump - allowance
    gv = warm & (excess > v_max * tau)
    ga = warm & (excess > a_max * tau**2)
    if ps.lkf.noise_level_max > 1.0:
        # a level that rises adds its extra noise to the prediction before the gates
        new = np.where(gated[0], noise_level_step(s.level, d2[0], ps.lkf), s.level)
        rise = new > s.level
        if rise.any():
            extra = np.exp(new) - np.exp(s.level)
            s.lP[rise] += extra[rise, None, None] * lkf_process_noise(dt[0], ps.lkf)[rise]
            r_p, S_p = lkf_innovation(s.lx, s.lP, meas.positions, c.Rp)
            Si_p = inv_batch(S_p)
            d2[0] = np.where(rise, mahalanobis_sq(r_p, Si_p), d2[0])
        s.level[...] = new
    gm = gated & (d2 > g.chi2_threshold)
    rej = gv | ga | gm
    acc = gated & ~rej
    # updates and (re-)initialisations
    joseph_update(s.lx, s.lP, r_p, Si_p, c.Rp, acc[0])
    ekf_update(s.ex, s.eP, r_q, Si_q, c.Rq, acc[1])
    lkf_initialise(s.lx, s.lP, meas.positions, c.Rp, ini[0], ps.lkf)
    s.level[ini[0]] = 0.0
    ekf_initialise(s.ex, s.eP, meas.quaternions, c.Rq, ini[1], ps.ekf)
    used = acc | ini
    s.t_acc[used] = t
    s.n_acc += acc
    s.n_acc[ini] = 1.0
    M[k.R_INI], M[k.R_ACC], M[k.R_GV], M[k.R_GA], M[k.R_GM], M[k.R_REJ] = ini, acc, gv, ga, gm, rej
    M[k.R_BOTH] = used[0] & used[1], rej[0] | rej[1]
    M[k.R_ANY] = ini[0] | ini[1], ~vis
    return np.count_nonzero(M, axis=2).tolist()
