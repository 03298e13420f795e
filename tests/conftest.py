"""Shared fixtures: robot models are loaded once per test session."""

from __future__ import annotations

import sys
import types
from collections.abc import Callable

import pytest

from hrcsafe.robot.model import RobotModel


@pytest.fixture(scope="session")
def ur5() -> RobotModel:
    return RobotModel.load("ur5")


@pytest.fixture(scope="session")
def panda() -> RobotModel:
    return RobotModel.load("panda")


#: ``install_rtde(name, control, receive)``: a stand-in of ur_rtde importable as ``name``.
InstallRtde = Callable[[str, type, type], None]


@pytest.fixture
def install_rtde(monkeypatch: pytest.MonkeyPatch) -> InstallRtde:
    """Install a stand-in of ur_rtde for one test: package ``name`` with ``rtde_control``
    (``RTDEControlInterface = control``) and ``rtde_receive`` (``RTDEReceiveInterface =
    receive``), for an adapter built with ``rtde_module=name``."""

    def install(name: str, control: type, receive: type) -> None:
        ctrl = types.ModuleType(f"{name}.rtde_control")
        recv = types.ModuleType(f"{name}.rtde_receive")
        ctrl.RTDEControlInterface = control  # type: ignore[attr-defined]
        recv.RTDEReceiveInterface = receive  # type: ignore[attr-defined]
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
        monkeypatch.setitem(sys.modules, f"{name}.rtde_control", ctrl)
        monkeypatch.setitem(sys.modules, f"{name}.rtde_receive", recv)

    return install
