"""Linear Kalman filters of the joint positions (paper Section 6.2, eq. 19): model and settings.

Every joint ``i`` has its own 9-state filter of

.. math::

    \\xi_{J_i} = \\begin{bmatrix} x_{J_i} \\\\ \\dot x_{J_i} \\\\ \\ddot x_{J_i} \\end{bmatrix}
    \\in \\mathbb{R}^9 \\qquad (19)

(position [m], velocity [m/s], acceleration [m/s^2], robot base frame), with a
constant-acceleration process model and a position measurement :math:`z = H\\xi + n`,
:math:`H = [I_3\\; 0\\; 0]`, :math:`n \\sim \\mathcal N(0, R)`:

.. math::

    F(\\Delta t) = \\begin{bmatrix} I & \\Delta t\\, I & \\tfrac12 \\Delta t^2 I \\\\
                 0 & I & \\Delta t\\, I \\\\ 0 & 0 & I \\end{bmatrix}, \\qquad
    \\xi^- = F(\\Delta t)\\,\\xi, \\quad P^- = F P F^T + Q(\\Delta t)

Each joint is predicted over its own interval (``dt = 0`` leaves a joint unchanged:
:math:`F(0) = I`, :math:`Q(0) = 0`).  The mean alone is extrapolated to the controller's time
(``TrackerBank.estimate``) as :math:`x + \\Delta t\\,(\\dot x + \\tfrac12 \\Delta t\\,\\ddot x)`,
:math:`\\dot x + \\Delta t\\,\\ddot x`.

This module holds the model's constants and settings.  The filter is implemented once, per
joint, in the compiled kernels of the tracker bank (:mod:`hrcsafe.tracking._kernels`:
``_lkf_predict``, ``_lkf_extrapolate``, ``_joseph``, ``_lkf_initialise``); a NumPy reference
form of every formula below, vectorised over joints, is in the tests
(``tests/tracking/filter_reference.py``).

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

Noise-level adaptation
----------------------
One :math:`Q` cannot suit a person standing, moving an arm slowly and reaching quickly: a
stiff filter smooths the slow moves and lags the quick ones, an agile one follows the quick
moves and passes the cameras' noise on in the slow ones (``docs/tracking.md``, "Choosing Q").
With ``noise_level_max`` above 1 each joint's filter scales its process noise by
:math:`e^{\\ell}`, :math:`P^- = F P F^T + e^{\\ell} Q(\\Delta t)`, with a log noise level
:math:`\\ell \\in [0, \\ln m_{max}]` matched to its own innovations (the continuous noise-level
adjustment of Bar-Shalom, Li and Kirubarajan, *Estimation with Applications to Tracking and
Navigation*, Sec. 11.7): after each gated position measurement, of innovation squared
Mahalanobis distance :math:`d^2 = r^T S^{-1} r` (3 on average for a filter whose :math:`Q`
fits the motion),

.. math::

    \\ell \\leftarrow \\mathrm{clip}\\Bigl(\\ell + \\begin{cases}
        \\kappa_r\\,(\\min(d^2, c)/d_z^2 - 1) & d^2 > d_z^2 \\\\
        \\kappa\\,(d^2/3 - 1) & \\text{else}
    \\end{cases},\\; 0,\\; \\ln m_{max}\\Bigr)

(``noise_level_rise`` :math:`\\kappa_r`, ``noise_level_rate`` :math:`\\kappa`, the dead zone
:data:`NOISE_LEVEL_DEAD_ZONE` :math:`d_z^2`, the chi-square 95 % point of 3 degrees of freedom,
and :data:`NOISE_LEVEL_NIS_CAP` :math:`c`, which bounds what one outlier can do).  An
innovation beyond what the model expects (a quick move) raises the level at once, and the
prediction gets the extra noise :math:`(e^{\\ell'} - e^{\\ell}) Q(\\Delta t)` before the gates
and the update judge that very measurement (a filter too stiff for a move sees it first;
rejected measurements count too); smaller ones track the level down slowly (the noise of a
joint at rest).  A (re-)initialised joint starts at level 0.  The level is part of the
bank's state (re-ordering replays it).  Measured in ``docs/tracking.md`` ("Choosing Q").

Measurement update and (re-)initialisation
------------------------------------------
Joseph form, :math:`P^+ = \\tfrac12 (A + A^T)`, :math:`A = (I - KH) P^- (I - KH)^T + K R K^T` with
:math:`K = P^- H^T S^{-1}`, :math:`S = H P^- H^T + R`, innovation :math:`r = z - H\\xi^-`
(squared Mahalanobis distance :math:`r^T S^{-1} r`).  The same update, generic in the state size
(any ``H = [I_m 0]``), serves the quaternion EKF (:mod:`hrcsafe.tracking.qekf`).  A joint
(re-)initialised from a measurement ``z`` gets

.. math::

    \\xi = [z;\\,0;\\,0], \\qquad
    P = \\operatorname{blkdiag}(R,\\; \\sigma_v^2 I_3,\\; \\sigma_a^2 I_3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from hrcsafe.config import Settings, choice, number, numbers

FloatArray = NDArray[np.float64]

#: Number of states per joint: position, velocity, acceleration (3 each).
STATE_DIM = 9
#: Number of measured components per joint (position).
MEAS_DIM = 3
#: Largest squared Mahalanobis distance of a position innovation the noise-level adaptation
#: takes (a larger one, an outlier, counts as this much).
NOISE_LEVEL_NIS_CAP = 30.0
#: The adaptation's dead zone: squared Mahalanobis distances up to the chi-square 95 % point of
#: 3 degrees of freedom track the level, larger ones raise it at once.
NOISE_LEVEL_DEAD_ZONE = 7.814727903251178
#: The paper's update period [s] for which its Q was tuned (Table 1, Section 7.1.1).
PAPER_DT = 0.04
#: The paper's LKF measurement noise variances R = diag(...) [m^2] (Section 7.1.1).
PAPER_LKF_R: tuple[float, float, float] = (3.2e-6, 8.4e-7, 1.91e-7)
#: The paper's per-step LKF process noise variances of position [m^2], velocity [m^2/s^2] and
#: acceleration [m^2/s^4] (each for the three axes), at :data:`PAPER_DT`.
PAPER_LKF_Q: tuple[float, float, float] = (1e-5, 1e-2, 1e-1)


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
    noise_level_max : float
        Largest factor :math:`m_{max}` the noise-level adaptation may scale Q by (module
        docstring); 1: no adaptation (the paper's filter).
    noise_level_rate : float
        :math:`\\kappa`: change of the log noise level per measurement per unit of relative
        innovation excess inside the dead zone [-].
    noise_level_rise : float
        :math:`\\kappa_r`: its rise per measurement per unit of relative excess beyond the
        dead zone [-].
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
    noise_level_max: float = number(1.0, lo=1.0, hi=1e6)
    noise_level_rate: float = number(0.3, lo=0.0, hi=10.0, lo_open=True)
    noise_level_rise: float = number(2.0, lo=0.0, hi=10.0, lo_open=True)

    @property
    def q_rate(self) -> FloatArray:
        """Diagonal ``(9,)`` of the spectral density :math:`Q_{ref}/\\Delta t_{ref}` ("scaled")."""
        return np.repeat(np.asarray(self.q_step, dtype=float), 3) / self.dt_ref
