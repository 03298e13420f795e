"""The safety runtime: everything that decides what the robot may do, and nothing else.

This package is the one home of the safety logic of Fig. 7; the simulator
(:mod:`hrcsafe.sim`) and a real cell (:mod:`hrcsafe.io`, ``hrcsafe live``) are its clients.  It
imports nothing from the simulator, the reports, the experiments or the benchmark.

:class:`HumanStateEstimator`
    Skeleton frames in, the human state out (stuck-frame filter, the bank of Kalman filters,
    hidden body parts, Skeleton Bones, the timeout).
:class:`SafetyFilter`
    One safety cycle: barrier rows, joint limits, the QP of eq. 17, the fallback; the nominal
    motion is the built-in path tracker or an external command.
:class:`SafetyRuntime`
    The multi-rate loop over a :class:`Clock` (a :class:`WallClock` or a
    :class:`SimulatedClock`) for any :class:`~hrcsafe.robot.interface.Robot`.
"""

from hrcsafe.control.nominal import (
    CartesianAcceleration,
    JointAcceleration,
    JointVelocity,
    NominalCommand,
    NominalPolicy,
    PathTracker,
)
from hrcsafe.robot.interface import JointState, Robot
from hrcsafe.runtime.calibration import calibrate_cell
from hrcsafe.runtime.clock import Clock, SimulatedClock, WallClock
from hrcsafe.runtime.controllers import CONTROLLERS, build_controller
from hrcsafe.runtime.estimator import Calibration, EstimatorCounters, HumanStateEstimator
from hrcsafe.runtime.filter import Command, SafetyFilter
from hrcsafe.runtime.hidden_parts import HiddenPartBound
from hrcsafe.runtime.runtime import (
    CycleObserver,
    HumanPerception,
    RuntimeStats,
    SafetyCycle,
    SafetyRuntime,
    Schedule,
)
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.tracking.sources import FrameReplay, SkeletonSource

__all__ = [
    "CONTROLLERS",
    "Calibration",
    "CartesianAcceleration",
    "Clock",
    "Command",
    "CycleObserver",
    "EstimatorCounters",
    "EstimatorSettings",
    "FrameReplay",
    "HiddenPartBound",
    "HumanPerception",
    "HumanStateEstimator",
    "JointAcceleration",
    "JointState",
    "JointVelocity",
    "NominalCommand",
    "NominalPolicy",
    "PathTracker",
    "Robot",
    "RuntimeStats",
    "SafetyCycle",
    "SafetyFilter",
    "SafetyRuntime",
    "Schedule",
    "SimulatedClock",
    "SkeletonSource",
    "WallClock",
    "build_controller",
    "calibrate_cell",
]
