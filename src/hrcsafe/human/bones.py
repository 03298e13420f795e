"""Skeleton Bones (paper Section 6.3): keep the tracked bone lengths at a person's reference.

When the operator first stands still in front of the cameras, the reference length of every bone
is measured (:meth:`BoneReference.from_standing`: the median over the standing frames).  Then,
for every skeleton received, each bone ``J_a -> J_a+1`` (parent -> joint) whose length differs
from its reference by more than a threshold :math:`\\epsilon` is corrected by moving the distal
joint :math:`J_{a+1}` along the bone (:func:`correct_bones`):

.. math::

    J_{a+1} \\leftarrow J_a + \\ell_{ref}\\,\\frac{J_{a+1} - J_a}{\\lVert J_{a+1} - J_a \\rVert}
    \\quad \\text{if} \\quad \\bigl|\\lVert J_{a+1} - J_a \\rVert - \\ell_{ref}\\bigr| > \\epsilon.

Bones are processed from the root outwards and the whole subtree below a corrected joint is
translated rigidly with it (a hand moves with its wrist), so every other bone keeps its measured
length and direction; every bone direction is unchanged (the root's own frame, which follows the
hip or shoulder line, can turn when a hip or shoulder is moved).  The
paper does not say what happens to the descendants; moving the distal joint alone would change
the length of its child bones and cascade corrections down the chain, which the rigid shift
avoids.

Because corrections only translate subtrees, the result has a closed form: each joint moves by
the sum of the shifts :math:`(\\ell_{ref}/\\ell - 1)(J_{a+1} - J_a)` of the corrected bones on its
path from the root, computed from the *measured* bone vectors.  It is evaluated one tree depth
in one walk over the joints, parents first, by a compiled kernel
(:mod:`hrcsafe.human._kernels`, about 2 us a skeleton against 80 us for the NumPy form).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.errors import ConfigError, GeometryError
from hrcsafe.human._kernels import correct_bones_kernel
from hrcsafe.human.bone_frames import check_joint_positions, check_joint_valid
from hrcsafe.human.skeleton import Skeleton, default_skeleton

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = ["BoneReference", "bone_lengths", "correct_bones"]


def bone_lengths(positions: ArrayLike, skeleton: Skeleton | None = None) -> FloatArray:
    """Length [m] of the bone ending at each joint, ``(..., J, 3) -> (..., J)`` (root: NaN)."""
    sk = skeleton or default_skeleton()
    p = check_joint_positions(positions, sk)
    par = np.where(sk.parents >= 0, sk.parents, 0)
    lengths = np.linalg.norm(p - p[..., par, :], axis=-1)
    lengths[..., sk.parents < 0] = np.nan
    return np.asarray(lengths)


@dataclass(frozen=True, eq=False)
class BoneReference:
    """Reference bone lengths of one person.

    Attributes
    ----------
    lengths : FloatArray, shape (J,)
        Reference length [m] of the bone ending at each joint; NaN for the root and for bones
        that were not measured (left uncorrected).
    skeleton : Skeleton
        The skeleton the lengths refer to.
    """

    lengths: FloatArray
    skeleton: Skeleton

    def __post_init__(self) -> None:
        n = self.skeleton.n_joints
        L = np.asarray(self.lengths, dtype=float)
        if L.shape != (n,):
            raise GeometryError(f"lengths must have shape ({n},) [m], got {L.shape}")
        child = self.skeleton.parents >= 0
        bad = child & np.isfinite(L) & ~(L > 0)
        if bad.any():
            names = [self.skeleton.joint_names[j] for j in np.flatnonzero(bad)]
            raise GeometryError(f"reference bone lengths must be > 0 m; bad for {names}")
        object.__setattr__(self, "lengths", L)

    @staticmethod
    def from_standing(
        positions: ArrayLike,
        valid: ArrayLike | None = None,
        skeleton: Skeleton | None = None,
        allow_unseen: bool = False,
    ) -> BoneReference:
        """Reference lengths from frames of the person standing still (median per bone).

        Parameters
        ----------
        positions : ArrayLike, shape (T, J, 3)
            Joint positions [m] (any frame) while the person stands still.
        valid : ArrayLike of bool, shape (T, J), optional
            Known joints (default: the finite ones); a bone counts in a frame when both of its
            joints are valid.
        skeleton : Skeleton, optional
            Default :func:`~hrcsafe.human.skeleton.default_skeleton`.
        allow_unseen : bool
            Leave bones that were never seen unmeasured (NaN, never corrected) instead of
            raising; e.g. the legs of the Vicon data.

        Raises
        ------
        GeometryError
            For wrong shapes, or (unless ``allow_unseen``) a bone never seen with both joints
            valid (the message names the bones).
        """
        sk = skeleton or default_skeleton()
        p = check_joint_positions(positions, sk)
        if p.ndim != 3 or p.shape[0] < 1:
            raise GeometryError(f"positions must have shape (T, {sk.n_joints}, 3), got {p.shape}")
        v = check_joint_valid(valid, p)
        par = np.where(sk.parents >= 0, sk.parents, 0)
        seen = v & v[:, par]
        lengths = np.where(seen, bone_lengths(np.where(v[..., None], p, np.nan), sk), np.nan)
        counts = seen.sum(axis=0)
        child = sk.parents >= 0
        unseen = child & (counts == 0)
        if unseen.any() and not allow_unseen:
            names = [
                f"{sk.joint_names[par[j]]}->{sk.joint_names[j]}" for j in np.flatnonzero(unseen)
            ]
            raise GeometryError(
                f"bones {names} were never seen with both joints valid in the {p.shape[0]} "
                "standing frames; record more frames or pass allow_unseen=True to leave them "
                "uncorrected"
            )
        ref = np.full(sk.n_joints, np.nan)
        measured = child & (counts > 0)
        ref[measured] = np.nanmedian(lengths[:, measured], axis=0)
        return BoneReference(ref, sk)


def correct_bones(
    positions: ArrayLike,
    valid: ArrayLike | None,
    reference: BoneReference,
    epsilon: float,
) -> tuple[FloatArray, int]:
    """Restore reference bone lengths where they deviate by more than ``epsilon`` (Section 6.3).

    See the module docstring: the distal joint of each deviating bone moves along the bone to
    the reference length and its subtree moves rigidly with it; root outwards.

    Parameters
    ----------
    positions : ArrayLike, shape (..., J, 3)
        Measured joint positions [m] (any frame; invalid joints may hold anything).
    valid : ArrayLike of bool, shape (..., J), optional
        Known joints (``None``: the finite ones).  Only bones with both joints valid and a
        measured reference are corrected; invalid joints are moved with their subtree too.
    reference : BoneReference
        Reference lengths, same skeleton.
    epsilon : float
        Threshold [m], >= 0.

    Returns
    -------
    corrected : FloatArray, shape (..., J, 3)
        The corrected positions (a new array).
    n_corrected : int
        Number of bones corrected (over all batch elements).

    Raises
    ------
    ConfigError
        For a negative or non-finite ``epsilon``.
    GeometryError
        For wrong shapes.
    """
    if not (isinstance(epsilon, float | int) and math.isfinite(epsilon) and epsilon >= 0):
        raise ConfigError("epsilon", epsilon, "a finite bone-length threshold >= 0 m")
    sk = reference.skeleton
    p = check_joint_positions(positions, sk)
    v = check_joint_valid(valid, p)
    flat = np.ascontiguousarray(p.reshape(-1, sk.n_joints, 3))
    out = np.empty_like(flat)
    n = correct_bones_kernel(
        flat, v.reshape(-1, sk.n_joints), sk.parents, reference.lengths, float(epsilon), out
    )
    return out.reshape(p.shape), int(n)
