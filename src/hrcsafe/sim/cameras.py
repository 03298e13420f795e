"""Simulated RGB-D skeleton cameras (paper Sections 6.1-6.2, 7.1).

A :class:`~hrcsafe.tracking.sources.SkeletonSource` delivers
:class:`~hrcsafe.tracking.frames.SkeletonFrame` objects that have *arrived* by a given time, so
the tracking loop can run at any rate; real cameras plug in behind the same protocol.
:class:`SimulatedCamera` produces them from a ground-truth
:class:`~hrcsafe.human.motion.HumanMotion`, with the imperfections the paper reports:

* capture at ``rate_hz`` (30 Hz) with clock jitter on the capture times (clipped to 40 % of the
  period so that captures stay in order); the stamp is the true capture time on the common clock;
* a transport latency (mean and jitter, never negative): ``arrival = stamp + latency``, but
  never before the camera's previous frame (one stream is first in, first out; frames of
  *different* cameras do arrive out of capture order);
* measurement noise in the camera frame: Gaussian on positions (default the paper's LKF
  :math:`R = \\mathrm{diag}(3.2\\cdot10^{-6}, 8.4\\cdot10^{-7}, 1.91\\cdot10^{-7})` m^2) and on the
  four quaternion components (the paper's EKF :math:`R`), then renormalised;
* a small fixed calibration error: a rigid transform applied to the data in the camera frame,
  so that data fused with the nominal pose show an offset (Fig. 15);
* occlusion by line of sight: a joint is hidden when the segment from the camera centre to it
  passes through a robot capsule (given per capture time) or through a body capsule of another
  body part.  The capsules of the joint's own body part cannot hide it: those that contain the
  joint (a hip sits inside the torso capsule) and those with an end at the joint, at its parent
  or at one of its children (a real tracker infers the pelvis even though the thighs are in
  front of it, but a far elbow behind the torso is lost);
* data-loss windows (no frames at all) and stuck windows (the camera repeats the last frame's
  values with new stamps, as the secondary camera of Fig. 15 did);
* outliers: with a probability per joint and frame, the position jumps by a distance drawn
  uniformly from ``outlier_jump_m`` in a uniformly random direction.

Camera frame: the optical convention, z along the viewing axis, x right, y down in the image.
A frame is only emitted when at least one joint is visible (a tracker that sees nobody sends
nothing: "data missing" in the paper's words), unless the camera sends heartbeats
(``heartbeat``: then a frame without a valid joint); ``max_range_m`` limits how far it sees.

Randomness is drawn in blocks of :data:`DRAW_BLOCK` consecutive captures: block ``b`` (captures
``b * DRAW_BLOCK`` to ``(b + 1) * DRAW_BLOCK - 1``) draws all its variates at once, as arrays and
in a fixed order, from ``np.random.default_rng((seed, b))``, and is kept while its captures are
simulated.  The variates of capture ``k`` are therefore a function of the seed and ``k`` alone,
and the frames depend on the seed and the motion only: not on how often or when
:meth:`SimulatedCamera.poll` (or :meth:`SimulatedCamera.capture_time`) is called.

The per-frame work (occlusion test and frame change of all joints) runs in two compiled kernels
(:func:`hrcsafe.geometry._kernels.line_of_sight_kernel` and ``transform_rows_kernel``), so that
a frame costs a few microseconds besides the evaluation of the motion and the robot capsules.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.config import (
    Settings,
    custom,
    flag,
    instance,
    integer,
    number,
    numbers,
    text,
    windows,
)
from hrcsafe.errors import ConfigError, GeometryError
from hrcsafe.geometry._kernels import line_of_sight_kernel, transform_rows_kernel
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.motion import HumanMotion
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.tracking.frames import SkeletonFrame

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "DRAW_BLOCK",
    "PAPER_POSITION_VARIANCE",
    "PAPER_QUATERNION_VARIANCE",
    "CameraConfig",
    "CapsulesFn",
    "SimulatedCamera",
    "default_camera_pair",
    "look_at",
]

#: The paper's LKF measurement noise R [m^2] (Intel RealSense D415 at 3 m), camera frame.
PAPER_POSITION_VARIANCE = (3.2e-6, 8.4e-7, 1.91e-7)
#: The paper's quaternion EKF measurement noise R (w, x, y, z components).
PAPER_QUATERNION_VARIANCE = (1.238e-5, 4.756e-5, 2.957e-5, 4.99e-5)

#: Number of consecutive captures whose random variates are drawn together (module docstring).
DRAW_BLOCK = 64

#: The point [m] the default cameras look at (the shared workspace in front of the robot).
DEFAULT_CAMERA_TARGET = (0.45, 0.0, 0.35)
#: Noise standard deviation of the default secondary camera relative to the main camera's.
SECONDARY_NOISE_FACTOR = 3.0

#: Robot capsules at a time [s]: ``t -> (a (k, 3), b (k, 3), r (k,))`` [m], world frame.
CapsulesFn = Callable[[float], tuple[FloatArray, FloatArray, FloatArray]]


def _covariance(key: str, value: ArrayLike, n: int) -> FloatArray:
    try:
        c = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(key, value, f"{n} variances or a finite ({n}, {n}) covariance") from None
    if c.shape == (n,):
        c = np.diag(c)
    if c.shape != (n, n) or not np.isfinite(c).all():
        raise ConfigError(key, value, f"{n} variances or a finite ({n}, {n}) covariance")
    if not np.allclose(c, c.T, rtol=0, atol=1e-15) or np.linalg.eigvalsh(c).min() < -1e-15:
        raise ConfigError(key, value, "a symmetric positive semi-definite covariance")
    c.flags.writeable = False
    return c


_COVARIANCE_BAD = {
    "nan": (float("nan"), 1e-6, 1e-6),
    "inf": (float("inf"), 1e-6, 1e-6),
    "wrong_type": "diagonal",
    "out_of_range": ((1.0, 2.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),  # not symmetric
}


def _in_windows(t: float, windows: tuple[tuple[float, float], ...]) -> tuple[float, float] | None:
    for w in windows:
        if w[0] <= t < w[1]:
            return w
    return None


@dataclass(frozen=True, eq=False, kw_only=True)
class CameraConfig(Settings):
    """Settings of one simulated skeleton camera.

    Attributes
    ----------
    camera_id : str
        Name of the camera (``SkeletonFrame.camera_id``).
    pose : RigidTransform
        Camera -> world transform (optical frame: z viewing axis, x right, y down).
    rate_hz : float
        Capture rate [Hz].
    phase_s : float
        Time [s] of the first nominal capture (captures at ``phase_s + k / rate_hz``, k >= 0).
    latency_s, latency_jitter_s : float
        Mean and standard deviation [s] of the latency from capture to arrival (clipped at 0).
    clock_jitter_s : float
        Standard deviation [s] of the capture times around the nominal grid (clipped at 40 %
        of the period).
    position_cov : FloatArray, shape (3, 3)
        Position noise covariance [m^2], camera frame (3 variances are accepted).
    quaternion_cov : FloatArray, shape (4, 4)
        Quaternion component noise covariance (4 variances are accepted).
    calibration_error : RigidTransform
        Applied to the data in the camera frame: what the camera reports is
        ``calibration_error`` of the true camera-frame pose.
    loss_windows, stuck_windows : tuple of (float, float)
        ``[t0, t1)`` capture-time windows [s] without frames / with repeated frames.
    outlier_probability : float
        Probability per joint and frame of an outlier jump.
    outlier_jump_m : tuple of float
        Range [m] of the outlier jump length.
    occlusion : bool
        Hide joints by line of sight.
    max_range_m : float
        Joints farther than this [m] from the camera are not seen (0: no limit): a person who
        walks away leaves the camera's view.
    heartbeat : bool
        At a capture that sees nobody, send a frame without a valid joint (a body-tracking
        camera's frame with no body in it) instead of nothing: the estimator's monitored zone
        (``tracking.exit_radius_m``) needs it to tell a camera that sees nobody from a dead one.
    seed : int
        Seed (>= 0) of the camera's randomness.
    """

    section = "camera"

    camera_id: str = text()
    pose: RigidTransform = instance(RigidTransform, doc="a RigidTransform (camera -> world)")
    rate_hz: float = number(30.0, lo=0.0, hi=1000.0, lo_open=True, unit="Hz")
    phase_s: float = number(0.0, lo=0.0, hi=10.0, unit="s")
    latency_s: float = number(0.05, lo=0.0, hi=1.0, unit="s")
    latency_jitter_s: float = number(0.005, lo=0.0, hi=0.5, unit="s")
    clock_jitter_s: float = number(0.001, lo=0.0, hi=0.5, unit="s")
    position_cov: FloatArray = custom(
        None,
        lambda key, v: _covariance(key, v, 3),
        "3 variances [m^2] or a symmetric positive semi-definite (3, 3) covariance",
        bad=_COVARIANCE_BAD,
        factory=lambda: np.diag(PAPER_POSITION_VARIANCE),
    )
    quaternion_cov: FloatArray = custom(
        None,
        lambda key, v: _covariance(key, v, 4),
        "4 variances or a symmetric positive semi-definite (4, 4) covariance",
        bad=_COVARIANCE_BAD,
        factory=lambda: np.diag(PAPER_QUATERNION_VARIANCE),
    )
    calibration_error: RigidTransform = instance(
        RigidTransform, factory=RigidTransform.identity, doc="a RigidTransform"
    )
    loss_windows: tuple[tuple[float, float], ...] = windows()
    stuck_windows: tuple[tuple[float, float], ...] = windows()
    outlier_probability: float = number(0.0, lo=0.0, hi=1.0)
    outlier_jump_m: tuple[float, ...] = numbers((0.3, 1.0), n=2, lo=0.0, hi=10.0, unit="m")
    occlusion: bool = flag(True)
    max_range_m: float = number(0.0, lo=0.0, hi=20.0, unit="m (0: no limit)")
    heartbeat: bool = flag(False)
    seed: int = integer(0, lo=0, hi=2**63 - 1)

    def check(self) -> None:
        lo, hi = self.outlier_jump_m
        if not lo <= hi:
            raise ConfigError("camera.outlier_jump_m", self.outlier_jump_m, "min <= max [m]")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> RigidTransform:
    """Camera -> world pose of a camera at ``eye`` [m] looking at ``target`` [m] (optical frame).

    z points from ``eye`` to ``target``, x to the right of the image (``z x up``), y down.

    Raises
    ------
    ConfigError
        If ``eye == target`` or the viewing axis is parallel to ``up``.
    """
    e = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - e
    n = np.linalg.norm(z)
    if not n > 1e-9:
        raise ConfigError("camera.target", target, "a point different from the camera position")
    z /= n
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-6:
        raise ConfigError("camera.up", up, "a direction not parallel to the viewing axis")
    x /= np.linalg.norm(x)
    return RigidTransform(np.stack([x, np.cross(z, x), z], axis=1), e)


def default_camera_pair(
    target: ArrayLike = DEFAULT_CAMERA_TARGET,
    seed: int = 0,
    secondary_noise_factor: float = SECONDARY_NOISE_FACTOR,
) -> tuple[CameraConfig, CameraConfig]:
    """A main camera and a noisier secondary camera watching the shared workspace (Figs. 8-9).

    The robot base is at the world origin; the default person stands 0.9 m in front of it
    (:mod:`hrcsafe.human.scripted`).  Both cameras are about 2.5-3 m from the scene, at different
    heights and from different sides, and look at ``target`` [m].

    * ``"main"``: at (-1.2, -2.3, 1.6) m, 30 Hz, latency 45 ± 5 ms, the paper's noise.
    * ``"secondary"``: at (-0.6, 2.5, 0.9) m, 30 Hz offset by 11 ms (unsynchronised),
      latency 60 ± 10 ms, noise standard deviations ``secondary_noise_factor`` times the main's
      (covariances times its square), and a calibration error of 1 cm and 0.5°.

    Parameters
    ----------
    target : ArrayLike, shape (3,)
        Point [m] both cameras look at.
    seed : int
        Seed of the main camera; the secondary uses ``seed + 1``.
    secondary_noise_factor : float
        Ratio of noise standard deviations, secondary / main (>= 1 in the paper).
    """
    if not (math.isfinite(secondary_noise_factor) and secondary_noise_factor > 0):
        raise ConfigError("secondary_noise_factor", secondary_noise_factor, "a factor > 0")
    k2 = secondary_noise_factor**2
    main = CameraConfig(
        camera_id="main",
        pose=look_at((-1.2, -2.3, 1.6), target),
        latency_s=0.045,
        latency_jitter_s=0.005,
        seed=seed,
    )
    secondary = CameraConfig(
        camera_id="secondary",
        pose=look_at((-0.6, 2.5, 0.9), target),
        phase_s=0.011,
        latency_s=0.060,
        latency_jitter_s=0.010,
        clock_jitter_s=0.002,
        position_cov=k2 * np.diag(PAPER_POSITION_VARIANCE),
        quaternion_cov=k2 * np.diag(PAPER_QUATERNION_VARIANCE),
        calibration_error=RigidTransform.from_rpy_xyz(
            (0.0, 0.0, math.radians(0.5)), (0.01, 0.0, 0.0)
        ),
        seed=seed + 1,
    )
    return main, secondary


@dataclass(frozen=True, eq=False)
class _Block:
    """The random variates of :data:`DRAW_BLOCK` consecutive captures (module docstring).

    Attributes
    ----------
    first : int
        Index of the block's first capture.
    stamps : list of float
        Capture times [s] (nominal grid plus clipped clock jitter).
    latency : list of float
        Transport latencies [s], >= 0.
    position_offset : FloatArray, shape (B, J, 3)
        Position noise plus outlier jumps [m], camera frame.
    quaternion_noise : FloatArray, shape (B, J, 4)
        Additive quaternion component noise (before renormalisation).
    """

    first: int
    stamps: list[float]
    latency: list[float]
    position_offset: FloatArray
    quaternion_noise: FloatArray


def _as_capsules(
    value: tuple[ArrayLike, ArrayLike, ArrayLike],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Robot capsules ``(a (k, 3), b (k, 3), r (k,))`` [m] as float arrays; checks the shapes."""
    ra = np.asarray(value[0], dtype=np.float64)
    rb = np.asarray(value[1], dtype=np.float64)
    rr = np.asarray(value[2], dtype=np.float64)
    if ra.ndim != 2:
        ra = ra.reshape(-1, 3)
    if rb.ndim != 2:
        rb = rb.reshape(-1, 3)
    if rr.ndim != 1:
        rr = rr.reshape(-1)
    n = rr.shape[0]
    if ra.shape != (n, 3) or rb.shape != (n, 3):
        raise GeometryError(
            f"robot capsules must be a (k, 3), b (k, 3), r (k,), got {ra.shape}, {rb.shape}, "
            f"{rr.shape}"
        )
    return ra, rb, rr


class SimulatedCamera:
    """A skeleton camera watching a ground-truth motion (module docstring).

    Parameters
    ----------
    config : CameraConfig
        The camera's settings.
    motion : HumanMotion
        Ground truth, world frame.
    robot_capsules : CapsulesFn, optional
        Robot capsules at a capture time (world frame) for occlusion; ``None``: no robot.
        Called only with capture times not after the latest polled time.
    skeleton : Skeleton, optional
        Default :func:`~hrcsafe.human.skeleton.default_skeleton`.
    body : int
        The body id its frames carry (one camera object per person: the people do not hide
        each other from it).
    """

    def __init__(
        self,
        config: CameraConfig,
        motion: HumanMotion,
        robot_capsules: CapsulesFn | None = None,
        skeleton: Skeleton | None = None,
        body: int = 0,
    ) -> None:
        self.config = config
        self.body = int(body)
        self.motion = motion
        self.robot_capsules = robot_capsules
        self.skeleton = skeleton or default_skeleton()
        self._world_to_camera = config.pose.inverse()
        self._to_data = config.calibration_error @ self._world_to_camera
        self._chol_p = np.linalg.cholesky(config.position_cov + 1e-300 * np.eye(3))
        self._chol_q = np.linalg.cholesky(config.quaternion_cov + 1e-300 * np.eye(4))
        sk = self.skeleton
        # (J, C) body capsules that cannot hide a joint: those with an end at the joint, at its
        # parent or at one of its children (the body part the joint belongs to)
        near = np.eye(sk.n_joints, dtype=bool)
        child = np.flatnonzero(sk.parents >= 0)
        near[child, sk.parents[child]] = True
        near[sk.parents[child], child] = True
        self._own_capsules = near[:, sk.capsule_proximal] | near[:, sk.capsule_distal]
        # the kernels' inputs, in their types, once
        self._origin = np.ascontiguousarray(config.pose.translation, dtype=np.float64)
        self._proximal = np.ascontiguousarray(sk.capsule_proximal, dtype=np.int64)
        self._distal = np.ascontiguousarray(sk.capsule_distal, dtype=np.int64)
        self._radius = np.ascontiguousarray(sk.capsule_radius, dtype=np.float64)
        self._rotation = np.ascontiguousarray(self._to_data.rotation, dtype=np.float64)
        self._translation = np.ascontiguousarray(self._to_data.translation, dtype=np.float64)
        self._quaternion = np.ascontiguousarray(self._to_data.quaternion, dtype=np.float64)
        self._no_robot = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
        self._n_joints = sk.n_joints
        self.reset()

    @property
    def camera_id(self) -> str:
        return self.config.camera_id

    def reset(self) -> None:
        """Forget the frames produced so far (start again from capture 0)."""
        self._next_k = 0
        self._blocks: dict[int, _Block] = {}
        self._pending: list[tuple[float, int, SkeletonFrame]] = []
        self._last_values: tuple[FloatArray, FloatArray, BoolArray] | None = None
        self._last_arrival = -np.inf

    # ---- randomness and timing ---------------------------------------------------------

    def _block(self, b: int) -> _Block:
        """The variates of block ``b`` (drawn on first use, then kept with the previous one)."""
        blk = self._blocks.get(b)
        if blk is not None:
            return blk
        c = self.config
        J = self.skeleton.n_joints
        B = DRAW_BLOCK
        rng = np.random.default_rng((c.seed, b))
        # fixed order and sizes: the variates of a capture depend on (seed, k) only; the outlier
        # variates come last and are not drawn when there are no outliers, so that the noise is
        # the same with and without them
        timing = rng.standard_normal((2, B))
        pos = (rng.standard_normal((B * J, 3)) @ self._chol_p.T).reshape(B, J, 3)
        quat = (rng.standard_normal((B * J, 4)) @ self._chol_q.T).reshape(B, J, 4)
        if c.outlier_probability > 0.0:
            outlier = rng.random((B, J)) < c.outlier_probability
            length = rng.uniform(c.outlier_jump_m[0], c.outlier_jump_m[1], (B, J))
            direction = rng.standard_normal((B, J, 3))
            norm = np.sqrt(np.einsum("bji,bji->bj", direction, direction))
            pos += (np.where(outlier, length, 0.0) / norm)[:, :, None] * direction
        limit = 0.4 * c.period_s
        first = b * B
        k = np.arange(first, first + B)
        jitter = np.clip(timing[0] * c.clock_jitter_s, -limit, limit)
        stamps = c.phase_s + k / c.rate_hz + jitter
        latency = np.maximum(0.0, c.latency_s + c.latency_jitter_s * timing[1])
        blk = _Block(first, stamps.tolist(), latency.tolist(), pos, quat)
        # poll() moves forward through the blocks; capture_time() may look at any
        for old in [key for key in self._blocks if key != b - 1]:
            del self._blocks[old]
        self._blocks[b] = blk
        return blk

    def capture_time(self, k: int) -> float:
        """Capture time [s] of capture ``k`` (nominal grid plus clock jitter)."""
        b = k // DRAW_BLOCK
        return self._block(b).stamps[k - b * DRAW_BLOCK]

    # ---- one capture -------------------------------------------------------------------

    def visible(self, state: HumanState, t: float) -> BoolArray:
        """Joints of ``state`` in the line of sight of the camera at time ``t`` (world frame).

        Parameters
        ----------
        state : HumanState
            Where the person is (world frame); only its valid joints can be visible.
        t : float
            Time [s] at which the robot capsules are evaluated (if the camera has a robot).

        Returns
        -------
        BoolArray, shape (J,)
            ``True`` for the valid joints that no capsule hides (module docstring).

        Raises
        ------
        GeometryError
            If the state does not have the skeleton's joints, a valid joint position or a robot
            capsule is not finite, or a radius is negative.
        """
        return self._line_of_sight(state, t)[0]

    def _check_state(self, state: HumanState) -> None:
        """The shapes of ``state`` fit the skeleton (the kernels do not check indices)."""
        J = self._n_joints
        if (
            state.positions.shape != (J, 3)
            or state.quaternions.shape != (J, 4)
            or state.joint_valid.shape != (J,)
        ):
            raise GeometryError(
                f"camera {self.camera_id!r}: a state of the {J}-joint skeleton needs positions "
                f"({J}, 3), quaternions ({J}, 4) and joint_valid ({J},), got "
                f"{state.positions.shape}, {state.quaternions.shape}, {state.joint_valid.shape}"
            )

    def _line_of_sight(self, state: HumanState, t: float) -> tuple[BoolArray, int]:
        """:meth:`visible` and the number of visible joints."""
        self._check_state(state)
        valid = np.asarray(state.joint_valid, dtype=bool)
        if not self.config.occlusion or not valid.any():
            vis = valid.copy()
            return vis, int(np.count_nonzero(vis))
        ra, rb, rr = (
            self._no_robot if self.robot_capsules is None else _as_capsules(self.robot_capsules(t))
        )
        vis = np.empty(valid.shape[0], dtype=bool)
        n = line_of_sight_kernel(
            self._origin,
            np.asarray(state.positions, dtype=np.float64),
            valid,
            self._proximal,
            self._distal,
            self._radius,
            self._own_capsules,
            ra,
            rb,
            rr,
            vis,
        )
        if n < 0:
            raise GeometryError(
                f"camera {self.camera_id!r} at t={t:.3f}s: the valid joint positions and the "
                "robot capsules must be finite and the capsule radii >= 0"
            )
        return vis, n

    def _frame(self, blk: _Block, i: int) -> SkeletonFrame | None:
        """Capture ``blk.first + i``, or ``None`` when the camera sends nothing."""
        c = self.config
        stamp = blk.stamps[i]
        # one camera's stream is first in, first out: a frame never overtakes the previous one
        arrival = max(stamp + blk.latency[i], self._last_arrival)
        self._last_arrival = arrival
        if c.loss_windows and _in_windows(stamp, c.loss_windows) is not None:
            return None
        if c.stuck_windows and _in_windows(stamp, c.stuck_windows) is not None:
            if self._last_values is None:
                return None
            p, q, v = self._last_values
            return SkeletonFrame(
                c.camera_id, stamp, p.copy(), q.copy(), v.copy(), arrival, self.body
            )
        state = self.motion.state(stamp)
        vis, n_visible = self._line_of_sight(state, stamp)
        J = self._n_joints
        if n_visible and c.max_range_m > 0.0:
            far = np.linalg.norm(np.asarray(state.positions) - self._origin, axis=1)
            vis &= far <= c.max_range_m
            n_visible = int(np.count_nonzero(vis))
        if n_visible == 0:
            if not c.heartbeat:
                return None
            # nobody seen: a frame without a valid joint (kept as the last values: a stuck
            # camera repeats it)
            p, q = np.zeros((J, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (J, 1))
            self._last_values = (p, q, vis)
            return SkeletonFrame(
                c.camera_id, stamp, p.copy(), q.copy(), vis.copy(), arrival, self.body
            )
        p = np.empty((J, 3))
        q = np.empty((J, 4))
        transform_rows_kernel(
            np.asarray(state.positions, dtype=np.float64),
            np.asarray(state.quaternions, dtype=np.float64),
            vis,
            self._rotation,
            self._translation,
            self._quaternion,
            blk.position_offset[i],
            blk.quaternion_noise[i],
            p,
            q,
        )
        self._last_values = (p, q, vis)
        return SkeletonFrame(c.camera_id, stamp, p.copy(), q.copy(), vis.copy(), arrival, self.body)

    # ---- the source protocol -----------------------------------------------------------

    def poll(self, t: float) -> list[SkeletonFrame]:
        """Frames that arrived by time ``t`` [s] and were not returned before, by arrival.

        Captures up to ``t`` are simulated on demand (the motion and the robot capsules are
        evaluated at their capture times).  Calling with an earlier ``t`` returns nothing new.
        """
        B = DRAW_BLOCK
        pending = self._pending
        k = self._next_k
        b = k // B
        blk = self._block(b)
        while True:
            i = k - blk.first
            if i == B:
                b += 1
                blk = self._block(b)
                i = 0
            if blk.stamps[i] > t:
                break
            frame = self._frame(blk, i)
            if frame is not None:
                heapq.heappush(pending, (frame.arrival, k, frame))
            k += 1
            self._next_k = k
        out = []
        while pending and pending[0][0] <= t:
            out.append(heapq.heappop(pending)[2])
        return out
