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

Two barriers turn this into one linear row in the joint accelerations (eq. 14 with eq. 7,
:math:`\\ddot x_{c,i} = J_{p,i}\\ddot q + \\dot J_{p,i}\\dot q`):

``paper``
    :math:`B_i = -\\ln\\frac{h}{1+h} + a_E\\frac{b_E \\dot h^2}{1 + b_E\\dot h^2}` (eq. 10) and
    :math:`a_{Bi}\\,\\ddot x_{c,i} \\le \\gamma / B_i - b_{Bi}` (eqs. 11-13).
``hocbf``
    :math:`\\ddot h + k_1\\dot h + k_0 h \\ge 0`: an exponential (higher-order) barrier.

The derivations are in ``docs/derivations.md``.  The functions of this module are vectorised
over links in NumPy; :meth:`BarrierBuilder.rows`, which runs every control cycle, computes the
same formulas for all links in one compiled kernel
(:func:`hrcsafe.control._kernels.barrier_rows_kernel`).

Several people: a :class:`~hrcsafe.human.state.HumanState` may stack the joints of ``P`` people
(``P * J`` joints, each person's in skeleton order).  Eq. 8 then takes the closest capsule over
everybody's capsules (capsule index ``12 p + c`` for capsule ``c`` of person ``p``), and there is
still one row per link.
"""

from __future__ import annotations

from typing import NamedTuple, NoReturn

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control import _kernels as kernels
from hrcsafe.errors import GeometryError
from hrcsafe.geometry.capsules import capsule_pair_distances, closest_point_on_segment
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotKinematics, RobotModel
from hrcsafe.settings import ControllerSettings
from hrcsafe.tracking.closest_point import point_motion

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


class BarrierGeometry(NamedTuple):
    """The constraint function of eq. 9 and its derivatives' ingredients, per link.

    Attributes
    ----------
    h : FloatArray, shape (n,)
        :math:`h_i = d_{ij} - D_s` [m].
    hd : FloatArray, shape (n,)
        :math:`\\dot h_i` [m/s].
    normal : FloatArray, shape (n, 3)
        :math:`n = r/\\|r\\|`, from the human point to the control point.
    curvature : FloatArray, shape (n,)
        :math:`(\\|\\dot r\\|^2 - \\dot h^2)/\\|r\\|` [m/s^2], the part of :math:`\\ddot h` that
        does not depend on accelerations.
    human_acc_n : FloatArray, shape (n,)
        :math:`n^T\\ddot x_h` [m/s^2].
    """

    h: FloatArray
    hd: FloatArray
    normal: FloatArray
    curvature: FloatArray
    human_acc_n: FloatArray


def barrier_geometry(
    x_c: FloatArray,
    v_c: FloatArray,
    x_h: FloatArray,
    v_h: FloatArray,
    a_h: FloatArray,
    radius_sum: FloatArray,
    ds: float,
) -> BarrierGeometry:
    """:math:`h, \\dot h` and the drift parts of :math:`\\ddot h` for point pairs ``(n, 3)``.

    Parameters
    ----------
    x_c, v_c : FloatArray, shape (n, 3)
        Control points [m] and their velocities [m/s].
    x_h, v_h, a_h : FloatArray, shape (n, 3)
        Human axis points [m], velocities [m/s] and accelerations [m/s^2].
    radius_sum : FloatArray, shape (n,)
        :math:`r_{c,i} + r_{h,j}` [m].
    ds : float
        :math:`D_s` [m].
    """
    r = x_c - x_h
    dist = np.sqrt(np.einsum("ij,ij->i", r, r))
    dist = np.maximum(dist, 1e-9)
    n = r / dist[:, None]
    rd = v_c - v_h
    hd = np.einsum("ij,ij->i", n, rd)
    curv = (np.einsum("ij,ij->i", rd, rd) - hd * hd) / dist
    return BarrierGeometry(
        h=dist - radius_sum - ds,
        hd=hd,
        normal=n,
        curvature=curv,
        human_acc_n=np.einsum("ij,ij->i", n, a_h),
    )


def paper_barrier(h: FloatArray, hd: FloatArray, a_e: float, b_e: float) -> FloatArray:
    """The barrier of eq. 10 (``nan`` where ``h <= 0``, outside its domain).

    .. math::
       B = -\\ln\\left(\\frac{h}{1+h}\\right) + a_E\\frac{b_E\\dot h^2}{1+b_E\\dot h^2}
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        hh = np.where(h > 0, h, np.nan)
        return -np.log(hh / (1.0 + hh)) + a_e * b_e * hd * hd / (1.0 + b_e * hd * hd)


def paper_cartesian_terms(
    g: BarrierGeometry, a_e: float, b_e: float
) -> tuple[FloatArray, FloatArray]:
    """:math:`a_{Bi}` (eq. 12) and :math:`b_{Bi}` (eq. 13) so that
    :math:`\\dot B_i = a_{Bi}\\,\\ddot x_{c,i} + b_{Bi}`.

    .. math::
       a_{Bi} = \\frac{2 a_E b_E \\dot h}{(1+b_E\\dot h^2)^2}\\, n^T, \\qquad
       b_{Bi} = -\\frac{\\dot h}{h(1+h)} + \\frac{2 a_E b_E \\dot h}{(1+b_E\\dot h^2)^2}
       \\left(-n^T\\ddot x_h + \\frac{\\|\\dot r\\|^2 - \\dot h^2}{\\|r\\|}\\right)

    Returns ``(a_B (n, 3), b_B (n,))``; ``nan`` rows where ``h <= 0``.
    """
    h, hd = g.h, g.hd
    dB_dhd = 2.0 * a_e * b_e * hd / (1.0 + b_e * hd * hd) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        hh = np.where(h > 0, h, np.nan)
        dB_dh = -1.0 / (hh * (1.0 + hh))
    a_b = dB_dhd[:, None] * g.normal
    b_b = dB_dh * hd + dB_dhd * (g.curvature - g.human_acc_n)
    return a_b, b_b


def hocbf_cartesian_terms(
    g: BarrierGeometry, k0: float, k1: float
) -> tuple[FloatArray, FloatArray]:
    """``(c, e)`` with :math:`\\ddot h + k_1\\dot h + k_0 h = c\\,\\ddot x_{c,i} + e`.

    .. math:: c = n^T, \\qquad e = -n^T\\ddot x_h + \\frac{\\|\\dot r\\|^2-\\dot h^2}{\\|r\\|}
              + k_1\\dot h + k_0 h
    """
    e = g.curvature - g.human_acc_n + k1 * g.hd + k0 * g.h
    return g.normal, e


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
    distance : FloatArray, shape (n,)
        :math:`d_{ij}` of eq. 8 [m], as the controller defines it (its control point).
    h, hd : FloatArray, shape (n,)
        Eq. 9 and its rate [m, m/s].
    barrier : FloatArray, shape (n,)
        :math:`B_i` of eq. 10 (paper barrier; ``nan`` for ``hocbf``).
    human_capsule : IntArray, shape (n,)
        Index of the closest human capsule (eq. 8).
    control_point, human_point : FloatArray, shape (n, 3)
        :math:`x_{c,i}` and :math:`x_h` [m].
    violated : BoolArray, shape (n,)
        Rows that cannot be formed (paper barrier with :math:`h_i \\le 0`): the QP is then
        infeasible by definition (the paper's barrier cannot recover a violation).
    """

    links: IntArray
    A: FloatArray
    upper: FloatArray
    distance: FloatArray
    h: FloatArray
    hd: FloatArray
    barrier: FloatArray
    human_capsule: IntArray
    control_point: FloatArray
    human_point: FloatArray
    violated: BoolArray

    @property
    def n(self) -> int:
        return int(self.A.shape[0])


class BarrierBuilder:
    """Builds the barrier rows of all links for a robot, a skeleton and controller settings."""

    def __init__(self, robot: RobotModel, skeleton: Skeleton, settings: ControllerSettings) -> None:
        self.robot = robot
        self.skeleton = skeleton
        self.settings = settings
        self.links = np.flatnonzero(robot.capsules.barrier).astype(np.int64)
        self.links.flags.writeable = False
        self._r_robot = robot.capsules.radius
        self._r_human = skeleton.capsule_radius
        self._prox = skeleton.capsule_proximal
        self._dist = skeleton.capsule_distal
        self._closest = settings.control_point == "closest"
        self._point_code = kernels.CLOSEST if self._closest else kernels.MIDPOINT
        self._barrier_code = kernels.HOCBF if settings.barrier == "hocbf" else kernels.PAPER
        params = np.empty(kernels.N_PARAMS)
        params[kernels.P_DS] = settings.ds
        params[kernels.P_A_E] = settings.a_e
        params[kernels.P_B_E] = settings.b_e
        params[kernels.P_GAMMA] = settings.gamma
        params[kernels.P_K0] = settings.k0
        params[kernels.P_K1] = settings.k1
        self._params = params
        # capsule tables of 1, 2, ... stacked people: (proximal, distal, radius)
        self._people: dict[int, tuple[IntArray, IntArray, FloatArray]] = {}

    def capsule_tables(self, n_joints: int) -> tuple[IntArray, IntArray, FloatArray]:
        """Proximal and distal joint and radius of every capsule of a state with ``n_joints``
        joints (``P`` people stacked: capsule ``12 p + c`` is capsule ``c`` of person ``p``)."""
        tables = self._people.get(n_joints)
        if tables is None:
            J = self.skeleton.n_joints
            P, rem = divmod(n_joints, J)
            if rem or P < 1:
                raise GeometryError(
                    f"a human state for this skeleton has a multiple of {J} joints (one block "
                    f"per person), got {n_joints}"
                )
            off = (np.arange(P, dtype=np.int64) * J)[:, None]
            tables = (
                (self._prox[None, :] + off).ravel(),
                (self._dist[None, :] + off).ravel(),
                np.tile(self._r_human, P),
            )
            self._people[n_joints] = tables
        return tables

    def empty(self, nv: int) -> BarrierRows:
        """No rows (no human capsule known)."""
        z = np.zeros(0)
        zi = np.zeros(0, dtype=np.int64)
        return BarrierRows(
            zi,
            np.zeros((0, nv)),
            z,
            z,
            z,
            z,
            z,
            zi,
            np.zeros((0, 3)),
            np.zeros((0, 3)),
            np.zeros(0, dtype=bool),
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
        nb_links = links.shape[0]
        nv = kin.qd.shape[0]
        prox, dist, r_human = self.capsule_tables(human.positions.shape[0])
        empty = np.empty
        # positional: links, A, upper, distance, h, hd, barrier, human_capsule, control_point,
        # human_point, violated
        rows = BarrierRows(
            links,
            empty((nb_links, nv)),
            empty(nb_links),
            empty(nb_links),
            empty(nb_links),
            empty(nb_links),
            empty(nb_links),
            empty(nb_links, dtype=np.int64),
            empty((nb_links, 3)),
            empty((nb_links, 3)),
            empty(nb_links, dtype=bool),
        )
        status = kernels.barrier_rows_kernel(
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
            self._point_code,
            self._barrier_code,
            self._params,
            rows.A,
            rows.upper,
            rows.distance,
            rows.h,
            rows.hd,
            rows.barrier,
            rows.human_capsule,
            rows.control_point,
            rows.human_point,
            rows.violated,
        )
        if status == kernels.ROWS_OK:
            return rows
        if status == kernels.ROWS_NO_HUMAN:
            return self.empty(nv)
        self._raise_non_finite(kin, human, prox, dist, r_human)

    def _raise_non_finite(
        self,
        kin: RobotKinematics,
        human: HumanState,
        prox: IntArray,
        dist: IntArray,
        r_human: FloatArray,
    ) -> NoReturn:
        """Raise the :class:`GeometryError` of the capsule functions for non-finite input."""
        links = self.links
        ra, rb = kin.capsule_a[links], kin.capsule_b[links]
        hvalid = human.joint_valid[prox] & human.joint_valid[dist]
        ha, hb = human.positions[prox], human.positions[dist]
        if self._closest:
            capsule_pair_distances(ra, rb, self._r_robot[links], ha, hb, r_human, hvalid)
        else:
            off = ~hvalid[:, None]
            closest_point_on_segment(
                (0.5 * (ra + rb))[:, None, :],
                np.where(off, 0.0, ha)[None],
                np.where(off, 0.0, hb)[None],
            )
        raise GeometryError("barrier rows: non-finite robot or human capsule coordinates")


def reference_rows(builder: BarrierBuilder, kin: RobotKinematics, human: HumanState) -> BarrierRows:
    """:meth:`BarrierBuilder.rows` in plain NumPy (the implementation before the kernel).

    Kept as the executable reference of the kernel's formulas (tests compare the two); one
    person only.
    """
    s = builder.settings
    sk = builder.skeleton
    links = builder.links
    ra, rb = kin.capsule_a[links], kin.capsule_b[links]
    rr = builder._r_robot[links]
    ha, hb = sk.capsule_endpoints(human.positions)
    hvalid = sk.capsule_valid(human.joint_valid)
    if not hvalid.any():
        return builder.empty(kin.qd.shape[0])
    k = np.arange(len(links))
    if s.control_point == "closest":
        pairs = capsule_pair_distances(ra, rb, rr, ha, hb, builder._r_human, hvalid)
        j = np.argmin(pairs.distance, axis=1)
        x_c = pairs.p_robot[k, j]
        x_h = pairs.p_human[k, j]
    else:
        x_mid = 0.5 * (ra + rb)
        off = ~hvalid[:, None]
        ps = closest_point_on_segment(
            x_mid[:, None, :], np.where(off, 0.0, ha)[None], np.where(off, 0.0, hb)[None]
        )
        d = ps.distance - rr[:, None] - builder._r_human[None, :]
        d = np.where(hvalid[None, :], d, np.inf)
        j = np.argmin(d, axis=1)
        x_c = x_mid
        x_h = ps.point[k, j]
    prox, dist_j = builder._prox[j], builder._dist[j]
    v_h, a_h = point_motion(
        x_h,
        human.positions[prox],
        human.velocities[prox],
        human.accelerations[prox],
        human.omega[dist_j],
        human.alpha[dist_j],
    )
    pts = kin.link_origin.copy()
    pts[links] = x_c
    J = kin.point_jacobians(pts)[links]
    v_c = np.einsum("kij,j->ki", J, kin.qd)
    drift = kin.point_drifts(pts)[links]
    g = barrier_geometry(x_c, v_c, x_h, v_h, a_h, rr + builder._r_human[j], s.ds)
    Jn = np.einsum("ki,kij->kj", g.normal, J)
    drift_n = np.einsum("ki,ki->k", g.normal, drift)
    if s.barrier == "hocbf":
        _, e = hocbf_cartesian_terms(g, s.k0, s.k1)
        A = -Jn
        upper = drift_n + e
        B = np.full(len(links), np.nan)
        violated = np.zeros(len(links), dtype=bool)
    else:
        a_b, b_b = paper_cartesian_terms(g, s.a_e, s.b_e)
        B = paper_barrier(g.h, g.hd, s.a_e, s.b_e)
        dB_dhd = np.einsum("ki,ki->k", a_b, g.normal)
        A = dB_dhd[:, None] * Jn
        upper = s.gamma / B - b_b - dB_dhd * drift_n
        violated = ~np.isfinite(upper)
        upper = np.where(violated, -np.inf, upper)
    return BarrierRows(
        links=links,
        A=A,
        upper=upper,
        distance=g.h + s.ds,
        h=g.h,
        hd=g.hd,
        barrier=B,
        human_capsule=j.astype(np.int64),
        control_point=x_c,
        human_point=x_h,
        violated=violated,
    )
