"""The robot end of the loop: a :class:`Robot` protocol and the simulated UR5 bridge.

A real driver (for example an RTDE client sending ``speedj`` commands) implements the same
protocol: it takes joint acceleration commands and reports its joint state, so it can replace
:class:`SimulatedRobot` without touching the controller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.errors import HrcsafeError
from hrcsafe.sim._kernels import integrate_steps

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class JointState:
    """Measured joint state.

    Attributes
    ----------
    q : FloatArray
        Joint positions [rad].
    qd : FloatArray
        Joint velocities [rad/s].
    """

    q: FloatArray
    qd: FloatArray


class Robot(Protocol):
    """What the loop needs of a robot (simulated or real)."""

    def state(self) -> JointState:
        """The latest measured joint state."""
        ...

    def command(self, qdd: FloatArray) -> None:
        """Send a joint acceleration command [rad/s^2], held until the next command."""
        ...


class SimulatedRobot:
    """A kinematic double integrator with the arm's position and velocity limits.

    The command reaches the joints only at the bridge's ticks (Table 1: every 8 ms), as through
    the UR5 bridge; between ticks the last command is held.  Integration is semi-implicit Euler
    at ``dt``; velocities are clamped to ``qd_limit`` and positions to ``[q_lower, q_upper]``
    (a joint at its limit stops).

    Parameters
    ----------
    q0 : array_like
        Initial joint positions [rad].
    q_lower, q_upper : array_like
        Joint position limits [rad].
    qd_limit : array_like
        Joint speed limits [rad/s].
    """

    def __init__(
        self, q0: ArrayLike, q_lower: ArrayLike, q_upper: ArrayLike, qd_limit: ArrayLike
    ) -> None:
        self.q = np.asarray(q0, dtype=float).copy()
        self.qd = np.zeros_like(self.q)
        self.q_lower = np.asarray(q_lower, dtype=float)
        self.q_upper = np.asarray(q_upper, dtype=float)
        self.qd_limit = np.asarray(qd_limit, dtype=float)
        self._pending = np.zeros_like(self.q)
        self._active = np.zeros_like(self.q)

    def state(self) -> JointState:
        return JointState(self.q.copy(), self.qd.copy())

    def command(self, qdd: FloatArray) -> None:
        qdd = np.asarray(qdd, dtype=float)
        if qdd.shape != self.q.shape or not np.isfinite(qdd).all():
            raise HrcsafeError(
                f"robot command must be {self.q.shape[0]} finite accelerations, got {qdd!r}"
            )
        self._pending = qdd.copy()

    def bridge_tick(self) -> None:
        """Latch the pending command (called at the bridge rate)."""
        self._active = self._pending

    def integrate(self, dt: float) -> None:
        """Advance the joints by one step of ``dt`` [s] under the active command."""
        self.advance(1, dt, np.empty((1, self.q.shape[0])), np.empty((1, self.q.shape[0])))

    def advance(self, n: int, dt: float, q_out: FloatArray, qd_out: FloatArray) -> None:
        """Advance ``n`` steps of ``dt`` [s] under the active command, in one compiled call.

        Per step and joint (semi-implicit Euler):
        ``qd = clip(qd + qdd dt, -qd_limit, qd_limit)``, ``q = q + qd dt``; a joint beyond its
        position limits is clamped there and stopped.

        Parameters
        ----------
        n : int
            Number of steps (>= 0).
        dt : float
            Step [s].
        q_out, qd_out : FloatArray, shape (>= n, nv)
            Rows ``0..n-1`` receive the joint positions [rad] and velocities [rad/s] after each
            step.
        """
        if n < 0 or q_out.shape[0] < n or qd_out.shape[0] < n:
            raise HrcsafeError(f"advance: {n} steps do not fit output rows {q_out.shape[0]}")
        q, qd = self.q.copy(), self.qd.copy()
        integrate_steps(
            q, qd, self._active, n, dt, self.q_lower, self.q_upper, self.qd_limit, q_out, qd_out
        )
        self.q, self.qd = q, qd
