"""Bone frames and swing rates (hrcsafe.human.bone_frames), SampledMotion (hrcsafe.human.motion)."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.errors import ConfigError, GeometryError
from hrcsafe.geometry.transforms import quat_exp, quat_rotate, quat_to_matrix
from hrcsafe.human.bone_frames import (
    bone_frames,
    bone_orientations,
    bone_swing_rates,
    frame_rates,
    joint_state_valid,
    state_from_kinematics,
)
from hrcsafe.human.motion import JointPositions, SampledMotion
from hrcsafe.human.scripted import StandingHuman
from hrcsafe.human.skeleton import default_skeleton

SK = default_skeleton()
J = SK.n_joints
PAR = np.where(SK.parents >= 0, SK.parents, 0)
CHILD = SK.parents >= 0
REST = StandingHuman().positions


def idx(name: str) -> int:
    return SK.joint_index(name)


def _wobble_params(seed: int, amp: float) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-amp, amp, (2, J, 3))
    w = rng.uniform(1.0, 4.0, (2, J, 3))
    ph = rng.uniform(0, 2 * np.pi, (2, J, 3))
    return a, w, ph


def wobble(t: np.ndarray | float, seed: int = 0, amp: float = 0.3) -> np.ndarray:
    """A smooth motion: each bone's rest vector turned by a small rotation vector (two
    sinusoids per axis, ``amp`` [rad] each) and stretched by up to 10 % (as tracked bones are),
    the pelvis swaying; forward kinematics."""
    a, w, ph = _wobble_params(seed, amp)
    tt = np.asarray(t, dtype=float)[..., None, None, None]
    rv = (a * np.sin(w * tt + ph)).sum(axis=-3)  # (..., J, 3)
    stretch = 1.0 + 0.1 * np.sin(w[0, :, 0] * tt[..., 0, 0, 0, None] + ph[1, :, 0])
    pos = np.zeros((*rv.shape[:-2], J, 3))
    pos[..., 0, :] = REST[0] + 0.3 * rv[..., 0, :]
    for j in range(1, J):
        bone = quat_rotate(quat_exp(rv[..., j, :]), REST[j] - REST[PAR[j]])
        pos[..., j, :] = pos[..., PAR[j], :] + stretch[..., j, None] * bone
    return pos


def wobble_derivs(
    t: float, seed: int = 0, amp: float = 0.3
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities, accelerations of :func:`wobble` (6th-order differences, h = 1e-3)."""
    h = 1e-3
    k = np.arange(-3, 4)
    p = wobble(t + h * k, seed, amp)
    c1 = np.array([-1, 9, -45, 0, 45, -9, 1]) / (60 * h)
    c2 = np.array([2, -27, 270, -490, 270, -27, 2]) / (180 * h * h)
    return p[3], np.tensordot(c1, p, axes=1), np.tensordot(c2, p, axes=1)


# ---- bone frames ------------------------------------------------------------------------


def test_frames_are_rotations_with_x_along_the_bone() -> None:
    poses = wobble(np.linspace(0, 5, 200), seed=1)
    frames, ok = bone_frames(poses)
    assert ok.all()
    eye = np.einsum("...ji,...jk->...ik", frames, frames)
    np.testing.assert_allclose(eye, np.broadcast_to(np.eye(3), eye.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(frames), 1.0, atol=1e-12)
    d = poses[:, CHILD] - poses[:, PAR[CHILD]]
    u = d / np.linalg.norm(d, axis=-1, keepdims=True)
    np.testing.assert_allclose(frames[:, CHILD][..., 0], u, atol=1e-12)
    q = bone_orientations(poses)
    np.testing.assert_allclose(quat_to_matrix(q), frames, atol=1e-9)


def test_root_frame_points_to_left_hip_and_falls_back_to_shoulders() -> None:
    p = REST.copy()
    frames, _ = bone_frames(p)
    lr = p[idx("l_hip")] - p[idx("r_hip")]
    np.testing.assert_allclose(frames[idx("pelvis"), :, 0], lr / np.linalg.norm(lr), atol=1e-12)
    # y toward the neck, z forward (the default person faces -x)
    np.testing.assert_allclose(frames[idx("pelvis"), :, 1], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(frames[idx("pelvis"), :, 2], [-1, 0, 0], atol=1e-12)
    valid = np.ones(J, bool)
    for n in ("l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle"):
        valid[idx(n)] = False
    p2 = p.copy()
    p2[idx("l_shoulder")] += [0.0, 0.0, 0.05]  # tilt the shoulder line: x must follow it
    frames2, ok2 = bone_frames(p2, valid=valid)
    sl = p2[idx("l_shoulder")] - p2[idx("r_shoulder")]
    np.testing.assert_allclose(frames2[idx("pelvis"), :, 0], sl / np.linalg.norm(sl), atol=1e-12)
    assert not ok2[idx("l_hip")] and ok2[idx("r_elbow")]


def test_orientations_continuous_through_a_straight_elbow() -> None:
    """The elbow straightens and bends again: the upper-arm frame must not jump."""
    t = np.linspace(0.0, 1.0, 2001)
    sh = REST[idx("r_shoulder")]
    p = np.repeat(REST[None], len(t), axis=0)
    # upper arm swings forward; elbow angle goes 60 deg -> 0 -> 60 deg
    swing = 0.3 + 1.0 * t
    flex = np.radians(60.0) * np.abs(1.0 - 2.0 * t)
    down, fwd = np.array([0, 0, -1.0]), np.array([-1.0, 0, 0])
    u1 = np.cos(swing)[:, None] * down + np.sin(swing)[:, None] * fwd
    u2 = np.cos(swing + flex)[:, None] * down + np.sin(swing + flex)[:, None] * fwd
    p[:, idx("r_elbow")] = sh + 0.29 * u1
    p[:, idx("r_wrist")] = p[:, idx("r_elbow")] + 0.26 * u2
    p[:, idx("r_hand")] = p[:, idx("r_wrist")] + 0.08 * u2
    q = bone_orientations(p)
    step = np.linalg.norm(np.diff(q, axis=0), axis=-1)
    # 2000 steps over ~1.6 rad of total motion: a continuous frame moves < 0.01 per step
    assert step.max() < 0.01, step.max(axis=0)


def test_orientations_continuous_on_random_smooth_motion() -> None:
    t = np.linspace(0.0, 4.0, 4001)
    for seed in range(3):
        q = bone_orientations(wobble(t, seed=seed, amp=0.4))
        step = np.linalg.norm(np.diff(q, axis=0), axis=-1)
        # 1 ms steps of a motion at up to a few rad/s: < 0.05; a frame flip would be >= 0.3
        assert step.max() < 0.05, (seed, step.max(axis=0))


def test_sign_continuity_and_reference() -> None:
    q = bone_orientations(wobble(np.linspace(0, 3, 300), seed=4))
    assert (np.sum(q[1:] * q[:-1], axis=-1) > 0).all()
    single = bone_orientations(REST)
    assert (single[:, 0] >= 0).all()
    flipped = bone_orientations(REST, reference=-single)
    np.testing.assert_allclose(flipped, -single)


def test_undefined_bones_get_identity() -> None:
    valid = np.ones(J, bool)
    valid[idx("r_elbow")] = False
    q = bone_orientations(np.where(valid[:, None], REST, np.nan), valid=valid)
    for n in ("r_elbow", "r_wrist"):
        np.testing.assert_array_equal(q[idx(n)], [1, 0, 0, 0])
    assert abs(q[idx("r_hand"), 0]) < 1  # wrist -> hand still defined
    sv = joint_state_valid(valid)
    assert not sv[idx("r_elbow")] and not sv[idx("r_wrist")] and sv[idx("r_hand")]


def test_bad_shapes_raise() -> None:
    with pytest.raises(GeometryError, match=r"\(\.\.\., 17, 3\)"):
        bone_frames(np.zeros((16, 3)))
    with pytest.raises(GeometryError, match="finite"):
        bone_frames(np.full((J, 3), np.nan), valid=np.ones(J, bool))


# ---- rates ------------------------------------------------------------------------------


def test_swing_rates_of_a_bone_spinning_at_constant_rate() -> None:
    w, t = 2.0, 0.3
    p = REST.copy()
    v = np.zeros_like(p)
    a = np.zeros_like(p)
    e = idx("r_elbow")
    sh = p[idx("r_shoulder")]
    # elbow circles the shoulder in the vertical x-z plane at 2 rad/s, radius 0.29 m
    p[e] = sh + 0.29 * np.array([np.sin(w * t), 0.0, -np.cos(w * t)])
    v[e] = 0.29 * w * np.array([np.cos(w * t), 0.0, np.sin(w * t)])
    a[e] = 0.29 * w * w * np.array([-np.sin(w * t), 0.0, np.cos(w * t)])
    omega, alpha = bone_swing_rates(p, v, a)
    np.testing.assert_allclose(omega[e], [0.0, -w, 0.0], atol=1e-12)
    np.testing.assert_allclose(alpha[e], 0.0, atol=1e-12)
    np.testing.assert_allclose(omega[idx("pelvis")], 0.0)


def test_swing_rates_of_a_bone_stretching_while_it_turns() -> None:
    """Length r(t) = 0.29 + 0.1 t, angle th(t) = w t + c t^2 / 2: alpha = c, no Coriolis term."""
    w, c, t = 1.5, -0.7, 0.4
    r, rd = 0.29 + 0.1 * t, 0.1
    th, thd = w * t + 0.5 * c * t * t, w + c * t
    u = np.array([np.sin(th), 0.0, -np.cos(th)])
    ut = np.array([np.cos(th), 0.0, np.sin(th)])  # d u / d th
    p, v, a = REST.copy(), np.zeros_like(REST), np.zeros_like(REST)
    e = idx("r_elbow")
    p[e] = p[idx("r_shoulder")] + r * u
    v[e] = rd * u + r * thd * ut
    a[e] = 2 * rd * thd * ut + r * c * ut - r * thd**2 * u
    omega, alpha = bone_swing_rates(p, v, a)
    np.testing.assert_allclose(omega[e], [0.0, -thd, 0.0], atol=1e-12)
    np.testing.assert_allclose(alpha[e], [0.0, -c, 0.0], atol=1e-12)


def test_swing_rates_match_finite_differences_of_frames() -> None:
    h = 1e-4
    for t in (0.3, 1.7, 2.9):
        p, v, a = wobble_derivs(t, seed=5)
        omega, alpha = bone_swing_rates(p, v, a)
        fr = bone_frames(np.stack([wobble_derivs(s, seed=5)[0] for s in (t - h, t, t + h)]))[0]
        w_fd, _ = frame_rates(fr[0], fr[1], fr[2], h)
        x = fr[1, :, :, 0]
        w_perp = w_fd - np.sum(w_fd * x, -1, keepdims=True) * x
        np.testing.assert_allclose(omega[CHILD], w_perp[CHILD], atol=2e-5)
        # alpha = d/dt (u x u_dot): compare with the FD derivative of omega
        o_m = bone_swing_rates(*wobble_derivs(t - h, seed=5))[0]
        o_p = bone_swing_rates(*wobble_derivs(t + h, seed=5))[0]
        np.testing.assert_allclose(alpha, (o_p - o_m) / (2 * h), atol=1e-5)
        assert np.abs(omega).max() > 0.1


# ---- SampledMotion ----------------------------------------------------------------------


def test_sampled_motion_matches_analytic_derivatives() -> None:
    times = np.arange(0.0, 4.0 + 1e-9, 0.01)
    m = SampledMotion(times, wobble(times, seed=6))
    assert m.duration == pytest.approx(4.0)
    for t in np.linspace(0.5, 3.5, 13):
        s = m.state(float(t))
        p, v, a = wobble_derivs(float(t), seed=6)
        np.testing.assert_allclose(s.positions, p, atol=2e-7)
        np.testing.assert_allclose(s.velocities, v, atol=2e-5)
        np.testing.assert_allclose(s.accelerations, a, atol=5e-3)
        om, al = bone_swing_rates(p, v, a)
        np.testing.assert_allclose(s.omega[CHILD], om[CHILD], atol=1e-4)
        np.testing.assert_allclose(s.alpha[CHILD], al[CHILD], atol=5e-2)
        assert s.joint_valid.all() and s.is_finite()


def test_sampled_motion_root_rates_of_a_turning_person() -> None:
    rate = 0.8  # rad/s about world z, pelvis at the origin
    times = np.arange(0.0, 3.0 + 1e-9, 0.01)
    c, s = np.cos(rate * times), np.sin(rate * times)
    R = np.zeros((len(times), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    base = REST - REST[idx("pelvis")]
    m = SampledMotion(times, np.einsum("tij,kj->tki", R, base))
    st = m.state(1.5)
    np.testing.assert_allclose(st.omega[idx("pelvis")], [0, 0, rate], atol=1e-5)
    np.testing.assert_allclose(st.alpha[idx("pelvis")], 0.0, atol=1e-3)
    # the neck (torso bone) is vertical and only spins: no swing
    np.testing.assert_allclose(st.omega[idx("neck")], 0.0, atol=1e-6)


def test_sampled_motion_gaps_and_holding() -> None:
    times = np.arange(0.0, 2.0 + 1e-9, 0.01)
    p = wobble(times, seed=7)
    valid = np.ones((len(times), J), bool)
    gap = (times > 0.995) & (times < 1.205)  # samples 1.00 .. 1.20 missing
    valid[gap, idx("r_wrist")] = False
    valid[:3, idx("l_elbow")] = False  # a stretch too short to fit: samples 3.. remain
    m = SampledMotion(times, np.where(valid[..., None], p, np.nan), valid)
    assert m.state(0.99).joint_valid[idx("r_wrist")]
    assert m.state(0.99 + 5e-7).joint_valid[idx("r_wrist")]  # within the tolerance
    for t in (0.995, 1.1, 1.205):
        s = m.state(t)
        assert not s.joint_valid[idx("r_wrist")]
        assert not s.joint_valid[idx("r_hand")]  # its parent (the wrist) is missing
        assert np.isnan(s.positions[idx("r_wrist")]).all()
        assert s.joint_valid[idx("r_elbow")] and s.is_finite()
    assert m.state(1.21).joint_valid[idx("r_wrist")]
    assert not m.state(0.01).joint_valid[idx("l_elbow")]
    assert m.state(0.03).joint_valid[idx("l_elbow")]
    late = m.state(5.0)
    np.testing.assert_allclose(late.positions, p[-1], atol=1e-12)
    np.testing.assert_array_equal(late.velocities, 0.0)
    assert late.stamp == 5.0


def test_sampled_motion_quaternions_continuous_in_time() -> None:
    times = np.arange(0.0, 3.0 + 1e-9, 0.01)
    m = SampledMotion(times, wobble(times, seed=8, amp=0.4))
    q = np.stack([m.state(float(t)).quaternions for t in np.linspace(0.0, 3.0, 601)])
    assert np.linalg.norm(np.diff(q, axis=0), axis=-1).max() < 0.05


def test_sampled_motion_smoothing_reduces_noise() -> None:
    rng = np.random.default_rng(9)
    times = np.arange(0.0, 3.0 + 1e-9, 0.01)
    clean = wobble(times, seed=9)
    noisy = clean + rng.normal(0.0, 0.003, clean.shape)
    raw = SampledMotion(times, noisy)
    smooth = SampledMotion(times, noisy, smoothing=1e-3)
    ts = np.linspace(0.5, 2.5, 41)
    truth = np.stack([wobble_derivs(float(t), seed=9)[1] for t in ts])
    err_raw = np.abs(np.stack([raw.state(float(t)).velocities for t in ts]) - truth).mean()
    err_s = np.abs(np.stack([smooth.state(float(t)).velocities for t in ts]) - truth).mean()
    assert err_s < 0.5 * err_raw


def test_sampled_motion_rejects_bad_input() -> None:
    with pytest.raises(GeometryError, match="increasing"):
        SampledMotion([0.0, 0.0, 1.0], np.zeros((3, J, 3)))
    with pytest.raises(GeometryError, match="shape"):
        SampledMotion([0.0, 1.0], np.zeros((3, J, 3)))
    with pytest.raises(ConfigError, match="smoothing"):
        SampledMotion(np.arange(10.0), np.zeros((10, J, 3)), smoothing=-1.0)
    with pytest.raises(ConfigError, match="min_stretch"):
        SampledMotion(np.arange(10.0), np.zeros((10, J, 3)), min_stretch=2)


# ---- the per-bone kernel against a vectorised reference -----------------------------------


def _ref_unit(v: np.ndarray, floor: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    n = np.sqrt(np.sum(v * v, axis=-1))
    ok = np.isfinite(n) & (n > floor)
    return np.where(ok[..., None], v / np.where(ok, n, 1.0)[..., None], 0.0), np.where(ok, n, 0.0)


def _ref_perp(v: np.ndarray, u: np.ndarray) -> np.ndarray:
    return v - np.sum(v * u, axis=-1, keepdims=True) * u


def _ref_frames(p: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The module docstring's rules, depth level by depth level in NumPy (one pose (J, 3))."""
    names = SK.joint_names
    p = np.where(v[:, None], p, 0.0)
    left, up = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    for a, b in (("l_shoulder", "r_shoulder"), ("l_hip", "r_hip")):  # later = preferred
        u, n = _ref_unit(p[idx(a)] - p[idx(b)])
        if v[idx(a)] and v[idx(b)] and n > 0:
            left = u
    u, n = _ref_unit(p[idx("neck")] - p[0])
    if v[idx("neck")] and v[0] and n > 0:
        up = u
    y, ny = _ref_unit(_ref_perp(up, left))
    up = y if ny > 1e-6 else _ref_unit(_ref_perp(np.array([0.0, 0.0, 1.0]), left))[0]
    xs, ys = np.zeros((J, 3)), np.zeros((J, 3))
    ok = np.zeros(J, bool)
    xs[0], ys[0], ok[0] = left, up, v[0]
    planes = {"l_elbow": ("l_wrist", 1.0), "r_elbow": ("r_wrist", 1.0)}
    planes |= {"l_knee": ("l_ankle", 1.0), "r_knee": ("r_ankle", -1.0)}

    def fallback(u: np.ndarray, limit: float) -> np.ndarray:
        return up if abs(u @ up) < limit else left

    for j in range(1, J):  # parents come first
        q = PAR[j]
        u, n = _ref_unit(p[j] - p[q])
        ok[j] = v[j] and v[q] and n > 0
        if q == 0:
            ref = up if names[j] in ("l_hip", "r_hip") else left
            if abs(u @ ref) >= 0.999:
                ref = fallback(u, 0.95)
        else:
            a, c = xs[q], xs[q] @ u
            if ok[q] and 1.0 + c > 1e-6:  # Rodrigues: R = I + [w]x + [w]x^2 / (1 + c)
                w = np.cross(a, u)
                wy = np.cross(w, ys[q])
                ref = ys[q] + wy + np.cross(w, wy) / (1.0 + c)
            else:
                ref = fallback(u, 0.95)
        if names[j] in planes:
            child, sign = planes[names[j]]
            uc, nc = _ref_unit(p[idx(child)] - p[j])
            weight = sign * (v[idx(child)] and nc > 0)
            ref = weight * np.cross(u, uc) + 0.25 * _ref_unit(_ref_perp(ref, u))[0]
        y, ny = _ref_unit(_ref_perp(ref, u))
        if ny <= 1e-9:
            y = _ref_unit(_ref_perp(fallback(u, 0.7), u))[0]
        xs[j], ys[j] = u, y
    frames = np.stack([xs, ys, np.cross(xs, ys)], axis=-1)
    return np.where(ok[:, None, None], frames, np.eye(3)), ok


def _odd_poses() -> list[tuple[np.ndarray, np.ndarray]]:
    """Poses that take the branches of the frame rules: gaps, fallbacks, folds, no hips, no root."""
    rng = np.random.default_rng(11)
    out = []
    for k in range(40):
        p = wobble(0.37 * k, seed=k % 5, amp=0.5)
        v = np.ones(J, bool)
        if k % 4 == 1:  # random gaps (parents of defined bones go missing: fallbacks)
            v[rng.choice(np.arange(1, J), size=rng.integers(1, 6), replace=False)] = False
        if k % 4 == 2:  # Vicon-like: no legs, one elbow missing
            v[[idx(n) for n in ("l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle")]] = 0
            v[idx("l_elbow")] = False
        if k % 5 == 3:  # a vertical forearm below a missing elbow: the left fallback
            p[idx("r_hand")] = p[idx("r_wrist")] + [0.0, 0.0, -0.08]
            v[idx("r_elbow")] = False
        if k % 5 == 4:  # the forearm folded back onto the upper arm: no transport
            p[idx("r_wrist")] = p[idx("r_elbow")] - 0.5 * (p[idx("r_elbow")] - p[idx("r_shoulder")])
        if k % 7 == 5:  # a zero-length bone, a straight elbow, a neck along the left axis
            p[idx("l_hand")] = p[idx("l_wrist")]
            e = p[idx("r_elbow")] - p[idx("r_shoulder")]
            p[idx("r_wrist")] = p[idx("r_elbow")] + 0.9 * e
            p[idx("neck")] = p[0] + 0.5 * (p[idx("l_hip")] - p[idx("r_hip")])
        if k % 6 == 0:  # no root: world up, and the root's children fall back
            v[0] = False
        out.append((np.where(v[:, None], p, np.nan), v))
    return out


def test_frames_match_a_vectorised_reference_on_odd_poses() -> None:
    for p, v in _odd_poses():
        ref, ok_ref = _ref_frames(p, v)
        frames, ok = bone_frames(p, valid=v)
        np.testing.assert_array_equal(ok, ok_ref)
        np.testing.assert_allclose(frames, ref, atol=1e-12)
    # a batch is its poses one by one
    poses = _odd_poses()
    batch, _ = bone_frames(np.stack([p for p, _ in poses]), valid=np.stack([v for _, v in poses]))
    for k, (p, v) in enumerate(poses):
        np.testing.assert_array_equal(batch[k], bone_frames(p, valid=v)[0])


def test_state_from_kinematics_agrees_with_the_array_functions() -> None:
    rng = np.random.default_rng(12)
    for p, v in _odd_poses():
        vel, acc = rng.normal(size=(J, 3)), rng.normal(size=(J, 3))
        ref = (
            bone_orientations(np.where(v[:, None], p, np.nan), valid=v)
            * rng.choice([-1, 1], J)[:, None]
        )
        root = (np.array([0.1, 0.2, 0.3]), np.array([-1.0, 0.5, 2.0]))
        s = state_from_kinematics(0.3, p, vel, acc, v, SK, ref, root)
        sv = joint_state_valid(v)
        np.testing.assert_array_equal(s.joint_valid, sv)
        np.testing.assert_allclose(
            s.quaternions, bone_orientations(p, valid=v, reference=ref), atol=1e-12
        )
        om, al = bone_swing_rates(
            np.nan_to_num(p), np.where(v[:, None], vel, 0.0), acc * v[:, None]
        )
        om[0], al[0] = root
        np.testing.assert_allclose(s.omega[sv], om[sv], atol=1e-12)
        np.testing.assert_allclose(s.alpha[sv], al[sv], atol=1e-12)
        assert np.isnan(s.omega[~sv]).all() and np.isnan(s.positions[~v]).all()
        np.testing.assert_array_equal(s.positions[v], p[v])


def _gappy_motion(smoothing: float | None = None) -> tuple[SampledMotion, np.ndarray, np.ndarray]:
    times = np.arange(0.0, 2.0 + 1e-9, 0.01)
    p = wobble(times, seed=13)
    valid = np.ones((len(times), J), bool)
    valid[(times > 0.5) & (times < 0.6), idx("r_wrist")] = False  # a gap
    valid[(times > 1.2) & (times < 1.25), idx("pelvis")] = False  # the root too
    valid[:150, idx("l_ankle")] = False  # one stretch, starting late
    m = SampledMotion(times, np.where(valid[..., None], p, np.nan), valid, smoothing=smoothing)
    return m, p, valid


@pytest.mark.parametrize("smoothing", [None, 1e-3])
def test_sampled_motion_evaluates_its_splines(smoothing: float | None) -> None:
    """The coefficient table gives each joint's own spline (and its derivatives), extrapolated
    within the tolerance at the ends of a stretch."""
    from scipy.interpolate import CubicSpline, make_smoothing_spline

    m, p, valid = _gappy_motion(smoothing)
    ts = [*np.linspace(-0.1, 2.1, 97), 0.5, 0.5 + 5e-7, 0.6 - 5e-7, 1.5 - 5e-7, 2.0 - 1e-7]
    for j in (idx("r_wrist"), idx("pelvis"), idx("l_ankle"), idx("head")):
        for i0, i1 in _stretches(valid[:, j]):
            t, y = m.times[i0:i1], p[i0:i1, j]
            if smoothing is None:
                cs = CubicSpline(t, y, axis=0)
                curves = [cs, cs.derivative(1), cs.derivative(2)]
            else:
                bs = make_smoothing_spline(t, y, lam=smoothing, axis=0)
                curves = [bs, bs.derivative(1), bs.derivative(2)]
            for tt in ts:
                inside = t[0] - 1e-6 <= tt <= t[-1] + 1e-6 and m.start <= tt <= m.duration
                pos, ok = m.positions(tt)
                if not inside:
                    continue
                assert ok[j], (j, tt)
                s = m.state(tt)
                for nu, got in enumerate((pos, s.velocities, s.accelerations)):
                    want = curves[nu](tt)
                    if smoothing is None and nu == 0:
                        np.testing.assert_array_equal(got[j], want)  # bit for bit
                    else:
                        np.testing.assert_allclose(got[j], want, atol=1e-12, rtol=0)
                np.testing.assert_array_equal(s.positions[j], pos[j])


def _stretches(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    e = np.flatnonzero(np.diff(m))
    return [(int(a), int(b)) for a, b in zip(e[::2], e[1::2], strict=True) if b - a >= 5]


def test_sampled_motion_validity_and_positions_protocol() -> None:
    m, _, _ = _gappy_motion()
    assert isinstance(m, JointPositions)
    for tt in np.linspace(-0.5, 2.5, 61):
        pos, ok = m.joint_positions(float(tt))
        s = m.state(float(tt))
        np.testing.assert_array_equal(s.joint_valid, joint_state_valid(ok))
        np.testing.assert_array_equal(np.isnan(pos).any(axis=1), ~ok)
        np.testing.assert_array_equal(s.positions[ok], pos[ok])


def test_sampled_motion_root_rates_are_central_differences_of_the_root_frame() -> None:
    m, _, _ = _gappy_motion()
    h = 1e-3
    for tt in (0.3, 0.77, 1.6):
        s = m.state(tt)
        fr = []
        for k in (-1, 0, 1):
            pos, ok = m.positions(tt + k * h)
            fr.append(bone_frames(pos, valid=ok)[0][0])
        w, a = frame_rates(fr[0], fr[1], fr[2], h)
        np.testing.assert_allclose(s.omega[0], w, atol=1e-12)
        np.testing.assert_allclose(s.alpha[0], a, atol=1e-8)  # rounding / h^2
    s = m.state(1.22)  # the root in its gap: no root rates
    assert not s.joint_valid[0] and np.isnan(s.omega[0]).all()


@pytest.mark.parametrize("smoothing", [None, 1e-3])
def test_sampled_motion_positions_many_equal_one_time_at_a_time(smoothing: float | None) -> None:
    """The vectorised evaluation gives the per-time positions and validity bit for bit,
    including the tolerance at stretch ends, the gaps and the held poses outside the samples."""
    m, _, _ = _gappy_motion(smoothing)
    edges = [0.5, 0.5 + 5e-7, 0.6 - 5e-7, 0.6, 1.2, 1.25 + 5e-7, 1.5 - 5e-7, 2.0 - 1e-7]
    ts = np.array([*np.linspace(-0.3, 2.3, 523), *edges, *(m.times[::7] + 2e-6)])
    pos, ok = m.joint_positions_many(ts)
    assert pos.shape == (len(ts), J, 3) and ok.shape == (len(ts), J)
    for k, tt in enumerate(ts):
        p1, v1 = m.joint_positions(float(tt))
        np.testing.assert_array_equal(ok[k], v1, err_msg=f"t={tt}")
        np.testing.assert_array_equal(pos[k], p1, err_msg=f"t={tt}")
    with pytest.raises(GeometryError, match="finite"):
        m.joint_positions_many([0.0, np.nan])
