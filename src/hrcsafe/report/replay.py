"""The data of the report's 3-D replay: each run downsampled and rounded to millimetres.

:func:`replay_payload` builds the JSON object that :func:`hrcsafe.report.html.write_report`
embeds in ``report.html`` (``<script type="application/json" id="hrcsafe-data">``) and that the
page's renderer (``assets/replay.js``) reads: the human skeleton's capsule topology
(:func:`skeleton_data`) and one :func:`replay_data` entry per run.  The frames are downsampled to
:data:`REPLAY_FPS` per simulated second and rounded to millimetres, so that a 10-s run adds a few
hundred kilobytes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrcsafe.geometry.capsules import capsule_pair_distances
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.sim.loop import RunResult

FloatArray = NDArray[np.float64]

__all__ = ["REPLAY_FPS", "replay_data", "replay_payload", "skeleton_data"]

#: Frames per second of simulated time in the 3-D replay.
REPLAY_FPS = 40.0

_MODE_CODE = {"qp": "q", "fallback": "f", "brake": "b"}


def _mm(a: Any) -> list[Any]:
    """Metres to integer millimetres (``None`` for non-finite values), flattened."""
    arr = np.asarray(a, dtype=float).ravel()
    ok = np.isfinite(arr)
    vals = np.where(ok, np.round(arr * 1000.0), 0.0).astype(np.int64).tolist()
    return [v if k else None for v, k in zip(vals, ok.tolist(), strict=True)]


def replay_data(
    result: RunResult,
    robot_radius: FloatArray,
    skeleton: Skeleton | None = None,
    fps: float = REPLAY_FPS,
) -> dict[str, Any]:
    """The downsampled, mm-rounded data of the 3-D replay of one run (JSON-able).

    Parameters
    ----------
    result : RunResult
        The run.
    robot_radius : FloatArray, shape (n_robot_capsules,)
        Robot capsule radii [m].
    skeleton : Skeleton, optional
        The human skeleton (default: :func:`~hrcsafe.human.skeleton.default_skeleton`).
    fps : float
        Frames per second of simulated time (at most one frame per controller cycle).

    Returns
    -------
    dict
        ``t`` (frame times [s]), ``ra``/``rb`` (robot capsule axis end points [mm], flat per
        frame), ``human`` (17 x 3 joint positions [mm] per frame, ``null`` where invalid),
        ``pair`` (per frame ``[distance, robot capsule, human capsule, x1, y1, z1, x2, y2, z2]``:
        the closest pair's surface points [mm], robot first; ``null`` without a valid human),
        ``sep`` (true separation [mm] at the frame time), ``mode`` (one letter per frame:
        ``q``/``f``/``b``), ``ee`` [mm], ``nominal`` (path [mm]) and the static metadata.
    """
    sk = skeleton or default_skeleton()
    log = result.log
    rr = np.asarray(robot_radius, dtype=float)
    n = len(log.ct)
    period = float(np.median(np.diff(log.ct))) if n > 1 else 1.0
    step = max(1, round(1.0 / (fps * period))) if period > 0 else 1
    idx = np.arange(0, n, step)
    t = log.ct[idx]
    # true separation at the frame times (sim rate, scored after each step)
    sep_vals = np.full(len(idx), np.nan)
    if log.t.size:
        at = np.clip(np.searchsorted(log.t, t), 0, log.t.size - 1)
        sep_vals = log.separation[at]
    pairs: list[list[Any] | None] = []
    for k in idx:
        ra, rb = log.capsule_a[k], log.capsule_b[k]
        hp = log.human_positions[k]
        jv: NDArray[np.bool_] = np.asarray(np.isfinite(hp).all(axis=1), dtype=bool)
        prox, dist, h_radius = sk.stacked_capsules(hp.shape[0])  # several people: stacked
        cv = jv[prox] & jv[dist]
        if not cv.any() or not (np.isfinite(ra).all() and np.isfinite(rb).all()):
            pairs.append(None)
            continue
        cp = capsule_pair_distances(ra, rb, rr, hp[prox], hp[dist], h_radius, cv)
        i, j = np.unravel_index(int(np.argmin(cp.distance)), cp.distance.shape)
        nrm = cp.normal[i, j]
        p_r = cp.p_robot[i, j] - rr[i] * nrm
        p_h = cp.p_human[i, j] + h_radius[j] * nrm
        d = _mm([cp.distance[i, j]])[0]
        pairs.append([d, int(i), int(j), *_mm(p_r), *_mm(p_h)])
    nominal = log.nominal_path
    if len(nominal) > 200:
        nominal = nominal[np.linspace(0, len(nominal) - 1, 200).round().astype(int)]
    cset = result.controller_settings
    return {
        "name": str(result.summary.get("controller", "run")),
        "t": [round(float(v), 4) for v in t],
        "duration": float(result.summary.get("duration_s", log.t[-1] if log.t.size else 0.0)),
        "ds": _mm([cset.ds])[0],
        "robotNames": list(log.robot_capsule_names),
        "robotRadius": _mm(rr),
        "ra": [_mm(log.capsule_a[k]) for k in idx],
        "rb": [_mm(log.capsule_b[k]) for k in idx],
        "human": [_mm(log.human_positions[k]) for k in idx],
        "pair": pairs,
        "sep": _mm(sep_vals),
        "mode": "".join(_MODE_CODE.get(str(m), "q") for m in log.mode[idx]),
        "ee": [_mm(log.ee[k]) for k in idx],
        "nominal": _mm(nominal),
        "contact": bool(result.summary.get("contact_steps", 0)),
    }


def skeleton_data(skeleton: Skeleton, people: int = 1) -> dict[str, Any]:
    """The human skeleton's capsules for the replay: names, joint names, end joints, radii [mm]
    (``people`` stacked: person ``p``'s names end in ``#p`` from the second one on)."""
    prox, dist, radius = skeleton.stacked_capsules(skeleton.n_joints * people)
    tag = [""] + [f"#{p}" for p in range(1, people)]
    return {
        "names": [f"{n}{t}" for t in tag for n in skeleton.capsule_names],
        "joints": [f"{n}{t}" for t in tag for n in skeleton.joint_names],
        "proximal": [int(v) for v in prox],
        "distal": [int(v) for v in dist],
        "radius": _mm(radius),
    }


def replay_payload(
    runs: Mapping[str, RunResult],
    robot_radius: FloatArray,
    skeleton: Skeleton | None = None,
    fps: float = REPLAY_FPS,
) -> dict[str, Any]:
    """The replay's whole data: ``skeleton`` (:func:`skeleton_data`) and ``runs``.

    ``runs`` is a list with one :func:`replay_data` entry per run, in the order of ``runs``,
    each ``name``d by its label (the key in ``runs``).
    """
    sk = skeleton or default_skeleton()
    people = max((r.log.human_positions.shape[1] // sk.n_joints for r in runs.values()), default=1)
    return {
        "skeleton": skeleton_data(sk, max(1, people)),
        "runs": [
            {**replay_data(res, robot_radius, sk, fps), "name": name} for name, res in runs.items()
        ],
    }
