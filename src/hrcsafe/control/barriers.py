"""Control barrier functions, one per robot link (paper Sections 5.3-5.5, eqs. 8-16).

For every robot link ``i`` the closest human capsule ``j`` is found (eq. 8) and the constraint
function

.. math:: h_i = d_{ij} - D_s = \\|x_{c,i} - x_h\\| - \\rho_{ij} - D_s \\qquad (9)

is built, with :math:`x_{c,i}` the link's control point, :math:`x_h` the closest point of the
human capsule's axis and :math:`\\rho_{ij} = r_{c,i} + r_{h,j}` the sum of the radii.  With
:math:`r = x_{c,i} - x_h`, :math:`n = r/\\|r\\|`:

.. math::
   \\dot h = n^T \\dot r, \\qquad
   \\ddot h = n^T(\\ddot x_{c,i} - \\ddot x_h) + \\frac{\\|\\dot r\\|^2 - \\dot h^2}{\\|r\\|}.

A barrier turns this into one linear row in the joint accelerations (eq. 14 with eq. 7,
:math:`\\ddot x_{c,i} = J_{p,i}\\ddot q + \\dot J_{p,i}\\dot q`); the QP (:mod:`hrcsafe.control.qp`)
stacks the rows of every barrier it is given:

:class:`PaperBarrier`
    :math:`B_i = -\\ln\\frac{h}{1+h} + a_E\\frac{b_E \\dot h^2}{1 + b_E\\dot h^2}` (eq. 10) and
    :math:`a_{Bi}\\,\\ddot x_{c,i} \\le \\gamma / B_i - b_{Bi}` (eqs. 11-13).
:class:`ExponentialBarrier`
    :math:`\\ddot h + k_1\\dot h + k_0 h \\ge 0`: an exponential (higher-order) barrier.

Any object with a ``rows(kin, human)`` method returning :class:`BarrierRows` (rows
:math:`A\\ddot q \\le u`: pink's and mink's :math:`G x \\le h`) is a barrier
(:class:`Barrier`).  The derivations are in ``docs/derivations.md``; the formulas are
implemented once, in compiled kernels (:mod:`hrcsafe.control._kernels`); their NumPy reference
forms and finite-difference checks are in ``tests/control``.

Several people: a :class:`~hrcsafe.human.state.HumanState` may stack the joints of ``P`` people
(``P * J`` joints, each person's in skeleton order).  Eq. 8 then takes the closest capsule over
everybody's capsules (capsule index ``12 p + c`` for capsule ``c`` of person ``p``), and there is
still one row per link.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control import _kernels
from hrcsafe.errors import GeometryError
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState, inflated_radii
from hrcsafe.robot.model import RobotKinematics, RobotModel
from hrcsafe.settings import ControllerSettings

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


class BarrierRows(NamedTuple):
    """Barrier constraints :math:`A\\,\\ddot q \\le u` for the QP, one row per barrier link.

    Attributes
    ----------
    links : IntArray, shape (n,)
        Robot capsule index of each row.
    A : FloatArray, shape (n, nv)
        Row coefficients (eqs. 15-16: :math:`\\mathcal S_i`, padded with zeros).
    upper : FloatArray, shape (n,)
        Right-hand sides (eq. 17: :math:`\\gamma/B_i - b_{Bi} - \\mathcal R_i\\dot\\Theta_i`).
    h, hd : FloatArray, shape (n,)
        Eq. 9 and its rate [m, m/s].
    barrier : FloatArray, shape (n,)
        :math:`B_i` of eq. 10 (paper barrier; ``nan`` for the exponential one).
    human_capsule : IntArray, shape (n,)
        Index of the closest human capsule (eq. 8).
    control_point, human_point : FloatArray, shape (n, 3)
        :math:`x_{c,i}` and :math:`x_h` [m].
    violated : BoolArray, shape (n,)
        Rows that cannot be formed (paper barrier with :math:`h_i \\le 0`): the QP is then
        infeasible by definition (the paper's barrier cannot recover a violation).
    n_violated : int
        How many (the safety filter falls back when any barrier has one).
    ds : float
        :math:`D_s` [m] of these rows.
    names : tuple of str
        A name per row (``"barrier:wrist_2"``).
    """

    links: IntArray
    A: FloatArray
    upper: FloatArray
    h: FloatArray
    hd: FloatArray
    barrier: FloatArray
    human_capsule: IntArray
    control_point: FloatArray
    human_point: FloatArray
    violated: BoolArray
    n_violated: int
    ds: float
    names: tuple[str, ...]

    @property
    def n(self) -> int:
        return int(self.A.shape[0])

    @property
    def distance(self) -> FloatArray:
        """:math:`d_{ij}` of eq. 8 [m], as the barrier defines it (its control point)."""
        return self.h + self.ds


class Barrier(Protocol):
    """What the safety filter needs of a barrier: rows in the joint accelerations."""

    name: str

    def rows(self, kin: RobotKinematics, human: HumanState) -> BarrierRows:
        """The rows for the robot state ``kin`` and a valid, finite human state."""
        ...


class CapsuleBarrier:
    """One barrier row per barrier link of a robot, against the capsules of the human.

    The base of :class:`PaperBarrier` and :class:`ExponentialBarrier` (which choose the
    formulation); not used on its own.

    Parameters
    ----------
    robot : RobotModel
        The arm and its capsules (the rows are for the capsules with ``barrier = true``).
    skeleton : Skeleton
        The human model.
    ds : float
        Safety margin :math:`D_s` [m] of eq. 9.
    control_point : {"midpoint", "closest"}
        The link's midpoint (paper, eq. 8) or the point of its axis closest to the human.
    """

    name = "capsules"

    def __init__(
        self, robot: RobotModel, skeleton: Skeleton, ds: float, control_point: str = "closest"
    ) -> None:
        if control_point not in ("midpoint", "closest"):
            raise ValueError(f"control_point must be 'midpoint' or 'closest', not {control_point}")
        self.robot = robot
        self.skeleton = skeleton
        self.ds = float(ds)
        self.control_point = control_point
        self.links = np.flatnonzero(robot.capsules.barrier).astype(np.int64)
        self.links.flags.writeable = False
        self.row_names = tuple(f"barrier:{robot.capsules.names[i]}" for i in self.links)
        self._closest = control_point == "closest"
        self._r_robot = robot.capsules.radius
        # capsule tables of 1, 2, ... stacked people: (proximal, distal, radius)
        self._people: dict[int, tuple[IntArray, IntArray, FloatArray]] = {}

    #: the formulation (set by the subclasses): the paper's barrier, or the exponential one
    paper: bool
    params: _kernels.BarrierParams

    def capsule_tables(self, n_joints: int) -> tuple[IntArray, IntArray, FloatArray]:
        """Proximal and distal joint and radius of every capsule of a state with ``n_joints``
        joints (``P`` people stacked: capsule ``12 p + c`` is capsule ``c`` of person ``p``)."""
        tables = self._people.get(n_joints)
        if tables is None:
            sk = self.skeleton
            J = sk.n_joints
            P, rem = divmod(n_joints, J)
            if rem or P < 1:
                raise GeometryError(
                    f"a human state for this skeleton has a multiple of {J} joints (one block "
                    f"per person), got {n_joints}"
                )
            off = (np.arange(P, dtype=np.int64) * J)[:, None]
            tables = (
                (sk.capsule_proximal[None, :] + off).ravel(),
                (sk.capsule_distal[None, :] + off).ravel(),
                np.tile(sk.capsule_radius, P),
            )
            self._people[n_joints] = tables
        return tables

    def empty(self, nv: int) -> BarrierRows:
        """No rows (no human capsule known)."""
        z = np.zeros(0)
        zi = np.zeros(0, dtype=np.int64)
        z3 = np.zeros((0, 3))
        return BarrierRows(
            zi, np.zeros((0, nv)), z, z, z, z, zi, z3, z3, np.zeros(0, bool), 0, self.ds, ()
        )

    def rows(self, kin: RobotKinematics, human: HumanState) -> BarrierRows:
        """Rows for the robot state ``kin`` and a valid, finite human state (one person, or
        several stacked; see the module docstring).

        Raises
        ------
        GeometryError
            When a robot capsule or a valid human capsule has non-finite coordinates.
        """
        links = self.links
        n, nv = links.shape[0], kin.qd.shape[0]
        prox, dist, r_human = self.capsule_tables(human.positions.shape[0])
        r_human = inflated_radii(r_human, prox, dist, human)
        empty = np.empty
        A, upper = empty((n, nv)), empty(n)
        h, hd, barrier = empty(n), empty(n), empty(n)
        human_capsule = empty(n, dtype=np.int64)
        control_point, human_point = empty((n, 3)), empty((n, 3))
        violated = empty(n, dtype=bool)
        status = _kernels.barrier_rows_kernel(
            kin.capsule_a,
            kin.capsule_b,
            links,
            self._r_robot,
            kin.link_origin,
            kin.link_omega,
            kin.link_drift_origin,
            kin.link_drift_alpha,
            kin.link_jacobian,
            kin.qd,
            human.positions,
            human.velocities,
            human.accelerations,
            human.omega,
            human.alpha,
            human.joint_valid,
            prox,
            dist,
            r_human,
            self._closest,
            self.paper,
            self.params,
            A,
            upper,
            h,
            hd,
            barrier,
            human_capsule,
            control_point,
            human_point,
            violated,
        )
        if status >= 0:
            # positional: links, A, upper, h, hd, barrier, human_capsule, control_point,
            # human_point, violated, n_violated, ds, names
            return BarrierRows(
                links, A, upper, h, hd, barrier, human_capsule, control_point, human_point,
                violated, status, self.ds, self.row_names,
            )  # fmt: skip
        if status == _kernels.ROWS_NO_HUMAN:
            return self.empty(nv)
        raise GeometryError("barrier rows: non-finite robot or human capsule coordinates")


class PaperBarrier(CapsuleBarrier):
    """The paper's barrier (eqs. 10-16): :math:`\\dot B_i \\le \\gamma / B_i`.

    Parameters
    ----------
    robot, skeleton, ds, control_point
        As :class:`CapsuleBarrier`.
    gamma : float
        Growth rate of eq. 11 [1/s].
    a_e, b_e : float
        Shape parameters of eq. 10 [-, s^2/m^2].
    """

    name = "paper"

    def __init__(
        self,
        robot: RobotModel,
        skeleton: Skeleton,
        ds: float,
        gamma: float,
        a_e: float,
        b_e: float,
        control_point: str = "midpoint",
    ) -> None:
        super().__init__(robot, skeleton, ds, control_point)
        self.paper = True
        nan = float("nan")
        self.params = _kernels.BarrierParams(
            self.ds, float(gamma), float(a_e), float(b_e), nan, nan
        )


class ExponentialBarrier(CapsuleBarrier):
    """The exponential (higher-order) barrier :math:`\\ddot h + k_1\\dot h + k_0 h \\ge 0`.

    Parameters
    ----------
    robot, skeleton, ds, control_point
        As :class:`CapsuleBarrier`.
    k0, k1 : float
        Gains [1/s^2, 1/s].
    """

    name = "exponential"

    def __init__(
        self,
        robot: RobotModel,
        skeleton: Skeleton,
        ds: float,
        k0: float,
        k1: float,
        control_point: str = "closest",
    ) -> None:
        super().__init__(robot, skeleton, ds, control_point)
        self.paper = False
        nan = float("nan")
        self.params = _kernels.BarrierParams(self.ds, nan, nan, nan, float(k0), float(k1))


def barrier_from_settings(
    robot: RobotModel, skeleton: Skeleton, settings: ControllerSettings
) -> PaperBarrier | ExponentialBarrier:
    """The barrier a :class:`~hrcsafe.settings.ControllerSettings` names (``barrier``,
    ``control_point``, ``ds`` and the formulation's parameters)."""
    s = settings
    if s.barrier == "paper":
        return PaperBarrier(robot, skeleton, s.ds, s.gamma, s.a_e, s.b_e, s.control_point)
    return ExponentialBarrier(robot, skeleton, s.ds, s.k0, s.k1, s.control_point)
