"""The controllers a cell can run, by name: the barrier filter and the industry baselines.

``cbf``
    The barrier safety filter (:class:`~hrcsafe.runtime.filter.SafetyFilter` with the barriers
    of the settings: :func:`~hrcsafe.control.barriers.barriers_from_settings`).
``ssm``
    ISO/TS 15066 speed and separation monitoring: the same QP without barrier rows, its speed
    scaled by :class:`~hrcsafe.control.baselines.SpeedSeparationMonitor`.
``zones``
    The green/yellow/red zones of Fig. 1 (:class:`~hrcsafe.control.baselines.SafetyZones`).
``none``
    The nominal controller alone (the same QP without barrier rows): no safety function.
"""

from __future__ import annotations

from hrcsafe.control.barriers import barriers_from_settings
from hrcsafe.control.baselines import (
    SafetyZones,
    SpeedScaling,
    SpeedSeparationMonitor,
    SsmSettings,
    ZoneSettings,
)
from hrcsafe.errors import ConfigError
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.braking_check import BrakingCheck
from hrcsafe.runtime.filter import SafetyFilter
from hrcsafe.runtime.stale_parts import StalePartBound
from hrcsafe.settings import ControllerSettings

CONTROLLERS = ("cbf", "ssm", "zones", "none")


def stale_part_bound(name: str, settings: ControllerSettings) -> StalePartBound | None:
    """The estimator's inflation of stale joints for controller ``name``
    (:mod:`hrcsafe.runtime.stale_parts`): the trusted age of ``cbf``'s braking check and
    separation rows (``None`` when both are off, and for the baselines, whose reaction time is
    the sensor's own, as ISO/TS 15066 takes it)."""
    return StalePartBound.from_controller(settings) if name == "cbf" else None


def build_controller(
    name: str,
    robot: RobotModel,
    skeleton: Skeleton,
    settings: ControllerSettings,
    *,
    path_speed: float,
    ssm: SsmSettings | None = None,
    zones: ZoneSettings | None = None,
) -> tuple[SafetyFilter, SpeedScaling | None]:
    """The safety filter and the speed-scaling function (if any) of controller ``name``.

    Parameters
    ----------
    name : {"cbf", "ssm", "zones", "none"}
        The controller (module docstring).
    robot, skeleton, settings
        The arm, the human model and the controller settings.
    path_speed : float
        The nominal motion's speed [m/s] at full scale (for ``ssm`` and ``zones``).
    ssm, zones : SsmSettings, ZoneSettings, optional
        The baselines' settings (defaults when not given).
    """
    if name not in CONTROLLERS:
        raise ConfigError("controller", name, f"one of {', '.join(CONTROLLERS)}")
    barriers = barriers_from_settings(robot, skeleton, settings) if name == "cbf" else []
    check = None
    if name == "cbf" and settings.braking_check:
        s = settings
        check = BrakingCheck(robot, skeleton, s.human_speed, s.reaction_time, s.max_deceleration)
    safety = SafetyFilter(
        robot, settings, barriers, joints_per_person=skeleton.n_joints, braking_check=check
    )
    if name == "ssm":
        return safety, SpeedSeparationMonitor(robot, skeleton, ssm or SsmSettings(), path_speed)
    if name == "zones":
        return safety, SafetyZones(robot, skeleton, zones or ZoneSettings(), path_speed)
    return safety, None
