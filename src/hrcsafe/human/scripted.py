"""Scripted human motions with exact derivatives: a standing person and a right-hand reach.

Frames and body axes
--------------------
World = robot base frame, z up.  The person stands with the pelvis at ``pelvis`` [m] and faces
``yaw`` [rad] about world z: forward :math:`F = (\\cos\\psi, \\sin\\psi, 0)`, up
:math:`U = (0, 0, 1)`, left :math:`L = U \\times F`.  The default places the pelvis 0.9 m in
front of the robot base, facing it (``yaw = pi``), 0.15 m above the base: with the base on a
0.75 m table and 0.9 m legs, the feet are on the floor.

Reach (:class:`ScriptedReach`)
------------------------------
The right hand tip (joint ``r_hand``) moves on the straight line from its rest position to the
target with the minimum-jerk profile (Flash & Hogan 1985)

.. math::

    x(t) = x_0 + (x_1 - x_0)\\,s(\\tau), \\quad s = 10\\tau^3 - 15\\tau^4 + 6\\tau^5, \\quad
    \\tau = (t - t_0) / T,

so :math:`\\dot s = (30\\tau^2 - 60\\tau^3 + 30\\tau^4)/T`,
:math:`\\ddot s = (60\\tau - 180\\tau^2 + 120\\tau^3)/T^2` and the peak hand speed is
:math:`1.875\\,\\lVert x_1 - x_0 \\rVert / T` at :math:`\\tau = 1/2`.  It holds, withdraws the same
way, pauses and repeats.

The arm follows the hand by two-link inverse kinematics: the hand tip lies on the forearm line,
``hand`` beyond the wrist, so shoulder -> elbow (``upper_arm``) and elbow -> hand tip
(``forearm + hand``) form a two-link chain.  The elbow lies on the circle of solutions on the
side of a fixed *pole* direction (down, out and slightly back: a fixed swivel).  The elbow's
velocity and acceleration follow by the chain rule from the hand's exact ones,

.. math::

    \\dot e = Df(x)[\\dot x], \\qquad \\ddot e = Df(x)[\\ddot x] + D^2 f(x)[\\dot x, \\dot x],

with the directional derivatives of the IK map :math:`f` from fourth-order central differences
in space (step 1 mm; error below 1e-8 m/s^2), and the wrist is a fixed affine combination of
elbow and hand.  Everything but the right arm is still.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.errors import ConfigError
from hrcsafe.human.bone_frames import state_from_kinematics
from hrcsafe.human.motion import _PartlyMoving
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.human.state import HumanState

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

__all__ = [
    "MAX_HAND_SPEED",
    "MAX_REACH_FRACTION",
    "MIN_JERK_PEAK",
    "BodyDimensions",
    "ScriptedReach",
    "StandingHuman",
    "min_jerk",
]

#: Peak of the normalised minimum-jerk speed profile: max ds/dtau = 1.875.
MIN_JERK_PEAK = 1.875
#: Fastest peak hand speed [m/s] accepted (fast reaches peak at 1.5-2.5 m/s).
MAX_HAND_SPEED = 3.0
#: Farthest a target may be from the shoulder, as a fraction of the arm length: the stretched
#: arm is an IK singularity (infinite elbow speed).
MAX_REACH_FRACTION = 0.95
#: Space step [m] of the directional differences of the IK map.
_IK_STEP_M = 1e-3
#: The points of the fourth-order differences: -2, -1, 1, 2 steps along the direction.
_IK_OFFSETS = np.array([-2.0, -1.0, 1.0, 2.0])[:, None] * _IK_STEP_M


@dataclass(frozen=True)
class BodyDimensions:
    """Segment lengths [m] of an adult, and the rest pose of the arms.

    Attributes
    ----------
    pelvis_neck, neck_head : float
        Torso (pelvis -> neck) and neck -> head-top lengths.
    shoulder_offset, shoulder_drop : float
        Neck -> shoulder: sideways and downwards.
    upper_arm, forearm, hand : float
        Shoulder -> elbow, elbow -> wrist, wrist -> hand tip.
    hip_offset, hip_drop : float
        Pelvis -> hip: sideways and downwards.
    thigh, shank : float
        Hip -> knee, knee -> ankle (straight legs).
    rest_hand_forward, rest_hand_down : float
        Rest position of each hand tip relative to its shoulder: forward and down (relaxed arm,
        elbow slightly bent).
    elbow_pole : tuple of float
        Direction the elbows point to, as (outward, up, forward) components in the body frame.
    """

    pelvis_neck: float = 0.50
    neck_head: float = 0.25
    shoulder_offset: float = 0.18
    shoulder_drop: float = 0.04
    upper_arm: float = 0.29
    forearm: float = 0.26
    hand: float = 0.08
    hip_offset: float = 0.10
    hip_drop: float = 0.05
    thigh: float = 0.42
    shank: float = 0.42
    rest_hand_forward: float = 0.15
    rest_hand_down: float = 0.50
    elbow_pole: tuple[float, float, float] = (0.35, -1.0, -0.25)

    def __post_init__(self) -> None:
        for name in (
            "pelvis_neck",
            "neck_head",
            "shoulder_offset",
            "upper_arm",
            "forearm",
            "hand",
            "hip_offset",
            "thigh",
            "shank",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value < 2.0):
                raise ConfigError(f"body.{name}", value, "a length in (0, 2) m")
        for name in ("shoulder_drop", "hip_drop", "rest_hand_forward", "rest_hand_down"):
            value = getattr(self, name)
            if not (math.isfinite(value) and abs(value) < 2.0):
                raise ConfigError(f"body.{name}", value, "a finite offset below 2 m")
        if len(self.elbow_pole) != 3 or not np.isfinite(self.elbow_pole).all():
            raise ConfigError("body.elbow_pole", self.elbow_pole, "3 finite components")
        if np.linalg.norm(self.elbow_pole) < 1e-3:
            raise ConfigError("body.elbow_pole", self.elbow_pole, "a non-zero direction")
        rest = math.hypot(self.rest_hand_forward, self.rest_hand_down)
        lo, hi = abs(self.upper_arm - self.forearm - self.hand), self.arm_length
        if not (lo + 0.02 < rest < MAX_REACH_FRACTION * hi):
            raise ConfigError(
                "body.rest_hand_forward/rest_hand_down",
                (self.rest_hand_forward, self.rest_hand_down),
                f"a rest hand {lo + 0.02:.3f}-{MAX_REACH_FRACTION * hi:.3f} m from the shoulder "
                f"(it is {rest:.3f} m)",
            )

    @property
    def arm_length(self) -> float:
        """Shoulder -> hand tip with the arm stretched [m]."""
        return self.upper_arm + self.forearm + self.hand


def min_jerk(tau: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Minimum-jerk profile and its first two derivatives in normalised time.

    Parameters
    ----------
    tau : ArrayLike
        Normalised time; values outside [0, 1] are clamped (rest before, arrived after).

    Returns
    -------
    s, ds, dds : FloatArray
        :math:`s(\\tau)`, :math:`ds/d\\tau`, :math:`d^2s/d\\tau^2` (derivatives zero outside).
    """
    t = np.asarray(tau, dtype=float)
    inside = (t > 0.0) & (t < 1.0)
    c = np.clip(t, 0.0, 1.0)
    s = c**3 * (10.0 - 15.0 * c + 6.0 * c * c)
    ds = np.where(inside, 30.0 * c**2 * (1.0 - c) ** 2, 0.0)
    dds = np.where(inside, 60.0 * c * (1.0 - c) * (1.0 - 2.0 * c), 0.0)
    return s, ds, dds


def _min_jerk(tau: float) -> tuple[float, float, float]:
    """:func:`min_jerk` of one value in plain floats (the same numbers, far cheaper)."""
    if not tau > 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    return (
        tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau),
        30.0 * tau**2 * (1.0 - tau) ** 2,
        60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau),
    )


def _body_axes(yaw: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Left, up, forward unit vectors of a person facing ``yaw`` [rad]."""
    f = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    u = np.array([0.0, 0.0, 1.0])
    return np.cross(u, f), u, f


def _elbow(
    shoulder: FloatArray, hand: FloatArray, l1: float, l2: float, pole: FloatArray
) -> FloatArray:
    """Elbow of the two-link chain shoulder -(l1)- elbow -(l2)- hand on the side of ``pole``.

    Vectorised over leading dimensions of ``hand``.
    """
    d = hand - shoulder
    dist = np.sqrt(np.add.reduce(d * d, axis=-1, keepdims=True))  # np.linalg.norm, cheaper
    n = d / dist
    a = (l1 * l1 - l2 * l2 + dist * dist) / (2.0 * dist)
    rho = np.sqrt(np.maximum(l1 * l1 - a * a, 0.0))
    e1 = pole - np.add.reduce(pole * n, axis=-1, keepdims=True) * n
    e1 /= np.sqrt(np.add.reduce(e1 * e1, axis=-1, keepdims=True))
    return np.asarray(shoulder + a * n + rho * e1)


def _rest_pose(
    pelvis: FloatArray, yaw: float, body: BodyDimensions, skeleton: Skeleton
) -> tuple[FloatArray, dict[str, FloatArray]]:
    """Joint positions ``(J, 3)`` of the standing rest pose, and the two elbow pole vectors."""
    left, up, fwd = _body_axes(yaw)
    b = body
    pts: dict[str, FloatArray] = {"pelvis": pelvis.copy()}
    pts["neck"] = pelvis + b.pelvis_neck * up
    pts["head"] = pts["neck"] + b.neck_head * up
    poles = {}
    for side, out in (("l", left), ("r", -left)):
        sh = pts["neck"] + b.shoulder_offset * out - b.shoulder_drop * up
        hand = sh + b.rest_hand_forward * fwd - b.rest_hand_down * up
        pole = b.elbow_pole[0] * out + b.elbow_pole[1] * up + b.elbow_pole[2] * fwd
        poles[side] = pole
        el = _elbow(sh, hand, b.upper_arm, b.forearm + b.hand, pole)
        pts[f"{side}_shoulder"] = sh
        pts[f"{side}_elbow"] = el
        pts[f"{side}_wrist"] = el + b.forearm / (b.forearm + b.hand) * (hand - el)
        pts[f"{side}_hand"] = hand
        hip = pelvis + b.hip_offset * out - b.hip_drop * up
        pts[f"{side}_hip"] = hip
        pts[f"{side}_knee"] = hip - b.thigh * up
        pts[f"{side}_ankle"] = hip - (b.thigh + b.shank) * up
    missing = [n for n in skeleton.joint_names if n not in pts]
    if missing:
        raise ConfigError(
            "skeleton", skeleton.joint_names, f"the 17 standard joints (unknown: {missing})"
        )
    return np.stack([pts[n] for n in skeleton.joint_names]), poles


def _vector3(key: str, value: ArrayLike) -> FloatArray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise ConfigError(key, value, "3 finite coordinates [m]")
    return v


def _restamped(state: HumanState, t: float) -> HumanState:
    """A copy of ``state`` (independent arrays) stamped ``t`` [s]."""
    return HumanState(
        float(t),
        state.valid,
        state.positions.copy(),
        state.velocities.copy(),
        state.accelerations.copy(),
        state.quaternions.copy(),
        state.omega.copy(),
        state.alpha.copy(),
        state.joint_valid.copy(),
    )


@dataclass(frozen=True, eq=False)
class StandingHuman:
    """A person standing still in the rest pose (for calibration, Skeleton Bones, tests).

    Attributes
    ----------
    pelvis : tuple of float
        Pelvis position [m], world.
    yaw : float
        Facing direction [rad] about world z.
    body : BodyDimensions
        Segment lengths.
    duration : float
        Length [s] of the motion (the person stands before and after as well).
    skeleton : Skeleton or None
        Default :func:`~hrcsafe.human.skeleton.default_skeleton`.
    """

    pelvis: tuple[float, float, float] = (0.9, 0.0, 0.15)
    yaw: float = math.pi
    body: BodyDimensions = field(default_factory=BodyDimensions)
    duration: float = 10.0
    skeleton: Skeleton | None = None
    _state: HumanState = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError("duration", self.duration, "a finite duration > 0 s")
        if not math.isfinite(self.yaw):
            raise ConfigError("yaw", self.yaw, "a finite angle [rad]")
        sk = self.skeleton or default_skeleton()
        pelvis = _vector3("pelvis", self.pelvis)
        object.__setattr__(self, "pelvis", tuple(float(x) for x in pelvis))
        p, _ = _rest_pose(pelvis, self.yaw, self.body, sk)
        z = np.zeros_like(p)
        state = state_from_kinematics(0.0, p, z, z, np.ones(sk.n_joints, bool), sk, None, None)
        object.__setattr__(self, "_state", state)

    @property
    def positions(self) -> FloatArray:
        """Rest-pose joint positions ``(J, 3)`` [m] (a property: see :meth:`joint_positions`)."""
        return self._state.positions.copy()

    def joint_positions(self, t: float) -> tuple[FloatArray, BoolArray]:
        """Joint positions ``(J, 3)`` [m] at ``t`` [s] (the rest pose) and where known (all).

        The :class:`~hrcsafe.human.motion.JointPositions` protocol.
        """
        return self._state.positions.copy(), self._state.joint_valid.copy()

    def joint_positions_many(self, times: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """The rest pose at each of ``times`` (N,) [s]: ``(N, J, 3)`` [m] and ``(N, J)``."""
        n = np.asarray(times, dtype=float).reshape(-1).shape[0]
        s = self._state
        return np.broadcast_to(s.positions, (n, *s.positions.shape)).copy(), np.broadcast_to(
            s.joint_valid, (n, *s.joint_valid.shape)
        ).copy()

    def state(self, t: float) -> HumanState:
        """The (constant) state, stamped ``t`` [s]."""
        return _restamped(self._state, t)


@dataclass(frozen=True, eq=False)
class ScriptedReach:
    """A standing person whose right (or left) hand reaches to a target and back (minimum
    jerk).

    Timeline: rest until ``t_start``; then ``repeats`` times: reach (``reach_s``), hold
    (``hold_s``), withdraw (``withdraw_s``), and ``pause_s`` at rest between repeats; rest for
    ``tail_s`` after the last withdrawal.  Give either ``reach_s`` or ``peak_speed`` (the peak
    hand speed of the reach, :math:`1.875\\,d / T`); with neither the reach peaks at 1.0 m/s.
    ``withdraw_s`` defaults to the reach duration.

    Attributes
    ----------
    target : tuple of float
        Point [m], world, that the hand tip reaches.
    hand : {"right", "left"}
        The hand that reaches (``r_hand`` or ``l_hand``; the other arm stays at rest).
    pelvis, yaw, body, skeleton
        As for :class:`StandingHuman`.
    t_start, hold_s, pause_s, tail_s : float
        Times [s] (see above).
    reach_s, withdraw_s : float or None
        Durations [s] of the reach and of the withdrawal.
    peak_speed : float or None
        Peak hand speed [m/s] of the reach, instead of ``reach_s``.
    repeats : int
        Number of reaches.

    Raises
    ------
    ConfigError
        For a target out of the arm's reach (the message names the distance and the arm
        length), too close to the shoulder, a straight hand path that the arm cannot follow,
        both or bad ``reach_s`` / ``peak_speed``, a peak speed above :data:`MAX_HAND_SPEED`, or
        bad times.
    """

    target: tuple[float, float, float]
    pelvis: tuple[float, float, float] = (0.9, 0.0, 0.15)
    hand: str = "right"
    yaw: float = math.pi
    body: BodyDimensions = field(default_factory=BodyDimensions)
    t_start: float = 0.5
    reach_s: float | None = None
    peak_speed: float | None = None
    hold_s: float = 1.0
    withdraw_s: float | None = None
    repeats: int = 1
    pause_s: float = 0.5
    tail_s: float = 0.5
    skeleton: Skeleton | None = None
    _rest: FloatArray = field(init=False, repr=False, compare=False)
    _pole: FloatArray = field(init=False, repr=False, compare=False)
    _reach: float = field(init=False, repr=False, compare=False)
    _withdraw: float = field(init=False, repr=False, compare=False)
    _sk: Skeleton = field(init=False, repr=False, compare=False)
    _fast: _ArmCache = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        sk = self.skeleton or default_skeleton()
        target = _vector3("target", self.target)
        pelvis = _vector3("pelvis", self.pelvis)
        object.__setattr__(self, "target", tuple(float(x) for x in target))
        object.__setattr__(self, "pelvis", tuple(float(x) for x in pelvis))
        if not math.isfinite(self.yaw):
            raise ConfigError("yaw", self.yaw, "a finite angle [rad]")
        for key in ("t_start", "hold_s", "pause_s", "tail_s"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(key, value, "a finite time >= 0 s")
        if not (isinstance(self.repeats, int) and self.repeats >= 1):
            raise ConfigError("repeats", self.repeats, "an integer >= 1")
        if self.hand not in ("right", "left"):
            raise ConfigError("hand", self.hand, '"right" or "left"')
        side = self.hand[0]
        rest, poles = _rest_pose(pelvis, self.yaw, self.body, sk)
        names = sk.joint_names
        shoulder = rest[names.index(f"{side}_shoulder")]
        hand0 = rest[names.index(f"{side}_hand")]
        self._check_reachable(shoulder, hand0, target, poles[side])
        dist = float(np.linalg.norm(target - hand0))
        if self.reach_s is not None and self.peak_speed is not None:
            raise ConfigError(
                "reach_s/peak_speed", (self.reach_s, self.peak_speed), "only one of the two"
            )
        if self.peak_speed is not None:
            v = self.peak_speed
            if not (math.isfinite(v) and 0.0 < v <= MAX_HAND_SPEED):
                raise ConfigError("peak_speed", v, f"a speed in (0, {MAX_HAND_SPEED}] m/s")
            reach = MIN_JERK_PEAK * dist / v
        elif self.reach_s is not None:
            reach = self.reach_s
            if not (math.isfinite(reach) and reach > 0.0):
                raise ConfigError("reach_s", reach, "a finite duration > 0 s")
        else:
            reach = MIN_JERK_PEAK * dist / 1.0
        withdraw = reach if self.withdraw_s is None else self.withdraw_s
        if not (math.isfinite(withdraw) and withdraw > 0.0):
            raise ConfigError("withdraw_s", withdraw, "a finite duration > 0 s")
        peak = MIN_JERK_PEAK * dist / min(reach, withdraw)
        if peak > MAX_HAND_SPEED:
            raise ConfigError(
                "reach_s/withdraw_s",
                (reach, withdraw),
                f"durations giving a peak hand speed <= {MAX_HAND_SPEED} m/s over {dist:.3f} m "
                f"(they give {peak:.2f} m/s)",
            )
        object.__setattr__(self, "_sk", sk)
        object.__setattr__(self, "_rest", rest)
        object.__setattr__(self, "_pole", poles[side])
        object.__setattr__(self, "_reach", float(reach))
        object.__setattr__(self, "_withdraw", float(withdraw))
        object.__setattr__(self, "_fast", _ArmCache.of(rest, target, sk, self.body, side))

    def _check_reachable(
        self, shoulder: FloatArray, hand0: FloatArray, target: FloatArray, pole: FloatArray
    ) -> None:
        b = self.body
        arm = b.arm_length
        dist = float(np.linalg.norm(target - shoulder))
        if dist > MAX_REACH_FRACTION * arm:
            raise ConfigError(
                "target",
                self.target,
                f"a point the {self.hand} arm can reach: it is {dist:.3f} m from the {self.hand} "
                "shoulder "
                f"{np.round(shoulder, 3).tolist()}, the arm is {arm:.3f} m long (upper arm "
                f"{b.upper_arm} + forearm {b.forearm} + hand {b.hand}), usable up to "
                f"{MAX_REACH_FRACTION * arm:.3f} m; move the target or the person closer",
            )
        inner = abs(b.upper_arm - b.forearm - b.hand) + 0.05
        s = np.linspace(0.0, 1.0, 201)[:, None]
        path = hand0 + s * (target - hand0)
        d = np.linalg.norm(path - shoulder, axis=1)
        if d.min() < inner:
            raise ConfigError(
                "target",
                self.target,
                f"a hand path that keeps {inner:.3f} m from the {self.hand} shoulder (it passes "
                f"{d.min():.3f} m from it)",
            )
        n = (path - shoulder) / d[:, None]
        pole_u = pole / np.linalg.norm(pole)
        if (np.linalg.norm(np.cross(n, pole_u), axis=1) < 0.15).any():
            raise ConfigError(
                "target",
                self.target,
                "a hand path that does not pass along the elbow pole direction (the elbow "
                "would flip); move the target",
            )

    # ---- timing ------------------------------------------------------------------------

    @property
    def reach_duration(self) -> float:
        """Duration [s] of each reach."""
        return self._reach

    @property
    def withdraw_duration(self) -> float:
        """Duration [s] of each withdrawal."""
        return self._withdraw

    @property
    def cycle_s(self) -> float:
        """Reach + hold + withdraw [s]."""
        return self._reach + self.hold_s + self._withdraw

    @property
    def duration(self) -> float:
        """End [s] of the motion (after the tail rest)."""
        n = self.repeats
        return self.t_start + n * self.cycle_s + (n - 1) * self.pause_s + self.tail_s

    @property
    def reach_distance(self) -> float:
        """Straight-line distance [m] from the rest hand to the target."""
        return float(np.linalg.norm(self._hand_target - self._hand_rest))

    @property
    def peak_hand_speed(self) -> float:
        """Peak hand speed [m/s] over the motion: :math:`1.875\\,d / \\min(T_r, T_w)`."""
        return MIN_JERK_PEAK * self.reach_distance / min(self._reach, self._withdraw)

    @property
    def rest_positions(self) -> FloatArray:
        """Rest-pose joint positions ``(J, 3)`` [m]."""
        return self._rest.copy()

    @property
    def _hand_rest(self) -> FloatArray:
        return self._fast.hand0

    @property
    def _hand_target(self) -> FloatArray:
        return np.asarray(self.target, dtype=float)

    def phase(self, t: float) -> tuple[float, float, float]:
        """Path parameter :math:`s` (0 rest, 1 target) and its first two time derivatives."""
        k = self.t_start
        for _ in range(self.repeats):
            if t < k + self._reach:
                s, ds, dds = _min_jerk((t - k) / self._reach)
                return s, ds / self._reach, dds / self._reach**2
            k += self._reach
            if t < k + self.hold_s:
                return 1.0, 0.0, 0.0
            k += self.hold_s
            if t < k + self._withdraw:
                s, ds, dds = _min_jerk((t - k) / self._withdraw)
                return 1.0 - s, -ds / self._withdraw, -dds / self._withdraw**2
            k += self._withdraw + self.pause_s
            if t < k:
                return 0.0, 0.0, 0.0
        return 0.0, 0.0, 0.0

    # ---- kinematics --------------------------------------------------------------------

    def _arm(self, hand: FloatArray) -> FloatArray:
        b = self.body
        return _elbow(self._fast.shoulder, hand, b.upper_arm, b.forearm + b.hand, self._pole)

    def _elbow_derivatives(
        self, hand: FloatArray, v: FloatArray, a: FloatArray
    ) -> tuple[list[float], list[float], list[float]]:
        """Elbow position, velocity, acceleration from the hand's (chain rule, module doc)."""
        h = _IK_STEP_M
        # the IK map at the hand and at 2 x 2 points along each non-zero direction, in one call
        dirs = [(w, n) for w in (v, a) if (n := math.sqrt(float(w @ w))) != 0.0]
        if dirs:
            u = np.array([w / n for w, n in dirs])  # unit directions
            points = np.concatenate([hand[None], (hand + _IK_OFFSETS * u[:, None]).reshape(-1, 3)])
        else:
            points = hand[None]
        e = self._arm(points).tolist()
        e0, dv, dvv, da = e[0], [0.0] * 3, [0.0] * 3, [0.0] * 3
        for i, (w, n) in enumerate(dirs):  # fourth-order differences, in plain floats
            em2, em1, ep1, ep2 = e[1 + 4 * i : 5 + 4 * i]
            d1 = [
                n * ((p2 - 8.0 * p1 + 8.0 * q1 - q2) / (12.0 * h))
                for p2, p1, q1, q2 in zip(em2, em1, ep1, ep2, strict=True)
            ]
            if w is v:
                dv = d1
                dvv = [
                    n * n * ((-p2 + 16.0 * p1 - 30.0 * p0 + 16.0 * q1 - q2) / (12.0 * h * h))
                    for p2, p1, p0, q1, q2 in zip(em2, em1, e0, ep1, ep2, strict=True)
                ]
            else:
                da = d1
        return e0, dv, [x + y for x, y in zip(da, dvv, strict=True)]

    def kinematics(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Joint positions [m], velocities [m/s], accelerations [m/s^2], each ``(J, 3)``."""
        return self._kinematics(*self.phase(t))

    def _kinematics(
        self, s: float, ds: float, dds: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        f = self._fast
        hand = f.hand0 + s * f.delta
        hv, ha = ds * f.delta, dds * f.delta
        e, ev, ea = self._elbow_derivatives(hand, hv, ha)
        c = f.wrist_ratio
        hands = (hand.tolist(), hv.tolist(), ha.tolist())
        wrists = [
            [x + c * (y - x) for x, y in zip(u, w, strict=True)]
            for u, w in zip((e, ev, ea), hands, strict=True)
        ]
        rows = np.array([e, wrists[0], hands[0], ev, wrists[1], hands[1], ea, wrists[2], hands[2]])
        p, v, a = self._rest.copy(), f.zero.copy(), f.zero.copy()
        arm = f.arm_index
        p[arm], v[arm], a[arm] = rows[:3], rows[3:6], rows[6:]
        return p, v, a

    def positions(self, t: float) -> tuple[FloatArray, BoolArray]:
        """Joint positions ``(J, 3)`` [m] at ``t`` [s] and where known (all), as in :meth:`state`.

        About a fifth of the cost of :meth:`state` (no derivatives, no frames).
        """
        f = self._fast
        hand = f.hand0 + self.phase(t)[0] * f.delta
        e = self._arm(hand)
        p = self._rest.copy()
        ie, iw, ih = f.arm
        p[ie], p[iw], p[ih] = e, e + f.wrist_ratio * (hand - e), hand
        return p, np.ones(len(p), dtype=bool)

    def joint_positions(self, t: float) -> tuple[FloatArray, BoolArray]:
        """The same as :meth:`positions` (the :class:`~hrcsafe.human.motion.JointPositions`
        protocol)."""
        return self.positions(t)

    def phase_many(self, times: ArrayLike) -> FloatArray:
        """The path parameter :math:`s` of :meth:`phase` at each of ``times`` (N,) [s]."""
        t = np.asarray(times, dtype=float).reshape(-1)
        s = np.zeros_like(t)
        k = self.t_start
        for _ in range(self.repeats):
            reach = (t >= k) & (t < k + self._reach)
            s = np.where(reach, min_jerk((t - k) / self._reach)[0], s)
            k += self._reach
            s = np.where((t >= k) & (t < k + self.hold_s), 1.0, s)
            k += self.hold_s
            back = (t >= k) & (t < k + self._withdraw)
            s = np.where(back, 1.0 - min_jerk((t - k) / self._withdraw)[0], s)
            k += self._withdraw + self.pause_s
        return s

    def joint_positions_many(self, times: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """:meth:`positions` at each of ``times`` (N,) [s], vectorised over the times:
        ``(N, J, 3)`` [m] and ``(N, J)`` (all known)."""
        f = self._fast
        hand = f.hand0 + self.phase_many(times)[:, None] * f.delta  # (N, 3)
        e = self._arm(hand)
        p = np.repeat(self._rest[None], len(hand), axis=0)
        ie, iw, ih = f.arm
        p[:, ie], p[:, iw], p[:, ih] = e, e + f.wrist_ratio * (hand - e), hand
        return p, np.ones(p.shape[:2], dtype=bool)

    def state(self, t: float) -> HumanState:
        """True state at ``t`` [s]; quaternion signs agree with the rest pose's.

        Only the reaching arm's three bones are recomputed (the rest of the body keeps its rest
        frames); the states at rest and at the target, which hold still, are kept.
        """
        s, ds, dds = self.phase(t)
        f = self._fast
        still = ds == 0.0 and dds == 0.0
        if still and s in f.still:
            return _restamped(f.still[s], t)
        p, v, a = self._kinematics(s, ds, dds)
        state = f.body.state(t, p, v, a)
        if still:
            f.still[s] = _restamped(state, t)
        return state


@dataclass(frozen=True, eq=False)
class _ArmCache:
    """What :class:`ScriptedReach` keeps: only the reaching arm moves."""

    body: _PartlyMoving  # the rest pose, for states with the arm moved
    arm: tuple[int, int, int]  # elbow, wrist, hand tip
    arm_index: IntArray
    zero: FloatArray  # (J, 3)
    shoulder: FloatArray
    hand0: FloatArray
    delta: FloatArray  # target - rest hand [m]
    wrist_ratio: float  # wrist = elbow + ratio (hand - elbow)
    still: dict[float, HumanState]  # states at rest (s = 0) and at the target (s = 1)

    @staticmethod
    def of(
        rest: FloatArray, target: FloatArray, sk: Skeleton, body: BodyDimensions, side: str = "r"
    ) -> _ArmCache:
        names = sk.joint_names
        arm = (
            names.index(f"{side}_elbow"),
            names.index(f"{side}_wrist"),
            names.index(f"{side}_hand"),
        )
        return _ArmCache(
            body=_PartlyMoving(rest, arm, sk),
            arm=arm,
            arm_index=np.array(arm),
            zero=np.zeros_like(rest),
            shoulder=rest[names.index(f"{side}_shoulder")],
            hand0=rest[arm[2]],
            delta=target - rest[arm[2]],
            wrist_ratio=body.forearm / (body.forearm + body.hand),
            still={},
        )
