"""Ground-truth human motion: the :class:`HumanMotion` protocol, bone frames from joint positions,
and :class:`SampledMotion` (splines through sampled joint positions).

A motion answers :meth:`HumanMotion.state` with a :class:`~hrcsafe.human.state.HumanState` in the
world (robot base) frame: per joint the position, velocity and acceleration, and the orientation,
angular velocity and angular acceleration of the bone that ends at the joint (the vectors of
eq. 19).  Simulated cameras (:mod:`hrcsafe.sim.cameras`) turn it into measurements; the
metrics compare the tracker against it.

Bone frames (:func:`bone_orientations`)
---------------------------------------
Joint positions fix only the *direction* of a bone.  The frame of bone ``parent(j) -> j`` is

* x-axis: the unit bone direction :math:`u_j = (p_j - p_{parent(j)}) / \\lVert\\cdot\\rVert`;
* y-axis: a twist reference made perpendicular to :math:`u_j`; z-axis :math:`x \\times y`.

The twist reference is chosen so that the frames change continuously with the pose:

* root (pelvis): its own frame, x from the right hip to the left hip (from the right shoulder to
  the left shoulder when the hips are not tracked, as in the Vicon data; world +y when neither
  pair is), y toward the neck orthogonalised against x (world +z without a neck), z = x × y,
  which points forward.  With these body axes L (left), U (up), F (forward):
* children of the root: the bone ``pelvis -> l_hip`` / ``r_hip`` takes U, any other child
  (``pelvis -> neck``) takes L;
* every other bone: the parent bone's y-axis carried onto the bone by the minimal rotation from
  the parent's direction to the bone's own (parallel transport along the chain).  It is smooth
  except when a bone folds fully back onto its parent (180°), which the body does not do;
* upper arm and thigh (the bones ending at an elbow or a knee) add the normal of the limb plane,
  :math:`\\pm u_j \\times u_{child}` (the elbow / knee flexion axis), to the transported reference
  with weight 1 against :data:`PLANE_FALLBACK_WEIGHT` for the transported vector.  The normal's
  length is the sine of the flexion angle, so it fades out smoothly as the limb straightens and
  the transported reference takes over; no threshold, no jump.  The forearm and shank inherit it
  by transport, so the upper arm and forearm share the elbow axis as their y-axis.

Fallbacks that are *not* continuous are used only where joints are missing: a bone whose parent
bone is unknown takes U (or L when the bone is vertical) as reference.  A bone is defined where
its joint and its parent are valid; undefined bones get the identity quaternion.

Angular rates
-------------
Positions do not observe the twist rate of a bone about its own axis.  The angular velocity and
acceleration of bone ``j`` are therefore its *swing* rates (:func:`bone_swing_rates`),

.. math::

    \\omega_j = u_j \\times \\dot u_j = \\frac{u_j \\times \\dot d_j}{r_j}, \\qquad
    \\alpha_j = \\dot\\omega_j = \\frac{u_j \\times \\ddot d_j - 2 \\dot r_j\\,\\omega_j}{r_j},

with :math:`d_j = p_j - p_{parent(j)}`, :math:`r_j = \\lVert d_j \\rVert`,
:math:`\\dot r_j = u_j \\cdot \\dot d_j`.  They are perpendicular to the bone and equal the
perpendicular part of the frame's full angular velocity; the twist rate of the reference rule
above is left out.  Eq. 22 needs no more: the closest human point lies on the bone axis, where the
twist moves nothing.  (A tracker that differentiates the quaternions estimates the full rate; to
compare it with ground truth, compare the components perpendicular to the bone.)  The root has
no bone: its rates are the full angular velocity and acceleration of the pelvis frame, from
central differences of the frame (step :data:`ROOT_RATE_STEP_S`).

Cost
----
``state(t)`` is called at up to 1 kHz by the simulation, one pose at a time, where every NumPy
call on tiny arrays costs about a microsecond whatever its size.  So the walk down the tree
(frames, quaternions and swing rates, bone by bone: :func:`_pose`), the root frame and its
rates, and :class:`SampledMotion`'s cubics are compiled kernels (:mod:`hrcsafe.human._kernels`:
numba, the formulas and the order of operations of the plain-Python form they replace, whose
numbers they give bit for bit, tested).  ``SampledMotion.state`` costs about 22 us on the Vicon
recordings (100 us in plain Python; most of what is left is NumPy glue around the kernels), and
a motion that moves only some joints recomputes only the bones they touch
(:class:`_PartlyMoving`: ``ScriptedReach.state`` about 50 us, most of it the arm's
kinematics).  :func:`bone_frames` and :func:`bone_orientations` run the same kernel over a batch
(about 2 us a pose; they serve set-up and analysis).  Positions alone (``joint_positions(t)``,
:class:`JointPositions`) cost about a third of a state.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline, CubicSpline, make_smoothing_spline

from hrcsafe.errors import ConfigError, GeometryError
from hrcsafe.geometry.transforms import cross
from hrcsafe.human import _kernels
from hrcsafe.human._kernels import (
    body_axes_kernel,
    bone_frames_kernel,
    bone_pose_kernel,
    cubics_kernel,
    root_rates_kernel,
)
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.human.state import HumanState

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

__all__ = [
    "PLANE_FALLBACK_WEIGHT",
    "ROOT_RATE_STEP_S",
    "HumanMotion",
    "JointPositions",
    "SampledMotion",
    "bone_frames",
    "bone_orientations",
    "bone_swing_rates",
    "frame_rates",
    "joint_state_valid",
    "state_from_kinematics",
]

#: Weight of the transported twist reference against the limb-plane normal (whose length is the
#: sine of the elbow / knee flexion): the plane dominates beyond about 15° of flexion.
PLANE_FALLBACK_WEIGHT = _kernels.PLANE_FALLBACK_WEIGHT  # 0.25 (the kernels' constant)
#: Time step [s] of the central differences that give the root frame's angular rates.
ROOT_RATE_STEP_S = 1e-3
#: Bones shorter than this [m] have no direction.
MIN_BONE_LENGTH = _kernels.MIN_BONE_LENGTH  # 1e-9

#: Children of the root whose twist reference is the body's up axis (the others take left).
_UP_REFERENCED = frozenset({"l_hip", "r_hip"})
#: Bones (by their end joint) that add a limb-plane normal: end joint -> (next joint, sign).
#: The signs make the plane normal agree with the transported reference in natural flexion
#: (elbows bend forward, knees backward).
_LIMB_PLANES: dict[str, tuple[str, float]] = {
    "l_elbow": ("l_wrist", 1.0),
    "r_elbow": ("r_wrist", 1.0),
    "l_knee": ("l_ankle", 1.0),
    "r_knee": ("r_ankle", -1.0),
}
#: Joint pairs whose differences give the body axes: left from the hips, else the shoulders; up
#: from the root (whose name the skeleton gives) to the neck.
_AXIS_PAIRS = (("l_hip", "r_hip"), ("l_shoulder", "r_shoulder"), ("neck", ""))


class HumanMotion(Protocol):
    """A person's true motion in the world (robot base) frame.

    ``duration`` is the time [s] at which the motion ends; ``state(t)`` may be asked for any
    ``t`` (before the start and after the end the person holds the first / last pose, at rest).
    """

    @property
    def duration(self) -> float:
        """Time [s] at which the motion ends."""
        ...

    def state(self, t: float) -> HumanState:
        """True state at time ``t`` [s] (positions, velocities, bone orientations and rates)."""
        ...


@runtime_checkable
class JointPositions(Protocol):
    """A motion that gives its joint positions alone, far cheaper than its full state.

    :class:`SampledMotion`, :class:`~hrcsafe.human.scripted.ScriptedReach` and
    :class:`~hrcsafe.human.scripted.StandingHuman` have it.  The
    :attr:`~hrcsafe.human.state.HumanState.joint_valid` of ``state(t)`` is
    :func:`joint_state_valid` of the validity returned here (a joint *and* its parent known).
    """

    def joint_positions(self, t: float) -> tuple[FloatArray, BoolArray]:
        """Joint positions ``(J, 3)`` [m] at ``t`` [s] (NaN where unknown) and where known."""
        ...

    def joint_positions_many(self, times: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """:meth:`joint_positions` at each of ``times`` (N,) [s]: ``(N, J, 3)`` and ``(N, J)``,
        in one vectorised evaluation (the simulator scores every 1 ms step this way)."""
        ...


# --------------------------------------------------------------------------------------------
# small vector helpers
# --------------------------------------------------------------------------------------------


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.einsum("...k,...k->...", a, b)


def _unit(v: FloatArray, min_norm: float = MIN_BONE_LENGTH) -> tuple[FloatArray, FloatArray]:
    """Unit vectors (zero where ``|v| <= min_norm`` or non-finite) and the norms."""
    n = np.sqrt(_dot(v, v))
    ok = np.isfinite(n) & (n > min_norm)
    u = np.where(ok[..., None], v / np.where(ok, n, 1.0)[..., None], 0.0)
    return u, np.where(ok, n, 0.0)


def check_joint_positions(positions: ArrayLike, skeleton: Skeleton) -> FloatArray:
    """Joint positions as a float array of shape ``(..., J, 3)`` [m]; a wrong shape raises
    :class:`~hrcsafe.errors.GeometryError` naming the expected one."""
    p = np.asarray(positions, dtype=float)
    if p.ndim < 2 or p.shape[-2:] != (skeleton.n_joints, 3):
        raise GeometryError(
            f"joint positions must have shape (..., {skeleton.n_joints}, 3) [m], got {p.shape}"
        )
    return p


def check_joint_valid(valid: ArrayLike | None, p: FloatArray) -> BoolArray:
    """A validity mask ``(..., J)`` for positions ``p`` (``None``: the finite joints); a wrong
    dtype or shape, or a valid joint with a non-finite position, raises
    :class:`~hrcsafe.errors.GeometryError`."""
    if valid is None:
        return np.asarray(np.isfinite(p).all(axis=-1))
    v = np.asarray(valid)
    if v.dtype != np.bool_ or v.shape != p.shape[:-1]:
        raise GeometryError(
            f"valid must be a boolean array of shape {p.shape[:-1]}, got {v.dtype} {v.shape}"
        )
    if not np.isfinite(p[v]).all():
        raise GeometryError("valid joints must have finite positions; mark the others invalid")
    return v


def joint_state_valid(valid: ArrayLike, skeleton: Skeleton | None = None) -> BoolArray:
    """Where a joint's full state is defined: the joint *and* its parent valid (root: itself).

    Parameters
    ----------
    valid : ArrayLike of bool, shape (..., J)
        Where the joint positions are known.
    skeleton : Skeleton, optional
        Default :func:`~hrcsafe.human.skeleton.default_skeleton`.

    Returns
    -------
    BoolArray, shape (..., J)
    """
    tree = _tree(skeleton or default_skeleton())
    v = np.asarray(valid, dtype=bool)
    return v & v[..., tree.par]  # the root is its own parent in the tree


#: One bone of :attr:`_Tree.steps`: (joint, parent, twist reference: 1 U, 2 L, 0
#: the parent's carried, next joint of its limb plane or -1, the plane's sign).
_Step = tuple[int, int, int, int, float]


@dataclass(frozen=True, eq=False)
class _Bones:
    """Bones for :func:`~hrcsafe.human._kernels.bone_pose_kernel`, parents first: ``index``
    (S, 4) rows ``(joint, parent, twist reference, next joint)`` of the :data:`_Step` s and
    ``sign`` (S,) their limb planes' signs."""

    index: IntArray
    sign: FloatArray

    @staticmethod
    def of(steps: Iterable[_Step]) -> _Bones:
        rows = list(steps)
        index = np.array([s[:4] for s in rows], dtype=np.int64).reshape(len(rows), 4)
        return _Bones(index, np.array([s[4] for s in rows], dtype=np.float64))


@dataclass(frozen=True, eq=False)
class _Tree:
    """A skeleton's tree for the frame and rate computations (:func:`_tree`)."""

    root: int
    #: Parent of each joint; the root is its own.
    par: IntArray
    #: The bones, parents first.
    steps: tuple[_Step, ...]
    #: The same, packed for the kernels.
    bones: _Bones
    #: Body axes from ``p[axis_a] - p[axis_b]`` (rows: hips, shoulders, neck - root) where the
    #: skeleton has both joints (``axis_known``).
    axis_a: IntArray
    axis_b: IntArray
    axis_known: BoolArray

    def moved(self, joints: set[int]) -> _Bones:
        """The :attr:`bones` whose frames change when ``joints`` move (all of them when the
        root frame does)."""
        if joints & {self.root, *self.axis_a[self.axis_known], *self.axis_b[self.axis_known]}:
            return self.bones
        out: list[_Step] = []
        redo: set[int] = set()
        for step in self.steps:
            j, p, _, c, _ = step
            if j in joints or p in joints or c in joints or p in redo:
                out.append(step)
                redo.add(j)
        return _Bones.of(out)


@lru_cache(maxsize=8)
def _tree(skeleton: Skeleton) -> _Tree:
    """The tree of ``skeleton`` (cached per skeleton object)."""
    sk = skeleton
    names, n = sk.joint_names, sk.n_joints
    root = int(np.flatnonzero(sk.parents < 0)[0])
    par = np.where(sk.parents >= 0, sk.parents, root).astype(np.int64)
    steps: list[_Step] = []
    for j in range(n):  # the skeleton lists parents first
        if j == root:
            continue
        p = int(par[j])
        reference = 0 if p != root else 1 if names[j] in _UP_REFERENCED else 2
        c, sign = _LIMB_PLANES.get(names[j], ("", 0.0))
        if c in names and int(sk.parents[names.index(c)]) == j:
            steps.append((j, p, reference, names.index(c), sign))
        else:
            steps.append((j, p, reference, -1, 0.0))
    pairs = [(a, b or names[root]) for a, b in _AXIS_PAIRS]
    known = np.array([a in names and b in names for a, b in pairs])
    return _Tree(
        root=root,
        par=par,
        steps=tuple(steps),
        bones=_Bones.of(steps),
        axis_a=np.array(
            [names.index(a) if k else 0 for (a, _), k in zip(pairs, known, strict=True)],
            dtype=np.int64,
        ),
        axis_b=np.array(
            [names.index(b) if k else 0 for (_, b), k in zip(pairs, known, strict=True)],
            dtype=np.int64,
        ),
        axis_known=known,
    )


@dataclass(eq=False)
class _Pose:
    """Bone frames of one pose (the output of :func:`_pose`).

    ``x``, ``y`` (J, 3): frame axes (x: unit bone direction, zero without one; root: left, up);
    ``q`` (J, 4): quaternions (w, x, y, z), the identity where undefined; ``defined`` (J,);
    ``omega``, ``alpha`` (J, 3): swing rates (NaN where the state is undefined; the root's are
    left to the caller), empty (0, 3) unless asked for.
    """

    x: FloatArray
    y: FloatArray
    q: FloatArray
    defined: BoolArray
    omega: FloatArray
    alpha: FloatArray

    def copy(self) -> _Pose:
        return _Pose(
            self.x.copy(),
            self.y.copy(),
            self.q.copy(),
            self.defined.copy(),
            self.omega.copy(),
            self.alpha.copy(),
        )


#: "No rates" and "no sign reference" for the kernels.
_NO_VECTORS = np.empty((0, 3))
_NO_QUATERNIONS = np.empty((0, 4))


def _pose(
    p: FloatArray,
    valid: BoolArray,
    tree: _Tree,
    axes: FloatArray,
    vel: FloatArray | None = None,
    acc: FloatArray | None = None,
    reference: FloatArray | None = None,
    start: _Pose | None = None,
    bones: _Bones | None = None,
) -> _Pose:
    """Bone frames (module docstring), quaternions and swing rates of one pose, bone by bone
    (:func:`~hrcsafe.human._kernels.bone_pose_kernel`).

    The frames are a walk down the tree (each bone's y-axis is its parent's carried along); on
    arrays of a few joints every NumPy call costs about a microsecond whatever its size, so the
    walk is compiled: about 4 us a pose with the rates, call included, where the plain-Python
    loop over the bones it replaces cost 30-40 us and a vectorised form (depth by depth, some 60
    NumPy calls) as much.

    Parameters
    ----------
    p : FloatArray, shape (J, 3)
        Joint positions [m]; anything where not ``valid``.
    valid : BoolArray, shape (J,)
        Known joints.
    tree : _Tree
        :func:`_tree` of the skeleton.
    axes : FloatArray, shape (2, 3)
        The root frame's x- and y-axes (:func:`_root_axes`).
    vel, acc : FloatArray, shape (J, 3), optional
        Joint velocities [m/s] and accelerations [m/s^2]: compute the swing rates.
    reference : FloatArray, shape (J, 4), optional
        Quaternions to agree in sign with (else ``w >= 0``).
    start, bones : optional
        Redo only these bones (:meth:`_Tree.moved`) of the pose ``start``, which is updated:
        for a pose of which only some joints move.

    Returns
    -------
    _Pose
    """
    rates = vel is not None and acc is not None
    if start is None:
        n = len(valid)
        out = _Pose(
            np.empty((n, 3)),
            np.empty((n, 3)),
            np.empty((n, 4)),
            np.empty(n, dtype=bool),
            np.empty((n, 3)) if rates else _NO_VECTORS,
            np.empty((n, 3)) if rates else _NO_VECTORS,
        )
    else:
        out = start
    b = tree.bones if bones is None else bones
    bone_pose_kernel(
        p,
        valid,
        b.index,
        b.sign,
        tree.root,
        start is None,
        axes,
        vel if rates else _NO_VECTORS,
        acc if rates else _NO_VECTORS,
        _NO_QUATERNIONS if reference is None else reference,
        out.x,
        out.y,
        out.q,
        out.defined,
        out.omega,
        out.alpha,
    )
    return out


def _root_axes(p: FloatArray, v: BoolArray, tree: _Tree) -> FloatArray:
    """The root frame axes (x = left, y = up; module docstring) of poses ``p`` (B, J, 3) with
    the validity ``v`` (J,) or (B, J): ``(B, 2, 3)``
    (:func:`~hrcsafe.human._kernels.body_axes_kernel`)."""
    out = np.empty((p.shape[0], 2, 3))
    body_axes_kernel(
        p, v[None] if v.ndim == 1 else v, tree.axis_a, tree.axis_b, tree.axis_known, out
    )
    return out


def _root_rates(frames: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
    """:func:`frame_rates` of the root frames ``(left, up)`` (3, 2, 3) at ``t - h, t, t + h``.

    With the axes :math:`c_k` (left, up, left x up) and :math:`\\mathrm{vee}(a b^T) =
    (b \\times a) / 2`: :math:`\\omega = \\sum_k c_k \\times (c_k^+ - c_k^-) / (4h)`,
    :math:`\\alpha = \\sum_k c_k \\times (c_k^+ + c_k^-) / (2h^2)`
    (:func:`~hrcsafe.human._kernels.root_rates_kernel`).
    """
    out = np.empty((2, 3))
    root_rates_kernel(frames, h, out)
    return out[0], out[1]


def bone_frames(
    positions: ArrayLike, skeleton: Skeleton | None = None, valid: ArrayLike | None = None
) -> tuple[FloatArray, BoolArray]:
    """Rotation matrices of the bone frames (see the module docstring) and where they exist.

    Parameters
    ----------
    positions : ArrayLike, shape (..., J, 3)
        Joint positions [m], any frame.
    skeleton : Skeleton, optional
        Default :func:`~hrcsafe.human.skeleton.default_skeleton`.
    valid : ArrayLike of bool, shape (..., J), optional
        Known joints (default: those with finite positions).

    Returns
    -------
    frames : FloatArray, shape (..., J, 3, 3)
        Columns x, y, z of each bone frame (body -> world); identity where undefined.
    defined : BoolArray, shape (..., J)
        :func:`joint_state_valid` of ``valid``, less bones of zero length.

    Raises
    ------
    GeometryError
        For a wrong shape or non-finite positions of valid joints.
    """
    x, y, _, defined = _frames(positions, skeleton, valid)
    frames = np.stack([x, y, cross(x, y)], axis=-1)
    return np.where(defined[..., None, None], frames, np.eye(3)), defined


def _frames(
    positions: ArrayLike, skeleton: Skeleton | None, valid: ArrayLike | None
) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
    """:func:`_pose` of each pose of a batch (without rates): x, y ``(..., J, 3)``,
    quaternions ``(..., J, 4)`` and where defined ``(..., J)``."""
    sk = skeleton or default_skeleton()
    p = check_joint_positions(positions, sk)
    v = check_joint_valid(valid, p)
    batch, n = p.shape[:-2], sk.n_joints
    p, v = p.reshape(-1, n, 3), v.reshape(-1, n)
    tree, b = _tree(sk), len(p)
    x, y, q = np.empty((b, n, 3)), np.empty((b, n, 3)), np.empty((b, n, 4))
    defined = np.empty((b, n), dtype=bool)
    bone_frames_kernel(
        p,
        v,
        tree.bones.index,
        tree.bones.sign,
        tree.root,
        tree.axis_a,
        tree.axis_b,
        tree.axis_known,
        x,
        y,
        q,
        defined,
    )
    return (
        x.reshape(*batch, n, 3),
        y.reshape(*batch, n, 3),
        q.reshape(*batch, n, 4),
        defined.reshape(*batch, n),
    )


def _continuous_signs(q: FloatArray, defined: BoolArray) -> FloatArray:
    """Flip quaternion signs along axis 0 so that each agrees with the last defined one."""
    out = q.copy()
    last = out[0].copy()
    for k in range(1, out.shape[0]):
        flip = (_dot(out[k], last) < 0.0) & defined[k]
        out[k] = np.where(flip[..., None], -out[k], out[k])
        last = np.where(defined[k][..., None], out[k], last)
    return out


def bone_orientations(
    positions: ArrayLike,
    skeleton: Skeleton | None = None,
    valid: ArrayLike | None = None,
    reference: ArrayLike | None = None,
) -> FloatArray:
    """Orientation quaternions (w, x, y, z) of the bone ending at each joint (root: pelvis frame).

    The frames are those of :func:`bone_frames` (x-axis along the bone ``parent -> joint``,
    continuous twist reference: see the module docstring).  Signs: a single pose ``(J, 3)`` gets
    ``w >= 0`` unless ``reference`` is given; a sequence ``(T, J, 3)`` is made sign-continuous
    along its first axis (each quaternion agrees with the last defined one of the same joint,
    starting from ``reference`` or ``w >= 0``).  Undefined bones (a joint or its parent invalid)
    get the identity.

    Parameters
    ----------
    positions : ArrayLike, shape (J, 3) or (T, J, 3)
        Joint positions [m].
    skeleton : Skeleton, optional
        Default :func:`~hrcsafe.human.skeleton.default_skeleton`.
    valid : ArrayLike of bool, shape (J,) or (T, J), optional
        Known joints (default: those with finite positions).
    reference : ArrayLike, shape (J, 4), optional
        Quaternions to agree in sign with (e.g. the previous pose's).

    Returns
    -------
    FloatArray, shape (J, 4) or (T, J, 4)
    """
    _, _, q, defined = _frames(positions, skeleton, valid)
    if reference is not None:
        ref = _check_reference(reference, q.shape[-2])
        first = q if q.ndim == 2 else q[0]
        first[...] = np.where((_dot(first, ref) < 0.0)[..., None], -first, first)
    if q.ndim >= 3 and q.shape[0] > 1:
        q = _continuous_signs(q, defined)
    return q


def _check_reference(reference: ArrayLike, n_joints: int) -> FloatArray:
    ref = np.asarray(reference, dtype=float)
    if ref.shape != (n_joints, 4):
        raise GeometryError(f"reference must have shape {(n_joints, 4)}, got {ref.shape}")
    return ref


# --------------------------------------------------------------------------------------------
# angular rates
# --------------------------------------------------------------------------------------------


def bone_swing_rates(
    positions: ArrayLike,
    velocities: ArrayLike,
    accelerations: ArrayLike,
    skeleton: Skeleton | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Swing angular velocity and acceleration of the bone ending at each joint.

    .. math::

        \\omega_j = \\frac{u_j \\times \\dot d_j}{r_j}, \\qquad
        \\alpha_j = \\frac{u_j \\times \\ddot d_j - 2\\,(u_j \\cdot \\dot d_j)\\,\\omega_j}{r_j}

    with :math:`d_j = p_j - p_{parent(j)}` (module docstring).  The twist rate about the bone is
    not observable from positions and is zero here.

    Parameters
    ----------
    positions, velocities, accelerations : ArrayLike, shape (..., J, 3)
        Joint positions [m], velocities [m/s], accelerations [m/s^2].
    skeleton : Skeleton, optional
        Default :func:`~hrcsafe.human.skeleton.default_skeleton`.

    Returns
    -------
    omega : FloatArray, shape (..., J, 3)
        [rad/s], world frame; zero for the root and for zero-length bones.
    alpha : FloatArray, shape (..., J, 3)
        [rad/s^2], world frame; idem.
    """
    sk = skeleton or default_skeleton()
    p = check_joint_positions(positions, sk)
    vel = np.asarray(velocities, dtype=float)
    acc = np.asarray(accelerations, dtype=float)
    if vel.shape != p.shape or acc.shape != p.shape:
        raise GeometryError(
            f"velocities {vel.shape} and accelerations {acc.shape} must match positions {p.shape}"
        )
    par = np.where(sk.parents >= 0, sk.parents, 0)
    d = p - p[..., par, :]
    dd = vel - vel[..., par, :]
    ddd = acc - acc[..., par, :]
    u, r = _unit(d)
    inv_r = np.where(r > 0, 1.0 / np.where(r > 0, r, 1.0), 0.0)[..., None]
    omega = cross(u, dd) * inv_r
    alpha = (cross(u, ddd) - 2.0 * _dot(u, dd)[..., None] * omega) * inv_r
    omega[..., sk.parents < 0, :] = 0.0
    alpha[..., sk.parents < 0, :] = 0.0
    return omega, alpha


def _vee(m: FloatArray) -> FloatArray:
    """Vector of the skew-symmetric part of ``(..., 3, 3)`` matrices."""
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def frame_rates(
    r_minus: FloatArray, r_mid: FloatArray, r_plus: FloatArray, h: float
) -> tuple[FloatArray, FloatArray]:
    """World angular velocity and acceleration of a frame from three samples ``h`` [s] apart.

    With :math:`\\dot R = [\\omega]_\\times R`: :math:`\\omega = \\mathrm{vee}(\\dot R R^T)` and
    :math:`\\alpha = \\mathrm{vee}(\\ddot R R^T)` (the skew part; :math:`[\\omega]_\\times^2` is
    symmetric), with second-order central differences for :math:`\\dot R, \\ddot R`.

    Parameters
    ----------
    r_minus, r_mid, r_plus : FloatArray, shape (..., 3, 3)
        Rotation matrices at ``t - h``, ``t``, ``t + h``.
    h : float
        Step [s].

    Returns
    -------
    omega : FloatArray, shape (..., 3)
        [rad/s].
    alpha : FloatArray, shape (..., 3)
        [rad/s^2].
    """
    rt = np.swapaxes(r_mid, -1, -2)
    omega = _vee((r_plus - r_minus) @ rt / (2.0 * h))
    alpha = _vee((r_plus - 2.0 * r_mid + r_minus) @ rt / (h * h))
    return omega, alpha


def state_from_kinematics(
    t: float,
    positions: FloatArray,
    velocities: FloatArray,
    accelerations: FloatArray,
    valid: BoolArray,
    skeleton: Skeleton,
    sign_reference: FloatArray | None = None,
    root_rates: tuple[FloatArray, FloatArray] | None = None,
) -> HumanState:
    """A :class:`HumanState` from joint kinematics (the motions of this package use it).

    Bone orientations come from :func:`bone_orientations` (signs agreeing with
    ``sign_reference``), bone rates from :func:`bone_swing_rates`, the root's rates from
    ``root_rates`` (``(omega, alpha)``, each (3,); zero when ``None``).  ``joint_valid`` is
    :func:`joint_state_valid` of ``valid``; unknown positions and undefined rates are NaN.

    Parameters
    ----------
    t : float
        Stamp [s].
    positions, velocities, accelerations : FloatArray, shape (J, 3)
        [m], [m/s], [m/s^2], world frame (anything where ``valid`` is False).
    valid : BoolArray, shape (J,)
        Known joints.
    skeleton : Skeleton
        Joint tree.
    sign_reference : FloatArray, shape (J, 4), optional
        Quaternions to agree in sign with.
    root_rates : tuple of FloatArray, optional
        Root angular velocity [rad/s] and acceleration [rad/s^2].

    Raises
    ------
    GeometryError
        For wrong shapes or non-finite positions of valid joints.
    """
    p = check_joint_positions(positions, skeleton)
    v = check_joint_valid(np.asarray(valid, dtype=bool), p)
    if p.ndim != 2:
        raise GeometryError(f"state_from_kinematics takes one pose (J, 3), got {p.shape}")
    ref = None if sign_reference is None else _check_reference(sign_reference, skeleton.n_joints)
    vel, acc = np.asarray(velocities, dtype=float), np.asarray(accelerations, dtype=float)
    if vel.shape != p.shape or acc.shape != p.shape:
        raise GeometryError(
            f"velocities {vel.shape} and accelerations {acc.shape} must match positions {p.shape}"
        )
    return _assemble_state(t, p, vel, acc, v, _tree(skeleton), ref, root_rates)


def _assemble_state(
    t: float,
    positions: FloatArray,
    velocities: FloatArray,
    accelerations: FloatArray,
    valid: BoolArray,
    tree: _Tree,
    sign_reference: FloatArray | None,
    root_rates: tuple[FloatArray, FloatArray] | None,
    axes: FloatArray | None = None,
    start: _Pose | None = None,
    bones: _Bones | None = None,
) -> HumanState:
    """:func:`state_from_kinematics` for checked input.

    ``axes``: the root frame's axes (2, 3), if known (:func:`_root_axes`); ``start``,
    ``bones``: as for :func:`_pose` (``start`` becomes the state's).
    """
    par, root = tree.par, tree.root
    if axes is None:
        axes = _root_axes(positions[None], valid, tree)[0]
    pose = _pose(
        positions, valid, tree, axes, velocities, accelerations, sign_reference, start, bones
    )
    omega, alpha = pose.omega, pose.alpha
    if valid[root]:
        omega[root], alpha[root] = (0.0, 0.0) if root_rates is None else root_rates
    if valid.all():
        p, v, a = (np.array(x, dtype=float) for x in (positions, velocities, accelerations))
    else:
        m = valid[:, None]
        p, v, a = (np.where(m, x, np.nan) for x in (positions, velocities, accelerations))
    return HumanState(
        stamp=float(t),
        valid=True,
        positions=p,
        velocities=v,
        accelerations=a,
        quaternions=pose.q,
        omega=omega,
        alpha=alpha,
        joint_valid=valid & valid.take(par),
    )


class _PartlyMoving:
    """States of a skeleton that holds a rest pose except for some joints (a scripted arm).

    The frames of the bones that the moving joints leave alone, the root frame and the sign
    reference (the rest pose's quaternions) are computed once; :meth:`state` redoes the others:
    the numbers of :func:`state_from_kinematics` with that sign reference and zero root rates.

    Parameters
    ----------
    rest : FloatArray, shape (J, 3)
        The rest pose [m] (all joints valid).
    moving : iterable of int
        The joints that may leave it.
    skeleton : Skeleton
        Joint tree.
    """

    def __init__(self, rest: FloatArray, moving: Iterable[int], skeleton: Skeleton) -> None:
        self._tree = tree = _tree(skeleton)
        self._valid = np.ones(skeleton.n_joints, dtype=bool)
        self._axes = _root_axes(rest[None], self._valid, tree)[0]
        self._bones = tree.moved(set(moving))
        self._reference = bone_orientations(rest, skeleton)
        zero = np.zeros_like(rest)
        self._rest = _pose(rest, self._valid, tree, self._axes, zero, zero, self._reference)

    def state(
        self, t: float, positions: FloatArray, velocities: FloatArray, accelerations: FloatArray
    ) -> HumanState:
        """The state at ``t`` [s] of the pose ``positions`` [m] (the rest pose but for the
        moving joints) with the joint velocities [m/s] and accelerations [m/s^2], each (J, 3)."""
        return _assemble_state(
            t,
            positions,
            velocities,
            accelerations,
            self._valid,
            self._tree,
            self._reference,
            None,
            self._axes,
            self._rest.copy(),
            self._bones,
        )


# --------------------------------------------------------------------------------------------
# SampledMotion
# --------------------------------------------------------------------------------------------


class SampledMotion:
    """A :class:`HumanMotion` through joint positions sampled at given times.

    Each joint's samples are split into gap-free stretches (maximal runs of valid samples); each
    stretch of at least ``min_stretch`` samples gets a cubic spline per coordinate
    (:class:`scipy.interpolate.CubicSpline`, not-a-knot, interpolating) or, with ``smoothing``, a
    smoothing spline (:func:`scipy.interpolate.make_smoothing_spline`).  Velocities and
    accelerations are the spline's first and second derivatives; bone rates follow from them
    (module docstring).  A joint is valid at ``t`` when ``t`` lies in one of its stretches (within
    ``1e-6`` s of its ends): inside a gap, or in a stretch too short to fit, it is invalid.
    Before the first sample and after the last the person holds the first / last pose, at rest.

    The splines are kept as one table of cubic coefficients per sample interval (192 bytes per
    joint and interval of a stretch), so that :meth:`state` and :meth:`positions` evaluate all
    joints at once (:func:`~hrcsafe.human._kernels.cubics_kernel`): about 22 us and 7 us per
    call for the Vicon recordings (against some 1 ms and 60 us for one spline object per
    stretch).  The positions are those of the per-stretch
    :class:`scipy.interpolate.CubicSpline` bit for bit.

    Parameters
    ----------
    times : ArrayLike, shape (T,)
        Strictly increasing sample times [s] on the motion's clock.
    positions : ArrayLike, shape (T, J, 3)
        Joint positions [m] in the world (robot base) frame; anything where invalid.
    valid : ArrayLike of bool, shape (T, J), optional
        Known samples (default: the finite ones).
    skeleton : Skeleton, optional
        Default :func:`~hrcsafe.human.skeleton.default_skeleton`.
    smoothing : float or "gcv", optional
        ``None`` (default): interpolate.  A float ``lam >= 0`` [m^2 s^3-ish, the penalty weight
        of :func:`~scipy.interpolate.make_smoothing_spline`; about 1e-3 suits millimetre noise
        at 100 Hz], or ``"gcv"`` for its automatic (generalised cross-validation) choice per
        stretch, which is slow (about 0.3 s per joint for 300 samples).
    min_stretch : int
        Fewest samples a stretch needs (>= 4; default 5); shorter ones count as missing.

    Raises
    ------
    GeometryError
        For wrong shapes, non-increasing times or non-finite valid positions.
    ConfigError
        For a negative smoothing or ``min_stretch < 4``.
    """

    #: Tolerance [s] on the ends of a stretch (assumes sample intervals longer than twice it).
    TIME_TOLERANCE_S = 1e-6

    def __init__(
        self,
        times: ArrayLike,
        positions: ArrayLike,
        valid: ArrayLike | None = None,
        skeleton: Skeleton | None = None,
        smoothing: float | Literal["gcv"] | None = None,
        min_stretch: int = 5,
    ) -> None:
        sk = skeleton or default_skeleton()
        t = np.asarray(times, dtype=float)
        p = check_joint_positions(positions, sk)
        if t.ndim != 1 or p.ndim != 3 or p.shape[0] != t.shape[0] or t.shape[0] < 1:
            raise GeometryError(
                f"times must have shape (T,) and positions (T, {sk.n_joints}, 3); got {t.shape} "
                f"and {p.shape}"
            )
        if not np.isfinite(t).all() or (np.diff(t) <= 0).any():
            raise GeometryError("sample times must be finite and strictly increasing")
        v = check_joint_valid(valid, p)
        if min_stretch < 4:
            raise ConfigError("min_stretch", min_stretch, "an integer >= 4 (a cubic needs 4)")
        if smoothing is not None and smoothing != "gcv":
            if not (
                isinstance(smoothing, float | int) and np.isfinite(smoothing) and smoothing >= 0
            ):
                raise ConfigError("smoothing", smoothing, "None, 'gcv' or a float >= 0")
        self.skeleton = sk
        self.times = t
        self.smoothing = smoothing
        self._tree = _tree(sk)
        self._time_list: list[float] = t.tolist()
        # Stretch s of joint j covers the sample intervals first..last; the cubic of interval i
        # is column i + offset of the coefficient table.  Row i + 1 of the cover table is the
        # stretch of each joint on interval i (-1: none, which indexes the last stretch, a zero
        # cubic for the joints that have none).
        cover = np.full((len(t) + 2, sk.n_joints), -1, dtype=np.int64)
        coefs: list[FloatArray] = []
        bounds: list[tuple[int, int, int]] = []  # (first, last, offset)
        n_rows = 0
        for j in range(sk.n_joints):
            for i0, i1 in _runs(v[:, j]):
                if i1 - i0 >= min_stretch:
                    cover[i0 + 1 : i1, j] = len(bounds)
                    bounds.append((i0, i1 - 2, n_rows - i0))
                    coefs.append(self._fit(t[i0:i1], p[i0:i1, j]))
                    n_rows += i1 - i0 - 1
        coefs.append(np.zeros((4, 1, 3)))
        bounds.append((0, 0, n_rows))
        self._cover = cover
        self._bounds = np.asarray(bounds, dtype=np.int64)
        # (8, intervals, 3): c0..c3 of c0 s^3 + c1 s^2 + c2 s + c3, then 3 c0, 6 c0, 2 c1, 2 c1
        # for the derivatives (contiguous, for the kernel's reads)
        c = np.concatenate(coefs, axis=1)
        c = np.concatenate([c, 3.0 * c[:1], 6.0 * c[:1], 2.0 * c[1:2], 2.0 * c[1:2]])
        self._coefs = np.ascontiguousarray(c)
        # sign reference: the sampled poses' quaternions, made continuous in time
        quats = bone_orientations(np.where(v[..., None], p, np.nan), sk, v)
        self._sample_quats: FloatArray = quats  # (T, J, 4)

    def _fit(self, t: FloatArray, y: FloatArray) -> FloatArray:
        """Cubic coefficients ``(4, len(t) - 1, 3)`` in ``s = t - t_i`` on each sample interval.

        Highest power first, as :class:`scipy.interpolate.PPoly` stores them.
        """
        if self.smoothing is None:
            return np.asarray(CubicSpline(t, y, axis=0).c)
        lam = None if self.smoothing == "gcv" else float(self.smoothing)
        bs: BSpline = make_smoothing_spline(t, y, lam=lam, axis=0)
        # the knots are the sample times: the derivatives at the left end give each cubic
        d = [bs(t[:-1]), *(bs.derivative(nu)(t[:-1]) for nu in (1, 2, 3))]
        return np.stack([d[3] / 6.0, d[2] / 2.0, d[1], d[0]])

    @property
    def duration(self) -> float:
        """Time [s] of the last sample."""
        return float(self.times[-1])

    @property
    def start(self) -> float:
        """Time [s] of the first sample."""
        return float(self.times[0])

    def _interval(self, t: float) -> int:
        """Sample interval ``[t_i, t_i+1)`` holding ``t`` (the first / last one beyond the ends)."""
        return min(max(bisect_right(self._time_list, t) - 1, 0), max(len(self._time_list) - 2, 0))

    def _stretches_at(self, t: float) -> IntArray:
        """Each joint's stretch holding ``t`` (within TIME_TOLERANCE_S of its ends), -1: none."""
        tl, tol = self._time_list, self.TIME_TOLERANCE_S
        i = self._interval(t)
        near = self._cover[i : i + 3]  # the stretches of intervals i - 1, i, i + 1
        sid = near[1]
        if i + 1 < len(tl) and tl[i + 1] - t <= tol:  # a stretch starting just after t
            sid = np.where(near[2] >= 0, near[2], sid)
        if t - tl[i] <= tol:  # a stretch ending just before t
            sid = np.where(sid >= 0, sid, near[0])
        return sid

    def _evaluate(
        self, stretches: IntArray, ts: list[float], mid: int | None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The joints' cubics at times ``ts`` [s], extrapolated beyond their stretches' ends
        (:func:`~hrcsafe.human._kernels.cubics_kernel`).

        Returns the positions ``(J, len(ts), 3)`` [m] at ``ts`` (bit for bit those of
        :class:`scipy.interpolate.CubicSpline`) and the velocities and accelerations ``(J, 3)``
        at ``ts[mid]`` (the positions at ``ts[0]`` for ``mid=None``); garbage for joints
        without a stretch.
        """
        n = len(stretches)
        pos = np.empty((n, len(ts), 3))
        rates = mid is not None
        vel, acc = (np.empty((n, 3)), np.empty((n, 3))) if rates else (_NO_VECTORS, _NO_VECTORS)
        cubics_kernel(
            self._coefs,
            self.times,
            self._bounds,
            stretches,
            np.array(ts),
            -1 if mid is None else mid,
            pos,
            vel,
            acc,
        )
        return (pos, vel, acc) if rates else (pos, pos[:, 0], pos[:, 0])

    def positions(self, t: float) -> tuple[FloatArray, BoolArray]:
        """Joint positions ``(J, 3)`` [m] at ``t`` (held outside the samples) and validity.

        About ten times cheaper than :meth:`state`; NaN where a joint is invalid.  The state's
        ``joint_valid`` is :func:`joint_state_valid` of the validity returned here.
        """
        tc = min(max(float(t), self._time_list[0]), self._time_list[-1])
        sid = self._stretches_at(tc)
        ok = sid >= 0
        pos = self._evaluate(sid, [tc], None)[0][:, 0]
        return np.where(ok[:, None], pos, np.nan), ok

    def joint_positions(self, t: float) -> tuple[FloatArray, BoolArray]:
        """The same as :meth:`positions` (the :class:`JointPositions` protocol)."""
        return self.positions(t)

    def joint_positions_many(self, times: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """:meth:`positions` at each of ``times`` (N,) [s], vectorised over the times.

        Returns ``(N, J, 3)`` positions [m] (NaN where invalid) and ``(N, J)`` validity, the
        same numbers as ``N`` calls of :meth:`positions`.
        """
        ts = np.asarray(times, dtype=float).reshape(-1)
        if not np.isfinite(ts).all():
            raise GeometryError("joint_positions_many: times must be finite")
        t_all, tol = self.times, self.TIME_TOLERANCE_S
        tc = np.clip(ts, t_all[0], t_all[-1])
        end = max(len(t_all) - 2, 0)
        i = np.clip(np.searchsorted(t_all, tc, side="right") - 1, 0, end)  # _interval
        # _stretches_at, vectorised: the stretch of interval i, or of a neighbour within tol
        sid = self._cover[i + 1]
        nxt = np.minimum(i + 1, len(t_all) - 1)
        starts = ((i + 1) < len(t_all)) & (t_all[nxt] - tc <= tol)
        sid = np.where(starts[:, None] & (self._cover[i + 2] >= 0), self._cover[i + 2], sid)
        ends = tc - t_all[i] <= tol
        sid = np.where(ends[:, None] & (sid < 0), self._cover[i], sid)
        ok = sid >= 0
        first, last, offset = self._bounds[sid].transpose(2, 0, 1)  # each (N, J)
        ii = np.minimum(np.maximum(i[:, None], first), last)
        c = self._coefs[:4].take(ii + offset, 1)  # (4, N, J, 3)
        sv = (tc[:, None] - t_all[ii])[..., None]
        s2 = sv * sv
        pos = ((c[3] + c[2] * sv) + c[1] * s2) + c[0] * (s2 * sv)
        return np.where(ok[..., None], pos, np.nan), ok

    def state(self, t: float) -> HumanState:
        """True state at time ``t`` [s] (see the class docstring)."""
        t = float(t)
        tl = self._time_list
        tc = min(max(t, tl[0]), tl[-1])
        held = tc != t
        sid = self._stretches_at(tc)
        ok = sid >= 0
        tree = self._tree
        axes = root_rates = None
        if not held and ok[tree.root]:
            # root rates: central differences of the root frame (step ROOT_RATE_STEP_S)
            h = ROOT_RATE_STEP_S
            pos, vel, acc = self._evaluate(sid, [tc - h, tc, tc + h], 1)  # (J, 3, 3)
            frames = _root_axes(pos.transpose(1, 0, 2), ok, tree)  # at t - h, t, t + h
            root_rates = _root_rates(frames, h)
            axes = frames[1]
            p = pos[:, 1]
        else:
            pos, vel, acc = self._evaluate(sid, [tc], 0)
            p = pos[:, 0]
            if held:
                vel = acc = np.zeros_like(p)
        # sign reference: the nearest sample's quaternions
        i = min(bisect_left(tl, tc), len(tl) - 1)
        if i > 0 and tc - tl[i - 1] < tl[i] - tc:
            i -= 1
        ref = self._sample_quats[i]
        return _assemble_state(t, p, vel, acc, ok, tree, ref, root_rates, axes)


def _runs(mask: BoolArray) -> list[tuple[int, int]]:
    """Half-open index ranges ``[i0, i1)`` of the True runs of a 1-D mask."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]
