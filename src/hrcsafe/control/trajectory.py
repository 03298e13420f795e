"""Offline trajectory generator for an end-effector path (paper Section 6.4).

A path is a list of Cartesian waypoints traversed with a fixed end-effector orientation.  The
geometric path is a C2 cubic spline through the waypoints, parametrised by chord length; the
timing is a cruise at the path speed with sinusoidal-acceleration ramps at both ends, so that the
reference position, velocity and acceleration are continuous and the path starts and ends at rest.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from hrcsafe.control._kernels import table_reference_kernel
from hrcsafe.errors import ConfigError

FloatArray = NDArray[np.float64]


class Reference(NamedTuple):
    """The reference at one instant.

    Attributes
    ----------
    position, velocity, acceleration : FloatArray, shape (3,)
        :math:`x_{ref}` [m], :math:`\\dot x_{ref}` [m/s], :math:`\\ddot x_{ref}` [m/s^2].
    rotation : FloatArray, shape (3, 3)
        Reference orientation (fixed).
    done : bool
        The reference has reached the end of the path.
    """

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    rotation: FloatArray
    done: bool


#: Longest path [s] (its reference is tabulated every ``TABLE_DT``: 600 s is 0.6 M rows).
MAX_PATH_DURATION_S = 600.0


class CartesianPath:
    """A timed end-effector path through waypoints.

    Parameters
    ----------
    waypoints : array_like, shape (k, 3)
        Points [m] in the robot base frame, k >= 2.
    rotation : array_like, shape (3, 3)
        Fixed end-effector orientation.
    speed : float
        Cruise speed along the path [m/s].
    ramp_s : float
        Duration of the acceleration and deceleration ramps [s].
    """

    TABLE_DT = 0.001

    def __init__(
        self, waypoints: ArrayLike, rotation: ArrayLike, speed: float, ramp_s: float = 0.5
    ) -> None:
        w = np.asarray(waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2 or not np.isfinite(w).all():
            raise ConfigError(
                "path.waypoints", w.tolist(), "a list of >= 2 finite [x, y, z] points"
            )
        if not (np.isfinite(speed) and speed > 0):
            raise ConfigError("path.speed", speed, "a speed > 0 m/s")
        if not (np.isfinite(ramp_s) and ramp_s > 0):
            raise ConfigError("path.ramp_s", ramp_s, "a ramp duration > 0 s")
        chords = np.linalg.norm(np.diff(w, axis=0), axis=1)
        if np.any(chords < 1e-6):
            raise ConfigError("path.waypoints", w.tolist(), "consecutive waypoints that differ")
        u = np.concatenate([[0.0], np.cumsum(chords)])
        self.waypoints = w
        self.rotation = np.asarray(rotation, dtype=float)
        self._spline = CubicSpline(u, w, axis=0, bc_type="clamped")
        # re-parametrise by arc length so that |dp/ds| = 1 and the cruise speed is exact
        uu = np.linspace(0.0, u[-1], 40 * len(w) + 200)
        speed_u = np.linalg.norm(self._spline(uu, 1), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed_u[1:] + speed_u[:-1]) * np.diff(uu))])
        self._u_of_s = CubicSpline(arc, uu)
        self.length = float(arc[-1])
        self.speed = float(speed)
        ramp_len = 0.5 * speed * ramp_s  # distance covered by one ramp
        if 2 * ramp_len > self.length:
            # short path: shrink the ramps, keep the speed
            ramp_s = self.length / speed
            ramp_len = 0.5 * self.length
        self.ramp_s = float(ramp_s)
        self._ramp_len = ramp_len
        self.duration = float(2 * ramp_s + (self.length - 2 * ramp_len) / speed)
        if not self.duration <= MAX_PATH_DURATION_S:  # checked before the table is allocated
            raise ConfigError(
                "path.speed",
                speed,
                f"a speed that covers the path's {self.length:.3g} m within "
                f"{MAX_PATH_DURATION_S:.0f} s (this one takes {self.duration:.3g} s)",
            )
        # tabulate the reference once (1 ms grid); reference() interpolates linearly, which is
        # exact to O(dt^2) and keeps the spline evaluations out of the control cycle
        n = max(2, int(np.ceil(self.duration / self.TABLE_DT)) + 1)
        grid = np.linspace(0.0, self.duration, n)
        #: grid step [s] of :attr:`table`
        self.grid_step = self.duration / (n - 1)
        prog = np.array([self._progress(float(tk)) for tk in grid])
        sa, sda, sdda = prog[:, 0], prog[:, 1:2], prog[:, 2:3]
        u = self._u_of_s(sa)
        du = self._u_of_s(sa, 1)[:, None]
        ddu = self._u_of_s(sa, 2)[:, None]
        p1 = self._spline(u, 1)
        dp = p1 * du  # dp/ds
        ddp = self._spline(u, 2) * du * du + p1 * ddu  # d2p/ds2
        #: the reference ``[p, v, a]`` (n, 9) [m, m/s, m/s^2] on the grid (read-only)
        self.table = np.concatenate(
            [self._spline(u), dp * sda, ddp * sda * sda + dp * sdda], axis=1
        )
        self.table.flags.writeable = False

    # ---------------------------------------------------------------- timing s(t)
    def _progress(self, t: float) -> tuple[float, float, float]:
        """Arc length s [m], ṡ [m/s], s̈ [m/s^2] at time t."""
        v, T, D = self.speed, self.ramp_s, self.duration
        if t <= 0:
            return 0.0, 0.0, 0.0
        if t >= D:
            return self.length, 0.0, 0.0
        if t < T:
            x = np.pi * t / T
            return (
                0.5 * v * (t - T / np.pi * np.sin(x)),
                0.5 * v * (1 - np.cos(x)),
                0.5 * v * np.pi / T * np.sin(x),
            )
        if t > D - T:
            s, sd, sdd = self._progress(D - t)
            return self.length - s, sd, -sdd
        return self._ramp_len + v * (t - T), v, 0.0

    def _geometry(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        u = float(self._u_of_s(s))
        du = float(self._u_of_s(s, 1))
        ddu = float(self._u_of_s(s, 2))
        p = self._spline(u)
        p1 = self._spline(u, 1)
        p2 = self._spline(u, 2)
        return p, p1 * du, p2 * du * du + p1 * ddu

    def exact_reference(self, t: float) -> Reference:
        """The reference at path time ``t`` [s] from the splines (slow; for checks)."""
        s, sd, sdd = self._progress(t)
        p, dp, ddp = self._geometry(s)
        return Reference(
            p, dp * sd, ddp * sd * sd + dp * sdd, self.rotation, bool(t >= self.duration)
        )

    def reference(self, t: float, rate: float = 1.0) -> Reference:
        """The reference at path time ``t`` [s] (interpolated in a 1-ms table).

        ``rate`` [-] is the current progress rate dτ/dt of a governed reference: the velocity
        scales with it and the acceleration with its square.
        """
        p, v, a = np.empty(3), np.empty(3), np.empty(3)
        table_reference_kernel(self.table, self.grid_step, self.duration, t, rate, p, v, a)
        return Reference(p, v, a, self.rotation, bool(t >= self.duration))

    def sample_positions(self, n: int = 400) -> FloatArray:
        """``n`` points [m] along the path (for path deviation and reachability checks)."""
        s = np.linspace(0.0, self.length, n)
        return np.asarray(self._spline(self._u_of_s(s)))
