"""The nominal task: a timed path, its progress, and the PD law (Trajectory Generator of Fig. 7).

:class:`NominalTracker` owns the path time :math:`\\tau`.  Without a governor :math:`\\tau = t`
(the paper).  With the governor, :math:`\\tau` advances at a rate
:math:`\\kappa \\in [0, 1]` that falls linearly from 1 to 0 as the end-effector position error
grows from a third of ``governor_error`` to ``governor_error``: a robot held up by a person does
not chase a reference that ran ahead, it resumes the path where it left it.  A controller can
also scale the rate itself (speed and separation monitoring does).

:meth:`NominalTracker.update` runs every control cycle: scalars stay Python floats, and the
reference of a :class:`~hrcsafe.control.trajectory.CartesianPath` and the PD law are one compiled
kernel call (:func:`hrcsafe.control._kernels.reference_pd_kernel`, the interpolation of
``CartesianPath.reference`` in the path's table; checked against ``reference`` itself when the
tracker is built, and not used if they differ).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control._kernels import reference_pd_kernel
from hrcsafe.control.pd import pd_acceleration
from hrcsafe.control.trajectory import CartesianPath, Reference
from hrcsafe.robot.model import RobotKinematics
from hrcsafe.settings import ControllerSettings

FloatArray = NDArray[np.float64]


class NominalTracker:
    """Reference progress and the PD law of eq. 21 for one path."""

    def __init__(self, path: CartesianPath, settings: ControllerSettings) -> None:
        self.path = path
        self.settings = settings
        self.kp = np.asarray(settings.kp, dtype=float)
        self.kd = np.asarray(settings.kd, dtype=float)
        self.tau = 0.0
        self.rate = 1.0
        self._last_t: float | None = None
        self.reference: Reference = path.reference(0.0)
        self._table = _path_table(path)

    def update(self, t: float, kin: RobotKinematics, speed_scale: float = 1.0) -> FloatArray:
        """Advance the path time to wall time ``t`` and return :math:`\\ddot x_{des}` (6,).

        Parameters
        ----------
        t : float
            Current time [s].
        kin : RobotKinematics
            Current robot kinematics.
        speed_scale : float
            Extra factor [0, 1] on the progress rate (used by speed-scaling controllers).
        """
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        rate = min(max(float(speed_scale), 0.0), 1.0)
        if self.settings.governor:
            ref_p, ee_p = self.reference.position, kin.ee_position
            err = math.sqrt(
                (ref_p[0] - ee_p[0]) ** 2 + (ref_p[1] - ee_p[1]) ** 2 + (ref_p[2] - ee_p[2]) ** 2
            )
            e1 = self.settings.governor_error
            e0 = e1 / 3.0
            rate *= min(max((e1 - err) / (e1 - e0), 0.0), 1.0)
        self.rate = rate
        self.tau = min(self.tau + rate * dt, self.path.duration)
        if self._table is None or not isinstance(kin, RobotKinematics):
            self.reference = self.path.reference(self.tau, rate)
            return pd_acceleration(
                self.reference,
                kin.ee_position,
                kin.ee_rotation,
                kin.ee_velocity(),
                self.kp,
                self.kd,
                self.settings.feedforward,
            )
        table, step = self._table
        path = self.path
        ref_p, ref_v, ref_a, out = np.empty(3), np.empty(3), np.empty(3), np.empty(6)
        reference_pd_kernel(
            table,
            step,
            path.duration,
            self.tau,
            rate,
            path.rotation,
            kin.ee_position,
            kin.ee_rotation,
            kin.ee_jacobian,
            kin.qd,
            self.kp,
            self.kd,
            self.settings.feedforward,
            ref_p,
            ref_v,
            ref_a,
            out,
        )
        self.reference = Reference(ref_p, ref_v, ref_a, path.rotation, self.tau >= path.duration)
        return out

    @property
    def done(self) -> bool:
        return self.tau >= self.path.duration


def _path_table(path: CartesianPath) -> tuple[FloatArray, float] | None:
    """The path's reference table and grid step, if :func:`reference_pd_kernel` reproduces
    ``path.reference`` exactly with them (else ``None``: the tracker calls ``reference``)."""
    table = getattr(path, "_table", None)
    step = getattr(path, "_grid_step", None)
    if not isinstance(table, np.ndarray) or table.ndim != 2 or table.shape[1] != 9:
        return None
    if table.shape[0] < 2 or not isinstance(step, float):
        return None
    # a dummy robot for the PD part (only the reference is compared)
    z3, z6, eye3, jac0 = np.zeros(3), np.zeros(6), np.eye(3), np.zeros((6, 1))
    d = path.duration
    for tau in (0.0, 0.37 * step, 0.5 * d + 0.3 * step, d - 0.2 * step, d, d + 1.0, -1.0):
        for rate in (1.0, 0.35):
            ref = path.reference(tau, rate)
            got = (np.empty(3), np.empty(3), np.empty(3))
            reference_pd_kernel(
                table, step, d, tau, rate, eye3, z3, eye3, jac0, np.zeros(1), z6, z6, False,
                *got, np.empty(6),
            )  # fmt: skip
            want = (ref.position, ref.velocity, ref.acceleration)
            if not all(np.array_equal(a, b) for a, b in zip(got, want, strict=True)):
                return None
            if ref.done != (tau >= d):
                return None
    return table, step
