"""Every settings class checks every field where it is built (``hrcsafe.config``).

The classes are found, not listed: every subclass of :class:`~hrcsafe.config.Settings` in the
package.  For each field, a NaN, an infinity, a value of the wrong type and a value out of its
range (where the field has a range) must raise :class:`ConfigError` naming the field's full key.
"""

from __future__ import annotations

import importlib
import math
import pkgutil
from dataclasses import MISSING, fields
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hrcsafe
from hrcsafe.config import (
    BAD_KINDS,
    CHECK,
    NOT_APPLICABLE,
    Check,
    Choice,
    Maybe,
    Number,
    Numbers,
    Points,
    Settings,
    Windows,
    from_table,
)
from hrcsafe.errors import ConfigError
from hrcsafe.geometry.transforms import RigidTransform


def _all_settings_classes() -> list[type[Settings]]:
    for mod in pkgutil.walk_packages(hrcsafe.__path__, "hrcsafe."):
        importlib.import_module(mod.name)
    out: list[type[Settings]] = []
    todo = list(Settings.__subclasses__())
    while todo:
        cls = todo.pop()
        out.append(cls)
        todo.extend(cls.__subclasses__())
    return sorted(out, key=lambda c: c.__qualname__)


CLASSES = _all_settings_classes()

#: Values for the fields that have no default.
REQUIRED: dict[str, dict[str, Any]] = {
    "PathSpec": {"waypoints": [[0.4, -0.2, 0.3], [0.4, 0.2, 0.3]], "speed": 0.3},
    "ScriptedHumanSpec": {"pelvis_xyz": (1.0, 0.0, 0.2), "target_xyz": (0.6, 0.0, 0.4)},
    "ViconHumanSpec": {"recording": "HumanRobotHandover-0"},
    "WalkPointSpec": {"xy": (1.0, 0.5)},
    "LiveCamera": {"id": "main"},
    "LivePublisher": {"cameras": ["main"]},
    "LiveConfig": {"scenario": "handover", "cameras": [{"id": "main"}]},
    "Scenario": {
        "name": "t",
        "duration_s": 1.0,
        "path": {"waypoints": [[0.4, -0.2, 0.3], [0.4, 0.2, 0.3]], "speed": 0.3},
    },
    "CameraConfig": {"camera_id": "c", "pose": RigidTransform.identity()},
    "CapsuleSpec": {"joint": "elbow_joint", "a": (0, 0, 0), "b": (0, 0, 0.4), "radius": 0.05},
    "CapsuleFile": {
        "end_effector_frame": "tool0",
        "capsules": [{"joint": "elbow_joint", "a": (0, 0, 0), "b": (0, 0, 0.4), "radius": 0.05}],
    },
}


def _required(cls: type[Settings]) -> dict[str, Any]:
    return dict(REQUIRED.get(cls.__name__, {}))


def _cases() -> list[tuple[type[Settings], str, str]]:
    cases = []
    for cls in CLASSES:
        for f in fields(cls):  # type: ignore[arg-type]
            if f.init:
                cases.extend((cls, f.name, kind) for kind in BAD_KINDS)
    return cases


def test_every_settings_class_is_found_and_builds_with_its_defaults() -> None:
    names = {c.__name__ for c in CLASSES}
    for expected in (
        "ControllerSettings",
        "LoopSettings",
        "SsmSettings",
        "ZoneSettings",
        "LkfSettings",
        "EkfSettings",
        "GateSettings",
        "FusionSettings",
        "FusionCamera",
        "EstimatorSettings",
        "Scenario",
        "RobotSpec",
        "PathSpec",
        "TrackingSpec",
        "CameraSpec",
    ):
        assert expected in names
    for cls in CLASSES:
        obj = from_table(cls, _required(cls))
        assert isinstance(obj, cls)
        for f in fields(cls):  # type: ignore[arg-type]
            assert isinstance(f.metadata.get(CHECK), Check), f"{cls.__name__}.{f.name}"
            if f.init and f.default is MISSING and f.default_factory is MISSING:
                assert f.name in _required(cls), f"{cls.__name__}.{f.name} needs a test value"


def _unwrap(check: Check) -> Check:
    return check.inner if isinstance(check, Maybe) else check


@pytest.mark.parametrize(
    ("cls", "name", "kind"), _cases(), ids=lambda v: getattr(v, "__name__", str(v))
)
def test_every_field_refuses_bad_values(cls: type[Settings], name: str, kind: str) -> None:
    check = next(f.metadata[CHECK] for f in fields(cls) if f.name == name)  # type: ignore[arg-type]
    bad = check.bad(kind)
    if bad is NOT_APPLICABLE:
        # every field refuses NaN, inf and a wrong type; a field with a range has an outside
        assert kind == "out_of_range", f"{cls.__name__}.{name}: no {kind} example"
        assert not isinstance(_unwrap(check), Number | Numbers | Points | Windows | Choice)
        return
    kwargs = _required(cls)
    kwargs[name] = bad
    with pytest.raises(ConfigError) as info:
        cls(**kwargs)
    key = f"{cls.section}.{name}" if cls.section else name
    assert info.value.key == key or info.value.key.startswith((key + ".", key + "["))
    assert key in str(info.value)


def test_errors_name_the_key_where_the_table_was_read() -> None:
    from hrcsafe.tracking.settings import GateSettings

    with pytest.raises(ConfigError) as info:
        from_table(GateSettings, {"min_interval_s": -1.0}, "scenario.tracking.gates")
    assert info.value.key == "scenario.tracking.gates.min_interval_s"
    with pytest.raises(ConfigError) as info:
        from_table(GateSettings, {"min_intervall_s": 0.1}, "x")
    assert info.value.key == "x.min_intervall_s" and "min_interval_s" in str(info.value)


def test_checks_convert_to_one_form() -> None:
    from hrcsafe.settings import ControllerSettings

    c = ControllerSettings(alpha=5, kp=[1, 2, 3, 4, 5, 6], period=np.float64(0.004))
    assert type(c.alpha) is float and c.alpha == 5.0
    assert c.kp == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert type(c.period) is float
    for bad in (True, np.bool_(True), "5", [5.0], None):
        with pytest.raises(ConfigError, match=r"controller\.alpha"):
            ControllerSettings(alpha=bad)


@settings(max_examples=300, deadline=None)
@given(
    lo=st.floats(-1e6, 1e6),
    width=st.floats(0.0, 1e6),
    lo_open=st.booleans(),
    hi_open=st.booleans(),
    value=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(10**9), 10**9),
        st.text(max_size=3),
        st.booleans(),
        st.none(),
    ),
)
def test_a_number_check_accepts_exactly_the_finite_numbers_of_its_interval(
    lo: float, width: float, lo_open: bool, hi_open: bool, value: Any
) -> None:
    hi = lo + width
    check = Number(lo, hi, lo_open, hi_open)
    numeric = isinstance(value, int | float) and not isinstance(value, bool)
    inside = (
        numeric
        and math.isfinite(float(value))
        and (float(value) > lo if lo_open else float(value) >= lo)
        and (float(value) < hi if hi_open else float(value) <= hi)
    )
    if inside:
        got = check("k", value)
        assert type(got) is float and got == float(value)
    else:
        with pytest.raises(ConfigError):
            check("k", value)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(st.floats(), st.text(max_size=2), st.integers()), max_size=8))
def test_a_numbers_check_takes_only_lists_of_good_numbers(values: list[Any]) -> None:
    check = Numbers(Number(-1.0, 1.0), n=3)
    ok = len(values) == 3 and all(
        isinstance(v, int | float)
        and not isinstance(v, bool)
        and math.isfinite(v)
        and -1.0 <= v <= 1.0
        for v in values
    )
    if ok:
        assert check("k", values) == tuple(float(v) for v in values)
    else:
        with pytest.raises(ConfigError):
            check("k", values)
    assert isinstance(Choice(("a",)).expected, str)


# ----------------------------------------------------------------------- presets of [tracking]


def test_paper_preset_sets_the_papers_orientation_noise_under_the_scenarios_keys() -> None:
    from hrcsafe.runtime.settings import tracking_table
    from hrcsafe.tracking.qekf import DEFAULT_EKF_Q, PAPER_EKF_Q, EkfSettings

    assert EkfSettings().q_step == DEFAULT_EKF_Q != PAPER_EKF_Q
    assert tracking_table("default", {"mode": "cameras"}) == {"mode": "cameras"}
    paper = tracking_table("paper", {"mode": "cameras", "process": {"lkf": {"model": "scaled"}}})
    assert paper == {
        "mode": "cameras",
        "process": {"lkf": {"model": "scaled"}, "ekf": {"q_step": list(PAPER_EKF_Q)}},
    }
    # the scenario's own key wins over the preset's
    own = {"process": {"ekf": {"q_step": [1e-6, 1e-3, 0.1]}}}
    assert tracking_table("paper", own) == own
    with pytest.raises(ConfigError, match="preset"):
        tracking_table("fast", {})


def test_simulate_runs_the_presets_tracker(monkeypatch: pytest.MonkeyPatch) -> None:
    import hrcsafe.sim.loop as loop
    from hrcsafe.sim.scenario import load_scenario
    from hrcsafe.tracking.qekf import DEFAULT_EKF_Q, PAPER_EKF_Q

    seen: list[tuple[float, ...]] = []

    class Stop(Exception):
        pass

    stale: list[Any] = []

    def capture(
        mode: str, motion: Any, skeleton: Any, robot: Any, scenario: Any, ds: float, bound: Any
    ):
        seen.append(tuple(scenario.tracking.estimator.process.ekf.q_step))
        stale.append(bound)
        raise Stop

    monkeypatch.setattr(loop, "build_perception", capture)
    scenario = load_scenario("demo").with_changes(duration_s=1.0)
    for preset in ("default", "paper"):
        with pytest.raises(Stop):
            loop.simulate(scenario, "cbf", preset)
    assert seen == [DEFAULT_EKF_Q, PAPER_EKF_Q]
    # the default's braking check trusts 0.1 s old positions; the paper's preset has none
    assert stale[0] is not None and stale[0].trusted_age_s == 0.1
    assert stale[1] is None
