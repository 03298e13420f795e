"""The documentation covers what the code accepts: every key of a scenario file."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pytest

from hrcsafe.control.baselines import SsmSettings, ZoneSettings
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.settings import ControllerSettings, LoopSettings
from hrcsafe.sim.faults import FaultSpec
from hrcsafe.sim.scenario import (
    CameraSpec,
    PathSpec,
    RobotSpec,
    Scenario,
    ScriptedHumanSpec,
    TrackingSpec,
    ViconHumanSpec,
    WalkPointSpec,
)
from hrcsafe.tracking.lkf import LkfSettings
from hrcsafe.tracking.qekf import EkfSettings
from hrcsafe.tracking.settings import FusionSettings, GateSettings

DOCS = Path(__file__).resolve().parents[1] / "docs"

#: settings class -> the key prefix its fields have in a scenario file
TABLES = [
    (RobotSpec, "robot"),
    (PathSpec, "path"),
    (ScriptedHumanSpec, "human"),
    (ViconHumanSpec, "human"),
    (WalkPointSpec, "human.walk[k]"),
    (TrackingSpec, "tracking"),
    (EstimatorSettings, "tracking"),
    (CameraSpec, "tracking.cameras[k]"),
    (FusionSettings, "tracking.fusion"),
    (GateSettings, "tracking.gates"),
    (LkfSettings, "tracking.process.lkf"),
    (EkfSettings, "tracking.process.ekf"),
    (ControllerSettings, "controller"),
    (LoopSettings, "loop"),
    (SsmSettings, "ssm"),
    (ZoneSettings, "zones"),
    (FaultSpec, "faults"),
]
#: fields that are tables of their own (documented by their own rows) or not file keys
NOT_KEYS = {"estimator", "fusion", "gates", "process", "source", "raw"}


@pytest.mark.parametrize(("cls", "prefix"), TABLES, ids=lambda v: getattr(v, "__name__", v))
def test_every_scenario_key_is_documented(cls: type, prefix: str) -> None:
    text = (DOCS / "scenarios.md").read_text(encoding="utf-8")
    missing = [
        f"{prefix}.{f.name}"
        for f in fields(cls)
        if f.name not in NOT_KEYS and f"`{prefix}.{f.name}`" not in text
    ]
    assert not missing, f"docs/scenarios.md does not document {missing}"


def test_every_top_level_key_is_documented() -> None:
    text = (DOCS / "scenarios.md").read_text(encoding="utf-8")
    tables = {"robot", "path", "human", "controller", "loop", "tracking", "ssm", "zones", "faults"}
    for f in fields(Scenario):
        if f.name in NOT_KEYS:
            continue
        assert (f"`{f.name}`" if f.name not in tables else f"`[{f.name}]`") in text, f.name
