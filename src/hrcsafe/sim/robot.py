"""The simulated arm: a kinematic double integrator behind the :class:`~hrcsafe.robot.Robot`
protocol.

The safety runtime hands it a command at the bridge's ticks (Table 1: every 8 ms, as through
the UR5 bridge); between ticks the command is held.  The simulator's clock integrates it between
the runtime's events (:meth:`SimulatedRobot.advance`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.errors import HrcsafeError
from hrcsafe.robot.interface import JointState
from hrcsafe.sim._kernels import integrate_steps

FloatArray = NDArray[np.float64]


class SimulatedRobot:
    """A kinematic double integrator with the arm's position and velocity limits.

    Integration is semi-implicit Euler; velocities are clamped to ``qd_limit`` and positions to
    ``[q_lower, q_upper]`` (a joint at its limit stops).  :meth:`stop` brakes every joint at
    ``stop_deceleration`` until the next command.  A watchdog does the same by itself when no
    command has arrived for ``watchdog_s`` (as a UR arm under ur_rtde's ``setWatchdog``): kill
    the safety loop and the arm stops.

    Parameters
    ----------
    q0 : array_like
        Initial joint positions [rad].
    q_lower, q_upper : array_like
        Joint position limits [rad].
    qd_limit : array_like
        Joint speed limits [rad/s].
    stop_deceleration : float
        Braking deceleration [rad/s^2] of :meth:`stop`.
    watchdog_s : float
        Longest time [s] without a command before the arm stops by itself (``inf``: none).
    """

    def __init__(
        self,
        q0: ArrayLike,
        q_lower: ArrayLike,
        q_upper: ArrayLike,
        qd_limit: ArrayLike,
        stop_deceleration: float = 10.0,
        watchdog_s: float = float("inf"),
    ) -> None:
        self.q = np.asarray(q0, dtype=float).copy()
        self.qd = np.zeros_like(self.q)
        self.q_lower = np.asarray(q_lower, dtype=float)
        self.q_upper = np.asarray(q_upper, dtype=float)
        self.qd_limit = np.asarray(qd_limit, dtype=float)
        if not (np.isfinite(stop_deceleration) and stop_deceleration > 0):
            raise HrcsafeError(f"stop_deceleration must be > 0 rad/s^2, got {stop_deceleration}")
        self.stop_deceleration = float(stop_deceleration)
        if not watchdog_s > 0:  # nan refused too
            raise HrcsafeError(f"watchdog_s must be > 0 s (or inf), got {watchdog_s}")
        self.watchdog_s = float(watchdog_s)
        self._active = np.zeros_like(self.q)
        self._braking = False
        self._since_command = 0.0
        self.watchdog_stops = 0

    def state(self) -> JointState:
        return JointState(self.q.copy(), self.qd.copy())

    def command(self, qdd: FloatArray) -> None:
        """Hold the joint accelerations ``qdd`` [rad/s^2] from now on."""
        qdd = np.asarray(qdd, dtype=float)
        if qdd.shape != self.q.shape or not np.isfinite(qdd).all():
            raise HrcsafeError(
                f"robot command must be {self.q.shape[0]} finite accelerations, got {qdd!r}"
            )
        self._active = qdd.copy()
        self._braking = False
        self._since_command = 0.0

    def stop(self) -> None:
        """Brake every joint to rest at ``stop_deceleration`` (until the next command)."""
        self._braking = True

    def advance(self, n: int, dt: float, q_out: FloatArray, qd_out: FloatArray) -> None:
        """Advance ``n`` steps of ``dt`` [s] under the held command, in one compiled call.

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
        held = n
        if not self._braking and math.isfinite(self.watchdog_s):
            # the watchdog fires after the step at which watchdog_s without a command is reached
            left = self.watchdog_s - self._since_command
            if n * dt < left - 1e-9 * dt:  # the common case: the watchdog does not fire
                held = n
            else:
                held = min(n, max(0, math.ceil(left / dt - 1e-9)))
        for m, braking, k0 in ((held, self._braking, 0), (n - held, True, held)):
            if m:
                integrate_steps(
                    q,
                    qd,
                    self._active,
                    m,
                    dt,
                    self.q_lower,
                    self.q_upper,
                    self.qd_limit,
                    braking,
                    self.stop_deceleration,
                    q_out[k0:],
                    qd_out[k0:],
                )
        if held < n:
            self._braking = True
            self.watchdog_stops += 1
        self._since_command += n * dt
        self.q, self.qd = q, qd
