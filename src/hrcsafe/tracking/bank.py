"""Multi-camera data fusion with a bank of Kalman filters (paper Section 6.2).

:class:`TrackerBank` keeps, for every skeleton joint, a 9-state position LKF
(:mod:`hrcsafe.tracking.lkf`) and a 10-state bone-orientation EKF
(:mod:`hrcsafe.tracking.qekf`), in the robot base frame.  Skeleton frames of any camera, in
any order, are fused as they arrive (:meth:`TrackerBank.process`); the controller reads the
state at its own time with :meth:`TrackerBank.estimate`.  ``docs/tracking.md`` describes the
models and every rule of this module in full; in short:

* **Asynchronous fusion.**  A frame's valid joints are predicted from their own filter time to
  the frame's capture stamp and updated with that camera's covariances (rotated into the base
  frame).  Occluded joints are not touched.
* **Out-of-order frames** (another camera's frame with an older stamp, due to a longer latency)
  are inserted exactly: the bank keeps the last ``history_len`` frames with a snapshot of the
  whole filter state after each, restores the snapshot before the late frame's stamp, applies the
  late frame and re-applies the newer ones.  Frames older than ``max_delay_s`` behind the newest
  applied stamp, or older than the history, are dropped and counted.
* **Gates** (Table 1 and a statistical gate), per joint and separately for position and
  orientation, with :math:`\\tau = \\max(t - t_{acc}, \\tau_{min})` the time since the last
  accepted measurement: a measurement is rejected when its jump from the prediction, beyond
  the camera's noise (``noise_sigmas`` standard deviations), implies a velocity error
  :math:`\\|r\\|/\\tau` or an acceleration error :math:`\\|r\\|/\\tau^2` above the thresholds
  (angles :math:`\\theta/\\tau`, :math:`\\theta/\\tau^2` for orientations), or when its squared
  Mahalanobis distance exceeds the chi-square quantile.  The plausibility gates are not applied
  until a joint has had ``warmup_updates`` measurements since its (re-)initialisation.
* **(Re-)initialisation.**  A joint without an accepted measurement for longer than
  ``reinit_after_s`` (never seen, occluded for long, or all its measurements rejected) is
  re-initialised from its next valid measurement, which is not gated: a real jump or a lost
  track cannot lock a joint out forever.
* **Timeouts.**  ``joint_valid`` is false for joints without an accepted position *and*
  orientation measurement within ``timeout_s``; ``valid`` is false before the first frame, when
  no frame with a valid joint has been captured within ``timeout_s``, or when no joint is valid.

Speed: a frame's checks, its transform into the base frame and the whole predict-gate-update of
all joints are three compiled kernels (:mod:`hrcsafe.tracking._kernels`, which implement the
models of :mod:`~hrcsafe.tracking.lkf` and :mod:`~hrcsafe.tracking.qekf` per joint and the
rules above); about 20 us a 17-joint frame instead of 300 us of batched NumPy calls
(``docs/performance.md``).  The frame results and counters are the types of
:mod:`hrcsafe.tracking.results`.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Mapping
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import ConfigError, SensorFrameError, TrackingError
from hrcsafe.geometry.transforms import matrix_to_quat
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.tracking import _kernels, lkf, qekf
from hrcsafe.tracking.frames import (
    MAX_CAMERA_RANGE_M,
    QUATERNION_NORM_TOLERANCE,
    SkeletonFrame,
    as_float64,
    validate_frame,
)
from hrcsafe.tracking.results import (
    DROP_REASONS,
    FrameResult,
    FrameStatus,
    GateCounts,
    TrackerCounters,
)
from hrcsafe.tracking.settings import FusionCamera, FusionSettings, GateSettings, ProcessSettings

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# EKF row reported for an invalid joint: identity quaternion, NaN rates
_INVALID_EKF_ROW = np.array([1.0, 0.0, 0.0, 0.0] + [np.nan] * 6)


class _Camera(NamedTuple):
    rot_t: FloatArray  # (3, 3) transposed camera->base rotation
    trans: FloatArray  # (3,)
    quat_t: FloatArray  # (4, 4) transposed L(q_C):  q_base = q_cam @ quat_t
    Rp: FloatArray  # (3, 3) base-frame position covariance
    Rq: FloatArray  # (4, 4) base-frame quaternion covariance
    allowance: tuple[float, float]  # noise allowance [m], [rad] of the plausibility gates


class _Measurement(NamedTuple):
    camera: int
    positions: FloatArray  # (J, 3) base frame (0 where invalid)
    quaternions: FloatArray  # (J, 4) base frame (identity where invalid)
    valid: BoolArray  # (J,)


class _State:
    """All mutable filter state in one flat buffer (cheap snapshots for re-ordering)."""

    def __init__(self, n: int) -> None:
        sizes = {
            "lx": n * lkf.STATE_DIM,
            "lP": n * lkf.STATE_DIM**2,
            "ex": n * qekf.STATE_DIM,
            "eP": n * qekf.STATE_DIM**2,
            "t_f": n,
            "t_acc": 2 * n,
            "n_acc": 2 * n,
            "scalars": 1,
            "level": n,
        }
        self.buf = np.empty(sum(sizes.values()))
        views: dict[str, FloatArray] = {}
        o = 0
        for k, size in sizes.items():
            views[k] = self.buf[o : o + size]
            o += size
        #: LKF states (J, 9) and covariances (J, 9, 9)
        self.lx = views["lx"].reshape(n, lkf.STATE_DIM)
        self.lP = views["lP"].reshape(n, lkf.STATE_DIM, lkf.STATE_DIM)
        #: EKF states (J, 10) and covariances (J, 10, 10)
        self.ex = views["ex"].reshape(n, qekf.STATE_DIM)
        self.eP = views["eP"].reshape(n, qekf.STATE_DIM, qekf.STATE_DIM)
        #: time [s] each joint's filters refer to (J,)
        self.t_f = views["t_f"]
        #: stamps [s] of the last accepted position (row 0) / orientation (row 1) measurement,
        #: -inf: never; (2, J)
        self.t_acc = views["t_acc"].reshape(2, n)
        #: accepted measurements since the last (re-)initialisation (the initial one included)
        self.n_acc = views["n_acc"].reshape(2, n)
        #: [0]: stamp [s] of the newest frame with a valid joint (-inf: none)
        self.scalars = views["scalars"]
        #: each joint's LKF log noise level (0: its Q as set; lkf noise-level adaptation)
        self.level = views["level"]
        self.reset()

    def reset(self) -> None:
        self.lx[...] = 0.0
        self.lP[...] = np.eye(lkf.STATE_DIM)
        self.ex[...] = 0.0
        self.ex[:, 0] = 1.0
        self.eP[...] = np.eye(qekf.STATE_DIM)
        self.t_f[...] = 0.0
        self.t_acc[...] = -np.inf
        self.n_acc[...] = 0.0
        self.scalars[...] = -np.inf
        self.level[...] = 0.0


class TrackerBank:
    """Bank of per-joint LKFs and EKFs fusing several asynchronous skeleton cameras.

    Parameters
    ----------
    skeleton : Skeleton
        The tracked skeleton (joint count and order of the frames).
    cameras : Mapping[str, FusionCamera]
        Camera id -> its transform to the robot base frame and its measurement covariances.
    process : ProcessSettings, optional
        LKF and EKF process models (default: the paper's Q, scaled to each step).
    gates : GateSettings, optional
        Outlier gates (default: Table 1 thresholds, 99.9 % chi-square gate).
    fusion : FusionSettings, optional
        Timeout and re-ordering bounds.

    Raises
    ------
    ConfigError
        When no camera is given.
    """

    def __init__(
        self,
        skeleton: Skeleton,
        cameras: Mapping[str, FusionCamera],
        process: ProcessSettings | None = None,
        gates: GateSettings | None = None,
        fusion: FusionSettings | None = None,
    ) -> None:
        if not cameras:
            raise ConfigError("tracker.cameras", dict(cameras), "at least one camera")
        self.skeleton = skeleton
        self.process_settings = process or ProcessSettings()
        self.gate_settings = gates or GateSettings()
        self.fusion_settings = fusion or FusionSettings()
        self._n = skeleton.n_joints
        self._camera_ids = tuple(cameras)
        self._cam_index = {cid: k for k, cid in enumerate(self._camera_ids)}
        g = self.gate_settings
        cams = []
        for cid in self._camera_ids:
            cfg = cameras[cid]
            if not isinstance(cfg, FusionCamera):
                raise ConfigError(f"tracker.cameras.{cid}", cfg, "a FusionCamera")
            Rp, Rq = cfg.base_covariances()
            C = cfg.transform.rotation
            Lc = qekf.left_matrix(matrix_to_quat(C)[None])[0]
            # noise allowance of the plausibility gates: kappa sigma [m] and 2 kappa sigma_q [rad]
            k = g.noise_sigmas
            allowance = (
                float(k * np.sqrt(np.linalg.eigvalsh(Rp)[-1])),
                float(2 * k * np.sqrt(np.linalg.eigvalsh(Rq)[-1])),
            )
            cams.append(
                _Camera(
                    C.T.copy(), cfg.transform.translation.copy(), Lc.T.copy(), Rp, Rq, allowance
                )
            )
        self._cams = tuple(cams)
        self._kernel_key: tuple[object, ...] = ()
        self._counts = np.zeros((_kernels.N_COUNT_ROWS, 2), dtype=np.int64)
        self._state = _State(self._n)
        self._last_stamp = dict.fromkeys(self._camera_ids, -np.inf)
        # re-ordering history: frames in stamp order and the state after each
        self._hist_stamps: list[float] = []
        self._hist_meas: list[_Measurement] = []
        self._hist_snaps: list[FloatArray] = []
        self._base_snap = self._state.buf.copy()
        self._base_stamp = -np.inf
        self._pool: list[FloatArray] = []
        self._reset_counters()

    # ------------------------------------------------------------------ public API

    @property
    def camera_ids(self) -> tuple[str, ...]:
        """The configured camera ids."""
        return self._camera_ids

    @property
    def n_joints(self) -> int:
        return self._n

    @property
    def time(self) -> float:
        """Newest capture stamp [s] applied so far (``-inf`` before the first frame)."""
        return self._hist_stamps[-1] if self._hist_stamps else self._base_stamp

    @property
    def counters(self) -> TrackerCounters:
        """A snapshot of the cumulative counters."""
        c = self._c
        return TrackerCounters(
            frames_received=c["received"],
            frames_applied=c["applied"],
            frames_reordered=c["reordered"],
            frames_replayed=c["replayed"],
            frames_dropped_late=c["dropped_late"],
            frames_dropped_invalid=sum(self._drops.values()),
            drop_reasons=MappingProxyType(dict(self._drops)),
            positions_rejected=c["rej_p"],
            orientations_rejected=c["rej_q"],
            gates=GateCounts(*self._gate_tot),
            initialisations=c["init"],
        )

    @property
    def camera_counts(self) -> dict[str, dict[str, int]]:
        """Per camera: frames ``applied`` (in order or re-ordered) and ``dropped`` (late,
        malformed, out of order) since the last :meth:`reset`."""
        return {cid: dict(v) for cid, v in self._by_camera.items()}

    def reset(self) -> None:
        """Forget every joint, the history, the per-camera stamps and the counters."""
        self._state.reset()
        self._last_stamp = dict.fromkeys(self._camera_ids, -np.inf)
        self._pool.extend(self._hist_snaps)
        self._hist_stamps.clear()
        self._hist_meas.clear()
        self._hist_snaps.clear()
        np.copyto(self._base_snap, self._state.buf)
        self._base_stamp = -np.inf
        self._reset_counters()

    def process(self, frame: SkeletonFrame, now: float | None = None) -> FrameResult:
        """Fuse one camera frame (predict its valid joints to its stamp, gate, update).

        Parameters
        ----------
        frame : SkeletonFrame
            The frame (positions and quaternions of any real dtype: converted to float64).
        now : float, optional
            The time [s] on the sensors' clock at which the frame is processed: a frame stamped
            more than ``future_tolerance_s`` after it is refused (a camera clock running fast
            must not move the bank's clock ahead).

        Raises
        ------
        TrackingError
            When the frame comes from a camera that is not configured.
        SensorFrameError
            When the frame is malformed (shapes, dtypes, non-finite stamp, non-finite or
            out-of-range positions of valid joints, non-unit or zero quaternions), stamped in
            the future, or its stamp is not after the previous frame of the same camera.
        """
        self._c["received"] += 1
        frame = as_float64(frame)
        cam = self._check(frame, now)
        return self._ingest(frame, cam)

    def process_or_drop(self, frame: SkeletonFrame, now: float | None = None) -> FrameResult:
        """Like :meth:`process`, but malformed, future-stamped and out-of-order frames and
        unknown cameras are dropped and counted (nothing raises).

        The returned result has status :attr:`FrameStatus.DROPPED_INVALID` and the reason in
        ``drop_reason`` (one of :data:`DROP_REASONS`); :attr:`counters` tallies them.
        """
        self._c["received"] += 1
        if not isinstance(frame, SkeletonFrame):
            self._drops["shape"] += 1
            return FrameResult(FrameStatus.DROPPED_INVALID, "", math.nan, drop_reason="shape")
        try:
            frame = as_float64(frame)
            cam = self._check(frame, now)
        except TrackingError:
            reason = "unknown_camera"
        except SensorFrameError:
            reason = self._classify(frame, now)
        else:
            return self._ingest(frame, cam)
        self._drops[reason] += 1
        tally = self._by_camera.get(frame.camera_id) if isinstance(frame.camera_id, str) else None
        if tally is not None:
            tally["dropped"] += 1
        try:
            stamp = float(frame.stamp)
        except (TypeError, ValueError, OverflowError):
            stamp = math.nan
        return FrameResult(
            FrameStatus.DROPPED_INVALID, str(frame.camera_id), stamp, drop_reason=reason
        )

    def estimate(self, t: float) -> HumanState:
        """Extrapolate the current estimate to time ``t`` [s] without changing the filters.

        Each joint is extrapolated (mean only) from its own filter time with the process models.
        Joints without an accepted position and orientation within ``timeout_s`` of ``t`` are
        invalid (NaN values, identity quaternion); ``valid`` is false before the first frame,
        when the newest frame with a valid joint is older than ``timeout_s``, or when no joint is
        valid.
        """
        s = self._state
        n = self._n
        if s.scalars[0] == -np.inf:
            return HumanState.invalid(float(t), n, "tracker: no frame yet")
        t = float(t)
        timeout = self.fusion_settings.timeout_s
        xl = np.empty((n, lkf.STATE_DIM))
        xe = np.empty((n, qekf.STATE_DIM))
        jv = np.empty(n, dtype=bool)
        # the mean extrapolation of every joint's LKF and EKF, in one kernel call
        any_valid = _kernels.estimate_kernel(s.lx, s.ex, s.t_f, s.t_acc, t, timeout, xl, xe, jv)
        valid = bool(t - s.scalars[0] <= timeout) and any_valid
        if not valid or not jv.all():
            bad = ~jv
            xl[bad] = np.nan
            xe[bad] = _INVALID_EKF_ROW
        return HumanState(
            stamp=t,
            valid=valid,
            positions=xl[:, 0:3],
            velocities=xl[:, 3:6],
            accelerations=xl[:, 6:9],
            quaternions=xe[:, 0:4],
            omega=xe[:, 4:7],
            alpha=xe[:, 7:10],
            joint_valid=jv,
            reason="" if valid else f"tracker timeout: no valid joint for {timeout} s",
        )

    def confirmed(self) -> BoolArray:
        """The joints whose position filter has had ``warmup_updates`` accepted measurements
        since its (re-)initialisation (``(J,)``; at least one).  A joint re-initialised from a
        single measurement is *tentative* until then: that measurement was not gated, and an
        outlier can start a track far from the body."""
        need = max(1, int(self.gate_settings.warmup_updates))
        return np.asarray(self._state.n_acc[0] >= need, dtype=bool)

    def fresh(self, t: float, max_age: float) -> BoolArray:
        """The joints with a position measurement accepted from a frame captured within
        ``max_age`` [s] before ``t`` [s, the sensors' clock] (``(J,)``)."""
        return np.asarray(float(t) - self._state.t_acc[0] <= max_age, dtype=bool)

    def position_ages(self, t: float) -> FloatArray:
        """How old [s] each joint's position is at ``t`` [s, the sensors' clock]: ``t`` less the
        capture stamp of the last frame whose position measurement it accepted (``(J,)``; inf
        for a joint never measured)."""
        return float(t) - self._state.t_acc[0]

    def positions_at(self, times: FloatArray) -> FloatArray:
        """Each joint's mean position [m] extrapolated from its filter time to a time of its
        own, ``times`` ``(J,)`` [s, the sensors' clock] (earlier times go back along the same
        constant-acceleration mean: :meth:`estimate`'s extrapolation); ``(J, 3)``."""
        s = self._state
        n = self._n
        times = np.asarray(times, dtype=float)
        if times.shape != (n,) or not np.isfinite(times).all():
            raise ValueError(
                f"times must be {n} finite numbers [s] (one per joint), not an array of shape "
                f"{times.shape} with {int(np.count_nonzero(~np.isfinite(times)))} non-finite"
            )
        out = np.empty((n, 3))
        xl = np.empty((n, lkf.STATE_DIM))
        xe = np.empty((n, qekf.STATE_DIM))
        jv = np.empty(n, dtype=bool)
        for t in np.unique(times):
            _kernels.estimate_kernel(s.lx, s.ex, s.t_f, s.t_acc, float(t), math.inf, xl, xe, jv)
            at = times == t
            out[at] = xl[at, 0:3]
        return out

    # ------------------------------------------------------------------ checks

    def _reset_counters(self) -> None:
        self._c = dict.fromkeys(
            ("received", "applied", "reordered", "replayed", "dropped_late", "rej_p", "rej_q",
             "init"),
            0,
        )  # fmt: skip
        self._drops = dict.fromkeys(DROP_REASONS, 0)
        self._gate_tot = [0] * 6
        self._by_camera = {cid: {"applied": 0, "dropped": 0} for cid in self._camera_ids}

    def frame_problem(self, frame: object, now: float | None = None) -> str:
        """Why :meth:`process_or_drop` would drop ``frame`` as malformed, or ``""`` when it
        would take it; nothing is fused (a frame that only shows its camera is capturing)."""
        if not isinstance(frame, SkeletonFrame):
            return "not a SkeletonFrame"
        try:
            self._check(as_float64(frame), now)
        except (TrackingError, SensorFrameError) as exc:
            return str(exc)
        return ""

    def _check(self, frame: SkeletonFrame, now: float | None) -> int:
        cid = frame.camera_id
        cam = self._cam_index.get(cid) if isinstance(cid, str) else None
        if cam is None:
            raise TrackingError(
                f"frame from unknown camera {cid!r}; configured cameras are "
                f"{', '.join(map(repr, self._camera_ids))}"
            )
        v = frame.valid
        if not isinstance(v, np.ndarray) or v.dtype != np.bool_:
            raise SensorFrameError(
                f"frame from {cid!r}: valid must be a boolean numpy array, got "
                f"{getattr(v, 'dtype', type(v).__name__)}",
                cid,
                float(frame.stamp),
            )
        self._validate(frame)
        t = float(frame.stamp)
        if now is not None and not t <= now + self.fusion_settings.future_tolerance_s:
            raise SensorFrameError(
                f"frame from {cid!r} is stamped {t:.6f}s, {t - now:.3f} s after the time it is "
                f"processed at ({now:.6f}s); the clock tolerance is "
                f"tracking.fusion.future_tolerance_s = {self.fusion_settings.future_tolerance_s} s",
                cid,
                t,
            )
        last = self._last_stamp[cid]
        if not t > last:
            raise SensorFrameError(
                f"frame from {cid!r} has stamp {t:.6f}s, not after that camera's previous frame "
                f"({last:.6f}s); each camera's stamps must strictly increase",
                cid,
                t,
            )
        return cam

    def _validate(self, frame: SkeletonFrame) -> None:
        """:func:`validate_frame`, with its value checks in a kernel for well-typed frames (the
        function itself runs, and raises, only when a check fails)."""
        n = self._n
        p, q, v = frame.positions, frame.quaternions, frame.valid
        if (
            isinstance(p, np.ndarray)
            and isinstance(q, np.ndarray)
            and p.dtype == np.float64
            and q.dtype == np.float64
            and p.shape == (n, 3)
            and q.shape == (n, 4)
            and v.shape == (n,)
            and math.isfinite(frame.stamp)
            and _kernels.frame_values_ok(p, q, v, QUATERNION_NORM_TOLERANCE, MAX_CAMERA_RANGE_M)
        ):
            return
        validate_frame(frame, n)

    def _classify(self, frame: SkeletonFrame, now: float | None) -> str:
        """Reason of a :class:`SensorFrameError` from :meth:`_check` (failure path only)."""
        try:
            t = float(frame.stamp)
        except (TypeError, ValueError, OverflowError):
            return "stamp"
        if not np.isfinite(t):
            return "stamp"
        p, q, v = frame.positions, frame.quaternions, frame.valid
        n = self._n
        if (
            not isinstance(v, np.ndarray)
            or v.dtype != np.bool_
            or not isinstance(p, np.ndarray)
            or not isinstance(q, np.ndarray)
            or p.dtype.kind not in "fiu"
            or q.dtype.kind not in "fiu"
            or p.shape != (n, 3)
            or q.shape != (n, 4)
            or v.shape != (n,)
        ):
            return "shape"
        if not np.isfinite(p[v]).all():
            return "non_finite"
        if not (np.abs(p[v]) <= MAX_CAMERA_RANGE_M).all():
            return "range"
        norms = np.linalg.norm(q[v], axis=1)
        if not (
            np.isfinite(norms).all() and (np.abs(norms - 1.0) <= QUATERNION_NORM_TOLERANCE).all()
        ):
            return "quaternion"
        # the clock checks come last: a frame with bad values counts as such
        if now is not None and not t <= now + self.fusion_settings.future_tolerance_s:
            return "future"
        return "backwards"

    # ------------------------------------------------------------------ fusion

    def _ingest(self, frame: SkeletonFrame, cam: int) -> FrameResult:
        t = float(frame.stamp)
        cid = frame.camera_id
        self._last_stamp[cid] = t
        newest = self.time
        if t < newest and (newest - t > self.fusion_settings.max_delay_s or t < self._base_stamp):
            self._c["dropped_late"] += 1
            self._by_camera[cid]["dropped"] += 1
            return FrameResult(FrameStatus.DROPPED_LATE, cid, t, drop_reason="late")
        c = self._cams[cam]
        vis = frame.valid.copy()
        # base frame; invalid joints may hold anything: finite placeholders (0, identity)
        p = np.empty((self._n, 3))
        q = np.empty((self._n, 4))
        _kernels.measurement_kernel(
            frame.positions, frame.quaternions, vis, c.rot_t, c.trans, c.quat_t, p, q
        )
        meas = _Measurement(cam, p, q, vis)
        self._c["applied"] += 1
        self._by_camera[cid]["applied"] += 1
        if t >= newest:
            counts = self._apply(t, meas)
            self._push(t, meas)
            return self._result(FrameStatus.APPLIED, cid, t, counts, 0)
        # late frame: restore the state before it, apply it, re-apply the newer frames
        k = bisect_right(self._hist_stamps, t)
        np.copyto(self._state.buf, self._hist_snaps[k - 1] if k else self._base_snap)
        counts = self._apply(t, meas)
        snap = self._pool.pop() if self._pool else np.empty_like(self._state.buf)
        np.copyto(snap, self._state.buf)
        self._hist_stamps.insert(k, t)
        self._hist_meas.insert(k, meas)
        self._hist_snaps.insert(k, snap)
        n_replay = len(self._hist_stamps) - k - 1
        for i in range(k + 1, len(self._hist_stamps)):
            self._apply(self._hist_stamps[i], self._hist_meas[i])
            np.copyto(self._hist_snaps[i], self._state.buf)
        self._trim()
        self._c["reordered"] += 1
        self._c["replayed"] += n_replay
        return self._result(FrameStatus.REORDERED, cid, t, counts, n_replay)

    def _push(self, t: float, meas: _Measurement) -> None:
        snap = self._pool.pop() if self._pool else np.empty_like(self._state.buf)
        np.copyto(snap, self._state.buf)
        self._hist_stamps.append(t)
        self._hist_meas.append(meas)
        self._hist_snaps.append(snap)
        self._trim()

    def _trim(self) -> None:
        while len(self._hist_stamps) > self.fusion_settings.history_len:
            self._pool.append(self._base_snap)
            self._base_snap = self._hist_snaps.pop(0)
            self._base_stamp = self._hist_stamps.pop(0)
            self._hist_meas.pop(0)

    def _result(
        self, status: FrameStatus, cid: str, t: float, counts: list[list[int]], n_replay: int
    ) -> FrameResult:
        k = _kernels
        gv, ga, gm = counts[k.R_GV], counts[k.R_GA], counts[k.R_GM]
        gates = GateCounts(gv[0], ga[0], gm[0], gv[1], ga[1], gm[1])
        rej = counts[k.R_REJ]
        c = self._c
        c["rej_p"] += rej[0]
        c["rej_q"] += rej[1]
        c["init"] += counts[k.R_ANY][0]
        tot = self._gate_tot
        for i, v in enumerate(gates):
            tot[i] += v
        acc, ini = counts[k.R_ACC], counts[k.R_INI]
        return FrameResult(
            status=status,
            camera_id=cid,
            stamp=t,
            accepted=counts[k.R_BOTH][0],
            rejected=counts[k.R_BOTH][1],
            accepted_positions=acc[0] + ini[0],
            accepted_orientations=acc[1] + ini[1],
            rejected_positions=rej[0],
            rejected_orientations=rej[1],
            initialised=counts[k.R_ANY][0],
            occluded=counts[k.R_ANY][1],
            replayed=n_replay,
            gates=gates,
        )

    def _kernel_params(self) -> tuple[tuple[_kernels.GateParams, ...], _kernels.ProcessParams]:
        """The settings as :func:`hrcsafe.tracking._kernels.apply_frame` reads them: the gate
        parameters of each camera and the process parameters (rebuilt when a settings object
        of the bank is replaced)."""
        g, ps = self.gate_settings, self.process_settings
        key = self._kernel_key
        if not key or key[0] is not g or key[1] is not ps:
            self._gate_params = tuple(
                _kernels.GateParams(
                    reinit_after_s=float(g.reinit_after_s),
                    min_interval_s=float(g.min_interval_s),
                    warmup_updates=float(g.warmup_updates),
                    chi2_threshold=float(g.chi2_threshold),
                    max_linear_velocity=float(g.max_linear_velocity),
                    max_angular_velocity=float(g.max_angular_velocity),
                    max_linear_acceleration=float(g.max_linear_acceleration),
                    max_angular_acceleration=float(g.max_angular_acceleration),
                    allowance_position=c.allowance[0],
                    allowance_orientation=c.allowance[1],
                )
                for c in self._cams
            )
            self._process_params = _kernels.ProcessParams(
                jerk_psd=float(ps.lkf.jerk_psd),
                init_velocity_std=float(ps.lkf.init_velocity_std),
                init_acceleration_std=float(ps.lkf.init_acceleration_std),
                init_omega_std=float(ps.ekf.init_omega_std),
                init_alpha_std=float(ps.ekf.init_alpha_std),
                level_max_log=float(np.log(ps.lkf.noise_level_max)),
                level_rate=float(ps.lkf.noise_level_rate),
                level_rise=float(ps.lkf.noise_level_rise),
                level_dead_zone=float(lkf.NOISE_LEVEL_DEAD_ZONE),
                level_nis_cap=float(lkf.NOISE_LEVEL_NIS_CAP),
            )
            self._white_jerk = ps.lkf.model == "white_jerk"
            self._lkf_q_rate = ps.lkf.q_rate
            self._ekf_q_rate = ps.ekf.q_rate
            self._kernel_key = (g, ps)
        return self._gate_params, self._process_params

    def _apply(self, t: float, meas: _Measurement) -> list[list[int]]:
        """Predict, gate and update the joints valid in one (base-frame) measurement.

        One call of :func:`hrcsafe.tracking._kernels.apply_frame` (the rules of the module
        docstring, the models of :mod:`~hrcsafe.tracking.lkf` and
        :mod:`~hrcsafe.tracking.qekf`).  Returns the per-frame counts, ``counts[row][pair]``
        (rows ``_kernels.R_*``, pair 0 position, 1 orientation).
        """
        s = self._state
        c = self._cams[meas.camera]
        gate, process = self._kernel_params()
        counts = self._counts
        _kernels.apply_frame(
            s.lx,
            s.lP,
            s.ex,
            s.eP,
            s.t_f,
            s.t_acc,
            s.n_acc,
            s.scalars,
            meas.positions,
            meas.quaternions,
            meas.valid,
            t,
            c.Rp,
            c.Rq,
            self._lkf_q_rate,
            self._ekf_q_rate,
            self._white_jerk,
            gate[meas.camera],
            process,
            counts,
            s.level,
        )
        return counts.tolist()
