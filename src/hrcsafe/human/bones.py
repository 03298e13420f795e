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

__all__ = ["BoneLengthTracker", "BoneReference", "bone_lengths", "correct_bones"]

#: Shortest bone [m] a measurement may give to count (a joint folded onto its parent is not a
#: measurement of a length).
MIN_BONE_M = 0.02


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


class BoneLengthTracker:
    r"""Reference bone lengths kept up to date while the person is tracked.

    One set-up frame (or a few frames of one pose) can measure a bone badly: a camera that
    sees an elbow 15 cm off in those frames would make Skeleton Bones pull the arm 15 cm off
    for the whole run.  The tracker keeps, per bone, the last ``window`` lengths measured while
    both of its joints were *confident* (updated by a camera within ``max_age_s``) and within
    :math:`[	ext{MIN\_BONE\_M}, 	ext{max bone}]` of the skeleton, and uses their median as
    the reference once it has ``min_samples`` of them; until then the set-up's reference.
    A sample is taken at most every ``sample_period_s`` (so that the window spans time, not
    one frame: 100 samples at 0.04 s are the last 4 s of confident tracking), and the medians
    are taken again at most every ``refresh_s``.

    Parameters
    ----------
    initial : BoneReference
        The set-up's reference (:meth:`BoneReference.from_standing`).
    window, min_samples : int
        Samples kept per bone, and samples before the median replaces the set-up's value
        (1 <= ``min_samples`` <= ``window``).
    sample_period_s, refresh_s : float
        Shortest time between two samples, and between two updates of the reference [s]
        (>= 0).
    """

    def __init__(
        self,
        initial: BoneReference,
        window: int = 100,
        min_samples: int = 15,
        sample_period_s: float = 0.04,
        refresh_s: float = 0.5,
    ) -> None:
        if not (1 <= min_samples <= window and math.isfinite(sample_period_s + refresh_s)):
            raise ConfigError(
                "bone tracker", (window, min_samples, sample_period_s),
                "window >= min_samples >= 1 and a finite sample period >= 0 s",
            )  # fmt: skip
        if not (sample_period_s >= 0 and refresh_s >= 0):
            raise ConfigError(
                "sample_period_s/refresh_s", (sample_period_s, refresh_s), "finite times >= 0 s"
            )
        sk = initial.skeleton
        self.initial = initial
        self.reference = initial
        self.window, self.min_samples = int(window), int(min_samples)
        self.sample_period_s = float(sample_period_s)
        self.refresh_s = float(refresh_s)
        self._refreshed = -math.inf
        self._parent = np.where(sk.parents >= 0, sk.parents, 0)
        self._child = sk.parents >= 0
        self._max = sk.max_bone_lengths()
        self._buf = np.full((self.window, sk.n_joints), np.nan)
        self._next = np.zeros(sk.n_joints, dtype=np.int64)
        self._count = np.zeros(sk.n_joints, dtype=np.int64)
        self._last_t = -math.inf

    @property
    def samples(self) -> NDArray[np.int64]:
        """Confident samples held per bone (at most ``window``)."""
        return np.minimum(self._count, self.window)

    def update(self, t: float, positions: FloatArray, confident: BoolArray) -> BoneReference:
        """Take the tracked skeleton at time ``t`` [s] (``(J, 3)`` [m]) and which joints are
        confident (``(J,)``); returns the current reference."""
        if t - self._last_t < self.sample_period_s - 1e-9:  # (a rounding of t is not early)
            return self.reference
        self._last_t = t
        par = self._parent
        ok = self._child & confident & confident[par]
        if not ok.any():
            return self.reference
        L = np.linalg.norm(positions - positions[par], axis=1)
        ok &= np.isfinite(L) & (L >= MIN_BONE_M) & (L <= self._max)
        js = np.flatnonzero(ok)
        if not js.size:
            return self.reference
        self._buf[self._next[js] % self.window, js] = L[js]
        self._next[js] += 1
        self._count[js] += 1
        if t - self._refreshed < self.refresh_s - 1e-9:
            return self.reference
        self._refreshed = t
        n = self.samples
        ref = self.initial.lengths.copy()
        ready = n >= self.min_samples
        for count in np.unique(n[ready]):  # bones sampled together share one call
            group = ready & (n == count)
            ref[group] = np.median(self._buf[:count, group], axis=0)
        self.reference = BoneReference(ref, self.initial.skeleton)
        return self.reference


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
