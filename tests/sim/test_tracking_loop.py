"""The tracking chain in the closed loop: estimates, not ground truth, drive the controller."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.errors import ConfigError
from hrcsafe.sim.loop import simulate
from hrcsafe.sim.scenario import load_scenario

pytestmark = pytest.mark.slow  # closed-loop runs with the camera chain


@pytest.fixture(scope="module")
def demo():
    return load_scenario("demo")


def test_demo_with_cameras_is_safe_and_reports_tracking(demo) -> None:
    s = simulate(demo, "cbf", "default", perception="cameras").summary
    assert s["perception"] == "cameras"
    assert s["contact_steps"] == 0
    assert s["min_separation_m"] > 0.05
    assert s["task_completed"]
    assert 0.0 < s["tracking_position_rmse_m"] < 0.05
    assert s["tracker_invalid_s"] == 0.0
    assert s["tracking_counters"]["frames_applied"] > 200
    assert s["calibration_rms_residual_m"]["secondary"] < 0.02


def test_losing_both_cameras_stops_the_robot(demo) -> None:
    """Both cameras give nothing in [1.0, 2.0) s: once the data is older than the braking check
    trusts (``reaction_time``, 0.1 s) the stale joints grow and the check brakes, at the latest
    the timeout does; the robot is at rest until the data comes back."""
    tracking = {
        "mode": "cameras",
        "cameras": [
            {"id": "main", "loss_windows": [[1.5, 2.5]]},
            {"id": "secondary", "loss_windows": [[1.5, 2.5]]},
        ],
    }
    sc = demo.with_changes(tracking=tracking)
    r = simulate(sc, "cbf", "default")
    s = r.summary
    assert s["brake_steps"] > 0
    # the camera clock runs warmup_s (0.5 s) ahead: the loss starts at loop time 1.0 s
    assert 0.8 <= s["tracker_invalid_s"] <= 1.2
    log = r.log
    # (the braking check also brakes now and then: the brakes of the loss are those after 1 s)
    loss = (log.ct >= 1.0) & (log.ct < 2.0)
    braking = log.ct[(log.mode == "brake") & loss]
    # not before the data is older than reaction_time, not after loss start + timeout + latency
    assert 1.0 + 0.1 - 0.05 <= braking.min() <= 1.0 + 0.2 + 0.08
    # and from then on the robot brakes until the data comes back
    assert np.all(log.mode[loss & (log.ct >= braking.min())] == "brake")
    # the robot is at rest before the data comes back, and nothing non-finite was commanded
    k = np.searchsorted(log.t, braking.min() + 0.5)
    k_end = np.searchsorted(log.t, 2.0)
    assert np.max(np.abs(log.qd[k:k_end])) < 1e-6
    assert np.isfinite(log.q).all()
    assert s["contact_steps"] == 0


def test_one_camera_lost_is_ridden_through(demo) -> None:
    """The main camera is lost for 1.5 s: the secondary carries the estimate.  The far arm
    (hidden from the secondary by the torso) is bounded by the skeleton, never dropped, and
    never stops the robot by itself: the estimate stays valid throughout."""
    cams = [{"id": "main", "loss_windows": [[1.0, 2.5]]}, {"id": "secondary"}]
    s = simulate(
        demo.with_changes(tracking={"mode": "cameras", "cameras": cams}), "cbf", "default"
    ).summary
    assert s["tracker_invalid_s"] == 0.0
    assert s["brake_steps"] == s["safety_events"]["braking_check_stops"]  # none for the loss
    assert s["hidden_part_estimates"] * 0.002 > 1.0  # the far arm bounded during the loss
    assert s["contact_steps"] == 0 and s["task_completed"]


@pytest.mark.parametrize(
    ("tracking", "key"),
    [
        ({"bogus": 1}, "tracking.bogus"),
        ({"fusion": {"timeout_s": 0.1}, "gates": {"reinit_after_s": 0.2}}, "tracking.gates"),
        ({"fusion": {"timeout_s": 1e6}}, "tracking.fusion.timeout_s"),
        ({"latency_s": float("nan")}, "tracking.latency_s"),
        ({"cameras": [{"id": "a"}, {"id": "a"}]}, "tracking.cameras"),
        ({"cameras": [{"id": "a", "loss_windows": [1.0, 2.0]}]}, "tracking.cameras[0].loss"),
        ({"cameras": [{"id": "a"}, {"rate_hz": "fast"}]}, "tracking.cameras[1].rate_hz"),
        ({"mode": "cameras", "process": {"lkf": {"dt_ref": 0}}}, "tracking.process.lkf.dt_ref"),
    ],
)
def test_bad_tracking_tables_are_rejected_when_read(demo, tracking: dict, key: str) -> None:
    """Every key of [tracking] is checked when the file is read, in ground-truth mode too."""
    with pytest.raises(ConfigError) as info:
        demo.with_changes(tracking=tracking)
    assert info.value.key.startswith(key)
