"""Skeleton Bones (hrcsafe.human.bones, paper Section 6.3)."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.errors import ConfigError, GeometryError
from hrcsafe.human.bone_frames import bone_frames
from hrcsafe.human.bones import BoneLengthTracker, BoneReference, bone_lengths, correct_bones
from hrcsafe.human.scripted import StandingHuman
from hrcsafe.human.skeleton import default_skeleton

SK = default_skeleton()
J = SK.joint_index
REST = StandingHuman().positions
CHILD = SK.parents >= 0


def descendants(j: int) -> list[int]:
    out = []
    for k in range(SK.n_joints):
        a = k
        while a >= 0:
            if a == j:
                out.append(k)
                break
            a = int(SK.parents[a])
    return out


def standing_frames(n: int = 60, seed: int = 0, noise: float = 0.005) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return REST + rng.normal(0.0, noise, (n, SK.n_joints, 3))


@pytest.fixture()
def reference() -> BoneReference:
    return BoneReference(bone_lengths(REST), SK)


def test_reference_from_standing_is_the_median() -> None:
    frames = standing_frames(101)
    valid = np.ones(frames.shape[:2], bool)
    valid[:50, J("r_wrist")] = False
    ref = BoneReference.from_standing(frames, valid)
    L = bone_lengths(frames)
    assert np.isnan(ref.lengths[J("pelvis")])
    assert ref.lengths[J("neck")] == pytest.approx(np.median(L[:, J("neck")]))
    # bones ending at or starting from the wrist: only the 51 frames where it was seen
    for j in (J("r_wrist"), J("r_hand")):
        assert ref.lengths[j] == pytest.approx(np.median(L[50:, j]))
    np.testing.assert_allclose(ref.lengths[CHILD], bone_lengths(REST)[CHILD], atol=0.004)


def test_unseen_bones_raise_or_stay_unmeasured() -> None:
    frames = standing_frames(20)
    valid = np.ones(frames.shape[:2], bool)
    valid[:, J("l_knee")] = False
    with pytest.raises(GeometryError, match=r"l_hip->l_knee.*l_knee->l_ankle"):
        BoneReference.from_standing(frames, valid)
    ref = BoneReference.from_standing(frames, valid, allow_unseen=True)
    assert np.isnan(ref.lengths[[J("l_knee"), J("l_ankle")]]).all()
    assert np.isfinite(ref.lengths[J("r_knee")])
    # an unmeasured bone is never corrected
    p = REST.copy()
    p[J("l_knee")] += [0.0, 0.0, 0.1]
    out, n = correct_bones(p, None, ref, 0.01)
    np.testing.assert_array_equal(out[J("l_knee")], p[J("l_knee")])
    assert n == 0


def test_correction_restores_length_and_moves_the_subtree_rigidly(
    reference: BoneReference,
) -> None:
    p = REST.copy()
    e, w = J("r_elbow"), J("r_wrist")
    fore = p[w] - p[e]
    sub = descendants(w)  # wrist and hand
    p[sub] += 0.05 * fore / np.linalg.norm(fore)  # forearm 5 cm too long, hand follows
    out, n = correct_bones(p, None, reference, epsilon=0.01)
    assert n == 1
    L = bone_lengths(out)
    assert L[w] == pytest.approx(reference.lengths[w], abs=1e-12)
    np.testing.assert_allclose(out[sub], REST[sub], atol=1e-12)
    others = [k for k in range(SK.n_joints) if k not in sub]
    np.testing.assert_array_equal(out[others], p[others])
    # the hand keeps its offset from the wrist (rigid shift), every bone keeps its direction
    np.testing.assert_allclose(out[J("r_hand")] - out[w], p[J("r_hand")] - p[w], atol=1e-12)
    f_in, _ = bone_frames(p)
    f_out, _ = bone_frames(out)
    np.testing.assert_allclose(f_out[:, :, 0], f_in[:, :, 0], atol=1e-12)


def test_within_epsilon_is_untouched(reference: BoneReference) -> None:
    p = REST.copy()
    p[J("head")] += [0.0, 0.0, 0.009]  # 9 mm < 10 mm
    out, n = correct_bones(p, None, reference, epsilon=0.01)
    assert n == 0
    np.testing.assert_array_equal(out, p)
    out, n = correct_bones(p, None, reference, epsilon=0.005)
    assert n == 1 and bone_lengths(out)[J("head")] == pytest.approx(0.25, abs=1e-12)


def test_corrections_at_several_depths_root_outwards(reference: BoneReference) -> None:
    rng = np.random.default_rng(3)
    p = REST + rng.normal(0.0, 0.04, REST.shape)  # every bone off by up to several cm
    out, n = correct_bones(p, None, reference, epsilon=0.002)
    L_in, L_out = bone_lengths(p), bone_lengths(out)
    off = CHILD & (np.abs(L_in - reference.lengths) > 0.002)
    assert n == int(off.sum()) >= 10
    np.testing.assert_allclose(L_out[off], reference.lengths[off], atol=1e-12)
    assert (np.abs(L_out[CHILD] - reference.lengths[CHILD]) <= 0.002).all()
    assert (np.abs(L_out[CHILD & ~off] - L_in[CHILD & ~off]) < 1e-12).all()
    np.testing.assert_array_equal(out[0], p[0])  # the root never moves
    # bone directions unchanged (the root's frame, from the hip line, is not a bone: it may turn)
    f_in, _ = bone_frames(p)
    f_out, _ = bone_frames(out)
    np.testing.assert_allclose(f_out[CHILD, :, 0], f_in[CHILD, :, 0], atol=1e-12)


def test_batches_match_single_frames_and_invalid_joints_are_skipped(
    reference: BoneReference,
) -> None:
    rng = np.random.default_rng(4)
    batch = REST + rng.normal(0.0, 0.03, (3, 5, SK.n_joints, 3))
    valid = rng.random((3, 5, SK.n_joints)) > 0.2
    out, n = correct_bones(batch, valid, reference, 0.01)
    total = 0
    for i in range(3):
        for k in range(5):
            single, m = correct_bones(batch[i, k], valid[i, k], reference, 0.01)
            np.testing.assert_allclose(out[i, k], single, atol=1e-15)
            total += m
    assert n == total > 0
    # a bone with an invalid end is not corrected
    p = REST.copy()
    p[J("r_elbow")] += [0.0, 0.0, -0.1]
    v = np.ones(SK.n_joints, bool)
    v[J("r_shoulder")] = False
    _, n = correct_bones(p, v, reference, 0.01)
    assert n == 1  # only elbow -> wrist (the shoulder -> elbow bone is unknown)


def test_bad_arguments(reference: BoneReference) -> None:
    with pytest.raises(ConfigError, match="epsilon"):
        correct_bones(REST, None, reference, -0.01)
    with pytest.raises(GeometryError, match="shape"):
        correct_bones(REST[:5], None, reference, 0.01)
    with pytest.raises(GeometryError, match="> 0"):
        BoneReference(np.zeros(SK.n_joints), SK)


def _correct_bones_numpy(
    p: np.ndarray, v: np.ndarray, ref: BoneReference, eps: float
) -> tuple[np.ndarray, int]:
    """The NumPy form the kernel replaced: one pass per tree depth, over a batch."""
    sk = ref.skeleton
    par = np.where(sk.parents >= 0, sk.parents, 0)
    bone = p - p[..., par, :]
    length = np.linalg.norm(bone, axis=-1)
    r = ref.lengths
    fix = (
        v
        & v[..., par]
        & (sk.parents >= 0)
        & np.isfinite(r)
        & np.isfinite(length)
        & (length > 0)
        & (np.abs(length - np.nan_to_num(r)) > eps)
    )
    scale = np.where(fix, np.nan_to_num(r) / np.where(fix, length, 1.0) - 1.0, 0.0)
    shift = np.where(fix[..., None], scale[..., None] * np.nan_to_num(bone), 0.0)
    depth = np.zeros(sk.n_joints, dtype=np.int64)
    for j in range(1, sk.n_joints):
        depth[j] = depth[sk.parents[j]] + 1
    offset = np.zeros_like(p)
    for d in range(1, int(depth.max()) + 1):
        js = np.flatnonzero(depth == d)
        offset[..., js, :] = offset[..., sk.parents[js], :] + shift[..., js, :]
    return p + offset, int(fix.sum())


def test_kernel_matches_the_numpy_form_bit_for_bit(reference: BoneReference) -> None:
    rng = np.random.default_rng(7)
    base = StandingHuman().positions
    p = base + rng.normal(0.0, 0.03, (40, *base.shape))
    v = rng.random((40, base.shape[0])) > 0.15
    p[~v] = np.where(rng.random(p[~v].shape) < 0.5, np.nan, 5.0)
    for eps in (0.0, 0.01, 0.05):
        got, n = correct_bones(p, v, reference, eps)
        want, n_ref = _correct_bones_numpy(p, v, reference, eps)
        np.testing.assert_array_equal(got, want)
        assert n == n_ref > 0


def _upper_arm_scaled(positions: np.ndarray, factor: float) -> np.ndarray:
    """``positions`` with the right upper arm ``factor`` times as long (the forearm and hand
    moved with the elbow)."""
    out = positions.copy()
    sh, el = J("r_shoulder"), J("r_elbow")
    shift = (factor - 1.0) * (positions[el] - positions[sh])
    for k in descendants(el):
        out[k] = out[k] + shift
    return out


def test_bone_tracker_replaces_a_bad_set_up_length_by_the_tracked_median() -> None:
    """A set-up that measured the upper arm twice as long: once the arm has been tracked
    confidently, the reference is the tracked median, and Skeleton Bones stops pulling the arm
    off; samples from unconfident joints and implausible lengths never enter."""
    rng = np.random.default_rng(3)
    el = J("r_elbow")
    true_len = float(bone_lengths(REST)[el])
    bad = BoneReference(bone_lengths(_upper_arm_scaled(REST, 2.0)), SK)
    tracker = BoneLengthTracker(bad, window=100, min_samples=20, sample_period_s=0.0, refresh_s=0.0)
    conf = np.ones(SK.n_joints, bool)
    unconf = conf.copy()
    unconf[el] = False
    for k in range(400):
        frame = REST + rng.normal(0.0, 0.005, REST.shape)
        if k % 3 == 0:  # an unconfident elbow far off, and an implausible arm: both ignored
            tracker.update(0.01 * k, _upper_arm_scaled(frame, 3.0), unconf)
            tracker.update(0.01 * k, _upper_arm_scaled(frame, 10.0), conf)
        ref = tracker.update(0.01 * k, frame, conf)
    np.testing.assert_allclose(ref.lengths[el], true_len, atol=0.005)
    np.testing.assert_allclose(bad.lengths[el], 2 * true_len, rtol=1e-12)  # untouched
    corrected, _ = correct_bones(REST, None, ref, 0.03)
    np.testing.assert_allclose(corrected, REST, atol=0.02)
    stale, _ = correct_bones(REST, None, bad, 0.03)
    assert np.abs(stale - REST).max() > 0.2  # what the set-up reference alone would do


def test_bone_tracker_keeps_the_set_up_value_until_it_has_enough_samples() -> None:
    el = J("r_elbow")
    ref0 = BoneReference(bone_lengths(_upper_arm_scaled(REST, 1.3)), SK)
    tracker = BoneLengthTracker(
        ref0, window=50, min_samples=10, sample_period_s=0.02, refresh_s=0.0
    )
    conf = np.ones(SK.n_joints, bool)
    for k in range(9):
        ref = tracker.update(0.02 * k, REST, conf)
        tracker.update(0.02 * k + 0.01, REST, conf)  # too soon after: no sample
    assert ref.lengths[el] == ref0.lengths[el]
    ref = tracker.update(0.2, REST, conf)
    np.testing.assert_allclose(ref.lengths[el], bone_lengths(REST)[el], rtol=1e-12)
    assert int(tracker.samples[el]) == 10
    with pytest.raises(ConfigError):
        BoneLengthTracker(ref0, window=5, min_samples=6)
