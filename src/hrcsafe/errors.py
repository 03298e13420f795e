"""The exceptions of hrcsafe.

Every error raised on purpose by the package derives from :class:`HrcsafeError`, so that an
application can catch "anything hrcsafe refused" in one place.  Each subclass carries the data
that was wrong as attributes, and its message says what would have been valid.
"""

from __future__ import annotations

from typing import Any


class HrcsafeError(Exception):
    """Root of every exception raised on purpose by hrcsafe.

    Subclasses with their own constructor arguments record them in ``_init_args`` so that the
    exception pickles (it must cross process boundaries in campaigns).
    """

    _init_args: tuple[Any, ...] = ()

    def __reduce__(self) -> str | tuple[Any, ...]:
        if self._init_args:
            return (type(self), self._init_args)
        return super().__reduce__()


class ConfigError(HrcsafeError, ValueError):
    """A setting or a scenario file has a missing, mistyped or out-of-range value.

    Attributes
    ----------
    key : str
        Dotted name of the offending setting (``"controller.alpha"``).
    value : Any
        The value that was given (``None`` when the key was missing).
    """

    def __init__(self, key: str, value: Any, expected: str) -> None:
        self._init_args = (key, value, expected)
        self.key = key
        self.value = value
        self.expected = expected
        super().__init__(f"setting {key!r} = {value!r} is invalid: expected {expected}")

    def rekeyed(self, old: str, new: str) -> ConfigError:
        """The same error with the key prefix ``old`` replaced by ``new`` (a table read at
        another place than its class's own section)."""
        if old == new:
            return self
        if not old:
            key = f"{new}.{self.key}"
        elif self.key == old or self.key.startswith(old + ".") or self.key.startswith(old + "["):
            key = new + self.key[len(old) :]
        else:
            return self
        return type(self)(key, self.value, self.expected)


class ScenarioError(ConfigError):
    """A scenario (TOML file or built-in name) cannot be found or read."""


class RobotModelError(HrcsafeError):
    """A robot description or capsule file cannot be loaded or does not match the robot."""


class UnreachableTargetError(HrcsafeError, ValueError):
    """A Cartesian path point lies outside the robot's reachable workspace.

    Attributes
    ----------
    point : tuple of float
        The point [m] that could not be reached.
    residual : float
        Remaining position error [m] of the best inverse-kinematics solution found.
    """

    def __init__(self, point: Any, residual: float, message: str = "") -> None:
        self._init_args = (point, residual, message)
        self.point = tuple(float(v) for v in point)
        self.residual = float(residual)
        super().__init__(
            message
            or f"path point {self.point} is out of reach: best IK residual {residual:.4f} m "
            "(move the point closer to the robot base or change the base pose)"
        )


class GeometryError(HrcsafeError, ValueError):
    """Geometric input with a wrong shape or non-finite values."""


class CalibrationError(HrcsafeError, ValueError):
    """Calibration data are degenerate (too few points, collinear points, NaN).

    Attributes
    ----------
    n_points : int
        Number of usable point pairs that were given.
    """

    def __init__(self, message: str, n_points: int = 0) -> None:
        self._init_args = (message, n_points)
        self.n_points = n_points
        super().__init__(message)


class SensorFrameError(HrcsafeError, ValueError):
    """A sensor frame (skeleton frame) is malformed: NaN, bad quaternion, wrong shape.

    Attributes
    ----------
    camera_id : str
        The camera that produced the frame ("" when unknown).
    stamp : float
        Its timestamp [s] (``nan`` when unknown).
    """

    def __init__(self, message: str, camera_id: str = "", stamp: float = float("nan")) -> None:
        self._init_args = (message, camera_id, stamp)
        self.camera_id = camera_id
        self.stamp = stamp
        super().__init__(message)


class RecordingFormatError(HrcsafeError, ValueError):
    """A recording file (Vicon CSV) is malformed or truncated.

    Attributes
    ----------
    path : str
        The file.
    line : int
        1-based line number where the problem was found (0 when not tied to one line).
    """

    def __init__(self, path: str, line: int, problem: str) -> None:
        self._init_args = (path, line, problem)
        self.path = str(path)
        self.line = line
        where = f"{path}:{line}" if line else str(path)
        super().__init__(f"{where}: {problem}")


class TrackingError(HrcsafeError):
    """The tracker was used in a way it cannot honour (unknown camera, unknown joint)."""


class SolverError(HrcsafeError):
    """The QP solver failed in a way that is not plain infeasibility (bad data, crash)."""


class RobotConnectionError(HrcsafeError):
    """The robot's interface failed or answered something unusable (a driver exception, a
    refused command, a state that is not finite numbers); the robot was told to stop before
    this was raised, and the cause is chained."""


class OutputError(HrcsafeError):
    """A file of ``--out`` could not be written (the computation itself had finished).

    Attributes
    ----------
    path : str
        The file or folder that could not be written.
    reason : str
        What the operating system said (``"Permission denied"``).
    """

    def __init__(self, path: str, reason: str) -> None:
        self._init_args = (path, reason)
        self.path = path
        self.reason = reason
        super().__init__(f"cannot write {path}: {reason}")
