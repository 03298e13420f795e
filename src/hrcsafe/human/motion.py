"""Ground-truth human motion: the :class:`HumanMotion` protocol and :class:`SampledMotion`
(splines through sampled joint positions).

A motion answers :meth:`HumanMotion.state` with a :class:`~hrcsafe.human.state.HumanState` in the
world (robot base) frame: per joint the position, velocity and acceleration, and the orientation,
angular velocity and angular acceleration of the bone that ends at the joint (the vectors of
eq. 19).  Simulated cameras (:mod:`hrcsafe.sim.cameras`) turn it into measurements; the
metrics compare the tracker against it.  The bone frames and rates of a state follow from the
joint kinematics as :mod:`hrcsafe.human.bone_frames` defines them (frames with a continuous
twist reference, swing rates of the bones, the root's rates from central differences of the
pelvis frame).

Cost
----
``state(t)`` is called at up to 1 kHz by the simulation, one pose at a time, where every NumPy
call on tiny arrays costs about a microsecond whatever its size.  So the walk down the tree
(:mod:`hrcsafe.human.bone_frames`), the root frame and its rates, and :class:`SampledMotion`'s
cubics are compiled kernels (:mod:`hrcsafe.human._kernels`: numba, the formulas and the order
of operations of the plain-Python form they replace, whose numbers they give bit for bit,
tested).  ``SampledMotion.state`` costs about 22 us on the Vicon recordings (100 us in plain
Python; most of what is left is NumPy glue around the kernels), and a motion that moves only
some joints recomputes only the bones they touch (:class:`_PartlyMoving`:
``ScriptedReach.state`` about 50 us, most of it the arm's kinematics).  Positions alone
(``joint_positions(t)``, :class:`JointPositions`) cost about a third of a state.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Iterable
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline, CubicSpline, make_smoothing_spline

from hrcsafe.errors import ConfigError, GeometryError
from hrcsafe.human._kernels import cubics_kernel
from hrcsafe.human.bone_frames import (
    _NO_VECTORS,
    ROOT_RATE_STEP_S,
    _assemble_state,
    _pose,
    _root_axes,
    _root_rates,
    _tree,
    bone_orientations,
    check_joint_positions,
    check_joint_valid,
)
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.human.state import HumanState

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

__all__ = ["HumanMotion", "JointPositions", "SampledMotion"]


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
    :func:`~hrcsafe.human.bone_frames.joint_state_valid` of the validity returned here (a joint
    *and* its parent known).
    """

    def joint_positions(self, t: float) -> tuple[FloatArray, BoolArray]:
        """Joint positions ``(J, 3)`` [m] at ``t`` [s] (NaN where unknown) and where known."""
        ...

    def joint_positions_many(self, times: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """:meth:`joint_positions` at each of ``times`` (N,) [s]: ``(N, J, 3)`` and ``(N, J)``,
        in one vectorised evaluation (the simulator scores every 1 ms step this way)."""
        ...


class _PartlyMoving:
    """States of a skeleton that holds a rest pose except for some joints (a scripted arm).

    The frames of the bones that the moving joints leave alone, the root frame and the sign
    reference (the rest pose's quaternions) are computed once; :meth:`state` redoes the others:
    the numbers of :func:`~hrcsafe.human.bone_frames.state_from_kinematics` with that sign
    reference and zero root rates.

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
    (:mod:`hrcsafe.human.bone_frames`).  A joint is valid at ``t`` when ``t`` lies in one of its
    stretches (within ``1e-6`` s of its ends): inside a gap, or in a stretch too short to fit, it
    is invalid.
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
        ``joint_valid`` is :func:`~hrcsafe.human.bone_frames.joint_state_valid` of the validity
        returned here.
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
