"""Typed, validated settings: Table 1 of the paper and the measured ``default`` preset.

Every parameter of Table 1 is a named field here.  Two presets exist:

``paper``
    Table 1 exactly: optimizer, data fusion and Cartesian controller at 25 Hz, UR5 bridge at
    125 Hz, alpha = 1.4 rad/s^2, beta = 8 rad/s, gamma = 30, D_s = 0.10 m, a_E = 2, b_E = 1,
    K_P = K_D = diag(20, 20, 20, 10, 10, 10), the paper's barrier (eq. 10), link midpoints as
    control points, the 0.8-per-0.04-s fallback, the paper's Q in the orientation filters
    (:data:`hrcsafe.runtime.settings.PRESET_TRACKING`).
``default``
    What our measurements show keeps people safe with a UR5 at full task speed (see
    ``docs/presets.md`` for the figures): the optimizer at 500 Hz, alpha = 10 rad/s^2, the
    second-order (exponential) barrier, the closest point of each link's axis as control point,
    a velocity feed-forward in the PD law and a progress governor on the reference.

Settings are frozen dataclasses; :func:`controller_settings` builds one from a preset name and a
mapping of overrides (a scenario's ``[controller]`` table), validating names, types and ranges.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from hrcsafe.config import (
    Settings,
    choice,
    flag,
    from_table,
    integer,
    number,
    numbers,
)
from hrcsafe.errors import ConfigError

BarrierKind = Literal["paper", "hocbf"]
ControlPointKind = Literal["midpoint", "closest"]
FallbackKind = Literal["graded", "paper"]
PRESETS = ("default", "paper")


@dataclass(frozen=True)
class ControllerSettings(Settings):
    """Settings of the safety controller (Table 1, "Safety Optimizer" and "Cartesian Controller").

    Every field is checked when the object is built (:mod:`hrcsafe.config`); the ranges are
    in ``docs/scenarios.md``.

    Attributes
    ----------
    barrier : {"paper", "hocbf"}
        ``paper``: the barrier B_i of eq. 10 and the rows of eq. 14.
        ``hocbf``: the exponential (higher-order) barrier
        :math:`\\ddot h + k_1 \\dot h + k_0 h \\ge 0`.
    control_point : {"midpoint", "closest"}
        Point on each link's axis whose distance is constrained: the midpoint (paper, eq. 8) or
        the point of the axis closest to the human at that instant.
    period : float
        Optimizer period [s] (Table 1: 0.04 s).
    alpha : float
        Joint acceleration bound :math:`\\|\\ddot q\\|_\\infty \\le \\alpha` [rad/s^2].
    beta : float
        Joint velocity bound [rad/s]:
        :math:`\\|\\dot q + \\ddot q\\,\\Delta t\\|_\\infty \\le \\beta`.
    dt : float
        :math:`\\Delta t` of eq. 17 [s]; 0 means "the optimizer period".
    gamma : float
        Growth rate of eq. 4 / eq. 11 [1/s].
    ds : float
        Safety margin :math:`D_s` of eq. 9 [m].
    a_e, b_e : float
        Shape parameters of the barrier of eq. 10 [-, s^2/m^2].
    k0, k1 : float
        Gains of the exponential barrier [1/s^2, 1/s].
    kp, kd : tuple of 6 floats
        Diagonals of K_P [1/s^2] and K_D [1/s] of eq. 21 (linear xyz, then angular).
    feedforward : bool
        Add the reference acceleration to eq. 21 (the paper's law has none).
    damping : float
        Tikhonov term :math:`\\lambda\\|\\ddot q\\|^2` in the QP cost [-] (keeps it strictly convex
        at singularities).
    fallback_factor, fallback_period : float
        When the QP has no solution the commanded velocity is scaled by ``fallback_factor`` per
        ``fallback_period`` [s] (paper: 0.8 per 0.04 s), i.e. by
        ``fallback_factor ** (period / fallback_period)`` per optimizer step.  The pair must
        leave at most 10 % of the speed after one second (the fallback brakes).
    stop_speed : float
        Joint speed [rad/s] below which a braking robot is considered stopped.
    max_deceleration : float
        Hard joint deceleration limit [rad/s^2] of the arm, used for emergency braking when the
        human state is invalid (tracker timeout, NaN) and as a cap for the fallback.  At least
        1 rad/s^2: the arm must stop in a bounded distance (3 rad/s stops within 4.5 rad).
    max_human_age_s : float
        Oldest human state [s] the filter acts on: a state whose ``stamp`` is older than this
        at the cycle's time is stale, and the robot brakes.
    governor : bool
        Slow the reference's progress when the end effector lags behind it, so that a held-up
        robot resumes its path instead of chasing a reference that ran ahead.
    governor_error : float
        Tracking error [m] at which the reference stops advancing (it advances at full rate below
        a third of it).
    separation : bool
        Add the separation rows (:class:`~hrcsafe.control.barriers.SeparationBarrier`): each
        link's approach speed toward its closest body part bounded by what the arm can shed
        before a person approaching at ``human_speed`` closes the gap (``cbf`` only).  Off by
        default: they keep every link 0.3 m from a person it approaches, which costs the demo
        campaign a quarter of its completed tasks (``docs/safety.md``).
    human_speed : float
        Approach speed bound of any body part [m/s] (ISO 13855: 2.0); the rows take the larger
        of it and the body part's measured approach speed.
    reaction_time : float
        How old the tracked position may be plus the command's delay [s] (the person moves at
        ``human_speed`` meanwhile).
    approach_deceleration : float
        Largest deceleration of a link's approach [m/s^2] the separation rows rely on (a link
        gets less where its joints, at half of ``alpha``, cannot give it).
    braking_check : bool
        Check every command a second time, on its own code path
        (:class:`~hrcsafe.runtime.braking_check.BrakingCheck`): braking after it must keep every
        robot capsule clear of where each body part can be (``human_speed`` times
        ``reaction_time`` plus the time into the braking), or the command is blended toward
        braking as far as it takes, or the robot brakes now (``cbf`` only).  On by default:
        it is what keeps a person at up to ``human_speed`` from meeting a link still moving
        toward them, at a price in task time (``docs/safety.md`` section 9); the ``paper``
        preset has it off.
    body_parts : bool
        Besides each link's row toward its closest capsule (eq. 8), a row toward the closest
        capsule of every other body part within reach (``hocbf`` and separation rows; see
        :mod:`hrcsafe.control.barriers`).
    fallback : {"graded", "paper"}
        When the rows cannot all be met: ``graded`` solves a QP on the separation rows that
        decelerates every link's approach toward the person as fast as the joints allow (a
        slack on each) and brakes the rest, never asking a link to move away; ``paper`` scales
        the velocity by ``fallback_factor`` (Sec. 5.5).
    """

    section = "controller"

    barrier: BarrierKind = choice("hocbf", options=("paper", "hocbf"))
    control_point: ControlPointKind = choice("closest", options=("midpoint", "closest"))
    period: float = number(0.002, lo=0.001, hi=0.1, unit="s")
    alpha: float = number(10.0, lo=0.0, hi=1000.0, lo_open=True, unit="rad/s^2")
    beta: float = number(3.0, lo=0.0, hi=100.0, lo_open=True, unit="rad/s")
    dt: float = number(0.0, lo=0.0, hi=1.0, unit="s (0: the optimizer period)")
    gamma: float = number(30.0, lo=0.0, hi=1e4, lo_open=True, unit="1/s")
    ds: float = number(0.10, lo=0.0, hi=2.0, lo_open=True, unit="m")
    a_e: float = number(2.0, lo=0.0, hi=1e3, lo_open=True)
    b_e: float = number(1.0, lo=0.0, hi=1e3, lo_open=True, unit="s^2/m^2")
    k0: float = number(25.0, lo=0.0, hi=1e4, lo_open=True, unit="1/s^2")
    k1: float = number(10.0, lo=0.0, hi=1e3, lo_open=True, unit="1/s")
    kp: tuple[float, ...] = numbers(
        (100.0,) * 6, n=6, lo=0.0, hi=1e5, lo_open=True, unit="1/s^2 (x, y, z, rx, ry, rz)"
    )
    kd: tuple[float, ...] = numbers(
        (20.0,) * 6, n=6, lo=0.0, hi=1e4, lo_open=True, unit="1/s (x, y, z, rx, ry, rz)"
    )
    feedforward: bool = flag(True)
    damping: float = number(1e-4, lo=0.0, hi=1.0)
    fallback_factor: float = number(0.8, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    fallback_period: float = number(0.04, lo=0.0, hi=0.5, lo_open=True, unit="s")
    stop_speed: float = number(1e-3, lo=0.0, hi=0.1, lo_open=True, unit="rad/s")
    max_deceleration: float = number(15.0, lo=1.0, hi=1000.0, unit="rad/s^2")
    max_human_age_s: float = number(0.3, lo=0.0, hi=1.0, lo_open=True, unit="s")
    governor: bool = flag(True)
    governor_error: float = number(0.3, lo=0.0, hi=10.0, lo_open=True, unit="m")
    separation: bool = flag(False)
    human_speed: float = number(2.0, lo=0.0, hi=10.0, unit="m/s")
    reaction_time: float = number(0.1, lo=0.0, hi=1.0, unit="s")
    approach_deceleration: float = number(5.0, lo=0.1, hi=100.0, unit="m/s^2")
    braking_check: bool = flag(True)
    body_parts: bool = flag(True)
    fallback: FallbackKind = choice("graded", options=("graded", "paper"))

    @property
    def qp_dt(self) -> float:
        """The :math:`\\Delta t` of eq. 17 [s]."""
        return self.dt if self.dt > 0 else self.period

    @property
    def fallback_step_factor(self) -> float:
        """Velocity scale applied per optimizer step in the fallback: 0.8^(T / 0.04)."""
        return float(self.fallback_factor ** (self.period / self.fallback_period))

    def check(self) -> None:
        # the fallback must brake: at most 10 % of the speed left after one second
        left = self.fallback_factor ** (1.0 / self.fallback_period)
        if not left <= FALLBACK_LEFT_AFTER_1S:
            raise ConfigError(
                "controller.fallback_factor",
                self.fallback_factor,
                f"a factor per fallback_period = {self.fallback_period} s that leaves at most "
                f"{FALLBACK_LEFT_AFTER_1S:.0%} of the speed after 1 s (this one leaves "
                f"{left:.1%}): at most "
                f"{FALLBACK_LEFT_AFTER_1S**self.fallback_period:.4g}",
            )


#: The fallback's largest speed fraction left after one second (``ControllerSettings.check``).
FALLBACK_LEFT_AFTER_1S = 0.1


@dataclass(frozen=True)
class LoopSettings(Settings):
    """Rates of the closed loop (Fig. 7, Table 1).

    Attributes
    ----------
    sim_dt : float
        The loop's time step [s]: every period is a multiple of it (and, in simulation, the
        integration step of the robot and of the ground-truth metrics).
    bridge_period : float
        Period of the robot bridge [s] (Table 1: 0.008 s; ``default``: 0.002 s, the 500 Hz of a
        UR e-series RTDE interface): commands reach the robot at its ticks.  It must not exceed
        the optimizer period.
    tracker_period : float
        Period at which the data fusion publishes a human state to the controller [s]
        (Table 1: 0.04 s). 0 means "every optimizer step".
    watchdog_s : float
        The robot's watchdog [s]: an arm that receives no command for this long stops by itself
        (the simulated arm brakes at its stop deceleration; a UR arm through ur_rtde's
        ``setWatchdog``).  At least twice the bridge period (one late tick is not a stall).
    max_overruns : int
        Consecutive safety cycles over their deadline (a filter cycle whose compute time, or
        whose start's lateness, exceeds the optimizer period) after which the runtime stops
        the robot; it resumes with the first cycle on time.
    """

    section = "loop"

    sim_dt: float = number(0.001, lo=1e-4, hi=0.01, unit="s")
    bridge_period: float = number(0.002, lo=0.0, hi=0.008, lo_open=True, unit="s")
    tracker_period: float = number(0.0, lo=0.0, hi=0.1, unit="s (0: every optimizer cycle)")
    watchdog_s: float = number(0.02, lo=0.004, hi=1.0, unit="s")
    max_overruns: int = integer(3, lo=1, hi=1000)


PAPER_CONTROLLER = ControllerSettings(
    barrier="paper",
    control_point="midpoint",
    period=0.04,
    alpha=1.4,
    beta=8.0,
    dt=0.04,
    gamma=30.0,
    ds=0.10,
    a_e=2.0,
    b_e=1.0,
    kp=(20.0, 20.0, 20.0, 10.0, 10.0, 10.0),
    kd=(20.0, 20.0, 20.0, 10.0, 10.0, 10.0),
    feedforward=False,
    governor=False,
    separation=False,
    braking_check=False,
    body_parts=False,
    fallback="paper",
)
PAPER_LOOP = LoopSettings(bridge_period=0.008, tracker_period=0.04)

DEFAULT_CONTROLLER = ControllerSettings()
DEFAULT_LOOP = LoopSettings()


def preset(name: str) -> tuple[ControllerSettings, LoopSettings]:
    """Controller and loop settings of preset ``name`` (``"default"`` or ``"paper"``)."""
    if name == "paper":
        return PAPER_CONTROLLER, PAPER_LOOP
    if name == "default":
        return DEFAULT_CONTROLLER, DEFAULT_LOOP
    raise ConfigError("preset", name, f"one of {', '.join(PRESETS)}")


def check_rates(loop: LoopSettings, controller: ControllerSettings) -> None:
    """The rules between the loop's and the optimizer's periods: every period a multiple of
    ``loop.sim_dt``, and the bridge at least as fast as the optimizer (a bridge slower than
    the optimizer would hold commands longer than they were computed for)."""
    for name, p in (
        ("loop.bridge_period", loop.bridge_period),
        ("controller.period", controller.period),
        ("loop.tracker_period", loop.tracker_period),
    ):
        if p == 0:
            continue
        k = p / loop.sim_dt
        if abs(k - round(k)) > 1e-6 or round(k) < 1:
            raise ConfigError(name, p, f"a multiple of loop.sim_dt = {loop.sim_dt} s")
    if loop.bridge_period > controller.period + 1e-12:
        raise ConfigError(
            "loop.bridge_period",
            loop.bridge_period,
            f"at most the optimizer period controller.period = {controller.period} s",
        )
    if not loop.watchdog_s >= 2.0 * loop.bridge_period - 1e-12:
        raise ConfigError(
            "loop.watchdog_s",
            loop.watchdog_s,
            f"at least twice the bridge period loop.bridge_period = {loop.bridge_period} s",
        )


def controller_settings(
    preset_name: str = "default", overrides: dict[str, Any] | None = None
) -> ControllerSettings:
    """Preset ``preset_name`` with the ``[controller]`` table ``overrides`` applied."""
    base, _ = preset(preset_name)
    return from_table(ControllerSettings, overrides or {}, base=base)


def loop_settings(
    preset_name: str, controller: ControllerSettings, overrides: dict[str, Any] | None = None
) -> LoopSettings:
    """Loop settings of a preset with the ``[loop]`` table ``overrides``, checked against the
    controller's period (:func:`check_rates`)."""
    _, base = preset(preset_name)
    loop = from_table(LoopSettings, overrides or {}, base=base)
    check_rates(loop, controller)
    return loop
