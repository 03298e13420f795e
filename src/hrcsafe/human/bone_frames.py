"""Bone frames from joint positions: orientations, swing rates and states of a pose.

Joint positions (tracked or simulated) give the frame of every bone, its orientation
quaternion and its angular rates: the vectors of eq. 19 of a
:class:`~hrcsafe.human.state.HumanState` (:func:`state_from_kinematics`).  With the checks of
joint positions and validity where they enter (:func:`check_joint_positions`,
:func:`check_joint_valid`, :func:`joint_state_valid`) this is what the runtime side needs of a
skeleton pose (:mod:`hrcsafe.human.bones` uses the checks); the simulated motions
(:mod:`hrcsafe.human.motion`, :mod:`hrcsafe.human.scripted`) build their states with it.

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
On arrays of a few joints every NumPy call costs about a microsecond whatever its size, so the
walk down the tree (frames, quaternions and swing rates, bone by bone: :func:`_pose`), the root
frame and its rates are compiled kernels (:mod:`hrcsafe.human._kernels`: numba, the formulas
and the order of operations of the plain-Python form they replace, whose numbers they give bit
for bit, tested): about 4 us a pose with the rates.  :func:`bone_frames` and
:func:`bone_orientations` run the same kernel over a batch (about 2 us a pose; they serve
set-up and analysis).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.errors import GeometryError
from hrcsafe.geometry.transforms import cross
from hrcsafe.human import _kernels
from hrcsafe.human._kernels import (
    body_axes_kernel,
    bone_frames_kernel,
    bone_pose_kernel,
    root_rates_kernel,
)
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.human.state import HumanState

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

__all__ = [
    "MIN_BONE_LENGTH",
    "PLANE_FALLBACK_WEIGHT",
    "ROOT_RATE_STEP_S",
    "bone_frames",
    "bone_orientations",
    "bone_swing_rates",
    "check_joint_positions",
    "check_joint_valid",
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
        _NO_QUATERNIONS,
        _NO_VECTORS,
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
