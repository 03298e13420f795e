"""Simulated skeleton cameras (hrcsafe.sim.cameras)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from hrcsafe.errors import ConfigError, GeometryError
from hrcsafe.geometry.capsules import point_capsule_distance, segment_hits_capsules
from hrcsafe.geometry.transforms import RigidTransform, quat_conjugate, quat_multiply
from hrcsafe.human.scripted import ScriptedReach, StandingHuman
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.sim.cameras import (
    DRAW_BLOCK,
    PAPER_POSITION_VARIANCE,
    PAPER_QUATERNION_VARIANCE,
    CameraConfig,
    SimulatedCamera,
    default_camera_pair,
    look_at,
)
from hrcsafe.tracking.frames import SkeletonFrame, validate_frame
from hrcsafe.tracking.sources import SkeletonSource

SK = default_skeleton()
J = SK.joint_index
PERSON = StandingHuman(duration=60.0)
TRUTH = PERSON.state(0.0)
EYE = np.array([-1.5, 0.0, 1.0])  # in front of the person (who faces -x), 2.4 m away


def camera(**kw: object) -> CameraConfig:
    base = CameraConfig(camera_id="cam", pose=look_at(EYE, (0.9, 0.0, 0.4)))
    return replace(base, **kw)  # type: ignore[arg-type]


def collect(cam: SkeletonSource, t_end: float, step: float = 0.01) -> list[SkeletonFrame]:
    out: list[SkeletonFrame] = []
    for t in np.arange(0.0, t_end + 1e-9, step):
        out += cam.poll(float(t))
    return out


def to_world(cfg: CameraConfig, frames: list[SkeletonFrame]) -> np.ndarray:
    return cfg.pose.apply(np.stack([f.positions for f in frames]))


def test_look_at_optical_frame() -> None:
    pose = look_at((0.0, -2.0, 1.0), (0.0, 0.0, 1.0))
    np.testing.assert_allclose(pose.rotation[:, 2], [0, 1, 0], atol=1e-12)  # z: viewing axis
    np.testing.assert_allclose(pose.rotation[:, 0], [1, 0, 0], atol=1e-12)  # x: image right
    np.testing.assert_allclose(pose.rotation[:, 1], [0, 0, -1], atol=1e-12)  # y: image down
    with pytest.raises(ConfigError):
        look_at((0, 0, 0), (0, 0, 1))


def test_frame_rate_clock_jitter_and_latency() -> None:
    cfg = camera(rate_hz=30.0, latency_s=0.05, latency_jitter_s=0.004, clock_jitter_s=0.001)
    frames = collect(SimulatedCamera(cfg, PERSON), 20.0)
    stamps = np.array([f.stamp for f in frames])
    assert len(frames) == pytest.approx(30 * 20, abs=3)
    assert (np.diff(stamps) > 0).all()
    assert np.diff(stamps).mean() == pytest.approx(1 / 30, rel=1e-3)
    jitter = stamps - np.arange(len(stamps)) / 30.0
    assert jitter.std() == pytest.approx(0.001, rel=0.15)
    lat = np.array([f.arrival - f.stamp for f in frames])
    assert lat.mean() == pytest.approx(0.05, abs=0.001)
    assert lat.std() == pytest.approx(0.004, rel=0.15)
    assert (lat >= 0).all()


def test_poll_returns_only_arrived_frames_once_in_arrival_order() -> None:
    cfg = camera(latency_s=0.05, latency_jitter_s=0.03)  # jitter > period
    cam = SimulatedCamera(cfg, PERSON)
    seen: list[SkeletonFrame] = []
    for t in np.arange(0.0, 5.0, 0.013):
        got = cam.poll(float(t))
        assert all(f.arrival <= t for f in got)
        assert [f.arrival for f in got] == sorted(f.arrival for f in got)
        seen += got
    assert len({f.stamp for f in seen}) == len(seen)
    # one camera's stream is FIFO: however large the latency jitter, no frame overtakes another
    assert all(b.stamp > a.stamp for a, b in itertools.pairwise(seen))
    # the frames do not depend on the polling rate
    other = collect(SimulatedCamera(cfg, PERSON), 5.0, step=0.1)
    n = min(len(other), len(seen)) - 5
    by_stamp = {f.stamp: f for f in other}
    for f in seen[:n]:
        np.testing.assert_array_equal(by_stamp[f.stamp].positions, f.positions)


def test_position_and_quaternion_noise_match_the_configuration() -> None:
    cov = np.array([[4e-6, 1.8e-6, 0.0], [1.8e-6, 1e-6, 0.0], [0.0, 0.0, 5e-7]])  # rho 0.9
    cfg = camera(occlusion=False, position_cov=cov, clock_jitter_s=0.0)
    frames = collect(SimulatedCamera(cfg, PERSON), 20.0, step=0.05)
    world_to_cam = cfg.pose.inverse()
    res = np.stack([f.positions for f in frames]) - world_to_cam.apply(TRUTH.positions)
    emp = np.cov(res.reshape(-1, 3).T)
    np.testing.assert_allclose(emp, cov, atol=0.05 * cov.max())  # 6800 samples: ~2 % error
    assert np.abs(res.mean(axis=(0, 1))).max() < 5e-5
    # quaternions: unit, and to first order the noise projected on the tangent of the sphere
    qt = world_to_cam.apply_quat(TRUTH.quaternions)
    q = np.stack([f.quaternions for f in frames])
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
    R = np.diag(PAPER_QUATERNION_VARIANCE)
    for j in (J("r_elbow"), J("head")):
        P = np.eye(4) - np.outer(qt[j], qt[j])
        emp_q = np.cov((q[:, j] - qt[j]).T)
        np.testing.assert_allclose(emp_q, P @ R @ P, atol=0.2 * R.max())


def test_frames_are_in_the_camera_frame() -> None:
    cfg = camera(occlusion=False)
    frames = collect(SimulatedCamera(cfg, PERSON), 2.0)
    world = to_world(cfg, frames)
    sigma = math.sqrt(max(PAPER_POSITION_VARIANCE))
    assert np.abs(world - TRUTH.positions).max() < 6 * sigma
    # the raw data are far from the world coordinates (a real frame change)
    assert np.abs(frames[0].positions - TRUTH.positions).max() > 1.0
    # orientations: rotating back gives the true ones up to noise
    q_cam = frames[0].quaternions
    q_world = RigidTransform(cfg.pose.rotation, cfg.pose.translation).apply_quat(q_cam)
    d = quat_multiply(q_world, quat_conjugate(TRUTH.quaternions))
    assert (np.abs(d[:, 0]) > 0.999).all()
    for f in frames:
        validate_frame(f, SK.n_joints)


def test_calibration_error_offsets_the_data() -> None:
    err = RigidTransform.from_rpy_xyz((0.0, 0.0, 0.0), (0.02, -0.01, 0.0))
    cfg = camera(occlusion=False, calibration_error=err)
    frames = collect(SimulatedCamera(cfg, PERSON), 2.0)
    offset = np.stack([f.positions for f in frames]) - cfg.pose.inverse().apply(TRUTH.positions)
    np.testing.assert_allclose(offset.mean(axis=(0, 1)), [0.02, -0.01, 0.0], atol=2e-4)


def test_occlusion_by_a_robot_capsule_between_camera_and_joint() -> None:
    hand = TRUTH.positions[J("r_hand")]
    mid = 0.5 * (EYE + hand)
    calls: list[float] = []

    def robot(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        calls.append(t)
        return mid[None] - [[0, 0, 0.05]], mid[None] + [[0, 0, 0.05]], np.array([0.04])

    cfg = camera()
    cam = SimulatedCamera(cfg, PERSON, robot_capsules=robot)
    frames = collect(cam, 2.0)
    valid = np.stack([f.valid for f in frames])
    assert not valid[:, J("r_hand")].any()
    assert valid[:, J("head")].all() and valid[:, J("l_hand")].all()
    assert max(calls) <= 2.0 and len(calls) == cam._next_k
    # the same camera without the robot sees the hand
    free = np.stack([f.valid for f in collect(SimulatedCamera(cfg, PERSON), 1.0)])
    assert free[:, J("r_hand")].all()


def test_self_occlusion_by_the_torso() -> None:
    """A camera at the person's left side loses the right elbow behind the torso."""
    left = TRUTH.positions[J("l_shoulder")] - TRUTH.positions[J("r_shoulder")]
    eye = TRUTH.positions[J("neck")] + 12.0 * left + [0.0, 0.0, -0.2]
    cfg = CameraConfig(camera_id="side", pose=look_at(eye, TRUTH.positions[J("pelvis")]))
    f = collect(SimulatedCamera(cfg, PERSON), 0.5)[0]
    hidden = {SK.joint_names[j] for j in np.flatnonzero(~f.valid)}
    assert {"r_elbow", "r_wrist", "r_hand"} <= hidden
    assert not {"l_shoulder", "l_elbow", "l_hand", "head", "pelvis"} & hidden


def test_loss_windows_produce_no_frames() -> None:
    cfg = camera(loss_windows=((1.0, 1.5), (3.0, 3.2)))
    frames = collect(SimulatedCamera(cfg, PERSON), 4.0)
    stamps = np.array([f.stamp for f in frames])
    assert not ((stamps >= 1.0) & (stamps < 1.5)).any()
    assert not ((stamps >= 3.0) & (stamps < 3.2)).any()
    assert ((stamps > 0.9) & (stamps < 1.0)).any() and ((stamps > 1.5) & (stamps < 1.6)).any()


def test_stuck_windows_repeat_the_last_frame() -> None:
    motion = ScriptedReach(target=(0.45, 0.15, 0.35), t_start=0.2)
    cfg = camera(occlusion=False, stuck_windows=((0.5, 0.8),))
    frames = collect(SimulatedCamera(cfg, motion), 1.2)
    stamps = np.array([f.stamp for f in frames])
    inside = np.flatnonzero((stamps >= 0.5) & (stamps < 0.8))
    assert len(inside) >= 8
    last = frames[inside[0] - 1]
    for k in inside:
        np.testing.assert_array_equal(frames[k].positions, last.positions)
        np.testing.assert_array_equal(frames[k].quaternions, last.quaternions)
    assert (np.diff(stamps[inside]) > 0).all()
    after = frames[inside[-1] + 1]
    assert np.abs(after.positions[J("r_hand")] - last.positions[J("r_hand")]).max() > 0.05


def test_outliers_at_the_configured_rate() -> None:
    cfg = camera(occlusion=False, outlier_probability=0.05, outlier_jump_m=(0.3, 1.0))
    frames = collect(SimulatedCamera(cfg, PERSON), 10.0, step=0.05)
    err = np.linalg.norm(to_world(cfg, frames) - TRUTH.positions, axis=-1)
    jumps = err > 0.2
    n = jumps.size
    assert jumps.mean() == pytest.approx(0.05, abs=3 * math.sqrt(0.05 * 0.95 / n))
    assert err[jumps].min() >= 0.3 - 0.01 and err[jumps].max() <= 1.0 + 0.01


def test_determinism_for_a_seed() -> None:
    cfg = camera(outlier_probability=0.02)
    a = collect(SimulatedCamera(cfg, PERSON), 1.0)
    b = collect(SimulatedCamera(cfg, PERSON), 1.0)
    assert [f.stamp for f in a] == [f.stamp for f in b]
    for fa, fb in zip(a, b, strict=True):
        np.testing.assert_array_equal(fa.positions, fb.positions)
        np.testing.assert_array_equal(fa.quaternions, fb.quaternions)
        assert fa.arrival == fb.arrival
    c = collect(SimulatedCamera(replace(cfg, seed=1), PERSON), 1.0)
    assert not np.allclose(np.nan_to_num(a[0].positions), np.nan_to_num(c[0].positions))
    cam = SimulatedCamera(cfg, PERSON)
    first = collect(cam, 1.0)
    cam.reset()
    again = collect(cam, 1.0)
    np.testing.assert_array_equal(first[3].positions, again[3].positions)


def test_default_camera_pair_sees_the_default_reach() -> None:
    main, secondary = default_camera_pair(seed=3)
    assert main.camera_id == "main" and secondary.camera_id == "secondary"
    assert main.seed == 3 and secondary.seed == 4
    assert abs(main.pose.translation[2] - secondary.pose.translation[2]) > 0.3  # heights differ
    np.testing.assert_allclose(np.diag(secondary.position_cov), 9 * np.diag(main.position_cov))
    motion = ScriptedReach(target=(0.45, 0.15, 0.35))
    for cfg in (main, secondary):
        frames = collect(SimulatedCamera(cfg, motion), 3.0)
        assert len(frames) > 80
        valid = np.stack([f.valid for f in frames])
        assert valid[:, J("head")].all() and valid[:, J("neck")].all()
        assert valid.mean() > 0.7


def test_bad_configuration_raises() -> None:
    pose = RigidTransform.identity()
    with pytest.raises(ConfigError, match="rate_hz"):
        CameraConfig(camera_id="c", pose=pose, rate_hz=0.0)
    with pytest.raises(ConfigError, match="position_cov"):
        CameraConfig(camera_id="c", pose=pose, position_cov=np.array([1.0, -1.0, 1.0]))
    with pytest.raises(ConfigError, match="loss_windows"):
        CameraConfig(camera_id="c", pose=pose, loss_windows=((2.0, 1.0),))
    with pytest.raises(ConfigError, match="outlier_probability"):
        CameraConfig(camera_id="c", pose=pose, outlier_probability=1.5)
    with pytest.raises(ConfigError, match="seed"):
        CameraConfig(camera_id="c", pose=pose, seed=-1)


def _visible_reference(cam: SimulatedCamera, state: HumanState, t: float) -> np.ndarray:
    """The NumPy formulation of SimulatedCamera.visible (segment_hits_capsules and
    point_capsule_distance over all body and robot capsules), as a reference."""
    vis = state.joint_valid.copy()
    if not cam.config.occlusion or not vis.any():
        return vis
    sk = cam.skeleton
    idx = np.flatnonzero(vis)
    pts = state.positions[idx]
    a, b = sk.capsule_endpoints(state.positions)
    r = sk.capsule_radius
    cap_ok = sk.capsule_valid(state.joint_valid)
    own = cam._own_capsules[idx][:, cap_ok]
    a, b, r = a[cap_ok], b[cap_ok], r[cap_ok]
    if cam.robot_capsules is not None:
        ra, rb, rr = cam.robot_capsules(t)
        a, b, r = np.concatenate([a, ra]), np.concatenate([b, rb]), np.concatenate([r, rr])
        own = np.concatenate([own, np.zeros((len(idx), len(rr)), dtype=bool)], axis=1)
    if r.size == 0:
        return vis
    hits = segment_hits_capsules(cam.config.pose.translation, pts, a, b, r)
    inside = point_capsule_distance(pts[:, None, :], a[None], b[None], r[None]) <= 0.0
    vis[idx] = ~(hits & ~own & ~inside).any(axis=1)
    return vis


def test_visible_matches_the_numpy_formulation_on_random_poses() -> None:
    rng = np.random.default_rng(7)
    reach = ScriptedReach(target=(0.45, 0.15, 0.35), t_start=0.2)
    robot: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    hidden = seen = 0
    for trial in range(150):
        base = reach.state(float(rng.uniform(0.0, 3.0)))
        positions = base.positions + rng.normal(scale=0.08, size=base.positions.shape)
        valid = rng.random(SK.n_joints) < 0.9
        positions[~valid] = np.nan
        state = replace(base, positions=positions, joint_valid=valid)
        n = int(rng.integers(0, 7))
        ra = rng.uniform((-0.2, -0.5, 0.0), (1.0, 0.5, 1.6), (n, 3))
        rb = ra + rng.normal(scale=0.25, size=(n, 3))
        robot[:] = [(ra, rb, rng.uniform(0.03, 0.1, n))]
        eye = rng.normal(size=3)
        eye = 2.5 * eye / np.linalg.norm(eye) + [0.5, 0.0, 1.0]
        cfg = CameraConfig(camera_id="c", pose=look_at(eye, (0.9, 0.0, 0.9)))
        cam = SimulatedCamera(cfg, PERSON, (lambda t: robot[0]) if trial % 5 else None)
        ref = _visible_reference(cam, state, 0.0)
        got = cam.visible(state, 0.0)
        np.testing.assert_array_equal(got, ref)
        assert got.dtype == np.bool_ and got.shape == (SK.n_joints,)
        hidden += int((valid & ~ref).sum())
        seen += int(ref.sum())
    assert hidden > 100 and seen > 1000  # both outcomes are exercised


def test_visible_rejects_non_finite_robot_capsules() -> None:
    bad = (np.full((1, 3), np.nan), np.zeros((1, 3)), np.array([0.1]))
    cam = SimulatedCamera(camera(), PERSON, robot_capsules=lambda t: bad)
    with pytest.raises(GeometryError, match="finite"):
        cam.visible(TRUTH, 0.0)
    short = (np.zeros((2, 3)), np.zeros((1, 3)), np.array([0.1]))
    cam = SimulatedCamera(camera(), PERSON, robot_capsules=lambda t: short)
    with pytest.raises(GeometryError, match="robot capsules"):
        cam.visible(TRUTH, 0.0)
    # a state of another skeleton
    few = replace(TRUTH, positions=TRUTH.positions[:5], joint_valid=TRUTH.joint_valid[:5])
    with pytest.raises(GeometryError, match="17-joint skeleton"):
        SimulatedCamera(camera(), PERSON).visible(few, 0.0)
    # no occlusion: the robot is never asked, every valid joint is visible
    cam = SimulatedCamera(camera(occlusion=False), PERSON, robot_capsules=lambda t: bad)
    np.testing.assert_array_equal(cam.visible(TRUTH, 0.0), TRUTH.joint_valid)


def _assert_same_frames(a: list[SkeletonFrame], b: list[SkeletonFrame]) -> None:
    assert len(a) == len(b) > 0
    for fa, fb in zip(a, b, strict=True):
        assert (fa.camera_id, fa.stamp, fa.arrival) == (fb.camera_id, fb.stamp, fb.arrival)
        np.testing.assert_array_equal(fa.positions, fb.positions)
        np.testing.assert_array_equal(fa.quaternions, fb.quaternions)
        np.testing.assert_array_equal(fa.valid, fb.valid)


def test_frames_do_not_depend_on_when_poll_is_called() -> None:
    """Polling every millisecond or once at the end gives the same frames (several blocks
    of variates, outliers, latency jitter above the period, a stuck window, a robot)."""
    motion = ScriptedReach(target=(0.45, 0.15, 0.35), t_start=0.2)
    cfg = camera(
        outlier_probability=0.05,
        latency_jitter_s=0.04,
        stuck_windows=((1.0, 1.3),),
        loss_windows=((2.5, 2.7),),
    )

    def robot(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = 0.3 + 0.2 * math.sin(t)
        return np.array([[x, -0.4, 0.9]]), np.array([[x, 0.4, 0.9]]), np.array([0.06])

    t_end = 3 * DRAW_BLOCK / cfg.rate_hz + 0.5
    often = collect(SimulatedCamera(cfg, motion, robot), t_end, step=0.001)
    once = SimulatedCamera(cfg, motion, robot).poll(t_end)
    _assert_same_frames(often, once)
    assert len(once) > 2.5 * DRAW_BLOCK
    # asking for capture times, in any order, changes nothing either
    cam = SimulatedCamera(cfg, motion, robot)
    ks = np.random.default_rng(3).permutation(4 * DRAW_BLOCK)
    times = {int(k): cam.capture_time(int(k)) for k in ks}
    mixed: list[SkeletonFrame] = []
    for t in np.arange(0.0, t_end + 1e-9, 0.02):
        mixed += cam.poll(float(t))
        cam.capture_time(int(ks[int(t * 50) % len(ks)]))
    _assert_same_frames(mixed, once)
    fresh = SimulatedCamera(cfg, motion, robot)
    assert all(fresh.capture_time(k) == times[k] for k in range(4 * DRAW_BLOCK))
    stamps = [f.stamp for f in once]
    assert set(stamps) <= set(times.values())


def test_outliers_do_not_change_the_noise_of_the_other_joints() -> None:
    cfg = camera(occlusion=False)
    clean = collect(SimulatedCamera(cfg, PERSON), 3.0, step=0.05)
    jumpy = collect(SimulatedCamera(replace(cfg, outlier_probability=0.1), PERSON), 3.0, 0.05)
    assert [f.stamp for f in clean] == [f.stamp for f in jumpy]
    p0 = np.stack([f.positions for f in clean])
    p1 = np.stack([f.positions for f in jumpy])
    same = (p0 == p1).all(axis=-1)
    assert 0.05 < 1.0 - same.mean() < 0.15  # the outliers, and only them, moved
    assert (np.linalg.norm(p1 - p0, axis=-1)[~same] >= 0.3 - 1e-9).all()
    np.testing.assert_array_equal(
        np.stack([f.quaternions for f in clean]), np.stack([f.quaternions for f in jumpy])
    )
