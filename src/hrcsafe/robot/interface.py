"""The robot end of the safety runtime: a :class:`Robot` protocol and the :class:`JointState`.

A robot (the simulated arm :class:`hrcsafe.sim.robot.SimulatedRobot`, a UR arm through
:class:`hrcsafe.io.ur_rtde.URRTDERobot`, or any other driver) reports its joint state, takes a
joint acceleration command that it holds until the next one, and stops on request.  The safety
runtime (:mod:`hrcsafe.runtime`) talks to nothing else.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class JointState(NamedTuple):
    """Measured joint state.

    Attributes
    ----------
    q : FloatArray, shape (nv,)
        Joint positions [rad].
    qd : FloatArray, shape (nv,)
        Joint velocities [rad/s].
    """

    q: FloatArray
    qd: FloatArray


class Robot(Protocol):
    """What the safety runtime needs of a robot (simulated or real)."""

    def state(self) -> JointState:
        """The latest measured joint state."""
        ...

    def command(self, qdd: FloatArray) -> None:
        """Send a joint acceleration command [rad/s^2], held until the next command."""
        ...

    def stop(self) -> None:
        """Brake to rest at the arm's own braking deceleration (and hold)."""
        ...
