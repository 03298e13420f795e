"""The industry baselines: speed and separation monitoring (ISO/TS 15066) and safety zones.

Both keep the robot on its nominal path and only change *how fast* it moves along it: they give
the progress rate :math:`\\kappa \\in [0, 1]` of the nominal motion (time scaling), never the
path; the safety filter takes it as its ``speed_scale`` argument (with the same QP as the
barrier filter, without barrier rows).

``ssm`` -- speed and separation monitoring (ISO/TS 15066:2016, clause 5.5.4)
    The protective separation distance for a robot approaching at speed :math:`v_r`

    .. math::
       S_p = \\underbrace{v_h (T_r + T_s)}_{S_h} + \\underbrace{v_r T_r}_{S_r}
             + \\underbrace{v_r T_s / 2}_{S_s} + C + Z_d + Z_r

    must not exceed the current separation :math:`S`. Solving :math:`S_p(v_r) \\le S` for
    :math:`v_r` gives the allowed robot speed

    .. math:: v_{allowed} = \\frac{S - v_h(T_r + T_s) - C - Z_d - Z_r}{T_r + T_s/2}

    and :math:`\\kappa_{target} = \\mathrm{clip}(v_{allowed} / v_{path}, 0, 1)`. The human speed
    :math:`v_h` is ISO 13855's 1.6 m/s, 2.0 m/s when the separation is below 0.5 m, unless
    ``measured_human_speed`` uses the tracker's estimate. :math:`\\kappa` falls at most as fast as
    braking at ``deceleration`` [m/s^2] along the path allows, and rises at most at
    ``resume_rate``. See ``docs/ssm.md`` for the sources.
``zones`` -- the green / yellow / red zones of the paper's Fig. 1
    Full speed beyond ``yellow_m``, ``reduced_scale`` of it between ``red_m`` and ``yellow_m``,
    stop within ``red_m``; changes of :math:`\\kappa` are rate-limited in the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from hrcsafe.config import Settings, flag, number
from hrcsafe.errors import ConfigError
from hrcsafe.geometry.capsules import capsule_pair_distances
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState, inflated_radii
from hrcsafe.robot.model import RobotModel

FloatArray = NDArray[np.float64]

#: ISO 13855 approach speeds [m/s] and the separation [m] below which the higher one applies.
ISO13855_SPEED = 1.6
ISO13855_SPEED_NEAR = 2.0
ISO13855_NEAR_M = 0.5


@dataclass(frozen=True)
class SsmSettings(Settings):
    """Parameters of speed and separation monitoring (names after ISO/TS 15066, 5.5.4).

    Attributes
    ----------
    reaction_time_s : float
        :math:`T_r`: sensing + processing + robot reaction time [s].
    stopping_time_s : float
        :math:`T_s`: robot stopping time from full speed [s].
    intrusion_m : float
        :math:`C`: intrusion distance [m] (reach of a body part beyond the tracked capsules).
    sensor_uncertainty_m : float
        :math:`Z_d`: position uncertainty of the human measurement [m].
    robot_uncertainty_m : float
        :math:`Z_r`: position uncertainty of the robot [m].
    measured_human_speed : bool
        Use the tracker's human speed instead of ISO 13855's 1.6 / 2.0 m/s.
    deceleration : float
        Braking deceleration along the path [m/s^2] (the robot's limit).
    resume_rate : float
        Largest increase of :math:`\\kappa` per second [1/s].
    """

    section = "ssm"

    reaction_time_s: float = number(0.1, lo=0.0, hi=1.0, lo_open=True, unit="s")
    stopping_time_s: float = number(0.25, lo=0.0, hi=2.0, unit="s")
    intrusion_m: float = number(0.0, lo=0.0, hi=2.0, unit="m")
    sensor_uncertainty_m: float = number(0.05, lo=0.0, hi=1.0, unit="m")
    robot_uncertainty_m: float = number(0.01, lo=0.0, hi=1.0, unit="m")
    measured_human_speed: bool = flag(False)
    deceleration: float = number(3.0, lo=0.5, hi=100.0, unit="m/s^2")
    resume_rate: float = number(2.0, lo=0.0, hi=100.0, lo_open=True, unit="1/s")


@dataclass(frozen=True)
class ZoneSettings(Settings):
    """The zones of Fig. 1.

    Attributes
    ----------
    red_m : float
        Stop when the separation is below this [m].
    yellow_m : float
        Reduced speed below this [m].
    reduced_scale : float
        Speed scale in the yellow zone [-].
    deceleration, resume_rate : float
        As in :class:`SsmSettings`.
    """

    section = "zones"

    red_m: float = number(0.3, lo=0.0, hi=5.0, lo_open=True, unit="m")
    yellow_m: float = number(0.8, lo=0.0, hi=10.0, lo_open=True, unit="m")
    reduced_scale: float = number(0.3, lo=0.0, hi=1.0)
    deceleration: float = number(3.0, lo=0.5, hi=100.0, unit="m/s^2")
    resume_rate: float = number(2.0, lo=0.0, hi=100.0, lo_open=True, unit="1/s")

    def check(self) -> None:
        if not self.red_m < self.yellow_m:
            raise ConfigError(
                "zones.red_m", self.red_m, f"0 < red_m < yellow_m = {self.yellow_m} m"
            )


def protective_separation(v_r: float, v_h: float, s: SsmSettings) -> float:
    """:math:`S_p` [m] of ISO/TS 15066 for robot speed ``v_r`` and human speed ``v_h`` [m/s]."""
    tr, ts = s.reaction_time_s, s.stopping_time_s
    return (
        v_h * (tr + ts)
        + v_r * tr
        + v_r * ts / 2.0
        + s.intrusion_m
        + s.sensor_uncertainty_m
        + s.robot_uncertainty_m
    )


def iso13855_human_speed(separation: float) -> float:
    """1.6 m/s, or 2.0 m/s when the separation is below 0.5 m (ISO 13855)."""
    return ISO13855_SPEED_NEAR if separation < ISO13855_NEAR_M else ISO13855_SPEED


def allowed_robot_speed(separation: float, v_h: float, s: SsmSettings) -> float:
    """Largest robot speed [m/s] with :math:`S_p \\le S` (0 when a stopped robot is too close)."""
    tr, ts = s.reaction_time_s, s.stopping_time_s
    free = (
        separation
        - v_h * (tr + ts)
        - s.intrusion_m
        - s.sensor_uncertainty_m
        - s.robot_uncertainty_m
    )
    return max(0.0, free / (tr + ts / 2.0))


def zone_scale(separation: float, z: ZoneSettings) -> float:
    """Speed scale of the zone the separation falls in (1, ``reduced_scale`` or 0)."""
    if separation <= z.red_m:
        return 0.0
    if separation <= z.yellow_m:
        return z.reduced_scale
    return 1.0


class SpeedScaling(Protocol):
    """A safety function that scales the nominal motion's speed (the filter's
    ``speed_scale`` argument)."""

    name: str

    def scale(self, t: float, q: FloatArray, human: HumanState) -> float:
        """The speed scale :math:`\\kappa \\in [0, 1]` at time ``t`` [s] for the robot at ``q``."""
        ...


class SeparationScaling:
    """Speed scaling by the separation between the robot's and the person's capsules: the base
    of :class:`SpeedSeparationMonitor` and :class:`SafetyZones`.

    :math:`\\kappa` follows the law's target but falls at most as fast as braking at the
    law's ``deceleration`` along the path allows, and rises at most at ``resume_rate``; an
    unusable human state (invalid, non-finite) targets 0.

    Parameters
    ----------
    robot : RobotModel
        The arm and its capsules.
    skeleton : Skeleton
        The human model.
    path_speed : float
        The nominal motion's speed [m/s] at :math:`\\kappa = 1` (the path's cruise speed).
    """

    name = "separation"

    def __init__(
        self,
        robot: RobotModel,
        skeleton: Skeleton,
        settings: SsmSettings | ZoneSettings,
        path_speed: float,
    ) -> None:
        self.robot = robot
        self.skeleton = skeleton
        self.settings = settings
        self.path_speed = float(path_speed)
        self.kappa = 1.0
        self.separation = float("inf")
        self._last_t: float | None = None

    def _separation(self, q: FloatArray, human: HumanState) -> float:
        robot = self.robot
        sk = self.skeleton
        a, b = robot.capsules_at(q)
        ha, hb = sk.capsule_endpoints(human.positions)
        valid = sk.capsule_valid(human.joint_valid)
        if not valid.any():
            return float("inf")
        r_h = inflated_radii(sk.capsule_radius, sk.capsule_proximal, sk.capsule_distal, human)
        d = capsule_pair_distances(a, b, robot.capsules.radius, ha, hb, r_h, valid)
        return float(np.min(d.distance))

    def _target(self, human: HumanState) -> float:  # pragma: no cover - set by the subclasses
        raise NotImplementedError

    def scale(self, t: float, q: FloatArray, human: HumanState) -> float:
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        if human.valid and human.is_finite():
            self.separation = self._separation(q, human)
            target = self._target(human)
        else:
            self.separation = float("nan")
            target = 0.0
        # brake at the deceleration limit, resume at a bounded rate
        law = self.settings
        down = law.deceleration / self.path_speed * dt
        up = law.resume_rate * dt
        self.kappa = float(np.clip(target, self.kappa - down, self.kappa + up))
        self.kappa = min(1.0, max(0.0, self.kappa))
        return self.kappa


class SpeedSeparationMonitor(SeparationScaling):
    """ISO/TS 15066 speed and separation monitoring (``ssm``; module docstring)."""

    name = "ssm"
    settings: SsmSettings

    def _target(self, human: HumanState) -> float:
        d = self.separation
        if self.settings.measured_human_speed:
            v = human.velocities[human.joint_valid]
            v_h = float(np.max(np.linalg.norm(v, axis=1))) if v.size else ISO13855_SPEED
        else:
            v_h = iso13855_human_speed(d)
        return min(1.0, allowed_robot_speed(d, v_h, self.settings) / self.path_speed)


class SafetyZones(SeparationScaling):
    """The green / yellow / red zones of the paper's Fig. 1 (``zones``; module docstring)."""

    name = "zones"
    settings: ZoneSettings

    def _target(self, human: HumanState) -> float:
        return zone_scale(self.separation, self.settings)
