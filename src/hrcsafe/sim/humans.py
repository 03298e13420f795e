"""The human end of the loop: motions from a scenario, and how the controller perceives them.

:func:`build_human` turns a scenario's ``[human]`` table into a ground-truth
:class:`~hrcsafe.human.motion.HumanMotion` expressed in the robot base frame.
A :class:`Perception` produces the :class:`HumanState` the controller sees:

``ground_truth``
    The true state (issue 2's set-up: the capsules of a scripted or recorded motion).
``cameras``
    Simulated skeleton cameras -> calibration -> bank of Kalman filters -> Skeleton Bones
    (:mod:`hrcsafe.sim.tracking_chain`).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import ConfigError
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.motion import HumanMotion
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState

FloatArray = NDArray[np.float64]

HUMAN_KINDS = ("scripted", "vicon", "none")


class Perception(Protocol):
    """How the controller learns about the human."""

    mode: str

    def observe(self, t: float, q: FloatArray) -> HumanState:
        """The human state available to the controller at time ``t`` (robot at ``q``)."""
        ...

    def truth_many(self, times: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]] | None:
        """True joint positions ``(N, J, 3)`` [m] and where they are known ``(N, J)``, at each
        of ``times`` (N,) [s], for scoring after the run (``None`` when there is no human)."""
        ...

    def summary(self) -> dict[str, Any]:
        """Extra keys for the run summary."""
        ...


def transform_state(state: HumanState, T: RigidTransform) -> HumanState:
    """Express a human state in another frame (positions, vectors and orientations)."""
    return HumanState(
        stamp=state.stamp,
        valid=state.valid,
        positions=T.apply(state.positions),
        velocities=T.apply_vector(state.velocities),
        accelerations=T.apply_vector(state.accelerations),
        quaternions=T.apply_quat(state.quaternions),
        omega=T.apply_vector(state.omega),
        alpha=T.apply_vector(state.alpha),
        joint_valid=state.joint_valid,
    )


class FramedMotion:
    """A motion given in the world frame, read in the robot base frame."""

    def __init__(self, motion: HumanMotion, world_to_base: RigidTransform) -> None:
        self.motion = motion
        self.world_to_base = world_to_base
        self.duration = motion.duration
        # decided once: most scenarios put the robot base at the world origin
        self._identity = bool(
            np.allclose(world_to_base.rotation, np.eye(3)) and not world_to_base.translation.any()
        )

    def state(self, t: float) -> HumanState:
        s = self.motion.state(t)
        return s if self._identity else transform_state(s, self.world_to_base)

    def joint_positions(self, t: float) -> tuple[FloatArray, NDArray[np.bool_]]:
        p, v = joint_positions(self.motion, t)
        return (p, v) if self._identity else (self.world_to_base.apply(p), v)

    def joint_positions_many(self, times: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        p, v = joint_positions_many(self.motion, times)
        return (p, v) if self._identity else (self.world_to_base.apply(p), v)


def joint_positions(motion: Any, t: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Joint positions and validity of any motion, the cheap way when it has one."""
    fast = getattr(motion, "joint_positions", None)
    if fast is not None:
        p, v = fast(t)
        return np.asarray(p, dtype=float), np.asarray(v, dtype=bool)
    s = motion.state(t)
    return s.positions, s.joint_valid


def joint_positions_many(motion: Any, times: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Joint positions ``(N, J, 3)`` [m] and validity ``(N, J)`` of any motion at ``times``
    (N,) [s]: one vectorised call when the motion has ``joint_positions_many``, else one
    :func:`joint_positions` per time."""
    ts = np.asarray(times, dtype=float).reshape(-1)
    fast = getattr(motion, "joint_positions_many", None)
    if fast is not None:
        p, v = fast(ts)
        return np.asarray(p, dtype=float), np.asarray(v, dtype=bool)
    pairs = [joint_positions(motion, float(t)) for t in ts]
    if not pairs:
        n = len(motion.state(0.0).joint_valid)
        return np.empty((0, n, 3)), np.empty((0, n), dtype=bool)
    return np.stack([p for p, _ in pairs]), np.stack([v for _, v in pairs])


class NoHuman:
    """An empty workspace."""

    duration = float("inf")

    def __init__(self, skeleton: Skeleton) -> None:
        self._n = skeleton.n_joints

    def state(self, t: float) -> HumanState:
        return HumanState(
            stamp=t,
            valid=True,
            positions=np.zeros((self._n, 3)),
            velocities=np.zeros((self._n, 3)),
            accelerations=np.zeros((self._n, 3)),
            quaternions=np.tile([1.0, 0.0, 0.0, 0.0], (self._n, 1)),
            omega=np.zeros((self._n, 3)),
            alpha=np.zeros((self._n, 3)),
            joint_valid=np.zeros(self._n, dtype=bool),
        )

    def joint_positions_many(self, times: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        n = np.asarray(times).reshape(-1).shape[0]
        return np.full((n, self._n, 3), np.nan), np.zeros((n, self._n), dtype=bool)


_SCRIPTED_KEYS = {
    "kind",
    "pelvis_xyz",
    "yaw_deg",
    "target_xyz",
    "start_s",
    "reach_s",
    "peak_speed",
    "hold_s",
    "withdraw_s",
    "repeats",
    "pause_s",
}


def scripted_from_spec(spec: dict[str, Any], skeleton: Skeleton) -> HumanMotion:
    """A :class:`~hrcsafe.human.scripted.ScriptedReach` from a ``[human]`` table."""
    from hrcsafe.human.scripted import ScriptedReach
    from hrcsafe.sim.scenario import check_settings_table, number, vector

    check_settings_table(spec, _SCRIPTED_KEYS, "human")
    opt: dict[str, Any] = {}
    for key, name in (
        ("reach_s", "reach_s"),
        ("peak_speed", "peak_speed"),
        ("withdraw_s", "withdraw_s"),
    ):
        if key in spec:
            opt[name] = number(spec, key, "human", positive=True)
    if "repeats" in spec:
        r = spec["repeats"]
        if isinstance(r, bool) or not isinstance(r, int) or r < 1:
            raise ConfigError("human.repeats", r, "an integer >= 1")
        opt["repeats"] = r
    try:
        return ScriptedReach(
            target=vector(spec, "target_xyz", "human"),  # type: ignore[arg-type]
            pelvis=vector(spec, "pelvis_xyz", "human"),  # type: ignore[arg-type]
            yaw=float(np.radians(number(spec, "yaw_deg", "human", default=180.0))),
            t_start=number(spec, "start_s", "human", default=0.5, nonneg=True),
            hold_s=number(spec, "hold_s", "human", default=1.0, nonneg=True),
            pause_s=number(spec, "pause_s", "human", default=0.5, nonneg=True),
            skeleton=skeleton,
            **opt,
        )
    except ConfigError as exc:
        if exc.key.startswith("human."):
            raise
        raise ConfigError(f"human.{exc.key}", exc.value, exc.expected) from None


_VICON_KEYS = {
    "kind",
    "recording",
    "data_dir",
    "offset_xyz",
    "offset_rpy_deg",
    "start_s",
    "speed",
    "smoothing",
}


def vicon_from_spec(spec: dict[str, Any], skeleton: Skeleton) -> HumanMotion:
    """A Vicon recording placed in the world, from a ``[human]`` table.

    ``start_s`` skips that much of the recording (it plays from that point at ``t = 0``);
    ``speed`` scales its time; ``smoothing`` is the smoothing-spline parameter of
    :class:`~hrcsafe.human.motion.SampledMotion` (default 1e-3: the raw 100 Hz marker data
    differentiated twice gives accelerations of hundreds of m/s^2 and, at gap edges and marker
    glitches, speeds of up to 9 m/s; 0 interpolates exactly).
    """
    from hrcsafe.human.vicon import RecordingRegistry
    from hrcsafe.sim.scenario import check_settings_table, number, vector

    check_settings_table(spec, _VICON_KEYS, "human")
    name = spec.get("recording")
    if not isinstance(name, str) or not name:
        raise ConfigError("human.recording", name, "the name of a recording (a CSV file stem)")
    registry = RecordingRegistry.discover(spec.get("data_dir"))
    rec = registry.load(name, skeleton)
    offset = RigidTransform.from_rpy_xyz(
        np.radians(vector(spec, "offset_rpy_deg", "human", default=(0.0, 0.0, 0.0))),
        vector(spec, "offset_xyz", "human", default=(0.0, 0.0, 0.0)),
    )
    speed = number(spec, "speed", "human", default=1.0, positive=True)
    start = number(spec, "start_s", "human", default=0.0, nonneg=True)
    if start >= rec.duration:
        raise ConfigError(
            "human.start_s", start, f"a time within the recording ({rec.duration:.1f} s)"
        )
    smoothing = number(spec, "smoothing", "human", default=1e-3, nonneg=True) or None
    return rec.motion(offset, time_offset=-start / speed, speed=speed, smoothing=smoothing)


def build_human(
    spec: dict[str, Any], skeleton: Skeleton, world_to_base: RigidTransform
) -> HumanMotion:
    """The ground-truth motion of a scenario's ``[human]`` table, in the robot base frame."""
    kind = spec.get("kind", "none")
    if kind == "none":
        return NoHuman(skeleton)
    if kind == "scripted":
        return FramedMotion(scripted_from_spec(spec, skeleton), world_to_base)
    if kind == "vicon":
        return FramedMotion(vicon_from_spec(spec, skeleton), world_to_base)
    raise ConfigError("human.kind", kind, f"one of {', '.join(HUMAN_KINDS)}")


class GroundTruthPerception:
    """The controller sees the true human state (optionally delayed by ``latency_s``)."""

    mode = "ground_truth"

    def __init__(self, motion: HumanMotion, latency_s: float = 0.0) -> None:
        self.motion = motion
        self.latency_s = latency_s
        self._is_empty = isinstance(motion, NoHuman)

    def observe(self, t: float, q: FloatArray) -> HumanState:
        return self.motion.state(max(0.0, t - self.latency_s))

    def truth_many(self, times: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]] | None:
        return None if self._is_empty else joint_positions_many(self.motion, times)

    def summary(self) -> dict[str, Any]:
        return {}


def build_perception(
    mode: str,
    motion: HumanMotion,
    skeleton: Skeleton,
    robot: Any,
    scenario: Any,
    ds: float,
) -> Perception:
    """``ground_truth`` or ``cameras`` perception for a run (``ds``: the controller's D_s [m])."""
    if mode == "ground_truth":
        lat = float(scenario.tracking.get("latency_s", 0.0))
        if lat < 0:
            raise ConfigError("tracking.latency_s", lat, "a latency >= 0 s")
        return GroundTruthPerception(motion, lat)
    if mode == "cameras":
        from hrcsafe.sim.tracking_chain import CameraPerception

        return CameraPerception(motion, skeleton, robot, scenario, ds)
    raise ConfigError("tracking.mode", mode, '"ground_truth" or "cameras"')
