r"""A second, independent check of every command: can the robot still brake clear of the people?

In the spirit of SARA shield's failsafe trajectory, and on its own code path (the robot's
capsules from Pinocchio, the capsule distances of :mod:`hrcsafe.geometry.capsules`, nothing of
the QP's rows or of the barrier kernel):

1. the state the command leads to after one optimizer period :math:`\Delta t`:
   :math:`q_1 = q + \dot q\Delta t + \tfrac12\ddot q\Delta t^2`, :math:`\dot q_1 = \dot q +
   \ddot q\Delta t`;
2. from there, every joint braking at the deceleration :math:`a` until it stops
   (:math:`T_k = |\dot q_{1,k}|/a`, standstill at :math:`T_s = \max_k T_k`), sampled at
   ``samples + 1`` instants; between two samples a point of capsule :math:`i` is at most
   :math:`\tfrac12\Delta\tau\, \sum_k |\dot q_{1,k}|\, L_{ik}` from the nearer sample
   (:math:`L_{ik}`, :attr:`~hrcsafe.robot.model.RobotModel.lever_bound`: how fast joint
   :math:`k` can move a point of capsule :math:`i`, in any pose), by which the capsule is grown;
3. where each body part can be at each sample's instant :math:`\tau_j`: its tracked capsule
   (inflated for hidden parts) grown by :math:`v_H\,(T_r + \Delta t + \tau_j +
   \Delta\tau/2)` (at most :math:`v_H\,(T_r + \Delta t + T_s)`), the speed bound
   ``human_speed`` times the reaction time, the period and the time into the braking (half a
   sample interval more: the arm between two samples is checked at the nearer one);
4. the command passes when every robot capsule of the braking trajectory is clear of every
   grown body part; otherwise the filter tries it blended a quarter, half and three quarters
   of the way toward braking, all three in one pass (:meth:`BrakingCheck.check_many`; the
   first blend that passes is sent), and brakes now if none does (``SafetyFilter`` mode
   ``brake``; ``docs/derivations.md`` 2e).

A robot at rest whose braking volume (its own capsules) is clear passes; a person already inside
the grown volume of a robot at rest makes every motion fail, so the robot waits until the person
has moved away: no robot motion can reach a person before it has stopped, whatever the person
does at up to ``human_speed``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrcsafe.geometry.capsules import min_capsule_distance
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState, inflated_radii
from hrcsafe.robot.model import RobotModel

FloatArray = NDArray[np.float64]


class BrakingCheckResult(NamedTuple):
    """The outcome of :meth:`BrakingCheck.check`.

    Attributes
    ----------
    ok : bool
        The command's braking trajectory stays clear of every grown body part.
    clearance : float
        The smallest clearance [m] (negative: overlap; ``inf``: nobody there).
    stop_time : float
        :math:`T_s` [s]: how long the robot needs to stop after the command.
    robot_capsule, human_capsule : int
        The closest pair (``-1`` when nobody is there).
    """

    ok: bool
    clearance: float
    stop_time: float
    robot_capsule: int
    human_capsule: int


class BrakingCheck:
    """The second check (module docstring).

    Parameters
    ----------
    robot : RobotModel
        The arm (every capsule is checked, not only the barrier links).
    skeleton : Skeleton
        The human model (one person or several stacked, as the filter takes them).
    human_speed : float
        :math:`v_H` [m/s], the speed bound of every body part (ISO 13855: 2.0).
    reaction_time : float
        :math:`T_r` [s]: how old the tracked position may be.
    deceleration : float
        :math:`a` [rad/s^2], every joint's braking deceleration (the filter's brake).
    samples : int
        Intervals of the sampled braking trajectory (>= 1).
    """

    def __init__(
        self,
        robot: RobotModel,
        skeleton: Skeleton,
        human_speed: float,
        reaction_time: float,
        deceleration: float,
        samples: int = 4,
    ) -> None:
        for name, v in (("human_speed", human_speed), ("reaction_time", reaction_time)):
            if not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, not {v}")
        if not (np.isfinite(deceleration) and deceleration > 0.0):
            raise ValueError(
                f"deceleration must be a finite number > 0 [rad/s^2], not {deceleration}"
            )
        if not (isinstance(samples, int) and samples >= 1):
            raise ValueError(f"samples must be an integer >= 1, not {samples!r}")
        self.robot = robot
        self.skeleton = skeleton
        self.human_speed = float(human_speed)
        self.reaction_time = float(reaction_time)
        self.deceleration = float(deceleration)
        self.samples = samples
        self._frac = np.linspace(0.0, 1.0, samples + 1)
        self._frac_mid = np.minimum(self._frac + 0.5 / samples, 1.0)
        self._lever_t = np.ascontiguousarray(robot.lever_bound.T, dtype=np.float64)
        self._last: tuple[HumanState, Any] | None = None
        self._indices: dict[int, tuple[NDArray[np.int64], NDArray[np.int64], FloatArray]] = {}

    def braking_trajectory(self, q1: FloatArray, qd1: FloatArray) -> tuple[FloatArray, float]:
        """Joint positions ``(samples + 1, nv)`` [rad] of braking from ``(q1, qd1)`` at the
        deceleration, and the time to standstill [s]."""
        Q, t_stop = self._trajectories(q1[None, :], qd1[None, :])
        return Q[0], float(t_stop[0])

    def _trajectories(self, q1: FloatArray, qd1: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`braking_trajectory` of ``B`` states ``(B, nv)``: ``(B, samples + 1, nv)``
        and ``(B,)``."""
        a = self.deceleration
        speed = np.abs(qd1)
        t_stop = speed.max(axis=1, initial=0.0) / a
        # each joint at tau_j stops at min(tau_j, T_k), T_k = |qd_k| / a
        tt = np.minimum(self._frac[None, :, None] * t_stop[:, None, None], (speed / a)[:, None, :])
        step = (speed[:, None, :] - (0.5 * a) * tt) * tt
        return q1[:, None, :] + np.sign(qd1)[:, None, :] * step, t_stop

    def _index(self, n_joints: int) -> tuple[NDArray[np.int64], NDArray[np.int64], FloatArray]:
        """Proximal and distal joints and radii [m] of every body capsule of ``n_joints``
        stacked joints (one person or several)."""
        idx = self._indices.get(n_joints)
        if idx is None:
            sk = self.skeleton
            people = n_joints // sk.n_joints
            off = (np.arange(people, dtype=np.int64) * sk.n_joints)[:, None]
            idx = (
                np.ascontiguousarray((sk.capsule_proximal[None, :] + off).ravel()),
                np.ascontiguousarray((sk.capsule_distal[None, :] + off).ravel()),
                np.ascontiguousarray(np.tile(sk.capsule_radius, people), dtype=np.float64),
            )
            self._indices[n_joints] = idx
        return idx

    def _people_of(
        self, human: HumanState, reuse: bool
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]] | None:
        """The body capsules of ``human`` (axis ends ``(m, 3)``, inflated radii, validity), or
        ``None`` when no capsule is valid; with ``reuse``, those of the previous call if it was
        for this same state (the filter checks the state of one cycle again for each blend)."""
        cached = self._last
        if reuse and cached is not None and cached[0] is human:
            return cached[1]
        jv = human.joint_valid
        prox, dist, radius = self._index(jv.shape[0])
        valid = jv[prox] & jv[dist]
        out = None
        if valid.any():
            pos = human.positions if jv.all() else np.where(jv[:, None], human.positions, 0.0)
            hr = np.ascontiguousarray(inflated_radii(radius, prox, dist, human), dtype=np.float64)
            out = (pos[prox], pos[dist], hr, valid)
        self._last = (human, out)
        return out

    def check(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        dt: float,
        human: HumanState,
        reuse: bool = False,
    ) -> BrakingCheckResult:
        """Whether the command ``qdd`` [rad/s^2], held for ``dt`` [s] from ``(q, qd)``, leaves a
        braking trajectory clear of where the people can be (module docstring).  ``reuse``:
        ``human`` is the very state of the previous call, unchanged (another command of the
        same cycle), and its capsules need not be rebuilt."""
        return self.check_many(q, qd, qdd[None, :], dt, human, reuse)[0]

    def check_many(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdds: FloatArray,
        dt: float,
        human: HumanState,
        reuse: bool = False,
    ) -> list[BrakingCheckResult]:
        """:meth:`check` of ``B`` commands ``qdds`` ``(B, nv)`` [rad/s^2] from the same state
        at once (the filter's blends toward braking), one result each.

        Raises
        ------
        ValueError
            ``qdds`` is not ``(B, nv)`` for the ``nv`` joints of ``q``.
        """
        if qdds.ndim != 2 or qdds.shape[1] != q.shape[0]:
            raise ValueError(
                f"check_many takes commands of shape (B, {q.shape[0]}), not {qdds.shape}"
            )
        q1 = q + qd * dt + 0.5 * qdds * dt * dt
        qd1 = qd + qdds * dt
        people = self._people_of(human, reuse)
        Q, t_stop = self._trajectories(q1, qd1)
        if people is None:
            return [BrakingCheckResult(True, float("inf"), float(t), -1, -1) for t in t_stop]
        ha, hb, hr, valid = people
        batch, k_samples, nv = Q.shape
        robot = self.robot
        ra, rb = robot.capsules_at_many(Q.reshape(-1, nv))
        n = robot.capsules.n
        ra = ra.reshape(batch, k_samples * n, 3)
        rb = rb.reshape(batch, k_samples * n, 3)
        step = t_stop / self.samples
        # how far a capsule's points can move between two samples (half of it: the nearer
        # sample), from the speeds of the joints that move it
        between = (0.5 * step)[:, None] * (np.abs(qd1) @ self._lever_t)
        # at sample j the arm is within `between` of where it is at any instant up to half a
        # step later, when a body part has moved at most v_H (T_r + dt + tau_j + step / 2)
        # (the growth is the same for every body part at a sample: it comes off the distance)
        # (tau_j = min(j + 1/2, samples) * step: half a step later, at most the standstill)
        tau = self._frac_mid[None, :] * t_stop[:, None]
        growth = self.human_speed * (self.reaction_time + dt + tau)
        # the growth of sample j taken onto its robot capsules' radii: every sample's capsules
        # in one distance call, the first smallest in sample order (a nan: never safe)
        rr = ((robot.capsules.radius + between)[:, None, :] + growth[:, :, None]).reshape(batch, -1)
        out = []
        for b in range(batch):
            d, i, j = min_capsule_distance(ra[b], rb[b], rr[b], ha, hb, hr, valid)
            out.append(BrakingCheckResult(d > 0.0, d, float(t_stop[b]), i % n if i >= 0 else -1, j))
        return out
