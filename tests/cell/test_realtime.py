"""Real-time scheduling of the live loop (``hrcsafe.cell.realtime``) and its ``[realtime]``
configuration: what is refused is reported, never raised, and never silently ignored."""

from __future__ import annotations

import os

import pytest

from hrcsafe.cell.config import LiveRealtime
from hrcsafe.cell.realtime import RealtimeResult, apply_realtime, normal_scheduling
from hrcsafe.config import from_table
from hrcsafe.errors import ConfigError


def test_nothing_asked_changes_nothing() -> None:
    before = os.sched_getscheduler(0), os.sched_getaffinity(0)
    res = apply_realtime(0)
    assert res == RealtimeResult("other", 0, tuple(sorted(before[1])), ())
    assert (os.sched_getscheduler(0), os.sched_getaffinity(0)) == before


def test_a_refused_policy_is_reported_and_the_thread_keeps_normal_scheduling(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def refuse(*_: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(os, "sched_setaffinity", refuse)
    res = apply_realtime(80, (0,))
    assert res.policy == "other" and res.priority == 0
    assert len(res.problems) == 2
    assert "CPU affinity [0] refused" in res.problems[0]
    assert "SCHED_FIFO priority 80 refused" in res.problems[1]
    assert "CAP_SYS_NICE" in res.problems[1] and "priority = 0" in res.problems[1]
    assert res.as_dict()["problems"] == list(res.problems)


def test_a_granted_policy_is_the_threads_until_given_back() -> None:
    res = apply_realtime(10)
    try:
        if res.problems:  # an unprivileged machine: reported, nothing changed
            assert res.policy == "other" and os.sched_getscheduler(0) == os.SCHED_OTHER
        else:
            assert res.policy == "fifo" and res.priority == 10
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
            assert os.sched_getparam(0).sched_priority == 10
    finally:
        normal_scheduling()
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


@pytest.mark.parametrize("priority", [-1, 100, 1.5, True])
def test_a_priority_outside_the_range_is_a_programming_error(priority: object) -> None:
    with pytest.raises(ValueError, match=r"\[0, 99\]"):
        apply_realtime(priority)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"priority": 100}, "realtime.priority"),
        ({"priority": 2.5}, "realtime.priority"),
        ({"cpus": [-1]}, "realtime.cpus[0]"),
        ({"cpus": "0"}, "realtime.cpus"),
        ({"policy": "fifo"}, "realtime.policy"),
    ],
)
def test_a_bad_realtime_table_names_its_key(table: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError) as err:
        from_table(LiveRealtime, table, "realtime")
    assert err.value.key == key
    assert from_table(LiveRealtime, {"priority": 80, "cpus": [1]}) == LiveRealtime(80, (1,))
