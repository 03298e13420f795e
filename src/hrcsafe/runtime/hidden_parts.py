"""The hidden-body-part rule: a joint that no camera sees is bounded, never dropped.

A body part hidden from every camera (the far arm behind the torso, a hand under the table,
a joint never seen at all) is still somewhere, and the robot must not run into it.  The
skeleton bounds where: a joint :math:`j` lies within the summed bone lengths

.. math:: L_{jk} = \\sum_{b \\in \\mathrm{path}(j, k)} \\ell_b

of any tracked joint :math:`k`, the path taken in the *undirected* bone tree (so a hidden
pelvis is bounded from the neck or a hip, a hidden elbow from the shoulder or the wrist).
:class:`HiddenPartBound` replaces each hidden joint :math:`j` of the person's body by its
nearest tracked joint :math:`k^* = \\arg\\min_k L_{jk}` (position, velocity, acceleration and
bone rates) and sets its *inflation* to :math:`L_{jk^*} + m` (``margin``): the capsules at
:math:`j` grow by it (:func:`~hrcsafe.human.state.inflated_radii`).  Each inflated capsule
contains the true one (a capsule end moved by at most :math:`L` and its radius grown by
:math:`L`), so the barrier keeps the robot away from wherever the hidden part can be.  A
tracked joint that is itself inflated by :math:`e_k` (a stale one,
:mod:`hrcsafe.runtime.stale_parts`) bounds :math:`j` within :math:`L_{jk} + e_k`: the nearest
joint is the one with the least :math:`L_{jk} + e_k`, and that sum plus :math:`m` is the
inflation.

This is the rule's liveness: it never stops the robot by itself.  The robot keeps working
and only the barrier rows of the inflated capsules constrain it: a robot moving away from a
possible hidden part is free to, and one inside the bound falls back and stops (the
fallback's reason names the hidden joints).  A hidden root with every tracked joint far from
the robot changes nothing near it.  A bone never measured (a joint never seen at set-up)
counts the skeleton's adult maximum for it (``Skeleton.max_bone_m``: 0.15 m from the pelvis to
a hip, 0.55 m for a thigh), unless its mirror bone on the other side of the body
(``Skeleton.mirror``) was measured: then the mirror's length times :math:`1 + \\mu`
(``mirror_tolerance``, 10 % by default), at most the adult maximum.  A person seen from both
sides often hides a hip from every camera at set-up and afterwards (the hands hang in front of
it); bounded from the other hip's 0.11 m instead of the 0.15 m maximum, the thigh grows 2.7 cm
less (``docs/safety.md`` section 3).  Joints that the person's body does not have (``body``:
e.g. the legs of an upper-body recording) are not bounded.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import ConfigError
from hrcsafe.human.bones import BoneReference
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


def bone_path_lengths(
    skeleton: Skeleton, bones: BoneReference, mirror_tolerance: float = 0.1
) -> FloatArray:
    """:math:`L_{jk}` [m] for every pair of joints: the summed reference bone lengths along
    the undirected bone tree (0 on the diagonal).

    A bone never measured counts :math:`\\min(\\ell_{max}, (1 + \\mu)\\,\\ell_{m})` when its
    mirror bone (:meth:`Skeleton.mirror_joints`) was measured as :math:`\\ell_m`, else its adult
    maximum :math:`\\ell_{max}` (:meth:`Skeleton.max_bone_lengths`); ``mirror_tolerance`` is
    :math:`\\mu` [-].
    """
    if not 0.0 <= mirror_tolerance <= 1.0:
        raise ConfigError("tracking.mirror_bone_tolerance", mirror_tolerance, "a number in [0, 1]")
    J = skeleton.n_joints
    measured = np.asarray(bones.lengths, dtype=float)
    lengths = measured.copy()
    longest = skeleton.max_bone_lengths()
    mirror = skeleton.mirror_joints()
    for j in np.flatnonzero(~np.isfinite(lengths)).tolist():
        m = int(mirror[j])
        if m >= 0 and np.isfinite(measured[m]):
            lengths[j] = min(float(longest[j]), (1.0 + mirror_tolerance) * float(measured[m]))
        else:
            lengths[j] = longest[j]
    L = np.full((J, J), np.inf)
    np.fill_diagonal(L, 0.0)
    for j, parent in enumerate(skeleton.parents.tolist()):
        if parent >= 0:
            L[j, parent] = L[parent, j] = lengths[j]
    for k in range(J):  # Floyd-Warshall (a tree of 17 joints: done once)
        L = np.minimum(L, L[:, k : k + 1] + L[k : k + 1, :])
    if not np.isfinite(L).all():
        raise ConfigError("skeleton.parents", skeleton.parents.tolist(), "a connected bone tree")
    return L


class HiddenPartBound:
    """Bounds the hidden joints of a person's estimate (module docstring).

    Parameters
    ----------
    skeleton : Skeleton
        The tracked skeleton.
    bones : BoneReference
        Reference bone lengths (Skeleton Bones, from set-up).
    body : BoolArray, shape (J,)
        The joints the person has (bounded when hidden).
    margin : float
        Added to every bound [m] (bone-length and calibration uncertainty).
    mirror_tolerance : float
        :math:`\tau` [-] of a bone never measured that is bounded from its mirror bone
        (:func:`bone_path_lengths`).
    """

    def __init__(
        self,
        skeleton: Skeleton,
        bones: BoneReference,
        body: BoolArray,
        margin: float,
        mirror_tolerance: float = 0.1,
    ) -> None:
        body = np.asarray(body, dtype=bool)
        if body.shape != (skeleton.n_joints,):
            raise ConfigError(
                "calibration.body", body.shape, f"{skeleton.n_joints} booleans (one per joint)"
            )
        self.skeleton = skeleton
        self.body = body
        self.margin = float(margin)
        self.paths = bone_path_lengths(skeleton, bones, mirror_tolerance)

    def hidden(self, state: HumanState) -> BoolArray:
        """The body's joints that ``state`` does not give."""
        return self.body & ~state.joint_valid

    def bound(self, state: HumanState) -> HumanState:
        """``state`` with every hidden joint of the body placed at its nearest tracked joint
        and inflated by the path length to it plus the margin plus the tracked joint's own
        inflation (``state`` itself when nothing is hidden, or nothing is tracked to bound
        from); the other joints keep their inflation."""
        valid = state.joint_valid
        hidden = self.body & ~valid
        if not hidden.any() or not valid.any():
            return state
        h = np.flatnonzero(hidden)
        # a tracked joint's own inflation (a stale one) carries over to a joint placed at it
        paths = self.paths[h] if state.inflation is None else self.paths[h] + state.inflation
        paths = np.where(valid[None, :], paths, np.inf)
        anchor = np.argmin(paths, axis=1)
        inflation = np.zeros(valid.shape[0]) if state.inflation is None else state.inflation.copy()
        inflation[h] = paths[np.arange(h.shape[0]), anchor] + self.margin
        arrays = {}
        for name in ("positions", "velocities", "accelerations", "quaternions", "omega", "alpha"):
            a = getattr(state, name).copy()
            a[h] = a[anchor]
            arrays[name] = a
        names = ", ".join(self.skeleton.joint_names[j] for j in h)
        return HumanState(
            state.stamp,
            state.valid,
            joint_valid=valid | hidden,
            reason=f"hidden body parts bounded by the skeleton: {names}",
            inflation=inflation,
            **arrays,
        )
