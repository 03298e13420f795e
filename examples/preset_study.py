"""Measure the demo under variations of the settings: the figures behind docs/presets.md.

Run:  python examples/preset_study.py   (about a minute per row on a 2-core machine)
"""

from __future__ import annotations

import json

from hrcsafe.sim.loop import simulate
from hrcsafe.sim.scenario import load_scenario

#: The barrier's own settings are studied with the braking check off (the barrier alone:
#: with the check on, the arm slows near the hand whatever the barrier does).
ALONE = {"braking_check": False}

VARIANTS: list[tuple[str, str, dict]] = [
    ("default", "default", {}),
    ("default, braking check off (the barrier alone)", "default", ALONE),
    ("barrier alone, midpoint control points", "default", {**ALONE, "control_point": "midpoint"}),
    ("barrier alone, paper barrier (eq. 10)", "default", {**ALONE, "barrier": "paper"}),
    ("barrier alone, 25 Hz optimizer", "default", {**ALONE, "period": 0.04}),
    ("barrier alone, alpha = 1.4 rad/s^2", "default", {**ALONE, "alpha": 1.4}),
    (
        "barrier alone, Table 1 PD gains",
        "default",
        {**ALONE, "kp": [20, 20, 20, 10, 10, 10], "kd": [20, 20, 20, 10, 10, 10]},
    ),
    ("paper (Table 1)", "paper", {}),
    ("paper, closest control points", "paper", {"control_point": "closest"}),
    ("paper, alpha = 10 rad/s^2, 500 Hz", "paper", {"alpha": 10.0, "period": 0.002, "dt": 0.002}),
]

KEYS = (
    "contact_steps",
    "min_separation_m",
    "min_barrier_distance_m",
    "task_completed",
    "task_time_s",
    "qp_failures",
    "path_deviation_max_m",
)


def main() -> None:
    base = load_scenario("demo")
    rows = []
    for label, preset, over in VARIANTS:
        sc = base.with_changes(controller={**base.controller, **over})
        s = simulate(sc, "cbf", preset).summary
        rows.append({"variant": label, **{k: s[k] for k in KEYS}})
        print(json.dumps(rows[-1]), flush=True)
    print(
        "\n| variant | contact steps | min separation [m] | min barrier distance [m] | "
        "task done | task time [s] | QP failures | max path deviation [m] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:

        def f(v: object) -> str:
            return f"{v:.3f}" if isinstance(v, float) else str(v)

        print("| " + " | ".join(f(r[k]) for k in ("variant", *KEYS)) + " |")


if __name__ == "__main__":
    main()
