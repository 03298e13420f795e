"""A real UR robot behind the :class:`~hrcsafe.robot.interface.Robot` protocol, through ``ur_rtde``.

The controller commands joint accelerations held for one period; a UR controller takes joint
*velocity* targets with an acceleration limit (``speedj``). :class:`URRTDERobot` integrates the
commanded acceleration over the period and sends the resulting velocity target with the
commanded acceleration's magnitude as the limit, so the arm follows the same velocity profile as
the simulated bridge. ``stop()`` decelerates with ``speedStop`` at ``stop_deceleration``.

``ur_rtde`` (SDU Robotics, MIT) is not a dependency of hrcsafe: install it next to hrcsafe on
the robot's computer (``pip install ur_rtde``). Nothing here runs without a robot; the adapter is
tested against a stand-in of the two RTDE interfaces (``tests/io/test_ur_rtde.py``).
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import HrcsafeError
from hrcsafe.robot.interface import JointState

FloatArray = NDArray[np.float64]


class URRTDERobot:
    """A UR arm driven by ``speedj`` at the optimizer's period.

    Parameters
    ----------
    host : str
        The robot's IP address.
    period : float
        Command period [s] (the optimizer period; 0.002 s for an e-series at 500 Hz).
    qd_limit : float
        Joint speed limit [rad/s] applied to every target (the UR5's 3.15 rad/s by default).
    stop_deceleration : float
        Deceleration [rad/s^2] of :meth:`stop`.
    rtde_module : str
        Module providing ``rtde_control`` / ``rtde_receive`` (for tests).
    """

    def __init__(
        self,
        host: str,
        period: float = 0.002,
        qd_limit: float = 3.15,
        stop_deceleration: float = 10.0,
        rtde_module: str = "",
    ) -> None:
        if not period > 0:
            raise HrcsafeError(f"period must be > 0 s, got {period}")
        prefix = f"{rtde_module}." if rtde_module else ""
        try:
            control = importlib.import_module(f"{prefix}rtde_control")
            receive = importlib.import_module(f"{prefix}rtde_receive")
        except ImportError as exc:
            raise HrcsafeError(
                "the UR adapter needs the ur_rtde package (pip install ur_rtde) on the robot's "
                f"computer: {exc}"
            ) from None
        self._ctrl: Any = control.RTDEControlInterface(host)
        self._recv: Any = receive.RTDEReceiveInterface(host)
        self.period = float(period)
        self.qd_limit = float(qd_limit)
        self.stop_deceleration = float(stop_deceleration)

    def state(self) -> JointState:
        q = np.asarray(self._recv.getActualQ(), dtype=float)
        qd = np.asarray(self._recv.getActualQd(), dtype=float)
        if (
            q.shape != (6,)
            or qd.shape != (6,)
            or not (np.isfinite(q).all() and np.isfinite(qd).all())
        ):
            raise HrcsafeError(f"robot reported an invalid joint state q={q!r}, qd={qd!r}")
        return JointState(q, qd)

    def command(self, qdd: FloatArray) -> None:
        """Send ``qd + qdd * period`` as the velocity target, ``|qdd|`` as the acceleration."""
        qdd = np.asarray(qdd, dtype=float)
        if qdd.shape != (6,) or not np.isfinite(qdd).all():
            self.stop()
            raise HrcsafeError(f"refusing to send a non-finite or mis-shaped command {qdd!r}")
        qd = self.state().qd
        target = np.clip(qd + qdd * self.period, -self.qd_limit, self.qd_limit)
        acc = max(float(np.max(np.abs(qdd))), 1e-3)
        self._ctrl.speedJ(target.tolist(), acc, self.period)

    def stop(self) -> None:
        """Decelerate to rest (``speedStop``)."""
        self._ctrl.speedStop(self.stop_deceleration)

    def close(self) -> None:
        self.stop()
        self._ctrl.stopScript()
