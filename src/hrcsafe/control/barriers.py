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
    :math:`\\ddot h + k_1\\dot h + k_0 h \\ge 0`: an exponential (higher-order) barrier, on
    the true capsule distance (its closest points slide).
:class:`SeparationBarrier`
    the approach speed of each link toward its closest body part, bounded by what the arm can
    shed before a person approaching at up to 2 m/s closes the gap (ISO/TS 15066's protective
    separation distance per link and body part, inside the QP).

Any object with a ``rows(kin, human)`` method returning :class:`BarrierRows` (rows
:math:`A\\ddot q \\le u`: pink's and mink's :math:`G x \\le h`) is a barrier
(:class:`Barrier`).  The derivations are in ``docs/derivations.md``; the formulas are
implemented once, in compiled kernels (:mod:`hrcsafe.control._kernels`); their NumPy reference
forms and finite-difference checks are in ``tests/control``.

Several people: a :class:`~hrcsafe.human.state.HumanState` may stack the joints of ``P`` people
(``P * J`` joints, each person's in skeleton order).  Eq. 8 then takes the closest capsule over
everybody's capsules (capsule index ``12 p + c`` for capsule ``c`` of person ``p``), and there is
still one row per link.

Body parts (``parts = True``, the default preset): one row per link toward its closest capsule
(eq. 8) is blind to every other body part, so a link that moves away from the torso may move
into the hand beside it.  With ``parts`` each link also gets a row toward the closest capsule of
every other body part (:data:`BODY_PARTS`, per person) within :data:`PART_ROW_RANGE` of its
margin; the rows of the closest capsules come first, one per link, in link order.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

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
        :math:`B_i` of eq. 10 (paper barrier), the largest approach speed :math:`u_{max}`
        [m/s] (separation rows; ``nan`` for the exponential barrier).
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
        A name per row (``"barrier:wrist_2"``, ``"separation:wrist_2"``).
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


#: The body parts of ``parts`` rows (capsule names of the skeleton).
BODY_PARTS: dict[str, tuple[str, ...]] = {
    "trunk": ("head", "torso"),
    "left_arm": ("l_upper_arm", "l_forearm", "l_hand"),
    "right_arm": ("r_upper_arm", "r_forearm", "r_hand"),
    "legs": ("l_thigh", "l_shank", "r_thigh", "r_shank"),
}
#: A body part's row is kept when its :math:`h` is at most this [m] (farther, no row it could
#: give binds before the part comes closer).
PART_ROW_RANGE = 0.3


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
    sliding : bool
        Differentiate the true distance, whose closest points slide along the axes as the
        bodies move (``docs/derivations.md`` section 2b), or hold the pair fixed on its
        bodies (the paper's eq. 14 with eq. 22).
    horizon : float
        With ``sliding``, a closest point at the end of an axis that starts sliding within
        ``horizon`` [s] counts as sliding (the optimizer period); ``>= 0``.
    parts : bool
        Also a row per link toward each other body part within reach (module docstring).
    """

    name = "capsules"

    def __init__(
        self,
        robot: RobotModel,
        skeleton: Skeleton,
        ds: float,
        control_point: str = "closest",
        sliding: bool = True,
        horizon: float = 0.002,
        parts: bool = False,
    ) -> None:
        if control_point not in ("midpoint", "closest"):
            raise ValueError(f"control_point must be 'midpoint' or 'closest', not {control_point}")
        if not (np.isfinite(horizon) and horizon >= 0.0):
            raise ValueError(f"horizon must be a finite time >= 0 [s], not {horizon}")
        self.sliding = bool(sliding)
        self.horizon = float(horizon)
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
        names = skeleton.capsule_names
        self._parts_cache: dict[int, dict[tuple[int, int], Any]] = {}
        self._part_of_cache: dict[int, IntArray] = {}
        self._part_of = np.zeros(0, dtype=np.int64)
        self.parts: tuple[tuple[str, IntArray], ...] = ()
        if parts:
            self.parts = tuple(
                (part, np.array([names.index(c) for c in caps], dtype=np.int64))
                for part, caps in BODY_PARTS.items()
                if all(c in names for c in caps)
            )

    #: the formulation (set by the subclasses): ``_kernels.FORM_*``
    formulation: int
    params: _kernels.BarrierParams

    def capsule_tables(self, n_joints: int) -> tuple[IntArray, IntArray, FloatArray]:
        """Proximal and distal joint and radius of every capsule of a state with ``n_joints``
        joints (``P`` people stacked: capsule ``12 p + c`` is capsule ``c`` of person ``p``)."""
        tables = self._people.get(n_joints)
        if tables is None:
            tables = self._people[n_joints] = self.skeleton.stacked_capsules(n_joints)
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
        several stacked; with ``parts`` also the body parts' rows; see the module docstring).

        Raises
        ------
        GeometryError
            When a robot capsule or a valid human capsule has non-finite coordinates.
        """
        prox, dist, r_human = self.capsule_tables(human.positions.shape[0])
        r_human = inflated_radii(r_human, prox, dist, human)
        base = self._kernel_rows(kin, human, prox, dist, r_human, self.row_names)
        # every other part is at least as far from a link as its closest capsule
        if not self.parts or not base.n or float(base.h.min()) > PART_ROW_RANGE:
            return base
        picked = []
        tables = self._part_tables(prox, dist)
        # the body part (and person) of each link's closest capsule: its part has its row
        closest_part = self._part_of[base.human_capsule]
        for (person, k), (g, g_prox, g_dist, names) in tables.items():
            rows = self._kernel_rows(kin, human, g_prox, g_dist, r_human[g], names)
            if not rows.n:
                continue
            keep = np.flatnonzero(
                (rows.h <= PART_ROW_RANGE) & (closest_part != person * len(self.parts) + k)
            )
            if keep.size:
                picked.append((rows, keep, g))
        return _with_part_rows(base, picked) if picked else base

    def _part_tables(
        self, prox: IntArray, dist: IntArray
    ) -> dict[tuple[int, int], tuple[IntArray, IntArray, IntArray, tuple[str, ...]]]:
        """Per (person, part): its capsules, their proximal and distal joints and the row
        names (computed once per number of people); and ``_part_of``, each capsule's
        ``person * n_parts + part`` (-1: in no part)."""
        n_caps = self.skeleton.n_capsules
        people = prox.shape[0] // n_caps
        tables = self._parts_cache.get(people)
        if tables is None:
            tables = {}
            part_of = np.full(people * n_caps, -1, dtype=np.int64)
            for person in range(people):
                for k, (part, caps) in enumerate(self.parts):
                    g = caps + person * n_caps
                    part_of[g] = person * len(self.parts) + k
                    names = tuple(f"{nm}:{part}" for nm in self.row_names)
                    tables[(person, k)] = (g, prox[g].copy(), dist[g].copy(), names)
            self._parts_cache[people] = tables
            self._part_of_cache[people] = part_of
        self._part_of = self._part_of_cache[people]
        return tables

    def _kernel_rows(
        self,
        kin: RobotKinematics,
        human: HumanState,
        prox: IntArray,
        dist: IntArray,
        r_human: FloatArray,
        names: tuple[str, ...],
    ) -> BarrierRows:
        """One row per link toward its closest capsule among ``prox``, ``dist``, ``r_human``
        (the kernel)."""
        links = self.links
        n, nv = links.shape[0], kin.qd.shape[0]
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
            self.formulation,
            self.sliding,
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
                violated, status, self.ds, names,
            )  # fmt: skip
        if status == _kernels.ROWS_NO_HUMAN:
            return self.empty(nv)
        raise GeometryError("barrier rows: non-finite robot or human capsule coordinates")


def _with_part_rows(
    base: BarrierRows, picked: list[tuple[BarrierRows, IntArray, IntArray]]
) -> BarrierRows:
    """``base``'s rows, then the rows ``keep`` of each body part's ``rows``, their human
    capsules mapped through the part's ``capsules`` (``picked``: ``(rows, keep, capsules)``)."""

    def cat(field: str) -> Any:
        return np.concatenate(
            [getattr(base, field)] + [getattr(r, field)[keep] for r, keep, _ in picked]
        )

    violated = cat("violated")
    human_capsule = np.concatenate(
        [base.human_capsule] + [g[r.human_capsule[keep]] for r, keep, g in picked]
    )
    return BarrierRows(
        cat("links"),
        cat("A"),
        cat("upper"),
        cat("h"),
        cat("hd"),
        cat("barrier"),
        human_capsule,
        cat("control_point"),
        cat("human_point"),
        violated,
        int(violated.sum()),
        base.ds,
        base.names + tuple(r.names[i] for r, keep, _ in picked for i in keep),
    )


class PaperBarrier(CapsuleBarrier):
    """The paper's barrier (eqs. 10-16): :math:`\\dot B_i \\le \\gamma / B_i`.

    Parameters
    ----------
    robot, skeleton, ds, control_point, sliding, horizon
        As :class:`CapsuleBarrier` (``sliding`` off by default: the paper holds the pair fixed).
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
        sliding: bool = False,
        horizon: float = 0.002,
    ) -> None:
        super().__init__(robot, skeleton, ds, control_point, sliding, horizon)
        self.formulation = _kernels.FORM_PAPER
        self.params = _kernels.BarrierParams(
            self.ds, gamma=float(gamma), a_e=float(a_e), b_e=float(b_e), horizon=self.horizon
        )


class ExponentialBarrier(CapsuleBarrier):
    """The exponential (higher-order) barrier :math:`\\ddot h + k_1\\dot h + k_0 h \\ge 0`.

    Parameters
    ----------
    robot, skeleton, ds, control_point, sliding, horizon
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
        sliding: bool = True,
        horizon: float = 0.002,
        parts: bool = False,
    ) -> None:
        super().__init__(robot, skeleton, ds, control_point, sliding, horizon, parts)
        self.formulation = _kernels.FORM_EXPONENTIAL
        self.params = _kernels.BarrierParams(
            self.ds, k0=float(k0), k1=float(k1), horizon=self.horizon
        )


class SeparationBarrier(CapsuleBarrier):
    r"""Speed and separation inside the barrier (``docs/derivations.md`` section 2c): one row
    per link that keeps the link's approach speed toward its closest body part within what the
    arm can shed before the gap closes, with the person approaching at up to ``human_speed``.

    The row is ISO/TS 15066's protective separation distance per link and body part, in the
    QP: after one optimizer step the approach speed :math:`u'` of the link's closest point must
    satisfy :math:`u'T_r + u'^2/(2a) + v u'/a \le g`, solved for :math:`u'`, with the gap
    :math:`g = d - D_s - v(T_r + \Delta t) - \Delta t\,u` and :math:`v` the larger of the
    bound and the body part's measured approach speed.  At :math:`g \le 0` the link may not
    approach at all: a person who reaches the robot finds it still or moving away.

    Parameters
    ----------
    robot, skeleton, ds, control_point, sliding, horizon
        As :class:`CapsuleBarrier`.
    human_speed : float
        Approach speed bound :math:`v_H` of any body part [m/s] (ISO 13855: 2.0).
    reaction_time : float
        :math:`T_r` [s]: how old the tracked position may be plus the command's delay (the
        person moves at :math:`v_H` meanwhile).
    deceleration : float
        Largest deceleration of a link's approach the rows rely on [m/s^2].
    step : float
        :math:`\Delta t` [s]: the optimizer period.
    joint_deceleration : float
        The joint deceleration [rad/s^2] the rows may ask of every joint: a link's approach
        decelerates at :math:`a = \min(\text{deceleration}, \text{joint_deceleration}\,
        \|n^TJ_p\|_1)`, what the joints can give along the normal.
    """

    name = "separation"

    def __init__(
        self,
        robot: RobotModel,
        skeleton: Skeleton,
        ds: float,
        human_speed: float,
        reaction_time: float,
        deceleration: float,
        step: float,
        joint_deceleration: float,
        control_point: str = "closest",
        sliding: bool = True,
        horizon: float = 0.002,
        parts: bool = False,
    ) -> None:
        for name, value, lo in (
            ("human_speed", human_speed, 0.0),
            ("reaction_time", reaction_time, 0.0),
            ("step", step, 0.0),
            ("joint_deceleration", joint_deceleration, 0.0),
        ):
            if not (np.isfinite(value) and value >= lo):
                raise ValueError(f"{name} must be a finite number >= {lo}, not {value}")
        if not (np.isfinite(deceleration) and deceleration > 0.0):
            raise ValueError(
                f"deceleration must be a finite number > 0 [m/s^2], not {deceleration}"
            )
        super().__init__(robot, skeleton, ds, control_point, sliding, horizon, parts)
        self.formulation = _kernels.FORM_SEPARATION
        self.row_names = tuple(f"separation:{robot.capsules.names[i]}" for i in self.links)
        self.params = _kernels.BarrierParams(
            self.ds,
            horizon=self.horizon,
            human_speed=float(human_speed),
            reaction_time=float(reaction_time),
            deceleration=float(deceleration),
            step=float(step),
            joint_deceleration=float(joint_deceleration),
        )


#: Share of the joint acceleration bound the separation rows may ask for (the rest is left to
#: the other rows and the task).
SEPARATION_JOINT_SHARE = 0.5


def barriers_from_settings(
    robot: RobotModel, skeleton: Skeleton, settings: ControllerSettings
) -> list[CapsuleBarrier]:
    """The barriers a :class:`~hrcsafe.settings.ControllerSettings` names: the barrier of
    :func:`barrier_from_settings`, and with ``separation`` the :class:`SeparationBarrier`."""
    out: list[CapsuleBarrier] = [barrier_from_settings(robot, skeleton, settings)]
    if settings.separation:
        out.append(separation_from_settings(robot, skeleton, settings))
    return out


def separation_from_settings(
    robot: RobotModel, skeleton: Skeleton, settings: ControllerSettings
) -> SeparationBarrier:
    """The :class:`SeparationBarrier` of a :class:`~hrcsafe.settings.ControllerSettings`
    (``human_speed``, ``reaction_time``, ``approach_deceleration``, ``ds``, the optimizer
    step; also the rows of the graded fallback)."""
    s = settings
    return SeparationBarrier(
        robot,
        skeleton,
        s.ds,
        s.human_speed,
        s.reaction_time,
        s.approach_deceleration,
        s.qp_dt,
        SEPARATION_JOINT_SHARE * s.alpha,
        s.control_point,
        horizon=s.qp_dt,
        parts=s.body_parts,
    )


def barrier_from_settings(
    robot: RobotModel, skeleton: Skeleton, settings: ControllerSettings
) -> PaperBarrier | ExponentialBarrier:
    """The barrier a :class:`~hrcsafe.settings.ControllerSettings` names (``barrier``,
    ``control_point``, ``ds`` and the formulation's parameters)."""
    s = settings
    if s.barrier == "paper":
        return PaperBarrier(robot, skeleton, s.ds, s.gamma, s.a_e, s.b_e, s.control_point)
    return ExponentialBarrier(
        robot, skeleton, s.ds, s.k0, s.k1, s.control_point, parts=s.body_parts
    )
