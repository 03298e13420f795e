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
all joints are three compiled kernels (:mod:`hrcsafe.tracking._kernels`, the formulas of
:mod:`~hrcsafe.tracking.lkf` and :mod:`~hrcsafe.tracking.qekf` per joint); about 20 us a
17-joint frame instead of 300 us of batched NumPy calls (``docs/performance.md``).
"""

from __future__ import annotations

import enum
import math
from bisect import bisect_right
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import ConfigError, SensorFrameError, TrackingError
from hrcsafe.geometry.transforms import matrix_to_quat
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.tracking import _kernels, lkf, qekf
from hrcsafe.tracking.frames import QUATERNION_NORM_TOLERANCE, SkeletonFrame, validate_frame
from hrcsafe.tracking.settings import FusionCamera, FusionSettings, GateSettings, ProcessSettings

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# EKF row reported for an invalid joint: identity quaternion, NaN rates
_INVALID_EKF_ROW = np.array([1.0, 0.0, 0.0, 0.0] + [np.nan] * 6)

#: Reasons for which :meth:`TrackerBank.process_or_drop` drops a frame (keys of the counters).
DROP_REASONS = ("stamp", "shape", "non_finite", "quaternion", "backwards", "unknown_camera")


class FrameStatus(enum.Enum):
    """What :meth:`TrackerBank.process` did with a frame."""

    #: Applied in capture order.
    APPLIED = "applied"
    #: Late (older than frames already applied): inserted, newer frames re-applied.
    REORDERED = "reordered"
    #: Too old to be inserted (``max_delay_s`` or history exceeded): ignored.
    DROPPED_LATE = "dropped_late"
    #: Malformed, ignored by :meth:`TrackerBank.process_or_drop`.
    DROPPED_INVALID = "dropped_invalid"


class GateCounts(NamedTuple):
    """Number of joints of one frame that failed each gate (a joint may fail several)."""

    linear_velocity: int = 0
    linear_acceleration: int = 0
    position_mahalanobis: int = 0
    angular_velocity: int = 0
    angular_acceleration: int = 0
    orientation_mahalanobis: int = 0


class FrameResult(NamedTuple):
    """The outcome of one frame.

    Attributes
    ----------
    status : FrameStatus
        Applied, re-ordered or dropped.
    camera_id : str
        The frame's camera.
    stamp : float
        Its capture stamp [s].
    accepted : int
        Joints whose position and orientation were both used (update or (re-)initialisation).
    rejected : int
        Joints with a position or an orientation measurement rejected by a gate.
    accepted_positions, accepted_orientations : int
        Position / orientation measurements used (updates plus (re-)initialisations).
    rejected_positions, rejected_orientations : int
        Position / orientation measurements rejected by a gate.
    initialised : int
        Joints (re-)initialised from this frame (position or orientation).
    occluded : int
        Joints not valid in the frame.
    replayed : int
        Newer frames re-applied after inserting this (late) frame.
    gates : GateCounts
        Rejections by gate.
    drop_reason : str
        One of :data:`DROP_REASONS`, ``"late"``, or ``""`` when the frame was used.
    """

    status: FrameStatus
    camera_id: str
    stamp: float
    accepted: int = 0
    rejected: int = 0
    accepted_positions: int = 0
    accepted_orientations: int = 0
    rejected_positions: int = 0
    rejected_orientations: int = 0
    initialised: int = 0
    occluded: int = 0
    replayed: int = 0
    gates: GateCounts = GateCounts()
    drop_reason: str = ""


@dataclass(frozen=True)
class TrackerCounters:
    """Cumulative counters of a :class:`TrackerBank` (tallied when a frame first arrives).

    Attributes
    ----------
    frames_received : int
        Frames passed to :meth:`~TrackerBank.process` / :meth:`~TrackerBank.process_or_drop`.
    frames_applied : int
        Frames used (in order or re-ordered).
    frames_reordered : int
        Late frames inserted into the history (out-of-order arrivals).
    frames_replayed : int
        Re-applications of newer frames caused by those insertions.
    frames_dropped_late : int
        Frames too old to be inserted.
    frames_dropped_invalid : int
        Malformed frames dropped by :meth:`~TrackerBank.process_or_drop`.
    drop_reasons : Mapping[str, int]
        Malformed frames by reason (:data:`DROP_REASONS`).
    positions_rejected, orientations_rejected : int
        Measurements rejected by a gate.
    gates : GateCounts
        Rejections by gate.
    initialisations : int
        Joint (re-)initialisations (position or orientation).
    """

    frames_received: int
    frames_applied: int
    frames_reordered: int
    frames_replayed: int
    frames_dropped_late: int
    frames_dropped_invalid: int
    drop_reasons: Mapping[str, int]
    positions_rejected: int
    orientations_rejected: int
    gates: GateCounts
    initialisations: int


class _Camera(NamedTuple):
    rot_t: FloatArray  # (3, 3) transposed camera->base rotation
    trans: FloatArray  # (3,)
    quat_t: FloatArray  # (4, 4) transposed L(q_C):  q_base = q_cam @ quat_t
    Rp: FloatArray  # (3, 3) base-frame position covariance
    Rq: FloatArray  # (4, 4) base-frame quaternion covariance
    allowance: FloatArray  # (2, 1) noise allowance [m], [rad] of the plausibility gates


class _Measurement(NamedTuple):
    camera: int
    positions: FloatArray  # (J, 3) base frame (0 where invalid)
    quaternions: FloatArray  # (J, 4) base frame (identity where invalid)
    valid: BoolArray  # (J,)


# rows of the per-frame mask table ``(_N_ROWS, 2, J)``; pair index 0: position, 1: orientation
_R_INI, _R_ACC, _R_GV, _R_GA, _R_GM, _R_REJ, _R_BOTH, _R_ANY = range(8)
_N_ROWS = 8
# in the last two rows: [accepted both, rejected any] and [initialised any, occluded]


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
            allowance = np.array(
                [
                    [k * np.sqrt(np.linalg.eigvalsh(Rp)[-1])],
                    [2 * k * np.sqrt(np.linalg.eigvalsh(Rq)[-1])],
                ]
            )
            cams.append(
                _Camera(
                    C.T.copy(), cfg.transform.translation.copy(), Lc.T.copy(), Rp, Rq, allowance
                )
            )
        self._cams = tuple(cams)
        self._kernel_key: tuple[object, ...] = ()
        self._counts = np.zeros((_N_ROWS, 2), dtype=np.int64)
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

    def process(self, frame: SkeletonFrame) -> FrameResult:
        """Fuse one camera frame (predict its valid joints to its stamp, gate, update).

        Raises
        ------
        TrackingError
            When the frame comes from a camera that is not configured.
        SensorFrameError
            When the frame is malformed (shapes, non-finite stamp or positions of valid joints,
            non-unit or zero quaternions) or its stamp is not after the previous frame of the
            same camera.
        """
        self._c["received"] += 1
        cam = self._check(frame)
        return self._ingest(frame, cam)

    def process_or_drop(self, frame: SkeletonFrame) -> FrameResult:
        """Like :meth:`process`, but malformed frames and unknown cameras are dropped and counted.

        The returned result has status :attr:`FrameStatus.DROPPED_INVALID` and the reason in
        ``drop_reason`` (one of :data:`DROP_REASONS`); :attr:`counters` tallies them.
        """
        self._c["received"] += 1
        try:
            cam = self._check(frame)
        except TrackingError:
            reason = "unknown_camera"
        except SensorFrameError:
            reason = self._classify(frame)
        else:
            return self._ingest(frame, cam)
        self._drops[reason] += 1
        return FrameResult(
            FrameStatus.DROPPED_INVALID, str(frame.camera_id), float(frame.stamp),
            drop_reason=reason,
        )  # fmt: skip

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
            return HumanState.invalid(float(t), n)
        t = float(t)
        timeout = self.fusion_settings.timeout_s
        xl = np.empty((n, lkf.STATE_DIM))
        xe = np.empty((n, qekf.STATE_DIM))
        jv = np.empty(n, dtype=bool)
        # lkf.extrapolate and qekf.extrapolate of every joint, in one kernel call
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
        )

    # ------------------------------------------------------------------ checks

    def _reset_counters(self) -> None:
        self._c = dict.fromkeys(
            ("received", "applied", "reordered", "replayed", "dropped_late", "rej_p", "rej_q",
             "init"),
            0,
        )  # fmt: skip
        self._drops = dict.fromkeys(DROP_REASONS, 0)
        self._gate_tot = [0] * 6

    def _check(self, frame: SkeletonFrame) -> int:
        cid = frame.camera_id
        cam = self._cam_index.get(cid)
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
            and _kernels.frame_values_ok(p, q, v, QUATERNION_NORM_TOLERANCE)
        ):
            return
        validate_frame(frame, n)

    def _classify(self, frame: SkeletonFrame) -> str:
        """Reason of a :class:`SensorFrameError` from :meth:`_check` (failure path only)."""
        t = frame.stamp
        if not np.isfinite(t):
            return "stamp"
        p, q, v = frame.positions, frame.quaternions, frame.valid
        n = self._n
        if (
            not isinstance(v, np.ndarray)
            or v.dtype != np.bool_
            or getattr(p, "shape", None) != (n, 3)
            or getattr(q, "shape", None) != (n, 4)
            or v.shape != (n,)
        ):
            return "shape"
        if not np.isfinite(p[v]).all():
            return "non_finite"
        norms = np.linalg.norm(q[v], axis=1)
        if not (
            np.isfinite(norms).all() and (np.abs(norms - 1.0) <= QUATERNION_NORM_TOLERANCE).all()
        ):
            return "quaternion"
        # the per-camera stamp order is checked last: a frame with bad values counts as such
        return "backwards"

    # ------------------------------------------------------------------ fusion

    def _ingest(self, frame: SkeletonFrame, cam: int) -> FrameResult:
        t = float(frame.stamp)
        cid = frame.camera_id
        self._last_stamp[cid] = t
        newest = self.time
        if t < newest and (newest - t > self.fusion_settings.max_delay_s or t < self._base_stamp):
            self._c["dropped_late"] += 1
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
        gv, ga, gm = counts[_R_GV], counts[_R_GA], counts[_R_GM]
        gates = GateCounts(gv[0], ga[0], gm[0], gv[1], ga[1], gm[1])
        rej = counts[_R_REJ]
        c = self._c
        c["rej_p"] += rej[0]
        c["rej_q"] += rej[1]
        c["init"] += counts[_R_ANY][0]
        tot = self._gate_tot
        for i, v in enumerate(gates):
            tot[i] += v
        acc, ini = counts[_R_ACC], counts[_R_INI]
        return FrameResult(
            status=status,
            camera_id=cid,
            stamp=t,
            accepted=counts[_R_BOTH][0],
            rejected=counts[_R_BOTH][1],
            accepted_positions=acc[0] + ini[0],
            accepted_orientations=acc[1] + ini[1],
            rejected_positions=rej[0],
            rejected_orientations=rej[1],
            initialised=counts[_R_ANY][0],
            occluded=counts[_R_ANY][1],
            replayed=n_replay,
            gates=gates,
        )

    def _kernel_params(self) -> FloatArray:
        """The settings as :func:`hrcsafe.tracking._kernels.apply_frame` reads them (rebuilt
        when a settings object of the bank is replaced)."""
        g, ps = self.gate_settings, self.process_settings
        key = self._kernel_key
        if not key or key[0] is not g or key[1] is not ps:
            k = _kernels
            p = np.empty(k.N_PARAMS)
            p[k.P_REINIT] = g.reinit_after_s
            p[k.P_MIN_INTERVAL] = g.min_interval_s
            p[k.P_WARMUP] = g.warmup_updates
            p[k.P_CHI2] = g.chi2_threshold
            p[k.P_V_MAX_P] = g.max_linear_velocity
            p[k.P_V_MAX_Q] = g.max_angular_velocity
            p[k.P_A_MAX_P] = g.max_linear_acceleration
            p[k.P_A_MAX_Q] = g.max_angular_acceleration
            p[k.P_LKF_WHITE_JERK] = 1.0 if ps.lkf.model == "white_jerk" else 0.0
            p[k.P_JERK_PSD] = ps.lkf.jerk_psd
            p[k.P_INIT_V] = ps.lkf.init_velocity_std
            p[k.P_INIT_A] = ps.lkf.init_acceleration_std
            p[k.P_INIT_W] = ps.ekf.init_omega_std
            p[k.P_INIT_ALPHA] = ps.ekf.init_alpha_std
            self._params = p
            self._lkf_q_rate = ps.lkf.q_rate
            self._ekf_q_rate = ps.ekf.q_rate
            self._kernel_key = (g, ps)
        return self._params

    def _apply(self, t: float, meas: _Measurement) -> list[list[int]]:
        """Predict, gate and update the joints valid in one (base-frame) measurement.

        One call of :func:`hrcsafe.tracking._kernels.apply_frame` (the rules of the module
        docstring, the formulas of :mod:`~hrcsafe.tracking.lkf` and
        :mod:`~hrcsafe.tracking.qekf`).  Returns the per-frame counts, ``counts[row][pair]``
        (rows ``_R_*``).
        """
        s = self._state
        c = self._cams[meas.camera]
        params = self._kernel_params()
        params[_kernels.P_ALLOW_P] = c.allowance[0, 0]
        params[_kernels.P_ALLOW_Q] = c.allowance[1, 0]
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
            params,
            counts,
        )
        return counts.tolist()

    def _apply_numpy(self, t: float, meas: _Measurement) -> list[list[int]]:
        """:meth:`_apply` in batched NumPy over the joints (the implementation before the
        kernel), kept as the executable reference of its formulas: the tests run both."""
        s = self._state
        g = self.gate_settings
        ps = self.process_settings
        M = np.zeros((_N_ROWS, 2, self._n), dtype=bool)
        c = self._cams[meas.camera]
        vis = meas.valid
        v_max = np.array([[g.max_linear_velocity], [g.max_angular_velocity]])
        a_max = np.array([[g.max_linear_acceleration], [g.max_angular_acceleration]])
        if not vis.any():
            M[...] = False
            np.logical_not(vis, out=M[_R_ANY, 1])
            return np.count_nonzero(M, axis=2).tolist()
        if t > s.scalars[0]:
            s.scalars[0] = t
        # rows: 0 position (LKF), 1 orientation (EKF)
        since = t - s.t_acc
        ini = np.logical_and(vis, since > g.reinit_after_s, out=M[_R_INI])
        gated = vis > ini  # valid and not re-initialised (boolean a & ~b)
        dt = np.where(gated, t - s.t_f, 0.0)
        lkf.predict(s.lx, s.lP, dt[0], ps.lkf)
        qekf.predict(s.ex, s.eP, dt[1], ps.ekf)
        np.copyto(s.t_f, t, where=vis)
        # innovations; occluded joints carry placeholder measurements (finite, never used)
        r_p = meas.positions - s.lx[:, 0:3]
        q = s.ex[:, 0:4]
        r_q = qekf.make_continuous(meas.quaternions, q) - q
        Si_p = lkf.inv_batch(s.lP[:, 0:3, 0:3] + c.Rp)
        Si_q = lkf.inv_batch(s.eP[:, 0:4, 0:4] + c.Rq)
        # gates (Table 1 plausibility, chi-square)
        jump, d2 = np.zeros((2, self._n)), np.zeros((2, self._n))
        np.sqrt(np.einsum("bi,bi->b", r_p, r_p), out=jump[0])
        jump[1] = qekf.rotation_angle(r_q)
        np.einsum("bi,bij,bj->b", r_p, Si_p, r_p, out=d2[0])
        np.einsum("bi,bij,bj->b", r_q, Si_q, r_q, out=d2[1])
        tau = np.maximum(since, g.min_interval_s)
        warm = gated & (s.n_acc >= g.warmup_updates)
        excess = jump - c.allowance
        gv = np.logical_and(warm, excess > v_max * tau, out=M[_R_GV])
        tau *= tau
        ga = np.logical_and(warm, excess > a_max * tau, out=M[_R_GA])
        gm = np.logical_and(gated, d2 > g.chi2_threshold, out=M[_R_GM])
        rej = np.logical_or(gv, ga, out=M[_R_REJ])
        rej |= gm
        acc = np.greater(gated, rej, out=M[_R_ACC])  # gated & ~rejected
        # updates and (re-)initialisations
        lkf.joseph_update(s.lx, s.lP, r_p, Si_p, c.Rp, acc[0])
        qekf.update(s.ex, s.eP, r_q, Si_q, c.Rq, acc[1])
        if ini.any():
            lkf.initialise(s.lx, s.lP, meas.positions, c.Rp, ini[0], ps.lkf)
            qekf.initialise(s.ex, s.eP, meas.quaternions, c.Rq, ini[1], ps.ekf)
        used = acc | ini
        np.copyto(s.t_acc, t, where=used)
        s.n_acc += acc
        np.copyto(s.n_acc, 1.0, where=ini)
        np.logical_and(used[0], used[1], out=M[_R_BOTH, 0])
        np.logical_or(rej[0], rej[1], out=M[_R_BOTH, 1])
        np.logical_or(ini[0], ini[1], out=M[_R_ANY, 0])
        np.logical_not(vis, out=M[_R_ANY, 1])
        return np.count_nonzero(M, axis=2).tolist()
