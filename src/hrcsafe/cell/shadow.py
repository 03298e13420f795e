"""Shadow mode: the whole safety chain on a real arm's state, without ever commanding it.

A cell is validated before the filter is trusted with the arm: the arm runs its own program
(the teach pendant's, a planner's), and hrcsafe reads its joint state, tracks the people,
runs the safety filter and logs what it *would* have commanded.  :class:`ShadowRobot` is the
:class:`~hrcsafe.robot.interface.Robot` of that mode: ``state()`` reads the arm, ``command()``
and ``stop()`` only count and remember.  :func:`ur_state_reader` reads a UR arm through
``ur_rtde``'s **receive** interface alone: the control interface (the one that uploads a script
and moves the arm) is never built, so nothing this process does can move or stop the arm.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import HrcsafeError, RobotConnectionError
from hrcsafe.robot.interface import JointState

FloatArray = NDArray[np.float64]


class ShadowRobot:
    """A robot that is read and never commanded.

    Parameters
    ----------
    read_state : callable
        Returns the arm's measured :class:`~hrcsafe.robot.interface.JointState` (raises on a
        failure).

    Attributes
    ----------
    commands : int
        ``command()`` calls: commands that were not sent.
    stops : int
        ``stop()`` calls: stops that were not sent.
    last_command : FloatArray or None
        The last joint acceleration [rad/s^2] that would have been sent.
    """

    def __init__(self, read_state: Callable[[], JointState]) -> None:
        self._read = read_state
        self.commands = 0
        self.stops = 0
        self.last_command: FloatArray | None = None

    def state(self) -> JointState:
        return self._read()

    def command(self, qdd: FloatArray) -> None:
        """Remember ``qdd`` [rad/s^2]; send nothing."""
        self.commands += 1
        self.last_command = np.array(qdd, dtype=float)

    def stop(self) -> None:
        """Count the stop; send nothing (the arm's own program and safety system run it)."""
        self.stops += 1


def ur_state_reader(
    host: str, rtde_module: str = "", n_joints: int = 6
) -> Callable[[], JointState]:
    """A ``read_state`` for :class:`ShadowRobot`: a UR arm's joint state through ``ur_rtde``'s
    ``RTDEReceiveInterface`` only.

    Parameters
    ----------
    host : str
        The robot's address.
    rtde_module : str
        Package providing ``rtde_receive`` ("" : ur_rtde's; a stand-in in tests and for the
        simulated controller).
    n_joints : int
        Joints of the arm.

    Raises
    ------
    HrcsafeError
        ``ur_rtde`` is not installed.
    RobotConnectionError
        The receive interface cannot connect; later, from the reader, a lost connection or a
        state that is not ``n_joints`` finite positions and velocities.
    """
    prefix = f"{rtde_module}." if rtde_module else ""
    try:
        receive = importlib.import_module(f"{prefix}rtde_receive")
    except ImportError as exc:
        raise HrcsafeError(
            f"shadow mode needs the ur_rtde package (pip install ur_rtde): {exc}"
        ) from None
    try:
        recv: Any = receive.RTDEReceiveInterface(host)
    except Exception as exc:
        raise RobotConnectionError(
            f"cannot connect the RTDE receive interface to {host!r}: {exc!r}"
        ) from exc

    def read() -> JointState:
        try:
            connected = recv.isConnected()
            q = np.array(recv.getActualQ(), dtype=float)
            qd = np.array(recv.getActualQd(), dtype=float)
        except Exception as exc:
            raise RobotConnectionError(f"reading the joint state failed: {exc!r}") from exc
        if connected is False:
            raise RobotConnectionError("the RTDE receive interface lost its connection")
        if (
            q.shape != (n_joints,)
            or qd.shape != (n_joints,)
            or not (np.isfinite(q).all() and np.isfinite(qd).all())
        ):
            raise RobotConnectionError(
                f"the arm reported an invalid joint state q={q!r}, qd={qd!r}"
            )
        return JointState(q, qd)

    return read
