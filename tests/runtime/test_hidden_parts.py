"""The hidden-body-part rule: hidden joints are bounded by the skeleton, never dropped.

A hidden joint is placed at its nearest tracked joint in the undirected bone tree and the
capsules at it grow by the path length plus a margin; the inflated capsules must contain the
true ones whatever the pose, the robot keeps working when the bound is far from it and falls
back when the bound reaches it.
"""

from __future__ import annotations

import dataclasses
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcsafe.control.barriers import barrier_from_settings
from hrcsafe.control.nominal import JointVelocity
from hrcsafe.errors import ConfigError
from hrcsafe.human.bones import BoneReference
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.human.state import HumanState, inflated_radii
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.calibration import Calibration
from hrcsafe.runtime.estimator import HumanStateEstimator
from hrcsafe.runtime.filter import SafetyFilter
from hrcsafe.runtime.hidden_parts import HiddenPartBound, bone_path_lengths
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.settings import controller_settings
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.settings import FusionCamera

SK = default_skeleton()
#: The adult maximum of each bone (a bone never measured counts it).
MAX_BONE = SK.max_bone_lengths()
J = SK.n_joints
IDX = {name: k for k, name in enumerate(SK.joint_names)}
PROX, DIST, RADIUS = SK.capsule_proximal, SK.capsule_distal, SK.capsule_radius
Q0 = np.array([0.0, -1.8, 1.8, -1.57, -1.57, 0.0])
MARGIN = EstimatorSettings().hidden_part_margin_m

#: reference length [m] of the bone ending at each joint (an adult)
LENGTHS = {
    "neck": 0.5, "head": 0.2,
    "l_shoulder": 0.18, "l_elbow": 0.28, "l_wrist": 0.26, "l_hand": 0.08,
    "r_shoulder": 0.18, "r_elbow": 0.28, "r_wrist": 0.26, "r_hand": 0.08,
    "l_hip": 0.1, "l_knee": 0.45, "l_ankle": 0.42,
    "r_hip": 0.1, "r_knee": 0.45, "r_ankle": 0.42,
}  # fmt: skip
REF = np.array([LENGTHS.get(n, np.nan) for n in SK.joint_names])
BONES = BoneReference(REF, SK)

UP, DOWN = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])
LEFT, FRONT = np.array([0.0, 1.0, 0.0]), np.array([-1.0, 0.0, 0.0])
#: bone directions of a person standing, facing -x
STANDING = {
    "neck": UP, "head": UP, "l_shoulder": LEFT, "r_shoulder": -LEFT,
    "l_elbow": DOWN, "l_wrist": DOWN, "l_hand": DOWN,
    "r_elbow": DOWN, "r_wrist": DOWN, "r_hand": DOWN,
    "l_hip": LEFT - 0.3 * UP, "r_hip": -LEFT - 0.3 * UP,
    "l_knee": DOWN, "l_ankle": DOWN, "r_knee": DOWN, "r_ankle": DOWN,
}  # fmt: skip


def walk_tree(root: np.ndarray, directions: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Joint positions: the root at ``root``, every bone ``lengths[j]`` along ``directions[j]``
    (normalised) from its parent."""
    p = np.empty((J, 3))
    p[0] = root
    for j in range(1, J):
        d = directions[j] / np.linalg.norm(directions[j])
        p[j] = p[SK.parents[j]] + lengths[j] * d
    return p


def pose(root: np.ndarray, **overrides: np.ndarray) -> np.ndarray:
    dirs = {**STANDING, **overrides}
    d = np.array([dirs.get(n, UP) for n in SK.joint_names], dtype=float)
    return walk_tree(np.asarray(root, dtype=float), d, REF)


def state_of(positions: np.ndarray, hidden: list[str] | np.ndarray = ()) -> HumanState:
    """A still person at ``positions``; ``hidden`` joints invalid (holding NaN)."""
    jv = np.ones(J, dtype=bool)
    if isinstance(hidden, np.ndarray):
        jv &= ~hidden
    else:
        jv[[IDX[n] for n in hidden]] = False
    p = positions.copy()
    p[~jv] = np.nan
    z = np.zeros((J, 3))
    return HumanState(
        0.0, True, p, z, z.copy(), np.tile([1.0, 0.0, 0.0, 0.0], (J, 1)), z.copy(), z.copy(), jv
    )


#: tau of a never-measured bone bounded from its mirror bone
TOLERANCE = EstimatorSettings().mirror_bone_tolerance


def unknown_bound(lengths: np.ndarray, tolerance: float = TOLERANCE) -> np.ndarray:
    """Per bone, what the rule takes for it: the measured length, else (1 + tau) times the
    measured mirror bone (``l_`` <-> ``r_`` by name) up to the adult maximum, else the maximum."""
    names = SK.joint_names
    bone = np.where(np.isfinite(lengths), lengths, MAX_BONE)
    for j, n in enumerate(names):
        other = {"l_": "r_", "r_": "l_"}.get(n[:2], "") + n[2:]
        if not np.isfinite(lengths[j]) and other in names:
            m = lengths[names.index(other)]
            if np.isfinite(m):
                bone[j] = min(MAX_BONE[j], (1.0 + tolerance) * m)
    return bone


def bfs_path_lengths(skeleton: Skeleton, lengths: np.ndarray) -> np.ndarray:
    """Brute force: from every joint, a breadth-first walk of the undirected parent tree."""
    n = skeleton.n_joints
    bone = unknown_bound(lengths)
    nbrs: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for j, parent in enumerate(skeleton.parents.tolist()):
        if parent >= 0:
            nbrs[j].append((parent, bone[j]))
            nbrs[parent].append((j, bone[j]))
    out = np.full((n, n), np.inf)
    for s in range(n):
        out[s, s] = 0.0
        todo = deque([s])
        while todo:
            a = todo.popleft()
            for b, w in nbrs[a]:
                if out[s, b] == np.inf:
                    out[s, b] = out[s, a] + w
                    todo.append(b)
    return out


def point_segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points ``x`` (..., 3) to the segment ``a -> b`` (degenerate included)."""
    d = b - a
    dd = float(d @ d)
    t = np.zeros(x.shape[:-1]) if dd == 0.0 else np.clip((x - a) @ d / dd, 0.0, 1.0)
    return np.linalg.norm(x - (a + t[..., None] * d), axis=-1)


def robot_clearance(kin, points: np.ndarray) -> np.ndarray:
    """Distance [m] of each point to the nearest robot capsule axis."""
    return np.min(
        [
            point_segment_distance(points, a, b)
            for a, b in zip(kin.capsule_a, kin.capsule_b, strict=True)
        ],
        axis=0,
    )


# ---------------------------------------------------------------------------- path lengths


def test_path_lengths_are_the_brute_force_tree_distances() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        lengths = rng.uniform(0.05, 0.6, J)
        lengths[0] = np.nan
        lengths[rng.random(J) < 0.25] = np.nan  # unknown bones count their adult maximum
        L = bone_path_lengths(SK, BoneReference(lengths, SK))
        np.testing.assert_allclose(L, bfs_path_lengths(SK, lengths), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(L, L.T)
        np.testing.assert_array_equal(np.diag(L), 0.0)
    # the undirected tree: a hand to the other hand through the neck; a knee to the pelvis
    L = bone_path_lengths(SK, BONES)
    arm = LENGTHS["l_shoulder"] + LENGTHS["l_elbow"] + LENGTHS["l_wrist"] + LENGTHS["l_hand"]
    np.testing.assert_allclose(L[IDX["l_hand"], IDX["r_hand"]], 2 * arm, rtol=0, atol=1e-12)
    np.testing.assert_allclose(L[IDX["l_knee"], IDX["pelvis"]], 0.55, rtol=0, atol=1e-12)
    unknown = REF.copy()
    unknown[IDX["l_knee"]] = np.nan
    both = unknown.copy()
    both[IDX["r_knee"]] = np.nan  # and its mirror: the adult maximum
    L = bone_path_lengths(SK, BoneReference(both, SK))
    np.testing.assert_allclose(
        L[IDX["l_ankle"], IDX["pelvis"]], 0.1 + MAX_BONE[IDX["l_knee"]] + 0.42, rtol=0, atol=1e-12
    )


def test_a_bone_never_measured_is_bounded_from_its_mirror_bone() -> None:
    unknown = REF.copy()
    unknown[[IDX["l_hip"], IDX["r_elbow"]]] = np.nan
    L = bone_path_lengths(SK, BoneReference(unknown, SK), 0.1)
    # the far hip from the near one's 0.1 m (not the 0.15 m maximum), the upper arm likewise
    np.testing.assert_allclose(L[IDX["l_hip"], IDX["pelvis"]], 0.11, rtol=0, atol=1e-12)
    np.testing.assert_allclose(L[IDX["r_elbow"], IDX["r_shoulder"]], 0.308, rtol=0, atol=1e-12)
    np.testing.assert_allclose(L[IDX["l_knee"], IDX["pelvis"]], 0.11 + 0.45, rtol=0, atol=1e-12)
    # tau = 0: the mirror's length itself; never beyond the adult maximum
    L0 = bone_path_lengths(SK, BoneReference(unknown, SK), 0.0)
    np.testing.assert_allclose(L0[IDX["l_hip"], IDX["pelvis"]], 0.1, rtol=0, atol=1e-12)
    L1 = bone_path_lengths(SK, BoneReference(unknown, SK), 1.0)
    np.testing.assert_allclose(
        L1[IDX["l_hip"], IDX["pelvis"]], MAX_BONE[IDX["l_hip"]], rtol=0, atol=1e-12
    )
    # a measured bone keeps its own length whatever its mirror
    np.testing.assert_allclose(L[IDX["r_hip"], IDX["pelvis"]], 0.1, rtol=0, atol=1e-12)
    # a skeleton without mirrors: the maximum
    plain = dataclasses.replace(SK, mirror=None)
    Lp = bone_path_lengths(plain, BoneReference(unknown, plain), 0.1)
    np.testing.assert_allclose(
        Lp[IDX["l_hip"], IDX["pelvis"]], MAX_BONE[IDX["l_hip"]], rtol=0, atol=1e-12
    )
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ConfigError, match="mirror_bone_tolerance"):
            bone_path_lengths(SK, BONES, bad)


def test_the_estimator_bounds_hidden_parts_with_its_mirror_tolerance() -> None:
    unknown = REF.copy()
    unknown[IDX["l_hip"]] = np.nan
    for tau in (0.0, 0.25):
        est = HumanStateEstimator(
            SK,
            RobotModel.load("ur5"),
            Calibration({"cam": FusionCamera()}, BoneReference(unknown, SK), np.ones(J, bool)),
            EstimatorSettings(mirror_bone_tolerance=tau),
            0.1,
        )
        paths = est._setup.hidden_parts.paths
        np.testing.assert_allclose(
            paths[IDX["l_hip"], IDX["pelvis"]], (1 + tau) * 0.1, rtol=0, atol=1e-12
        )


def test_a_bone_tree_that_is_not_connected_is_refused() -> None:
    parents = SK.parents.copy()
    parents[IDX["l_hip"]] = -1  # a second root: the left leg is cut off
    broken = Skeleton(
        SK.joint_names, parents, SK.capsule_names, PROX, DIST, RADIUS
    )  # not validated by the dataclass itself
    with pytest.raises(ConfigError):
        bone_path_lengths(broken, BoneReference(REF, broken))


# ---------------------------------------------------------------------------- containment


def check_bound(
    true_p: np.ndarray, hidden: np.ndarray, ref: np.ndarray, margin: float
) -> tuple[HumanState, np.ndarray]:
    """Bound ``hidden`` of the true pose; check the rule against a brute-force oracle and the
    containment of every true capsule; return the bounded state and per capsule the largest
    distance of the true segment to the bounded one divided by its inflation."""
    bound = HiddenPartBound(SK, BoneReference(ref, SK), np.ones(J, bool), margin)
    state = state_of(true_p, hidden)
    out = bound.bound(state)
    if not hidden.any():
        assert out is state
        return out, np.zeros(len(PROX))
    assert out is not state and out.valid and out.joint_valid.all()
    paths = bfs_path_lengths(SK, ref)
    tracked = np.flatnonzero(~hidden)
    for j in range(J):
        if hidden[j]:
            best = np.min(paths[j, tracked])
            assert out.inflation is not None
            np.testing.assert_allclose(out.inflation[j], best + margin, rtol=0, atol=1e-12)
            # placed at a tracked joint at that path length
            k = np.flatnonzero((~hidden) & np.all(out.positions[j] == true_p, axis=1))
            assert k.size and np.isclose(paths[j, k], best, rtol=0, atol=1e-12).any()
        else:
            assert out.inflation[j] == 0.0
            np.testing.assert_array_equal(out.positions[j], true_p[j])
    infl = inflated_radii(RADIUS, PROX, DIST, out) - RADIUS
    s = np.linspace(0.0, 1.0, 21)[:, None]
    ratio = np.zeros(len(PROX))
    for c, (a, b) in enumerate(zip(PROX, DIST, strict=True)):
        pts = true_p[a] + s * (true_p[b] - true_p[a])
        d = point_segment_distance(pts, out.positions[a], out.positions[b])
        assert np.all(d <= infl[c] + 1e-9), (SK.capsule_names[c], d.max(), infl[c])
        ratio[c] = d.max() / infl[c] if infl[c] > 0 else 0.0
    return out, ratio


@settings(max_examples=200, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    hidden=st.lists(st.booleans(), min_size=J, max_size=J).filter(lambda h: not all(h)),
    margin=st.sampled_from([0.0, MARGIN]),
    p_unknown=st.sampled_from([0.0, 0.3]),
)
def test_inflated_capsules_contain_the_true_capsules(
    seed: int, hidden: list[bool], margin: float, p_unknown: float
) -> None:
    rng = np.random.default_rng(seed)
    lengths = rng.uniform(0.03, 0.55, J)  # the true bones
    ref = lengths.copy()
    ref[0] = np.nan
    unknown = rng.random(J) < p_unknown  # unknown: at most what the rule takes for it long
    ref[unknown] = np.nan
    lengths[unknown] = rng.uniform(0.0, 1.0, unknown.sum()) * unknown_bound(ref)[unknown]
    dirs = rng.normal(size=(J, 3))
    true_p = walk_tree(rng.uniform(-2.0, 2.0, 3), dirs, lengths)
    check_bound(true_p, np.array(hidden), ref, margin)


def test_the_bound_is_tight_for_a_straight_arm() -> None:
    # the right arm stretched out; wrist and hand hidden: bounded from the elbow, the true
    # hand exactly the bound's distance away
    true_p = pose([0.0, 0.0, 1.0], r_elbow=-LEFT, r_wrist=-LEFT, r_hand=-LEFT)
    hidden = np.zeros(J, bool)
    hidden[[IDX["r_wrist"], IDX["r_hand"]]] = True
    out, ratio = check_bound(true_p, hidden, REF, 0.0)
    c = SK.capsule_names.index("r_hand")
    np.testing.assert_allclose(ratio[c], 1.0, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(out.positions[IDX["r_hand"]], true_p[IDX["r_elbow"]])
    np.testing.assert_allclose(
        out.inflation[IDX["r_hand"]], LENGTHS["r_wrist"] + LENGTHS["r_hand"], rtol=0, atol=1e-12
    )
    assert "r_wrist" in out.reason and "r_hand" in out.reason


def test_a_hidden_joint_takes_its_anchors_motion_and_keeps_a_larger_inflation() -> None:
    p = pose([0.0, 0.0, 1.0])
    s = state_of(p, ["l_elbow"])
    v = np.arange(J * 3, dtype=float).reshape(J, 3)
    s = HumanState(
        s.stamp, True, s.positions, v, 2 * v, s.quaternions, 3 * v, 4 * v, s.joint_valid,
        inflation=np.full(J, 0.01) * (np.arange(J) == IDX["l_elbow"]) + 0.9 * (np.arange(J) == 0),
    )  # fmt: skip
    out = HiddenPartBound(SK, BONES, np.ones(J, bool), MARGIN).bound(s)
    e, w = IDX["l_elbow"], IDX["l_wrist"]  # the wrist (0.26 m) is nearer than the shoulder
    for name, k in (("velocities", 1), ("accelerations", 2), ("omega", 3), ("alpha", 4)):
        np.testing.assert_array_equal(getattr(out, name)[e], k * v[w])
    np.testing.assert_allclose(out.inflation[e], 0.26 + MARGIN, rtol=0, atol=1e-12)
    assert out.inflation[0] == 0.9  # an inflation the state already had is kept
    np.testing.assert_array_equal(s.joint_valid[e], False)  # the input is not modified


def test_nothing_hidden_or_nothing_tracked_returns_the_state_itself() -> None:
    bound = HiddenPartBound(SK, BONES, np.ones(J, bool), MARGIN)
    s = state_of(pose([0.0, 0.0, 1.0]))
    assert bound.bound(s) is s
    legs = np.array([n.endswith(("hip", "knee", "ankle")) for n in SK.joint_names])
    upper = HiddenPartBound(SK, BONES, ~legs, MARGIN)
    s = state_of(pose([0.0, 0.0, 1.0]), legs)  # only joints outside the body are missing
    assert upper.bound(s) is s and not upper.hidden(s).any()
    none = state_of(pose([0.0, 0.0, 1.0]), np.ones(J, bool))
    assert bound.bound(none) is none
    with pytest.raises(ConfigError):
        HiddenPartBound(SK, BONES, np.ones(J - 1, bool), MARGIN)


# ---------------------------------------------------------------------------- the filter


@pytest.fixture(scope="module")
def barriers(ur5: RobotModel):
    """The default (exponential) barrier and the paper's, with their settings."""
    out = {}
    for name, over in (("default", {}), ("paper", {"barrier": "paper"})):
        s = controller_settings("default", over)
        out[name] = (s, barrier_from_settings(ur5, SK, s))
    return out


def _step(ur5: RobotModel, safety, human: HumanState):
    s, barrier = safety
    filt = SafetyFilter(ur5, s, [barrier])
    return filt, filt.step(0.0, Q0, np.zeros(6), human, JointVelocity(np.full(6, 0.2)))


@pytest.mark.parametrize("barrier", ["default", "paper"])
def test_a_hidden_pelvis_far_from_the_robot_changes_nothing(
    ur5: RobotModel, barriers, barrier: str
) -> None:
    safety = barriers[barrier]
    true_p = pose([2.0, 0.1, 0.3])
    kin = ur5.kinematics(Q0, np.zeros(6))
    assert robot_clearance(kin, true_p).min() >= 1.0
    bounded = HiddenPartBound(SK, BONES, np.ones(J, bool), MARGIN).bound(
        state_of(true_p, ["pelvis"])
    )
    assert bounded.valid and bounded.joint_valid.all()
    assert bounded.inflation[IDX["pelvis"]] == pytest.approx(0.1 + MARGIN, abs=1e-12)  # a hip
    assert "pelvis" in bounded.reason
    filt, cmd = _step(ur5, safety, bounded)
    checked, why = filt.human_problem(0.0, bounded)
    assert why == "" and checked is not None and checked.inflation is not None
    assert cmd.mode == "qp", cmd.reason
    assert cmd.rows[0].n_violated == 0 and not cmd.rows[0].violated.any()
    # the torso's row sees the grown capsule: 15 cm less clearance than the measured one
    measured = _step(ur5, safety, state_of(true_p))[1]
    assert cmd.rows[0].h.min() < measured.rows[0].h.min() - 0.1


def _reaching(ur5: RobotModel) -> tuple[np.ndarray, list[str]]:
    """A person whose right hand touches the robot's tool, reaching along -x, and the joints
    hidden from the cameras: the wrist (10 cm from the tool) and the hand."""
    tool = ur5.kinematics(Q0, np.zeros(6)).capsule_b[-1]  # the tool's tip
    hand = tool + np.array([0.02, 0.0, 0.0])
    shoulder = hand - FRONT * (LENGTHS["r_elbow"] + LENGTHS["r_wrist"] + LENGTHS["r_hand"])
    neck = shoulder + LEFT * LENGTHS["r_shoulder"]
    true_p = pose(
        neck - UP * LENGTHS["neck"], r_elbow=FRONT, r_wrist=FRONT, r_hand=FRONT, l_elbow=LEFT
    )
    np.testing.assert_allclose(true_p[IDX["r_hand"]], hand, rtol=0, atol=1e-12)
    return true_p, ["r_wrist", "r_hand"]


@pytest.mark.parametrize("barrier", ["default", "paper"])
def test_a_hidden_wrist_next_to_the_tool_makes_the_robot_fall_back(
    ur5: RobotModel, barriers, barrier: str
) -> None:
    safety = barriers[barrier]
    kin = ur5.kinematics(Q0, np.zeros(6))
    true_p, hidden = _reaching(ur5)
    tracked = [IDX[n] for n in SK.joint_names if n not in hidden]
    assert robot_clearance(kin, true_p[tracked]).min() > 0.3
    assert robot_clearance(kin, true_p[[IDX["r_wrist"]]])[0] < 0.12
    # dropping the hidden joints would let the robot go on...
    dropped = _step(ur5, safety, state_of(true_p, hidden))[1]
    assert dropped.mode == "qp" and dropped.rows[0].n_violated == 0
    assert dropped.rows[0].h.min() > 0.1
    # ...the bound reaches the tool: h <= 0 and the robot falls back
    bounded = HiddenPartBound(SK, BONES, np.ones(J, bool), MARGIN).bound(state_of(true_p, hidden))
    assert bounded.reason == "hidden body parts bounded by the skeleton: r_wrist, r_hand"
    _, cmd = _step(ur5, safety, bounded)
    assert cmd.mode == "fallback" and cmd.reason
    rows = cmd.rows[0]
    assert rows.h.min() <= 0.0
    assert SK.capsule_names[rows.human_capsule[np.argmin(rows.h)]] in ("r_forearm", "r_hand")
    if barrier == "paper":  # the paper's rows cannot be formed at h <= 0
        assert rows.n_violated > 0 and cmd.reason.startswith("barrier violated")
    # the fallback's reason says why (a row violated, or QP infeasible) and names the hidden
    # joints the bound stands for
    assert "hidden body parts bounded by the skeleton: r_wrist, r_hand" in cmd.reason
    if barrier == "paper":
        np.testing.assert_array_equal(cmd.qdd, 0.0)  # at rest, the paper's fallback holds it
    else:
        # the graded fallback holds it too: no link starts to approach (derivations 2d: it
        # stops approaches, it does not restore margins)
        assert cmd.reason.endswith(": graded")
        np.testing.assert_allclose(cmd.qdd, 0.0, atol=1e-9)


def test_a_float32_bounded_state_keeps_its_inflation_in_the_filter(
    ur5: RobotModel, barriers
) -> None:
    true_p, hidden = _reaching(ur5)
    bounded = HiddenPartBound(SK, BONES, np.ones(J, bool), MARGIN).bound(state_of(true_p, hidden))
    f32 = dataclasses.replace(bounded, positions=bounded.positions.astype(np.float32))
    filt, cmd = _step(ur5, barriers["default"], f32)
    checked, why = filt.human_problem(0.0, f32)
    assert why == "" and checked is not None
    # the filter converts the arrays and keeps the bound (dropping it would let the robot go
    # on, "qp", next to the hidden hand)
    assert checked.inflation is not None
    np.testing.assert_array_equal(checked.inflation, bounded.inflation)
    assert cmd.mode == "fallback"


# ---------------------------------------------------------------------------- the estimator


def _estimator(ur5: RobotModel, body: np.ndarray | None) -> HumanStateEstimator:
    upper = np.array([not n.endswith(("hip", "knee", "ankle")) for n in SK.joint_names])
    ref = np.where(upper, REF, np.nan)  # the legs were never seen at set-up
    cal = Calibration({"cam": FusionCamera()}, BoneReference(ref, SK), upper, body)
    return HumanStateEstimator(SK, ur5, cal, EstimatorSettings(), 0.1)


def _upper_body_frames(t_end: float) -> list[SkeletonFrame]:
    """One camera (the robot's frame) seeing only the upper body of a still person."""
    rng = np.random.default_rng(7)
    p0 = pose([2.0, 0.0, 0.9])
    upper = np.array([not n.endswith(("hip", "knee", "ankle")) for n in SK.joint_names])
    out = []
    for k in range(int(t_end * 30)):
        p = p0 + rng.normal(0.0, 0.001, p0.shape)  # noisy: never a frozen repeat
        p[~upper] = np.nan
        q = np.tile([1.0, 0.0, 0.0, 0.0], (J, 1))
        out.append(SkeletonFrame("cam", k / 30, p, q, upper.copy(), k / 30 + 0.03))
    return out


def test_joints_never_seen_at_set_up_are_bounded_if_in_the_body(ur5: RobotModel) -> None:
    frames = _upper_body_frames(0.5)
    legs = [IDX[n] for n in SK.joint_names if n.endswith(("hip", "knee", "ankle"))]
    est = _estimator(ur5, None)  # default body: every joint
    est.process(frames, now=frames[-1].arrival)
    t = frames[-1].stamp
    s = est.estimate(t, Q0)
    assert s.valid and s.joint_valid.all()
    assert s.inflation is not None
    assert np.all(s.inflation[legs] >= MAX_BONE[legs])
    for name, chain in (
        ("hip", ("hip",)),
        ("knee", ("hip", "knee")),
        ("ankle", ("hip", "knee", "ankle")),
    ):
        for side in "lr":
            np.testing.assert_allclose(
                s.inflation[IDX[f"{side}_{name}"]],
                sum(MAX_BONE[IDX[f"{side}_{b}"]] for b in chain) + MARGIN,
                rtol=0,
                atol=1e-12,
            )
            np.testing.assert_array_equal(s.positions[IDX[f"{side}_{name}"]], s.positions[0])
    assert s.is_finite()
    assert est.counters.hidden_part_estimates == 1
    # an upper-body person: hips in the body, knees and ankles not
    body = np.ones(J, bool)
    body[[IDX[n] for n in ("l_knee", "l_ankle", "r_knee", "r_ankle")]] = False
    est = _estimator(ur5, body)
    est.process(frames, now=frames[-1].arrival)
    s = est.estimate(t, Q0)
    assert s.valid
    np.testing.assert_array_equal(s.joint_valid, body)
    assert np.isnan(s.positions[~body]).all()
    np.testing.assert_allclose(
        s.inflation[[IDX["l_hip"], IDX["r_hip"]]],
        MAX_BONE[[IDX["l_hip"], IDX["r_hip"]]] + MARGIN,
        rtol=0,
        atol=1e-12,
    )


def test_the_estimator_counts_hidden_part_estimates(ur5: RobotModel) -> None:
    frames = _upper_body_frames(0.5)
    upper = np.array([not n.endswith(("hip", "knee", "ankle")) for n in SK.joint_names])
    est = _estimator(ur5, None)
    assert not est.estimate(0.0, Q0).valid  # no frame yet: invalid, nothing bounded
    assert est.counters.hidden_part_estimates == 0
    est.process(frames, now=frames[-1].arrival)
    t = frames[-1].stamp
    for k in range(3):
        assert est.estimate(t + 0.01 * k, Q0).valid
    assert est.counters.hidden_part_estimates == 3
    assert not est.estimate(t + 1.0, Q0).valid  # timed out: not counted
    assert est.counters.hidden_part_estimates == 3
    # a person whose body is what the camera sees: nothing to bound, nothing counted
    only = _estimator(ur5, upper)
    only.process(frames, now=frames[-1].arrival)
    s = only.estimate(t, Q0)
    assert s.valid and s.inflation is None and s.reason == ""
    assert only.counters.hidden_part_estimates == 0


def test_a_track_restarted_on_an_outlier_is_hidden_not_followed(ur5: RobotModel) -> None:
    """The pelvis is hidden long enough for its track to lapse, then comes back with one
    outlier 0.8 m off (the measurement that restarts a track is not gated).  Until gated
    measurements confirm it, the restarted pelvis is treated as hidden: it is bounded from
    its neighbours, and Skeleton Bones does not move the whole upper body to it."""
    rng = np.random.default_rng(11)
    p0 = pose([2.0, 0.0, 0.9])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (J, 1))
    pelvis = IDX["pelvis"]
    frames = []
    for k in range(int(1.2 * 30)):
        t = k / 30
        p = p0 + rng.normal(0.0, 0.001, p0.shape)
        valid = np.ones(J, bool)
        if 0.5 <= t < 0.9:
            valid[pelvis] = False  # hidden for 0.4 s: more than reinit_after_s and timeout_s
            p[pelvis] = np.nan
        elif 0.9 <= t < 0.95:
            p[pelvis] += [0.0, 0.8, 0.0]  # the frame that restarts the track: an outlier
        frames.append(SkeletonFrame("cam", t, p, q, valid, t + 0.03))
    est = _estimator(ur5, None)
    seen = []
    for f in frames:
        est.process([f], now=f.arrival)
        if f.stamp >= 0.9:
            seen.append(est.estimate(f.stamp, Q0))
    first = seen[0]
    assert first.valid and first.inflation is not None and first.inflation[pelvis] > 0.0
    upper = [IDX[n] for n in ("neck", "head", "l_hand", "r_hand", "l_shoulder", "r_shoulder")]
    for s in seen:
        # the confirmed joints stay where they are measured (Bones moved them 0.8 m before)
        np.testing.assert_allclose(s.positions[upper], p0[upper], atol=0.02)
        # and the pelvis is never placed at the outlier without an inflation that covers it
        infl = 0.0 if s.inflation is None else float(s.inflation[pelvis])
        assert np.linalg.norm(s.positions[pelvis] - p0[pelvis]) <= infl + 0.02
    assert est.counters.tentative_joints > 0
