"""Settings of the bank of Kalman filters (:mod:`hrcsafe.tracking.bank`): cameras, process
models, gates and timing rules.

All are validated settings (:mod:`hrcsafe.config`); in a scenario file they are the tables
``[tracking.process.lkf]``, ``[tracking.process.ekf]``, ``[tracking.gates]`` and
``[tracking.fusion]`` (``docs/scenarios.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import chdtri

from hrcsafe.config import Settings, instance, integer, number, numbers
from hrcsafe.geometry.transforms import RigidTransform, matrix_to_quat
from hrcsafe.tracking import qekf
from hrcsafe.tracking.lkf import PAPER_LKF_R, LkfSettings
from hrcsafe.tracking.qekf import PAPER_EKF_R, EkfSettings

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FusionCamera(Settings):
    """One camera of the bank.

    Attributes
    ----------
    transform : RigidTransform
        Camera frame -> robot base frame (eq. 20, and eq. 18 for a secondary camera).
    position_var : tuple of 3 float
        Diagonal of the LKF measurement covariance [m^2] along the *camera* axes; default the
        paper's :data:`~hrcsafe.tracking.lkf.PAPER_LKF_R`.
    quaternion_var : tuple of 4 float
        Diagonal of the EKF measurement covariance of the camera-frame quaternion (w, x, y, z);
        default the paper's :data:`~hrcsafe.tracking.qekf.PAPER_EKF_R`.
    """

    section = "tracking.camera"

    transform: RigidTransform = instance(
        RigidTransform, factory=RigidTransform.identity, doc="a RigidTransform (camera -> base)"
    )
    position_var: tuple[float, float, float] = numbers(
        PAPER_LKF_R, n=3, lo=0.0, hi=1.0, lo_open=True, unit="m^2"
    )
    quaternion_var: tuple[float, float, float, float] = numbers(
        PAPER_EKF_R, n=4, lo=0.0, hi=1.0, lo_open=True
    )

    def base_covariances(self) -> tuple[FloatArray, FloatArray]:
        """The measurement covariances in the base frame: ``(R_p (3, 3), R_q (4, 4))``.

        .. math::

            R_p^{base} = C\\, R_p\\, C^T, \\qquad R_q^{base} = L(q_C)\\, R_q\\, L(q_C)^T

        with :math:`C` the camera-to-base rotation and :math:`q_C` its quaternion
        (``q_base = q_C ⊗ q_camera``).
        """
        C = self.transform.rotation
        Lc = qekf.left_matrix(matrix_to_quat(C)[None])[0]
        Rp = C @ np.diag(np.asarray(self.position_var, dtype=float)) @ C.T
        Rq = Lc @ np.diag(np.asarray(self.quaternion_var, dtype=float)) @ Lc.T
        return 0.5 * (Rp + Rp.T), 0.5 * (Rq + Rq.T)


@dataclass(frozen=True)
class ProcessSettings(Settings):
    """Process models of the bank: position LKFs and orientation EKFs."""

    section = "tracking.process"

    lkf: LkfSettings = instance(LkfSettings, factory=LkfSettings)
    ekf: EkfSettings = instance(EkfSettings, factory=EkfSettings)


@dataclass(frozen=True)
class GateSettings(Settings):
    """Outlier gates of the data fusion (Table 1 thresholds and a chi-square gate).

    Attributes
    ----------
    max_linear_velocity : float
        Largest velocity error [m/s] a position jump may imply, :math:`\\|r\\|/\\tau` (2 m/s).
    max_linear_acceleration : float
        Largest acceleration error [m/s^2] it may imply, :math:`\\|r\\|/\\tau^2` (10 m/s^2).
    max_angular_velocity : float
        Largest angular velocity error [rad/s] an orientation jump may imply (10 rad/s).
    max_angular_acceleration : float
        Largest angular acceleration error [rad/s^2] it may imply (30 rad/s^2).
    min_interval_s : float
        Lower bound :math:`\\tau_{min}` [s] of the interval :math:`\\tau` the jumps are divided by
        (default the paper's update period 0.04 s): two cameras' frames a few ms apart must not
        turn millimetre noise into a large "velocity".
    noise_sigmas : float
        The plausibility gates only count the part of a jump beyond ``noise_sigmas`` standard
        deviations of the camera's measurement noise (largest axis; for orientations the angle
        :math:`2\\sqrt{\\lambda_{max}(R_q)}`), so that they judge motion, not noise.
    chi2_probability : float
        Probability of the chi-square quantile (3 degrees of freedom) of the Mahalanobis gate;
        1.0 disables it.
    warmup_updates : int
        The plausibility gates apply once a joint has had this many accepted measurements since
        its (re-)initialisation, the initialising one included (before, its velocity estimate is
        still near its initial 0); the chi-square gate always applies.
    reinit_after_s : float
        A joint whose last accepted measurement is older than this [s] is re-initialised from its
        next measurement without gating.  Finite (a joint must never be locked out for good).

    The largest value of a threshold's range effectively disables that gate.
    """

    section = "tracking.gates"

    max_linear_velocity: float = number(2.0, lo=0.0, hi=1e3, lo_open=True, unit="m/s")
    max_linear_acceleration: float = number(10.0, lo=0.0, hi=1e5, lo_open=True, unit="m/s^2")
    max_angular_velocity: float = number(10.0, lo=0.0, hi=1e4, lo_open=True, unit="rad/s")
    max_angular_acceleration: float = number(30.0, lo=0.0, hi=1e6, lo_open=True, unit="rad/s^2")
    min_interval_s: float = number(0.04, lo=0.0, hi=1.0, lo_open=True, unit="s")
    noise_sigmas: float = number(3.0, lo=0.0, hi=100.0)
    chi2_probability: float = number(0.999, lo=0.0, hi=1.0, lo_open=True)
    warmup_updates: int = integer(5, lo=0, hi=1000)
    reinit_after_s: float = number(0.1, lo=0.0, hi=10.0, lo_open=True, unit="s")

    @property
    def chi2_threshold(self) -> float:
        """Gate on the squared Mahalanobis distance (``inf`` when disabled)."""
        if self.chi2_probability >= 1.0:
            return float("inf")
        return float(chdtri(3, 1.0 - self.chi2_probability))


@dataclass(frozen=True)
class FusionSettings(Settings):
    """Timing rules of the bank.

    Attributes
    ----------
    timeout_s : float
        A joint (and the whole estimate) is invalid when its last accepted measurement (the last
        frame with a valid joint) was captured longer than this [s] ago (default 0.2 s).
    max_delay_s : float
        Frames whose stamp is more than this [s] older than the newest applied stamp are dropped.
    history_len : int
        Number of applied frames kept for re-ordering late frames (bounds the replay cost).
    future_tolerance_s : float
        Clock tolerance [s]: a frame stamped later than the time it is processed at (on the
        sensors' clock) by more than this is dropped (reason ``future``) and never moves the
        bank's clock (a camera clock running fast cannot blind the tracker).
    """

    section = "tracking.fusion"

    timeout_s: float = number(0.2, lo=0.0, hi=1.0, lo_open=True, unit="s")
    max_delay_s: float = number(0.25, lo=0.0, hi=1.0, lo_open=True, unit="s")
    history_len: int = integer(32, lo=1, hi=1000)
    future_tolerance_s: float = number(0.05, lo=0.0, hi=1.0, unit="s")
