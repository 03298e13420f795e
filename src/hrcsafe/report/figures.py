"""Figures of a run (the paper's Figs. 16-20, for our runs), as matplotlib PNGs.

* ``distances.png``: distance of each barrier link to its closest human capsule against time,
  with the :math:`D_s` band and the spans where the QP had no solution (Figs. 17, 19);
* ``end_effector.png``: nominal vs executed end-effector position per axis (Figs. 18, 20);
* ``links_3d.png``: 3-D executed paths of links 2, 3 and 5 against their nominal paths (Fig. 16);
* ``separation.png``: the true (ground-truth) separation against time.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def _spans(mask: NDArray[np.bool_], t: FloatArray) -> list[tuple[float, float]]:
    """Contiguous time spans where ``mask`` is true."""
    out: list[tuple[float, float]] = []
    if mask.size == 0:
        return out
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    for s, e in zip(starts, ends, strict=True):
        out.append((float(t[s]), float(t[e]) + dt))
    return out


def _shade(ax: plt.Axes, log: object) -> None:
    t = log.ct  # type: ignore[attr-defined]
    mode = log.mode  # type: ignore[attr-defined]
    first = True
    for a, b in _spans(mode == "fallback", t):
        ax.axvspan(
            a,
            b,
            color="tab:red",
            alpha=0.15,
            lw=0,
            label="QP infeasible (fallback)" if first else None,
        )
        first = False
    first = True
    for a, b in _spans(mode == "brake", t):
        ax.axvspan(
            a,
            b,
            color="k",
            alpha=0.12,
            lw=0,
            label="brake (braking check, or no valid human state)" if first else None,
        )
        first = False


def link_distances_from_capsules(log: object, robot_radius: FloatArray) -> FloatArray:
    """Per control cycle and barrier link, the capsule distance [m] to the closest human capsule
    as the controller saw the person (for controllers without barrier rows)."""
    from hrcsafe.geometry.capsules import capsule_pair_distances
    from hrcsafe.human.skeleton import default_skeleton

    sk = default_skeleton()
    links = log.barrier_links  # type: ignore[attr-defined]
    hp = log.human_positions  # type: ignore[attr-defined]
    ca = log.capsule_a  # type: ignore[attr-defined]
    cb = log.capsule_b  # type: ignore[attr-defined]
    out = np.full((len(hp), len(links)), np.nan)
    prox, dist, h_radius = sk.stacked_capsules(hp.shape[1])  # several people: stacked
    for k in range(len(hp)):
        valid = np.isfinite(hp[k]).all(axis=1)
        cv = valid[prox] & valid[dist]
        if not cv.any():
            continue
        pos = np.where(valid[:, None], hp[k], 0.0)
        d = capsule_pair_distances(
            ca[k][links],
            cb[k][links],
            robot_radius[links],
            pos[prox],
            pos[dist],
            h_radius,
            cv,
        ).distance
        out[k] = d.min(axis=1)
    return out


def plot_distances(
    log: object, ds: float, path: Path, title: str = "", robot_radius: FloatArray | None = None
) -> Path:
    """Distance of each barrier link to the closest human capsule (eq. 8) against time.

    Runs without barrier rows (``none``, ``ssm``, ``zones``) have no eq. 8 distances; with
    ``robot_radius`` given they are computed from the logged capsules instead.
    """
    fig, ax = plt.subplots(figsize=(8, 4.2))
    t = log.ct  # type: ignore[attr-defined]
    D = log.link_distance  # type: ignore[attr-defined]
    if not np.isfinite(D).any() and robot_radius is not None:
        D = link_distances_from_capsules(log, robot_radius)
    names = [log.robot_capsule_names[i] for i in log.barrier_links]  # type: ignore[attr-defined]
    for k, n in enumerate(names):
        d = np.where(np.isfinite(D[:, k]), D[:, k], np.nan)
        ax.plot(t, d, lw=1.4, label=n)
    ax.axhspan(0.0, ds, color="0.6", alpha=0.35, lw=0, label=f"$D_s$ = {ds:.2f} m")
    _shade(ax, log)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("link distance $d_{ij}$ to closest human capsule [m]")
    finite = D[np.isfinite(D)]
    ax.set_ylim(min(-0.02, float(finite.min()) - 0.02) if finite.size else -0.02, 0.8)
    ax.set_title(title or "Distance between robot links and the human (cf. paper Fig. 17)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_separation(log: object, ds: float, path: Path, title: str = "") -> Path:
    """The true surface-to-surface separation (ground truth) against time."""
    fig, ax = plt.subplots(figsize=(8, 3.4))
    t = log.t  # type: ignore[attr-defined]
    s = np.where(np.isfinite(log.separation), log.separation, np.nan)  # type: ignore[attr-defined]
    ax.plot(t, s, color="tab:blue", lw=1.4, label="true separation")
    ax.axhline(ds, color="0.4", ls="--", lw=1, label=f"$D_s$ = {ds:.2f} m")
    ax.axhline(0.0, color="tab:red", lw=1, label="contact")
    _shade(ax, log)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("min. robot-human distance [m]")
    ax.set_ylim(-0.1, 0.8)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or "Ground-truth separation")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_end_effector(log: object, path: Path, title: str = "") -> Path:
    """Nominal (reference) vs executed end-effector position per axis (cf. paper Fig. 18)."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    t = log.ct  # type: ignore[attr-defined]
    for k, (ax, lab) in enumerate(zip(axes, "xyz", strict=True)):
        ax.plot(t, log.ee_ref[:, k], color="tab:blue", lw=1.3, label="nominal")  # type: ignore[attr-defined]
        ax.plot(t, log.ee[:, k], color="tab:red", lw=1.3, label="executed")  # type: ignore[attr-defined]
        _shade(ax, log)
        ax.set_ylabel(f"{lab} [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(title or "End-effector position: nominal vs executed (cf. paper Fig. 18)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_links_3d(
    log: object, nominal_links: FloatArray, links: tuple[int, ...], path: Path, title: str = ""
) -> Path:
    """3-D executed (solid) vs nominal (dotted) midpoints of some links (cf. paper Fig. 16)."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    colors = ["tab:red", "tab:green", "k", "tab:blue", "tab:purple", "tab:orange"]
    mids = 0.5 * (log.capsule_a + log.capsule_b)  # type: ignore[attr-defined]
    names = log.robot_capsule_names  # type: ignore[attr-defined]
    for c, i in zip(colors, links, strict=False):
        ax.plot(*nominal_links[:, i].T, ls=":", color=c, lw=1.5)
        ax.plot(*mids[:, i].T, ls="-", color=c, lw=1.5, label=f"link {i + 1} ({names[i]})")
    hp = log.human_positions  # type: ignore[attr-defined]
    ok = np.isfinite(hp).all(axis=(1, 2))
    if ok.any():
        from hrcsafe.human.skeleton import default_skeleton

        sk = default_skeleton()
        j = sk.joint_index("r_hand")
        ax.plot(*hp[ok, j].T, color="tab:orange", lw=1.0, alpha=0.7, label="human right hand")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(title or "Link paths: nominal (dotted) vs executed (solid) (cf. paper Fig. 16)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_fault_matrix(faults: Mapping[str, Mapping[str, Mapping[str, Any]]], path: Path) -> Path:
    """The fault campaign (``campaign --faults``): per fault and controller, the runs with a
    contact (robot-caused hatched) and the time from the fault to standstill (median as a bar,
    maximum as a tick; no bar where the arm rode every run of the fault through)."""
    kinds = list(faults)
    names = list(next(iter(faults.values())))
    fig, (ax_c, ax_t) = plt.subplots(1, 2, figsize=(11, 0.38 * len(kinds) + 1.6), sharey=True)
    y = np.arange(len(kinds))
    h = 0.8 / max(1, len(names))
    for k, name in enumerate(names):
        off = y - 0.4 + (k + 0.5) * h
        per = [faults[kind][name] for kind in kinds]
        runs = np.array([float(e["runs"]) for e in per])
        contact = np.array([float(e["contact_runs"]) for e in per])
        robot = np.array([float(e["robot_caused_contact_runs"]) for e in per])
        bars = ax_c.barh(off, contact / runs, h, label=name)
        ax_c.barh(off, robot / runs, h, color="none", hatch="//", edgecolor="k", lw=0)
        tts = [e["time_to_stop_s"] for e in per]
        med = np.array([np.nan if t["median"] is None else t["median"] for t in tts])
        mx = np.array([np.nan if t["max"] is None else t["max"] for t in tts])
        ax_t.barh(off, med, h, color=bars.patches[0].get_facecolor(), label=name)
        ax_t.plot(mx, off, "|", color="k", ms=8)
    ax_c.set_yticks(y, kinds)
    ax_c.invert_yaxis()
    ax_c.set_xlim(0, 1)
    ax_c.set_xlabel("runs with contact (hatched: robot-caused) [-]")
    ax_t.set_xlabel("fault to standstill [s] (bar: median, tick: max)")
    for ax in (ax_c, ax_t):
        ax.grid(axis="x", alpha=0.3)
    ax_t.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
