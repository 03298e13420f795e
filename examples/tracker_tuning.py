"""Measure the tracker's process noise on recorded people: the figures behind the default Q.

Every shipped Vicon recording (``hrcsafe/human/data/vicon-hrc``) is played as the true motion
of a person in front of the UR5 (the ``handover`` scenario's placement), seen by the two
simulated cameras of that scenario (noise, latency, dropouts; no robot in the way), calibrated
by eq. 18 and fused by a :class:`~hrcsafe.tracking.bank.TrackerBank`.  The bank is read every
0.04 s, as the controller reads it, and compared with the truth at that instant:

* ``pos_mm``: RMSE [mm] of the joint positions (what the barriers use), over all recordings,
  and ``median_mm``, the median of the recordings' own RMSEs;
* ``vel``: RMSE [m/s] of the joint velocities;
* ``ang_deg``: RMSE [deg] of the bone orientations, ``omega``: of their angular velocities
  [rad/s];
* ``pos_rej``, ``ori_rej``, ``inits``: position / orientation measurements the gates rejected,
  and filter (re-)initialisations (each joint's first one included).

Run:  python examples/tracker_tuning.py             (about 10 s per row on a 2-core machine)
      python examples/tracker_tuning.py --json      (one JSON object per row)
"""

from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

#: (label, [tracking.process.lkf] table, [tracking.process.ekf] table)
ROWS: list[tuple[str, dict[str, Any], dict[str, Any]]] = [
    ("paper Q (LKF and EKF)", {}, {"q_step": [1e-5, 1e-4, 1e-2]}),
    ("default: paper LKF, measured EKF", {}, {}),
    ("EKF q_step (1e-5, 3e-3, 0.3)", {}, {"q_step": [1e-5, 3e-3, 0.3]}),
    ("EKF q_step (1e-5, 3e-2, 3)", {}, {"q_step": [1e-5, 3e-2, 3.0]}),
    ("LKF white jerk q_j = 1", {"model": "white_jerk", "jerk_psd": 1.0}, {}),
    ("LKF white jerk q_j = 10", {"model": "white_jerk", "jerk_psd": 10.0}, {}),
    ("LKF white jerk q_j = 100", {"model": "white_jerk", "jerk_psd": 100.0}, {}),
    ("LKF white jerk q_j = 1000", {"model": "white_jerk", "jerk_psd": 1000.0}, {}),
    ("LKF q_step (1e-6, 1e-3, 1e-1)", {"q_step": [1e-6, 1e-3, 1e-1]}, {}),
    ("LKF q_step (1e-5, 1e-2, 3e-1)", {"q_step": [1e-5, 1e-2, 3e-1]}, {}),
    (
        "LKF white jerk q_j = 0.3, noise level up to 1000",
        {"model": "white_jerk", "jerk_psd": 0.3, "noise_level_max": 1000.0},
        {},
    ),
]
DURATION_S = 20.0
TICK_S = 0.04


def one_recording(recording: str, lkf: dict[str, Any], ekf: dict[str, Any]) -> dict[str, Any]:
    """Sums of squared errors and the bank's counters for one recording."""
    from hrcsafe.config import from_table
    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.sim.cameras import SimulatedCamera
    from hrcsafe.sim.humans import build_human
    from hrcsafe.sim.perception import simulate_setup, tracking_setup
    from hrcsafe.sim.scenario import load_scenario
    from hrcsafe.tracking.bank import TrackerBank
    from hrcsafe.tracking.settings import ProcessSettings

    base = load_scenario("handover")
    scenario = base.with_changes(human={**base.raw["human"], "recording": recording})
    sk = default_skeleton()
    motion = build_human(scenario.human, sk, scenario.robot.base.inverse(), DURATION_S)
    setup = tracking_setup(scenario.tracking, int(scenario.seed))
    calibration, _ = simulate_setup(setup, motion, sk, int(scenario.seed))
    frames = []
    for cfg in setup.cameras:
        cam = SimulatedCamera(cfg, motion, None, sk)
        frames.extend(f for f in cam.poll(DURATION_S + 1.0) if f.stamp <= DURATION_S)
    frames.sort(key=lambda f: f.arrival)
    est_settings = scenario.tracking.estimator
    bank = TrackerBank(
        sk,
        calibration.cameras,
        process=from_table(ProcessSettings, {"lkf": lkf, "ekf": ekf}, "tracking.process"),
        gates=est_settings.gates,
        fusion=est_settings.fusion,
    )
    sums = dict.fromkeys(("pos", "vel", "ang", "omega"), 0.0)
    n = 0
    i = 0
    for t in np.arange(1.0, DURATION_S, TICK_S):
        while i < len(frames) and frames[i].arrival <= t:
            bank.process_or_drop(frames[i])
            i += 1
        est = bank.estimate(float(t))
        truth = motion.state(float(t))
        m = est.joint_valid & truth.joint_valid & bank.confirmed()
        dot = np.abs(np.sum(est.quaternions[m] * truth.quaternions[m], axis=1)).clip(0.0, 1.0)
        sums["pos"] += float(np.sum((est.positions[m] - truth.positions[m]) ** 2))
        sums["vel"] += float(np.sum((est.velocities[m] - truth.velocities[m]) ** 2))
        sums["ang"] += float(np.sum((2.0 * np.arccos(dot)) ** 2))
        sums["omega"] += float(np.sum((est.omega[m] - truth.omega[m]) ** 2))
        n += int(m.sum())
    c = bank.counters
    return {
        "recording": recording,
        "n": n,
        **sums,
        "pos_rej": c.positions_rejected,
        "ori_rej": c.orientations_rejected,
        "inits": c.initialisations,
    }


def measure_row(
    pool: ProcessPoolExecutor, recordings: list[str], lkf: dict[str, Any], ekf: dict[str, Any]
) -> dict[str, Any]:
    """One row of the table: every recording with these process models."""
    res = list(
        pool.map(
            one_recording,
            recordings,
            [lkf] * len(recordings),
            [ekf] * len(recordings),
        )
    )
    n = sum(r["n"] for r in res)
    per = [1e3 * math.sqrt(r["pos"] / max(r["n"], 1)) for r in res]
    return {
        "pos_mm": 1e3 * math.sqrt(sum(r["pos"] for r in res) / n),
        "median_mm": float(np.median(per)),
        "vel": math.sqrt(sum(r["vel"] for r in res) / n),
        "ang_deg": math.degrees(math.sqrt(sum(r["ang"] for r in res) / n)),
        "omega": math.sqrt(sum(r["omega"] for r in res) / n),
        "pos_rej": sum(r["pos_rej"] for r in res),
        "ori_rej": sum(r["ori_rej"] for r in res),
        "inits": sum(r["inits"] for r in res),
    }


def main() -> None:
    from hrcsafe.human.vicon import RecordingRegistry

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="one JSON object per row")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    args = ap.parse_args()
    recordings = sorted(RecordingRegistry.discover().names)
    if not args.json:
        print(f"{len(recordings)} recordings, {DURATION_S:.0f} s each, read every {TICK_S} s")
        print(
            f"{'process noise':36s} {'pos_mm':>7s} {'median':>7s} {'vel':>6s} {'ang_deg':>7s} "
            f"{'omega':>6s} {'pos_rej':>7s} {'ori_rej':>7s} {'inits':>6s}"
        )
    with ProcessPoolExecutor(args.workers) as pool:
        for label, lkf, ekf in ROWS:
            row = measure_row(pool, recordings, lkf, ekf)
            if args.json:
                print(json.dumps({"label": label, "lkf": lkf, "ekf": ekf, **row}), flush=True)
            else:
                print(
                    f"{label:36s} {row['pos_mm']:7.2f} {row['median_mm']:7.2f} {row['vel']:6.3f} "
                    f"{row['ang_deg']:7.2f} {row['omega']:6.3f} {row['pos_rej']:7d} "
                    f"{row['ori_rej']:7d} {row['inits']:6d}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
