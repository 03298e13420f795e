"""The nominal motion the safety filter follows as closely as it safely can.

A nominal command is one of three typed values, and becomes the cost of the QP
(:mod:`hrcsafe.control.qp`):

:class:`CartesianAcceleration`
    A desired end-effector acceleration :math:`\\ddot x_{des}` (6,) (eq. 21's output): the cost
    :math:`\\|J\\ddot q + \\dot J\\dot q - \\ddot x_{des}\\|^2` of eq. 17.
:class:`JointAcceleration`
    Desired joint accelerations (a planner, a teleoperation device): :math:`\\|\\ddot q -
    \\ddot q_{des}\\|^2`.
:class:`JointVelocity`
    Desired joint velocities (MoveIt's ``JointTrajectory`` velocities, a jog command): reached
    in one safety cycle, :math:`\\ddot q_{des} = (\\dot q_{des} - \\dot q)/T`.

:class:`PathTracker` is the built-in nominal policy (the Trajectory Generator and Cartesian
Controller of Fig. 7): it owns the path time :math:`\\tau` and gives a
:class:`CartesianAcceleration` from the PD law of eq. 21.  Without a governor
:math:`\\tau = t` (the paper).  With the governor, :math:`\\tau` advances at a rate
:math:`\\kappa \\in [0, 1]` that falls linearly from 1 to 0 as the end-effector position error
grows from a third of ``governor_error`` to ``governor_error``: a robot held up by a person does
not chase a reference that ran ahead, it resumes the path where it left it.  A speed-scaling
safety function (SSM) scales the rate too (the ``speed_scale`` argument).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control._kernels import reference_pd_kernel
from hrcsafe.control.trajectory import CartesianPath, Reference
from hrcsafe.robot.model import RobotKinematics
from hrcsafe.settings import ControllerSettings

FloatArray = NDArray[np.float64]


class CartesianAcceleration(NamedTuple):
    """A desired end-effector acceleration.

    Attributes
    ----------
    xdd : FloatArray, shape (6,)
        Linear [m/s^2] and angular [rad/s^2] acceleration, world-aligned at the end effector.
    """

    xdd: FloatArray


class JointAcceleration(NamedTuple):
    """Desired joint accelerations ``qdd`` (nv,) [rad/s^2]."""

    qdd: FloatArray


class JointVelocity(NamedTuple):
    """Desired joint velocities ``qd`` (nv,) [rad/s], to be reached in one safety cycle."""

    qd: FloatArray


NominalCommand = CartesianAcceleration | JointAcceleration | JointVelocity


class NominalPolicy(Protocol):
    """A nominal motion computed in the safety cycle from the robot's current kinematics."""

    def command(self, t: float, kin: RobotKinematics, speed_scale: float = 1.0) -> NominalCommand:
        """The nominal command at time ``t`` [s]; ``speed_scale`` in [0, 1] slows it (0: hold)."""
        ...


class PathTracker:
    """Reference progress along a :class:`CartesianPath` and the PD law of eq. 21.

    Parameters
    ----------
    path : CartesianPath
        The nominal end-effector path (robot base frame).
    settings : ControllerSettings
        ``kp``, ``kd``, ``feedforward``, ``governor``, ``governor_error``.
    """

    def __init__(self, path: CartesianPath, settings: ControllerSettings) -> None:
        self.path = path
        self.settings = settings
        self.kp = np.asarray(settings.kp, dtype=float)
        self.kd = np.asarray(settings.kd, dtype=float)
        self.tau = 0.0
        self.rate = 1.0
        self._last_t: float | None = None
        self.reference: Reference = path.reference(0.0)

    def command(
        self, t: float, kin: RobotKinematics, speed_scale: float = 1.0
    ) -> CartesianAcceleration:
        """Advance the path time to wall time ``t`` and return :math:`\\ddot x_{des}` (eq. 21).

        Parameters
        ----------
        t : float
            Current time [s].
        kin : RobotKinematics
            Current robot kinematics.
        speed_scale : float
            Extra factor [0, 1] on the progress rate (0 while the robot brakes).
        """
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        rate = min(max(float(speed_scale), 0.0), 1.0)
        s = self.settings
        if s.governor:
            ref_p, ee_p = self.reference.position, kin.ee_position
            err = math.sqrt(
                (ref_p[0] - ee_p[0]) ** 2 + (ref_p[1] - ee_p[1]) ** 2 + (ref_p[2] - ee_p[2]) ** 2
            )
            e1 = s.governor_error
            e0 = e1 / 3.0
            rate *= min(max((e1 - err) / (e1 - e0), 0.0), 1.0)
        self.rate = rate
        path = self.path
        self.tau = min(self.tau + rate * dt, path.duration)
        ref_p, ref_v, ref_a, out = np.empty(3), np.empty(3), np.empty(3), np.empty(6)
        reference_pd_kernel(
            path.table,
            path.grid_step,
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
            s.feedforward,
            ref_p,
            ref_v,
            ref_a,
            out,
        )
        self.reference = Reference(ref_p, ref_v, ref_a, path.rotation, self.tau >= path.duration)
        return CartesianAcceleration(out)

    @property
    def done(self) -> bool:
        """The reference has reached the end of the path."""
        return self.tau >= self.path.duration
