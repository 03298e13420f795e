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
from hrcsafe.sim.scenario import CrowdSpec, HumanSpec, ScriptedHumanSpec, ViconHumanSpec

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


def vicon_from_spec(spec: ViconHumanSpec, skeleton: Skeleton, until_s: float = 60.0) -> HumanMotion:
    """A Vicon recording placed in the world, from a ``[human]`` table.

    ``start_s`` skips that much of the recording (it plays from that point at ``t = 0``);
    ``speed`` scales its time; ``smoothing`` is the smoothing-spline parameter of
    :class:`~hrcsafe.human.motion.SampledMotion` (0 interpolates exactly); ``end_s`` and
    ``loop`` play a part of it once or over and over, until ``until_s`` [s]
    (:meth:`~hrcsafe.human.vicon.ViconRecording.clip`).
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
    if spec.end_s == 0.0 and not spec.loop:
        return rec.motion(
            offset,
            time_offset=-spec.start_s / spec.speed,
            speed=spec.speed,
            smoothing=spec.smoothing or None,
        )
    end = spec.end_s or rec.duration
    if end <= spec.start_s:
        raise ConfigError(
            "human.end_s", spec.end_s, f"a time after start_s = {spec.start_s} s (or 0: the end)"
        )
    try:
        return rec.clip(
            spec.start_s,
            end,
            offset,
            spec.speed,
            spec.smoothing or None,
            loop_until_s=until_s if spec.loop else None,
            blend_s=spec.loop_blend_s,
        )
    except ConfigError as exc:
        raise ConfigError(f"human.{exc.key}", exc.value, exc.expected) from None


def _walking(motion: HumanMotion, spec: ScriptedHumanSpec | ViconHumanSpec) -> HumanMotion:
    """``motion`` carried along the spec's ``[[human.walk]]`` (itself without one)."""
    if not spec.walk:
        return motion
    from hrcsafe.human.walk import Walking, walk_path_from_table

    reference = spec.pelvis_xyz if isinstance(spec, ScriptedHumanSpec) else spec.offset_xyz
    return Walking(motion, walk_path_from_table(spec.walk), reference)


class Crowd:
    """Several people as one motion: their joints stacked in order (``P * J`` joints, the
    layout of the barriers and of the estimator's output)."""

    def __init__(self, people: list[HumanMotion]) -> None:
        if len(people) < 2:
            raise ConfigError("human", len(people), "at least two people in a crowd")
        self.people = people
        self.duration = max(float(p.duration) for p in people)

    def state(self, t: float) -> HumanState:
        from hrcsafe.runtime.estimator import stack_people

        return stack_people([p.state(t) for p in self.people])

    def joint_positions(self, t: float) -> tuple[FloatArray, NDArray[np.bool_]]:
        pairs = [joint_positions(p, t) for p in self.people]
        return np.concatenate([p for p, _ in pairs]), np.concatenate([v for _, v in pairs])

    def joint_positions_many(self, times: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        pairs = [joint_positions_many(p, times) for p in self.people]
        return (
            np.concatenate([p for p, _ in pairs], axis=1),
            np.concatenate([v for _, v in pairs], axis=1),
        )


def people_of(motion: HumanMotion) -> list[HumanMotion]:
    """The people of a motion (a :class:`Crowd`'s, or the motion itself)."""
    return list(motion.people) if isinstance(motion, Crowd) else [motion]


def build_human(
    spec: HumanSpec, skeleton: Skeleton, world_to_base: RigidTransform, until_s: float = 60.0
) -> HumanMotion:
    """The ground-truth motion of a scenario's ``[human]`` table, in the robot base frame
    (a looped recording plays until ``until_s`` [s], the run's duration)."""
    if isinstance(spec, ScriptedHumanSpec):
        return FramedMotion(_walking(scripted_from_spec(spec, skeleton), spec), world_to_base)
    if isinstance(spec, ViconHumanSpec):
        motion = vicon_from_spec(spec, skeleton, until_s)
        return FramedMotion(_walking(motion, spec), world_to_base)
    if isinstance(spec, CrowdSpec):
        return Crowd([build_human(p, skeleton, world_to_base, until_s) for p in spec.people])
    return NoHuman(skeleton)
