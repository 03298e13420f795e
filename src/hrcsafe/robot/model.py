"""A serial robot arm on Pinocchio with one capsule per link (paper Section 5.1, Fig. 4).

:class:`RobotModel` loads a URDF (by default from ``example-robot-data``) and a capsule file
(``robot/data/<name>.toml``) and computes, for a joint state ``(q, qd)``, everything the safety
controller needs in one :meth:`RobotModel.kinematics` call: the capsules in the world frame, the
motion of the link frames, and the 6-D end-effector Jacobian and drift.  Jacobians and drift terms
of arbitrary points on the links (the control points of eq. 7) follow from those with
:meth:`RobotKinematics.point_jacobians` and :meth:`RobotKinematics.point_drifts`.

Every joint-space quantity has ``nv`` columns; the Jacobian of a point on link ``i`` is zero in
the columns of joints that do not move that link, so its non-zero block is the paper's
:math:`J_{p,i} \\in \\mathbb{R}^{3\\times i}` over :math:`\\Theta_i = (q_1, \\dots, q_i)`.
"""

from __future__ import annotations

import ctypes
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from hrcsafe.config import (
    MAX_SETTINGS_FILE_BYTES,
    Instance,
    Settings,
    Text,
    flag,
    from_table,
    number,
    numbers,
    optional,
    read_limited,
    sequence,
    text,
)
from hrcsafe.errors import ConfigError, RobotModelError, UnreachableTargetError
from hrcsafe.geometry.transforms import RigidTransform, cross, skew
from hrcsafe.robot._kernels import capsules_kernel, kinematics_kernel

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: doubles per joint placement (rotation column-major, then translation) and per motion vector
_SE3_DOUBLES = 12
_MOTION_DOUBLES = 6


@dataclass(frozen=True, eq=False)
class CapsuleSet:
    """The robot's capsules, as read from a capsule file.

    Attributes
    ----------
    names : tuple of str
        Capsule (link) names, base to tip.
    joint_ids : IntArray, shape (n,)
        Pinocchio joint index of each capsule's parent joint.
    a_local, b_local : FloatArray, shape (n, 3)
        Axis end points [m] in the parent joint's frame.
    radius : FloatArray, shape (n,)
        Radii [m].
    barrier : BoolArray, shape (n,)
        Which capsules get a barrier row.
    """

    names: tuple[str, ...]
    joint_ids: NDArray[np.int64]
    a_local: FloatArray
    b_local: FloatArray
    radius: FloatArray
    barrier: BoolArray

    @property
    def n(self) -> int:
        return len(self.names)


class RobotKinematics(NamedTuple):
    """Kinematic quantities of the robot at one joint state (all in the robot base frame).

    Attributes
    ----------
    q, qd : FloatArray, shape (nv,)
        Joint positions [rad] and velocities [rad/s] they were computed for.
    capsule_a, capsule_b : FloatArray, shape (n, 3)
        Capsule axis end points [m].
    link_origin : FloatArray, shape (n, 3)
        Origin [m] of each capsule's parent-joint frame.
    link_omega : FloatArray, shape (n, 3)
        Angular velocity [rad/s] of each capsule's link.
    link_velocity : FloatArray, shape (n, 3)
        Linear velocity [m/s] of each link-frame origin.
    link_drift_origin : FloatArray, shape (n, 3)
        Classical acceleration [m/s^2] of each link origin at zero joint acceleration
        (:math:`\\dot J \\dot q` of the origin).
    link_drift_alpha : FloatArray, shape (n, 3)
        Angular acceleration [rad/s^2] of each link at zero joint acceleration.
    link_jacobian : FloatArray, shape (n, 6, nv)
        Spatial Jacobian of each link (rows: linear velocity at the world origin, angular
        velocity), with the columns of joints that do not move the link set to zero.
    ee_position : FloatArray, shape (3,)
        End-effector position [m].
    ee_rotation : FloatArray, shape (3, 3)
        End-effector orientation.
    ee_jacobian : FloatArray, shape (6, nv)
        End-effector Jacobian (linear; angular), world-aligned at the end effector.
    ee_drift : FloatArray, shape (6,)
        :math:`\\dot J_{rob}\\dot q`: classical linear and angular acceleration at zero
        joint acceleration [m/s^2, rad/s^2].
    """

    q: FloatArray
    qd: FloatArray
    capsule_a: FloatArray
    capsule_b: FloatArray
    link_origin: FloatArray
    link_omega: FloatArray
    link_velocity: FloatArray
    link_drift_origin: FloatArray
    link_drift_alpha: FloatArray
    link_jacobian: FloatArray
    ee_position: FloatArray
    ee_rotation: FloatArray
    ee_jacobian: FloatArray
    ee_drift: FloatArray

    def ee_velocity(self) -> FloatArray:
        """End-effector twist ``(v, ω)`` [m/s, rad/s], shape (6,)."""
        return self.ee_jacobian @ self.qd

    def point_jacobians(self, points: FloatArray) -> FloatArray:
        """Position Jacobians ``(n, 3, nv)`` of one point [m] per capsule, fixed to its link.

        .. math:: J_{p} = J_{lin} - [p]_\\times J_{ang}

        (the linear rows of :attr:`link_jacobian` are the velocity of the point at the world
        origin).
        """
        jl = self.link_jacobian[:, :3, :]
        ja = self.link_jacobian[:, 3:, :]
        return jl - skew(points) @ ja

    def point_velocities(self, points: FloatArray) -> FloatArray:
        """Velocities [m/s] of one point per capsule, ``(n, 3)``."""
        return self.link_velocity + cross(self.link_omega, points - self.link_origin)

    def point_drifts(self, points: FloatArray) -> FloatArray:
        """:math:`\\dot J_{p,i}\\dot\\Theta_i` of one point per capsule, ``(n, 3)`` [m/s^2].

        .. math::
           \\dot J_p \\dot q = a_o + \\alpha \\times r + \\omega \\times (\\omega \\times r),
           \\qquad r = p - o

        with :math:`a_o` the origin's classical acceleration at zero joint acceleration (eq. 7).
        """
        r = points - self.link_origin
        w = self.link_omega
        return self.link_drift_origin + cross(self.link_drift_alpha, r) + cross(w, cross(w, r))


def _chain_bounds(
    model: pin.Model,
    capsules: CapsuleSet,
    chain_mask: NDArray[np.bool_],
    q_lower: FloatArray,
    q_upper: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    r""":attr:`RobotModel.lever_bound` and :attr:`RobotModel.reach_bound`: a point :math:`p`
    of capsule :math:`i` moves at :math:`\lVert \dot p\rVert \le \sum_k |\dot q_k|\, L_{ik}`,
    and lies within :math:`R_i` of the base frame's origin (its radius included).

    A revolute joint :math:`k` moves :math:`p` at :math:`|\dot q_k|` times its distance from
    the joint's axis, at most :math:`\lVert p - o_k\rVert`.  From joint :math:`k`'s frame to
    the capsule's parent joint :math:`J` the chain adds each joint's placement in its parent,
    :math:`t_j` (rotated, not lengthened), a prismatic joint of the chain its travel as well,
    and the capsule its end point :math:`p_{loc}` in :math:`J`'s frame, so

    .. math::

        L_{ik} = \sum_{j \in (k, J]} \big(\lVert t_j\rVert + s_j\big) +
        \max(\lVert a_{loc}\rVert, \lVert b_{loc}\rVert)

    (:math:`s_j = \max(|q_{lo,j}|, |q_{up,j}|)` for a prismatic joint, 0 otherwise) in every
    configuration; a prismatic joint :math:`k` moves every point at :math:`|\dot q_k|`
    (:math:`L_{ik} = 1`).  A bound from the joint placements, not from one pose: the distance
    from the base at ``q = 0`` is not one (the UR5's tool tip comes 0.997 m from its shoulder's
    axis in some poses, 0.93 m from the base at ``q = 0``).  The same sum down to the base,
    plus the capsule's radius, is :math:`R_i` (the first joint's placement in the base frame
    included).
    """
    out = np.zeros(chain_mask.shape)
    reach = np.zeros(capsules.n)
    for i, jid in enumerate(capsules.joint_ids.tolist()):
        ends = np.linalg.norm([capsules.a_local[i], capsules.b_local[i]], axis=1)
        # walk from the capsule's joint toward the base, summing the path below each joint
        path = float(ends.max())
        j = int(jid)
        while j > 0:
            joint = model.joints[j]
            if joint.nv != 1:
                raise RobotModelError(
                    f"joint {model.names[j]!r} ({joint.shortname()}) has {joint.nv} degrees of "
                    "freedom: only arms with 1-DoF revolute or prismatic joints are supported"
                )
            prismatic = joint.shortname().startswith("JointModelP")  # PX, PY, PZ, unaligned
            iv = joint.idx_v
            out[i, iv] = 1.0 if prismatic else path
            path += float(np.linalg.norm(model.jointPlacements[j].translation))
            if prismatic:
                path += float(max(abs(q_lower[iv]), abs(q_upper[iv])))
            j = int(model.parents[j])
        reach[i] = path + float(capsules.radius[i])
    return np.where(chain_mask, out, 0.0), reach


class RobotModel:
    """A serial arm with link capsules.

    Parameters
    ----------
    model : pinocchio.Model
        Kinematic model (fixed base).
    capsules : CapsuleSet
        The link capsules.
    ee_frame : str
        Name of the end-effector frame.
    name : str
        Robot name (for messages and reports).

    Attributes
    ----------
    chain_mask : BoolArray, shape (n, nv)
        The joints that move each capsule (its parent joint's ancestors, itself included).
    lever_bound : FloatArray, shape (n, nv)
        :math:`L_{ik}`: how fast any point of capsule ``i``'s axis can move per unit speed of
        joint ``k``, in any configuration within the position limits [m/rad; 1 for a
        prismatic joint; 0 where the joint does not move the capsule] (:func:`_chain_bounds`).
    reach_bound : FloatArray, shape (n,)
        How far [m] any point of capsule ``i`` (its radius included) can be from the base
        frame's origin, in any configuration within the position limits.
    """

    def __init__(self, model: pin.Model, capsules: CapsuleSet, ee_frame: str, name: str) -> None:
        if not model.existFrame(ee_frame):
            raise RobotModelError(f"robot {name!r} has no frame {ee_frame!r} for the end effector")
        self.model = model
        self.data = model.createData()
        self.capsules = capsules
        self.name = name
        self.ee_frame = ee_frame
        self._ee_id = model.getFrameId(ee_frame)
        self.nv = int(model.nv)
        self.nq = int(model.nq)
        if self.nq != self.nv:
            raise RobotModelError(
                f"robot {name!r} has nq={self.nq} != nv={self.nv}: only arms with 1-DoF revolute "
                "or prismatic joints are supported (lock the other joints in the capsule file)"
            )
        # columns of the joints that move each capsule (ancestors in the kinematic tree)
        mask = np.zeros((capsules.n, self.nv), dtype=bool)
        for k, jid in enumerate(capsules.joint_ids):
            j = int(jid)
            while j > 0:
                iv = model.joints[j].idx_v
                mask[k, iv : iv + model.joints[j].nv] = True
                j = model.parents[j]
        self.chain_mask = mask
        self._a0 = np.zeros(self.nv)
        self.q_lower = np.asarray(model.lowerPositionLimit, dtype=float).copy()
        self.q_upper = np.asarray(model.upperPositionLimit, dtype=float).copy()
        self.qd_limit = np.asarray(model.velocityLimit, dtype=float).copy()
        # the end effector as a point fixed on its parent joint (for the kinematics kernel)
        frame = model.frames[self._ee_id]
        self._ee_joint = int(frame.parentJoint)
        self._ee_rotation_local = np.array(frame.placement.rotation)
        self._ee_translation_local = np.array(frame.placement.translation)
        self._ee_mask = np.zeros(self.nv, dtype=bool)
        j = self._ee_joint
        while j > 0:
            iv = model.joints[j].idx_v
            self._ee_mask[iv : iv + model.joints[j].nv] = True
            j = model.parents[j]
        self._views = _pinocchio_views(model, self.data)
        self.lever_bound, self.reach_bound = _chain_bounds(
            model, capsules, mask, self.q_lower, self.q_upper
        )

    def _rebuild_views(self) -> _PinocchioViews:
        """New views after ``self.data`` was replaced (they must read the current Data)."""
        self._views = _pinocchio_views(self.model, self.data)
        return self._views

    def __getstate__(self) -> dict[str, Any]:
        # the views point into this process's pinocchio.Data: rebuilt for the unpickled copy
        state = self.__dict__.copy()
        del state["_views"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._views = _pinocchio_views(self.model, self.data)

    # ------------------------------------------------------------------ loading
    @staticmethod
    def load(name: str = "ur5", capsule_file: str | Path | None = None) -> RobotModel:
        """Load robot ``name`` from ``example-robot-data`` with its capsule file.

        The capsule file defaults to the packaged ``robot/data/<name>.toml``.
        """
        if capsule_file is None:
            try:
                text = resources.files("hrcsafe.robot").joinpath(f"data/{name}.toml").read_text()
            except FileNotFoundError:
                raise RobotModelError(
                    f"no packaged capsule file for robot {name!r}; available: "
                    f"{', '.join(available_robots())}; or pass capsule_file="
                ) from None
            source = f"hrcsafe/robot/data/{name}.toml"
        else:
            path = Path(capsule_file)
            if not path.is_file():
                raise RobotModelError(f"capsule file {str(path)!r} does not exist")
            text, source = _read_text(path), str(path)
        spec = _parse_capsule_file(text, source)
        return RobotModel._finish(_load_pinocchio_model(name), spec, source, name)

    @staticmethod
    def from_urdf(
        urdf: str | Path,
        capsule_file: str | Path,
        package_dirs: list[str] | None = None,
        name: str | None = None,
    ) -> RobotModel:
        """Load any serial arm from a URDF file and a capsule file (same format as the
        packaged ones)."""
        urdf = Path(urdf)
        if not urdf.is_file():
            raise RobotModelError(f"URDF file {str(urdf)!r} does not exist")
        path = Path(capsule_file)
        if not path.is_file():
            raise RobotModelError(f"capsule file {str(path)!r} does not exist")
        spec = _parse_capsule_file(_read_text(path), str(path))
        try:
            model = pin.buildModelFromUrdf(str(urdf))
        except Exception as exc:  # Pinocchio raises ValueError/RuntimeError on bad URDFs
            raise RobotModelError(f"cannot read URDF {str(urdf)!r}: {exc}") from None
        del package_dirs  # meshes are not needed for kinematics
        return RobotModel._finish(model, spec, str(path), name or urdf.stem)

    @staticmethod
    def _finish(model: pin.Model, spec: CapsuleFile, source: str, name: str) -> RobotModel:
        locked = spec.locked_joints
        if locked:
            ids = []
            for jn in locked:
                if not model.existJointName(jn):
                    raise RobotModelError(f"{source}: locked joint {jn!r} not in robot {name!r}")
                ids.append(model.getJointId(jn))
            model = pin.buildReducedModel(model, ids, pin.neutral(model))
        capsules = _capsules_from_spec(model, spec, source)
        return RobotModel(model, capsules, spec.end_effector_frame, name)

    # ------------------------------------------------------------------ kinematics
    def kinematics(self, q: ArrayLike, qd: ArrayLike) -> RobotKinematics:
        """All kinematic quantities at ``(q, qd)`` (one forward pass, q̈ = 0 for the drifts).

        Two Pinocchio calls (``forwardKinematics(q, qd, 0)``, then ``computeJointJacobians``
        on those placements) and one compiled kernel that reads Pinocchio's arrays and fills
        every field (:func:`hrcsafe.robot._kernels.kinematics_kernel`).  The end-effector
        Jacobian and drift are those of the end-effector point on its parent joint, as
        Pinocchio's ``LOCAL_WORLD_ALIGNED`` frame Jacobian and classical acceleration give them.
        Every call returns new arrays.
        """
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q, qd, self._a0)
        pin.computeJointJacobians(m, d)
        views = self._views if self._views.data is d else self._rebuild_views()
        placements, velocities, accelerations = views.read()
        J = views.jacobian()
        c = self.capsules
        n, nv = c.n, self.nv
        empty = np.empty
        # positional: q, qd, capsule_a, capsule_b, link_origin, link_omega, link_velocity,
        # link_drift_origin, link_drift_alpha, link_jacobian, ee_position, ee_rotation,
        # ee_jacobian, ee_drift
        kin = RobotKinematics(
            q,
            qd,
            empty((n, 3)),
            empty((n, 3)),
            empty((n, 3)),
            empty((n, 3)),
            empty((n, 3)),
            empty((n, 3)),
            empty((n, 3)),
            empty((n, 6, nv)),
            empty(3),
            empty((3, 3)),
            empty((6, nv)),
            empty(6),
        )
        kinematics_kernel(
            placements,
            velocities,
            accelerations,
            J,
            c.joint_ids,
            self.chain_mask,
            c.a_local,
            c.b_local,
            self._ee_joint,
            self._ee_rotation_local,
            self._ee_translation_local,
            self._ee_mask,
            kin.capsule_a,
            kin.capsule_b,
            kin.link_origin,
            kin.link_omega,
            kin.link_velocity,
            kin.link_drift_origin,
            kin.link_drift_alpha,
            kin.link_jacobian,
            kin.ee_position,
            kin.ee_rotation,
            kin.ee_jacobian,
            kin.ee_drift,
        )
        return kin

    def pinocchio_kinematics(self, q: FloatArray, qd: FloatArray) -> None:
        """The Pinocchio calls of :meth:`kinematics` alone (for the benchmark's floor)."""
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q, qd, self._a0)
        pin.computeJointJacobians(m, d)

    def capsules_at(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Capsule end points ``(a, b)`` [m] at ``q`` (placements only; cheaper than kinematics)."""
        d = self.data
        pin.forwardKinematics(self.model, d, np.asarray(q, dtype=float))
        views = self._views if self._views.data is d else self._rebuild_views()
        placements = views.read_placements()
        c = self.capsules
        a = np.empty((c.n, 3))
        b = np.empty((c.n, 3))
        capsules_kernel(placements, c.joint_ids, c.a_local, c.b_local, a, b)
        return a, b

    def capsules_at_many(self, qs: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """:meth:`capsules_at` for ``K`` joint states ``qs`` (K, nv): ``(a, b)``, each
        (K, n, 3) [m] (for scoring a whole run at once)."""
        Q = np.asarray(qs, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self.nq:
            raise RobotModelError(
                f"capsules_at_many takes (K, {self.nq}) joint states, got {Q.shape}"
            )
        c = self.capsules
        a = np.empty((Q.shape[0], c.n, 3))
        b = np.empty((Q.shape[0], c.n, 3))
        m, d = self.model, self.data
        views = self._views if self._views.data is d else self._rebuild_views()
        fk = pin.forwardKinematics
        for k in range(Q.shape[0]):
            fk(m, d, Q[k])
            capsules_kernel(views.read_placements(), c.joint_ids, c.a_local, c.b_local, a[k], b[k])
        return a, b

    def ee_pose(self, q: ArrayLike) -> RigidTransform:
        """End-effector pose at ``q``."""
        m, d = self.model, self.data
        pin.framesForwardKinematics(m, d, np.asarray(q, dtype=float))
        M = d.oMf[self._ee_id]
        return RigidTransform(np.array(M.rotation), np.array(M.translation))

    # ------------------------------------------------------------------ inverse kinematics
    def inverse_kinematics(
        self,
        position: ArrayLike,
        rotation: ArrayLike,
        q0: ArrayLike,
        *,
        tol: float = 1e-5,
        max_iter: int = 300,
        damping: float = 1e-6,
    ) -> FloatArray:
        """Joint positions that place the end effector at a pose (damped least squares).

        Raises
        ------
        UnreachableTargetError
            When the best solution leaves a position error above 1 mm, or violates the joint
            limits.
        """
        target = pin.SE3(np.asarray(rotation, dtype=float), np.asarray(position, dtype=float))
        q = np.asarray(q0, dtype=float).copy()
        m, d = self.model, self.data
        err = np.full(6, np.inf)
        for _ in range(max_iter):
            pin.framesForwardKinematics(m, d, q)
            dM = target.actInv(d.oMf[self._ee_id])
            err = pin.log6(dM).vector
            if np.linalg.norm(err) < tol:
                break
            J = pin.computeFrameJacobian(m, d, q, self._ee_id, pin.ReferenceFrame.LOCAL)
            Jlog = pin.Jlog6(dM)
            Jt = Jlog @ J
            dq = -Jt.T @ np.linalg.solve(Jt @ Jt.T + damping * np.eye(6), err)
            q = pin.integrate(m, q, np.clip(dq, -0.5, 0.5))
        pos_err = float(np.linalg.norm(self.ee_pose(q).translation - np.asarray(position)))
        if pos_err > 1e-3 or np.linalg.norm(err[3:]) > 1e-2:
            raise UnreachableTargetError(position, pos_err)
        if np.any(q < self.q_lower - 1e-9) or np.any(q > self.q_upper + 1e-9):
            raise UnreachableTargetError(
                position,
                pos_err,
                f"path point {np.round(np.asarray(position, dtype=float), 4).tolist()} is "
                f"reachable only outside the joint limits (q = {np.round(q, 3).tolist()})",
            )
        return q


def available_robots() -> list[str]:
    """Names of the robots with a packaged capsule file."""
    root = resources.files("hrcsafe.robot").joinpath("data")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


@lru_cache(maxsize=8)
def _cached_urdf_model(name: str) -> pin.Model:
    import example_robot_data as erd

    try:
        robot = erd.load(name)
    except Exception as exc:  # the loader raises a bare ValueError/ImportError for unknown names
        raise RobotModelError(f"example-robot-data cannot load robot {name!r}: {exc}") from None
    return robot.model


def _load_pinocchio_model(name: str) -> pin.Model:
    return pin.Model(_cached_urdf_model(name))


@dataclass(frozen=True)
class CapsuleSpec(Settings):
    """One ``[[capsules]]`` table of a capsule file.

    Attributes
    ----------
    name : str
        Capsule (link) name (default ``link<k>``).
    joint : str
        The link's parent joint; ``a`` and ``b`` are given in its frame.
    a, b : tuple of 3 float
        Axis end points [m].
    radius : float
        Radius [m] enclosing the link's housing.
    barrier : bool
        Build a barrier row for it (``false``: only in the separation metric).
    """

    section = "capsules"

    joint: str = text()
    a: tuple[float, ...] = numbers(n=3, lo=-5.0, hi=5.0, unit="m")
    b: tuple[float, ...] = numbers(n=3, lo=-5.0, hi=5.0, unit="m")
    radius: float = number(lo=0.0, hi=1.0, lo_open=True, unit="m")
    name: str | None = optional(text())
    barrier: bool = flag(True)


@dataclass(frozen=True)
class CapsuleFile(Settings):
    """A capsule file (``robot/data/<name>.toml``; the format is in ``docs/scenarios.md``).

    Attributes
    ----------
    end_effector_frame : str
        The frame whose pose the path prescribes.
    capsules : tuple of CapsuleSpec
        One capsule per link, base to tip; at least one with ``barrier = true``.
    locked_joints : tuple of str
        Joints held at their neutral position (e.g. gripper fingers).
    robot : str
        The robot's name (informative).
    """

    section = ""

    end_effector_frame: str = text()
    capsules: tuple[CapsuleSpec, ...] = sequence(Instance(CapsuleSpec), n_min=1, n_max=64)
    locked_joints: tuple[str, ...] = sequence(Text(), n_max=64)
    robot: str = text("", empty=True)

    def check(self) -> None:
        if not any(c.barrier for c in self.capsules):
            raise ConfigError(
                "capsules", [c.name for c in self.capsules], "at least one capsule with a barrier"
            )


def _read_text(path: Path) -> str:
    try:
        return read_limited(path, MAX_SETTINGS_FILE_BYTES).decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotModelError(f"cannot read capsule file {str(path)!r}: {exc}") from None


def _parse_capsule_file(text_: str, source: str) -> CapsuleFile:
    try:
        data = tomllib.loads(text_)
    except tomllib.TOMLDecodeError as exc:
        raise RobotModelError(f"{source}: not valid TOML: {exc}") from None
    try:
        return from_table(CapsuleFile, data, "")
    except ConfigError as exc:
        raise RobotModelError(f"{source}: {exc}") from None


def _capsules_from_spec(model: pin.Model, spec: CapsuleFile, source: str) -> CapsuleSet:
    names, jids = [], []
    for k, c in enumerate(spec.capsules):
        if not model.existJointName(c.joint):
            joints = [model.names[i] for i in range(1, model.njoints)]
            raise RobotModelError(
                f"{source}: capsules[{k}]: joint {c.joint!r} is not one of {joints}"
            )
        names.append(c.name or f"link{k}")
        jids.append(model.getJointId(c.joint))
    return CapsuleSet(
        names=tuple(names),
        joint_ids=np.asarray(jids, dtype=np.int64),
        a_local=np.asarray([c.a for c in spec.capsules], dtype=float),
        b_local=np.asarray([c.b for c in spec.capsules], dtype=float),
        radius=np.asarray([c.radius for c in spec.capsules], dtype=float),
        barrier=np.asarray([c.barrier for c in spec.capsules], dtype=bool),
    )


class _PinocchioViews:
    """Pinocchio's joint placements, velocities and accelerations as ``(njoints, k)`` arrays.

    Pinocchio stores ``data.oMi``, ``data.v`` and ``data.a`` as contiguous C++ vectors (12 and 6
    doubles per joint).  Where that layout is confirmed (at load time, against Pinocchio's own
    accessors) the arrays here are zero-copy views of that memory, so that a kernel reads all
    joints without a Python accessor call per joint (the views live as long as the
    ``pinocchio.Data``, which the :class:`RobotModel` owns).  Otherwise (another Pinocchio
    build) :meth:`read` copies joint by joint through the accessors.
    """

    def __init__(self, data: pin.Data, njoints: int) -> None:
        self._data = data
        #: the pinocchio.Data these arrays belong to
        self.data = data
        self._n = njoints
        self._placements = _contiguous_view(data.oMi, njoints, _SE3_DOUBLES)
        self._velocities = _contiguous_view(data.v, njoints, _MOTION_DOUBLES)
        self._accelerations = _contiguous_view(data.a, njoints, _MOTION_DOUBLES)
        self.zero_copy = all(
            v is not None for v in (self._placements, self._velocities, self._accelerations)
        )
        self._buf = np.empty((3, njoints, _SE3_DOUBLES))
        # data.J: Pinocchio hands out a view of the same matrix on every access
        J = data.J
        self._jacobian = J if _address(J) == _address(data.J) else None

    def jacobian(self) -> FloatArray:
        """The joint Jacobian ``data.J`` (6, nv), world frame."""
        return self._jacobian if self._jacobian is not None else self._data.J

    def read_placements(self) -> FloatArray:
        if self._placements is not None:
            return self._placements
        out = self._buf[0]
        for j in range(self._n):
            M = self._data.oMi[j]
            out[j, :9] = M.rotation.ravel(order="F")
            out[j, 9:] = M.translation
        return out

    def read(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(placements (njoints, 12), velocities (njoints, 6), accelerations (njoints, 6))``."""
        if self.zero_copy:
            return self._placements, self._velocities, self._accelerations  # type: ignore[return-value]
        v = self._buf[1, :, :_MOTION_DOUBLES]
        a = self._buf[2, :, :_MOTION_DOUBLES]
        for j in range(self._n):
            v[j] = self._data.v[j].vector
            a[j] = self._data.a[j].vector
        return self.read_placements(), v, a


def _address(x: FloatArray) -> int:
    return int(x.__array_interface__["data"][0])


def _contiguous_view(items: Any, n: int, size: int) -> FloatArray | None:
    """A zero-copy ``(n, size)`` view of a Pinocchio ``StdVec_SE3`` (``size`` 12) or
    ``StdVec_Motion`` (``size`` 6), or ``None`` when its elements are not laid out back to back
    as expected."""
    if size == _SE3_DOUBLES:
        rot = [items[j].rotation for j in range(n)]
        trans = [items[j].translation for j in range(n)]
        flat = [np.concatenate([r.ravel(order="F"), p]) for r, p in zip(rot, trans, strict=True)]
        starts = [_address(r) for r in rot]
        layout_ok = all(r.flags.f_contiguous for r in rot) and all(
            _address(p) == r + 9 * 8 for p, r in zip(trans, starts, strict=True)
        )
    else:
        vec = [items[j].vector for j in range(n)]
        flat = [np.array(v) for v in vec]
        starts = [_address(v) for v in vec]
        layout_ok = all(v.flags.c_contiguous for v in vec)
    base = starts[0]
    if not layout_ok or starts != [base + 8 * size * j for j in range(n)]:
        return None
    view = np.ctypeslib.as_array((ctypes.c_double * (n * size)).from_address(base))
    view = view.reshape(n, size)
    # confirm the contents against the accessors
    if not all(np.array_equal(view[j], f, equal_nan=True) for j, f in enumerate(flat)):
        return None
    return view


def _pinocchio_views(model: pin.Model, data: pin.Data) -> _PinocchioViews:
    # fill the arrays with a non-trivial state before the layout check
    q = pin.neutral(model) + 0.1
    v = np.linspace(0.1, 0.5, model.nv)
    pin.forwardKinematics(model, data, q, v, np.full(model.nv, 0.3))
    return _PinocchioViews(data, int(model.njoints))
