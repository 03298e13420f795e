"""The human state that the safety controller consumes (the output of tracking, or ground truth).

A :class:`HumanState` gives, per skeleton joint, the position, linear velocity and acceleration,
and the orientation, angular velocity and angular acceleration of the bone that ends at that
joint (eq. 19). The safety controller reads the capsules and, through eq. 22, the motion of the
closest human point from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class HumanState:
    """Estimated (or true) motion of one person at time ``stamp``.

    Attributes
    ----------
    stamp : float
        Time [s] the state refers to.
    valid : bool
        ``False`` when the tracker has lost the person (timeout): the controller must brake.
    positions, velocities, accelerations : FloatArray, shape (J, 3)
        Joint positions [m], velocities [m/s] and accelerations [m/s^2] in the robot base frame.
    quaternions : FloatArray, shape (J, 4)
        Orientation (w, x, y, z) of the bone ending at each joint (the root: pelvis frame).
    omega, alpha : FloatArray, shape (J, 3)
        Angular velocity [rad/s] and acceleration [rad/s^2] of those bones, world frame.
    joint_valid : BoolArray, shape (J,)
        Joints for which the values above are meaningful (e.g. no legs in the Vicon data).
    reason : str
        Why an invalid state is invalid (the safety filter's brake reason); for a valid state,
        what it bounds instead of measuring (hidden body parts), or "".
    inflation : FloatArray, shape (J,), optional
        Per joint, how far [m] the true joint may lie from ``positions`` (0: measured).  A
        joint hidden from every camera is placed at a tracked joint and bounded by the bone
        lengths between them (:mod:`hrcsafe.runtime.hidden_parts`); the capsules at it grow by
        this much (:func:`inflated_radii`).  ``None``: every valid joint is measured.
    """

    stamp: float
    valid: bool
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray
    quaternions: FloatArray
    omega: FloatArray
    alpha: FloatArray
    joint_valid: BoolArray
    reason: str = ""
    inflation: FloatArray | None = None

    @property
    def n_joints(self) -> int:
        return int(self.positions.shape[0])

    def is_finite(self) -> bool:
        """True when every value of a valid joint is finite."""
        m = self.joint_valid
        return bool(
            np.isfinite(self.positions[m]).all()
            and np.isfinite(self.velocities[m]).all()
            and np.isfinite(self.accelerations[m]).all()
            and np.isfinite(self.omega[m]).all()
            and np.isfinite(self.alpha[m]).all()
        )

    @staticmethod
    def invalid(stamp: float, n_joints: int, reason: str = "no person known") -> HumanState:
        """A state that says "no person known" (``reason``): the controller brakes on it."""
        z = np.full((n_joints, 3), np.nan)
        q = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (n_joints, 1))
        return HumanState(
            stamp,
            False,
            z,
            z.copy(),
            z.copy(),
            q,
            z.copy(),
            z.copy(),
            np.zeros(n_joints, bool),
            reason,
        )


def inflated_radii(
    radius: FloatArray, proximal: NDArray[np.int64], distal: NDArray[np.int64], human: HumanState
) -> FloatArray:
    """Capsule radii [m] of ``human``: each capsule's ``radius`` plus the larger
    :attr:`~HumanState.inflation` of its two joints (``radius`` itself without inflation).

    Replacing a capsule's end by a point within :math:`L` of it and growing the radius by
    :math:`L` gives a capsule that contains the true one (the segment moves by at most
    :math:`L` everywhere), so distances to the inflated capsules bound the true ones from below.
    """
    if human.inflation is None:
        return radius
    infl = human.inflation
    return radius + np.maximum(infl[proximal], infl[distal])


#: Array attributes of a :class:`HumanState` and the number of columns of each.
_COLUMNS = (
    ("positions", 3),
    ("velocities", 3),
    ("accelerations", 3),
    ("quaternions", 4),
    ("omega", 3),
    ("alpha", 3),
)


def checked_state(state: object, joints_per_person: int) -> HumanState | str:
    """``state`` as a :class:`HumanState` of C-contiguous float64 arrays, or the reason it
    cannot be one (a string).

    The arrays must have ``n`` rows, ``n`` a positive multiple of ``joints_per_person`` (one
    block per person), 3 columns (4 for the quaternions), real dtypes (float32 is converted);
    ``joint_valid`` is ``n`` booleans, ``inflation`` ``None`` or ``n`` real numbers, ``valid`` a
    bool and ``stamp`` a finite number.  Values are not checked here (the safety filter checks
    their finiteness and range, the inflation's included).
    """
    if not isinstance(state, HumanState):
        return f"not a HumanState: {type(state).__name__}"
    if not isinstance(state.valid, bool | np.bool_):
        return f"valid is {type(state.valid).__name__}, not a bool"
    try:
        stamp = float(state.stamp)
    except (TypeError, ValueError):
        return f"stamp {state.stamp!r} is not a number"
    if not np.isfinite(stamp):
        return f"stamp {stamp} is not finite"
    jv = state.joint_valid
    if not isinstance(jv, np.ndarray) or jv.ndim != 1 or jv.dtype != np.bool_:
        return "joint_valid must be a 1-D boolean array"
    n = jv.shape[0]
    if n < 1 or n % joints_per_person:
        return f"{n} joints: expected a positive multiple of {joints_per_person}"
    arrays: dict[str, FloatArray] = {}
    converted = False
    for name, cols in _COLUMNS:
        a = getattr(state, name)
        if not isinstance(a, np.ndarray) or a.shape != (n, cols):
            shape = getattr(a, "shape", type(a).__name__)
            return f"{name} has shape {shape}, expected ({n}, {cols})"
        if a.dtype != np.float64 or not a.flags.c_contiguous:
            if a.dtype.kind not in "fiu":
                return f"{name} has dtype {a.dtype}, expected real numbers"
            a = np.ascontiguousarray(a, dtype=np.float64)
            converted = True
        arrays[name] = a
    infl = state.inflation
    if infl is not None:
        if not isinstance(infl, np.ndarray) or infl.shape != (n,) or infl.dtype.kind not in "fiu":
            return f"inflation must be {n} real numbers, got {getattr(infl, 'shape', infl)!r}"
        if infl.dtype != np.float64 or not infl.flags.c_contiguous:
            infl = np.ascontiguousarray(infl, dtype=np.float64)
            converted = True
    if not converted and isinstance(state.valid, bool):
        return state
    return HumanState(
        stamp,
        bool(state.valid),
        joint_valid=jv,
        reason=str(state.reason),
        inflation=infl,
        **arrays,
    )
