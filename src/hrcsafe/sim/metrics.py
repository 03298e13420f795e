"""Scoring a run from ground truth (never fed back into control).

The summary's keys are documented in ``docs/summary.md``; :data:`SUMMARY_KEYS` lists them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from hrcsafe.geometry.capsules import (
    closest_points_segment_segment,
    min_capsule_distances,
)
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.robot.model import RobotModel

FloatArray = NDArray[np.float64]

#: Keys every run summary has (see docs/summary.md for their meaning).
SUMMARY_KEYS = (
    "scenario",
    "controller",
    "preset",
    "duration_s",
    "ds_m",
    "min_separation_m",
    "min_barrier_distance_m",
    "contact_steps",
    "robot_caused_contact_steps",
    "task_completed",
    "task_time_s",
    "nominal_task_time_s",
    "path_deviation_max_m",
    "path_deviation_rms_m",
    "qp_failures",
    "brake_steps",
    "stopped_s",
    "cycle_us",
    "control_rate_hz",
    "max_human_speed_mps",
    "closest_link",
)

#: Joint speed [rad/s] below which the robot counts as stopped.
STOPPED_SPEED = 0.01
#: End-effector distance [m] to the final waypoint that counts as "task done".
GOAL_TOLERANCE = 0.01


@dataclass(frozen=True, eq=False)
class Separation:
    """Smallest surface distance between the robot and the human at one instant."""

    distance: float
    robot_capsule: int
    human_capsule: int


def path_deviation(executed: FloatArray, nominal_samples: FloatArray) -> tuple[float, float]:
    """Max and RMS distance [m] of executed end-effector positions to the nominal path.

    The nominal path is given as dense samples; the distance to the polyline through them is
    approximated by the nearest sample refined on its two neighbouring segments.
    """
    if len(executed) == 0:
        return 0.0, 0.0
    tree = cKDTree(nominal_samples)
    _, idx = tree.query(executed)
    best = np.full(len(executed), np.inf)
    for off in (-1, 0):
        i0 = np.clip(idx + off, 0, len(nominal_samples) - 2)
        a, b = nominal_samples[i0], nominal_samples[i0 + 1]
        ab = b - a
        t = np.clip(
            np.einsum("ij,ij->i", executed - a, ab)
            / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18),
            0.0,
            1.0,
        )
        d = np.linalg.norm(executed - (a + t[:, None] * ab), axis=1)
        best = np.minimum(best, d)
    return float(best.max()), float(np.sqrt(np.mean(best**2)))


#: Speed [m/s] of the robot's closest point toward the person's closest point above which a
#: contact counts as caused by the robot (a person walking into a stopped or retreating robot
#: does not).
ROBOT_CAUSED_SPEED = 0.05


def robot_toward_human(
    robot: RobotModel,
    q: FloatArray,
    qd: FloatArray,
    ra: FloatArray,
    rb: FloatArray,
    ha: FloatArray,
    hb: FloatArray,
    sep: Separation,
) -> float:
    """Speed [m/s] of the robot's closest point toward the person's closest point."""
    i, j = sep.robot_capsule, sep.human_capsule
    pair = closest_points_segment_segment(ra[i], rb[i], ha[j], hb[j])
    n = np.asarray(pair.q - pair.p, dtype=float)  # robot -> human
    norm = float(np.linalg.norm(n))
    if norm < 1e-9:
        return float("inf")  # axes touch: count it as robot-caused (conservative)
    kin = robot.kinematics(q, qd)
    pts = kin.link_origin.copy()
    pts[i] = pair.p
    v = kin.point_velocities(pts)[i]
    return float(v @ n / norm)


class Scores(NamedTuple):
    """A run scored against the ground truth (:func:`score_run`).

    Attributes
    ----------
    separation : FloatArray, shape (N,)
        True separation [m] after each step (``inf``: nobody there).
    robot_caused_contact_steps : int
        Contact steps with the robot's closest point moving toward the person faster than
        :data:`ROBOT_CAUSED_SPEED`.
    closest_counts : IntArray, shape (n_capsules,)
        Steps each robot capsule was the closest one within 0.3 m.
    max_human_speed : float
        Largest true joint speed [m/s] (1-ms differences of a smooth motion).
    min_robot_capsule : int
        The robot capsule closest to the person when the separation was smallest (``-1``:
        nobody there).
    """

    separation: FloatArray
    robot_caused_contact_steps: int
    closest_counts: NDArray[np.int64]
    max_human_speed: float
    min_robot_capsule: int = -1


def score_run(
    robot: RobotModel,
    skeleton: Skeleton,
    truth: tuple[FloatArray, NDArray[np.bool_]] | None,
    q: FloatArray,
    qd: FloatArray,
    dt: float,
) -> Scores:
    """Score a run from its joint states ``q``, ``qd`` (N, nv) and the true joint positions
    after each step ``truth`` (``(N, J, 3)``, ``(N, J)``; ``None``: nobody), all at once."""
    n = q.shape[0]
    sep = np.full(n, np.inf)
    closest = np.zeros(robot.capsules.n, dtype=np.int64)
    if truth is None or not n:
        return Scores(sep, 0, closest, 0.0)
    pos, valid = truth
    ra_all, rb_all = robot.capsules_at_many(q)
    # several people: their joints stacked, capsule 12 p + c is capsule c of person p
    prox, dist, radius = skeleton.stacked_capsules(pos.shape[1])
    hv_all = valid[:, prox] & valid[:, dist]
    hv3 = hv_all[..., None]
    ha_all = np.where(hv3, pos[:, prox], 0.0)
    hb_all = np.where(hv3, pos[:, dist], 0.0)
    d_all, ri, hj = min_capsule_distances(
        ra_all, rb_all, robot.capsules.radius, ha_all, hb_all, radius, hv_all
    )
    sep[:] = d_all
    close = (ri >= 0) & (d_all < 0.3)
    np.add.at(closest, ri[close], 1)
    robot_caused = 0
    for c in np.flatnonzero(d_all <= 0.0):
        s = Separation(float(d_all[c]), int(ri[c]), int(hj[c]))
        speed = robot_toward_human(
            robot, q[c], qd[c], ra_all[c], rb_all[c], ha_all[c], hb_all[c], s
        )
        if speed > ROBOT_CAUSED_SPEED:
            robot_caused += 1
    max_speed = 0.0
    both = valid[1:] & valid[:-1]
    if both.any():
        step = np.linalg.norm(pos[1:] - pos[:-1], axis=2)[both] / dt
        max_speed = float(step.max())
    k_min = int(np.argmin(d_all))
    return Scores(sep, robot_caused, closest, max_speed, int(ri[k_min]))
