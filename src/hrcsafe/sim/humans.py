"""The simulated person: :func:`build_human` turns a scenario's ``[human]`` table into a
ground-truth :class:`~hrcsafe.human.motion.HumanMotion` expressed in the robot base frame (how the
runtime perceives it is :mod:`hrcsafe.sim.perception`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import ConfigError
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.motion import HumanMotion
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.sim.scenario import HumanSpec, ScriptedHumanSpec, ViconHumanSpec

FloatArray = NDArray[np.float64]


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


def scripted_from_spec(spec: ScriptedHumanSpec, skeleton: Skeleton) -> HumanMotion:
    """A :class:`~hrcsafe.human.scripted.ScriptedReach` from a ``[human]`` table (unset values
    take the motion's defaults)."""
    from hrcsafe.human.scripted import ScriptedReach

    opt: dict[str, Any] = {
        name: getattr(spec, key)
        for key, name in (
            ("start_s", "t_start"),
            ("reach_s", "reach_s"),
            ("peak_speed", "peak_speed"),
            ("hold_s", "hold_s"),
            ("withdraw_s", "withdraw_s"),
            ("repeats", "repeats"),
            ("pause_s", "pause_s"),
        )
        if getattr(spec, key) is not None
    }
    if spec.yaw_deg is not None:
        opt["yaw"] = math.radians(spec.yaw_deg)
    try:
        return ScriptedReach(
            target=spec.target_xyz,  # type: ignore[arg-type]
            pelvis=spec.pelvis_xyz,  # type: ignore[arg-type]
            hand=spec.hand,
            skeleton=skeleton,
            **opt,
        )
    except ConfigError as exc:
        if exc.key.startswith("human."):
            raise
        key = {"t_start": "start_s", "target": "target_xyz", "pelvis": "pelvis_xyz"}.get(
            exc.key, exc.key
        )
        raise ConfigError(f"human.{key}", exc.value, exc.expected) from None


def vicon_from_spec(spec: ViconHumanSpec, skeleton: Skeleton) -> HumanMotion:
    """A Vicon recording placed in the world, from a ``[human]`` table.

    ``start_s`` skips that much of the recording (it plays from that point at ``t = 0``);
    ``speed`` scales its time; ``smoothing`` is the smoothing-spline parameter of
    :class:`~hrcsafe.human.motion.SampledMotion` (0 interpolates exactly).
    """
    from hrcsafe.human.vicon import RecordingRegistry

    registry = RecordingRegistry.discover(spec.data_dir or None)
    try:
        rec = registry.load(spec.recording, skeleton)
    except ConfigError as exc:
        raise exc.rekeyed("recording", "human.recording") from None
    offset = RigidTransform.from_rpy_xyz(np.radians(spec.offset_rpy_deg), spec.offset_xyz)
    if spec.start_s >= rec.duration:
        raise ConfigError(
            "human.start_s", spec.start_s, f"a time within the recording ({rec.duration:.1f} s)"
        )
    return rec.motion(
        offset,
        time_offset=-spec.start_s / spec.speed,
        speed=spec.speed,
        smoothing=spec.smoothing or None,
    )


def build_human(spec: HumanSpec, skeleton: Skeleton, world_to_base: RigidTransform) -> HumanMotion:
    """The ground-truth motion of a scenario's ``[human]`` table, in the robot base frame."""
    if isinstance(spec, ScriptedHumanSpec):
        return FramedMotion(scripted_from_spec(spec, skeleton), world_to_base)
    if isinstance(spec, ViconHumanSpec):
        return FramedMotion(vicon_from_spec(spec, skeleton), world_to_base)
    return NoHuman(skeleton)
