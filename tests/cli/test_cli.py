"""The command line: JSON on stdout only, errors as one line with exit status 2."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hrcsafe.report.output
import hrcsafe.sim.campaign
import hrcsafe.sim.compare
import hrcsafe.sim.loop
from hrcsafe.cli import MAX_RUNS, MAX_WORKERS, SEED_LIMIT, main
from hrcsafe.sim.loop import RunResult
from hrcsafe.sim.metrics import SUMMARY_KEYS
from hrcsafe.sim.scenario import load_scenario

SHORT = """
name = "short"
duration_s = 0.5
[robot]
name = "ur5"
q_seed = [0.0, -1.8, 1.8, -1.57, -1.57, 0.0]
[path]
waypoints = [[0.4, -0.1, 0.3], [0.4, 0.1, 0.3]]
speed = 0.3
[human]
kind = "scripted"
pelvis_xyz = [1.05, 0.0, 0.2]
target_xyz = [0.7, 0.0, 0.4]
start_s = 0.1
peak_speed = 1.0
"""


def test_run_json_prints_one_object_with_all_keys(tmp_path, capsys) -> None:
    f = tmp_path / "short.toml"
    f.write_text(SHORT)
    out = tmp_path / "out"
    assert main(["run", str(f), "--json", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert set(SUMMARY_KEYS) <= set(summary)
    assert summary["scenario"] == "short"
    for name in ("summary.json", "cbf_distances.png", "cbf_end_effector.png", "cbf_run.npz"):
        assert (out / name).is_file()


def test_scenarios_lists_the_demo(capsys) -> None:
    assert main(["scenarios", "--json"]) == 0
    assert "demo" in json.loads(capsys.readouterr().out)


def test_errors_are_one_line_with_status_2(tmp_path, capsys) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(SHORT.replace("speed = 0.3", "speed = -0.3"))
    assert main(["run", str(f), "--json"]) == 2
    err = capsys.readouterr()
    assert err.out == ""
    assert "path.speed" in err.err and len(err.err.strip().splitlines()) == 1
    assert main(["run", "no-such-scenario"]) == 2


def test_bad_flag_is_rejected() -> None:
    with pytest.raises(SystemExit):
        main(["demo", "--controller", "magic"])


def test_validate_tracking_quick_json(tmp_path, capsys) -> None:
    assert main(["validate-tracking", "--quick", "--json", "--out", str(tmp_path)]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in (
        "wrist_velocity",
        "wrist_acceleration",
        "elbow_angular_velocity",
        "elbow_angular_acceleration",
    ):
        assert {"rmse", "lag_s", "savgol_rmse"} <= set(d["validation"][key])
    assert d["validation"]["position_rmse_raw_m"] > 0
    assert (tmp_path / "tracking.json").is_file()
    assert any(p.suffix == ".png" for p in tmp_path.iterdir())


def test_validate_tracking_takes_process_settings(capsys) -> None:
    """``--set tracking.process.lkf.KEY=VALUE`` changes the filters it validates (and the JSON
    says which); another key, or a bad value, is a one-line error naming the key."""
    argv = [
        "validate-tracking",
        "--quick",
        "--json",
        "--set",
        "tracking.process.lkf.model=white_jerk",
    ]
    assert main([*argv, "--set", "tracking.process.lkf.noise_level_max=1000"]) == 0
    lkf = json.loads(capsys.readouterr().out)["process"]["lkf"]
    assert lkf["model"] == "white_jerk" and lkf["noise_level_max"] == 1000.0
    assert main(["validate-tracking", "--quick", "--set", "tracking.mode=cameras"]) == 2
    assert "tracking.process.lkf.KEY" in capsys.readouterr().err
    assert main(["validate-tracking", "--set", "tracking.process.lkf.noise_level_max=0.5"]) == 2
    assert "'tracking.process.lkf.noise_level_max' = 0.5" in capsys.readouterr().err


def test_compare_json_shape(tmp_path, capsys) -> None:
    f = tmp_path / "short.toml"
    f.write_text(SHORT)
    assert main(["compare", str(f), "--controllers", "cbf,ssm", "--json", "--quiet"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["scenario"] == "short" and set(d["controllers"]) == {"cbf", "ssm"}
    assert set(SUMMARY_KEYS) <= set(d["controllers"]["ssm"])


# --- no traceback from any command on any input --------------------------------------------


@pytest.fixture(scope="module")
def tiny() -> RunResult:
    """A real, short run (the built-in demo cut to 0.3 s), returned by the stubs below."""
    return hrcsafe.sim.loop.simulate(load_scenario("demo").with_changes(duration_s=0.3))


@pytest.fixture
def tiny_file(tmp_path: Path) -> Path:
    f = tmp_path / "tiny.toml"
    f.write_text(load_scenario("demo").with_changes(duration_s=0.3).to_toml())
    return f


@pytest.fixture
def stub_simulate(monkeypatch: pytest.MonkeyPatch, tiny: RunResult) -> None:
    """``simulate`` returns the tiny run (with the controller asked for) without running."""

    def simulate(scenario: Any, controller: str = "cbf", *args: Any, **kwargs: Any) -> RunResult:
        return dataclasses.replace(tiny, summary={**tiny.summary, "controller": controller})

    monkeypatch.setattr(hrcsafe.sim.loop, "simulate", simulate)
    monkeypatch.setattr(hrcsafe.sim.compare, "simulate", simulate)


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _blocked(tmp_path: Path) -> Path:
    """A regular file: no folder can be made under it."""
    f = tmp_path / "a-file"
    f.write_text("")
    return f


def _usage_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """argparse's refusal: exit status 2, its last stderr line."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err.strip().splitlines()[-1]


def test_run_unwritable_out_still_prints_the_summary(
    tmp_path: Path, tiny_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The real run finishes; only --out fails: JSON on stdout, one line on stderr, status 2."""
    out = _blocked(tmp_path) / "out"
    assert main(["run", str(tiny_file), "--json", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert set(SUMMARY_KEYS) <= set(summary) and summary["duration_s"] == 0.3
    assert _one_line(captured.err) == f"hrcsafe: error: cannot write {out}: Not a directory"


@pytest.mark.parametrize("case", ["under_a_file", "a_file", "report_is_a_folder", "proc"])
@pytest.mark.usefixtures("stub_simulate")
def test_run_unwritable_out_kinds(
    tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Failing at the first mkdir or at the last file: the table is printed, then the error."""
    if case == "under_a_file":
        out, bad = _blocked(tmp_path) / "x" / "y", None
    elif case == "a_file":
        out = bad = _blocked(tmp_path)
    elif case == "report_is_a_folder":
        out = tmp_path / "out"
        bad = out / "report.html"
        bad.mkdir(parents=True)
    else:
        if not Path("/proc/self").is_dir():
            pytest.skip("no /proc")
        out, bad = Path("/proc/hrcsafe-no-such-dir"), None
    assert main(["run", "demo", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert "hrcsafe run: demo" in captured.out and "min_separation_m" in captured.out
    line = _one_line(captured.err)
    assert line.startswith("hrcsafe: error: cannot write ")
    if bad is not None:
        assert line.startswith(f"hrcsafe: error: cannot write {bad}: ")
    if case == "report_is_a_folder":
        assert (out / "summary.json").is_file() and (out / "cbf_run.npz").is_file()


@pytest.mark.usefixtures("stub_simulate")
def test_compare_unwritable_out_still_prints_the_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = _blocked(tmp_path) / "out"
    argv = ["compare", "demo", "--controllers", "cbf,ssm", "--quiet", "--out", str(out)]
    assert main([*argv, "--json"]) == 2
    captured = capsys.readouterr()
    assert set(json.loads(captured.out)["controllers"]) == {"cbf", "ssm"}
    assert _one_line(captured.err) == f"hrcsafe: error: cannot write {out}: Not a directory"
    # and the table
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "hrcsafe compare: demo" in captured.out
    assert _one_line(captured.err).startswith("hrcsafe: error: cannot write ")


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--seed", "-1"),
        ("--seed", str(SEED_LIMIT)),
        ("--seed", "nan"),
        ("--runs", "0"),
        ("--runs", str(MAX_RUNS + 1)),
        ("--runs", "2.5"),
        ("--workers", "0"),
        ("--workers", str(MAX_WORKERS + 1)),
        ("--workers", "two"),
    ],
)
def test_campaign_numbers_are_checked_where_they_enter(
    option: str, value: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(hrcsafe.sim.campaign, "run_campaign", _must_not_run)
    line = _usage_error(capsys, ["campaign", "demo", option, value])
    assert line.startswith(f"hrcsafe campaign: error: argument {option}: {value!r} is invalid")
    assert "expected an integer from" in line


def test_validate_tracking_seed_is_checked(capsys: pytest.CaptureFixture[str]) -> None:
    line = _usage_error(capsys, ["validate-tracking", "--seed", "-1"])
    assert line.startswith("hrcsafe validate-tracking: error: argument --seed: '-1' is invalid")


def test_validate_tracking_checks_out_before_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The experiments write their figures as they go: --out is checked before they start."""
    import hrcsafe.experiments.tracking_validation as tv

    monkeypatch.setattr(tv, "tracking_experiments", _must_not_run)
    out = _blocked(tmp_path)
    assert main(["validate-tracking", "--quick", "--json", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert _one_line(captured.err) == (
        f"hrcsafe: error: cannot write {out}: a file of that name exists (a folder is needed)"
    )


def _must_not_run(*args: Any, **kwargs: Any) -> Any:
    raise AssertionError("the campaign ran")


@pytest.mark.parametrize(
    ("argv", "key"),
    [
        (["--address", "tcp://127.0.0.1:8786"], "address"),
        (["--backend", "dask"], "address"),
    ],
)
def test_campaign_address_goes_with_dask(
    argv: list[str], key: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(hrcsafe.sim.campaign, "run_campaign", _must_not_run)
    assert main(["campaign", "demo", "--quiet", *argv]) == 2
    assert _one_line(capsys.readouterr().err).startswith(f"hrcsafe: error: setting {key!r}")


def test_campaign_checks_out_before_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The campaign writes its failing variants as it goes: --out is checked before any run."""
    monkeypatch.setattr(hrcsafe.sim.campaign, "run_campaign", _must_not_run)
    out = _blocked(tmp_path) / "out"
    assert main(["campaign", "demo", "--runs", "1", "--quiet", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert _one_line(captured.err) == f"hrcsafe: error: cannot write {out}: Not a directory"


def test_campaign_result_survives_an_unwritable_campaign_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    result = {"scenario": "demo", "runs": 1, "seed": 3, "controllers": {}}
    monkeypatch.setattr(hrcsafe.sim.campaign, "run_campaign", lambda *a, **k: dict(result))
    out = tmp_path / "out"
    (out / "campaign.json").mkdir(parents=True)
    argv = ["campaign", "demo", "--runs", "1", "--seed", "3", "--quiet", "--json"]
    assert main([*argv, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert json.loads(captured.out) == result
    line = _one_line(captured.err)
    assert line.startswith(f"hrcsafe: error: cannot write {out / 'campaign.json'}: ")


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("binary.toml", bytes(range(256))),
        ("latin1.toml", 'name = "café"\nduration_s = 0.3\n'.encode("latin-1")),
        ("missing.toml", None),
    ],
)
def test_unreadable_scenario_files_are_one_line(
    tmp_path: Path, name: str, content: bytes | None, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / name
    if content is not None:
        f.write_bytes(content)
    for command in ("run", "compare", "campaign"):
        assert main([command, str(f), "--json", "--quiet"]) == 2
        captured = capsys.readouterr()
        assert captured.out == ""
        line = _one_line(captured.err)
        assert line.startswith("hrcsafe: error: setting 'scenario'") and str(f) in line
        assert ("UTF-8" in line) == (content is not None)


def test_internal_error_is_one_line_and_the_traceback_needs_v(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def broken(*args: Any, **kwargs: Any) -> RunResult:
        raise RuntimeError("the simulator broke\non two lines")

    monkeypatch.setattr(hrcsafe.sim.loop, "simulate", broken)
    code = main(["run", "demo", "--json"])
    assert code not in (0, 2)
    captured = capsys.readouterr()
    assert captured.out == ""
    assert _one_line(captured.err) == (
        "hrcsafe: internal error: RuntimeError: the simulator broke on two lines "
        "(please report; run with -v for the traceback)"
    )
    for argv in (["-v", "run", "demo"], ["run", "demo", "-v"]):
        assert main(argv) == code
        err = capsys.readouterr().err
        assert "Traceback" in err and "RuntimeError: the simulator broke" in err
        assert err.strip().splitlines()[-1].startswith("hrcsafe: internal error: RuntimeError")


def test_interrupt_is_status_130_and_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def interrupted(*args: Any, **kwargs: Any) -> RunResult:
        raise KeyboardInterrupt

    monkeypatch.setattr(hrcsafe.sim.loop, "simulate", interrupted)
    assert main(["demo"]) == 130
    assert _one_line(capsys.readouterr().err) == "hrcsafe: interrupted"


def test_other_file_errors_are_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """An ``OSError`` outside --out (a recording, say) names its file; no traceback."""

    def unreadable(*args: Any, **kwargs: Any) -> RunResult:
        raise PermissionError(13, "Permission denied", "/data/take.csv")

    monkeypatch.setattr(hrcsafe.sim.loop, "simulate", unreadable)
    assert main(["demo", "--json"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line == "hrcsafe: error: cannot access /data/take.csv: Permission denied"


def _cli(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hrcsafe.cli", *argv],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "COLUMNS": "100"},
    )


@pytest.mark.slow
def test_exit_statuses_of_the_real_command(tmp_path: Path) -> None:
    f = tmp_path / "binary.toml"
    f.write_bytes(b"\x00\xff\xfe")
    proc = _cli("run", str(f), "--json")
    assert proc.returncode == 2 and proc.stdout == ""
    assert _one_line(proc.stderr).startswith("hrcsafe: error: setting 'scenario'")
    proc = _cli("campaign", "demo", "--seed", "-1")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "argument --seed: '-1' is invalid" in proc.stderr


_OPTIONS = ["--controller", "--preset", "--perception", "--out", "--json", "--quiet", "-v"]
_WORDS = ["cbf", "ssm", "zones", "none", "default", "paper", "ground_truth", "cameras"]
_VALUES = st.one_of(
    st.sampled_from(_WORDS),
    st.integers(-(10**20), 10**20).map(str),
    st.floats().map(str),
    st.sampled_from(["nan", "-nan", "inf", "-inf", "-1", "-0.5", "1e309", "-", "--", "", " "]),
    st.text(max_size=8),
)
_ITEMS = st.one_of(
    st.tuples(st.sampled_from(_OPTIONS), _VALUES).map(list),
    st.sampled_from(_OPTIONS).map(lambda o: [o]),
    _VALUES.map(lambda v: [v]),
)


@pytest.mark.usefixtures("stub_simulate")
@settings(
    max_examples=50,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(items=st.lists(_ITEMS, max_size=6))
def test_random_arguments_never_give_a_traceback(
    items: list[list[str]],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
) -> None:
    """``hrcsafe run demo ...`` with random options: exit status 0 or 2, never a traceback."""

    def unwritable(out: Path, *args: Any, **kwargs: Any) -> dict[str, Any]:
        raise PermissionError(13, "Permission denied", str(out))

    monkeypatch.setattr(hrcsafe.report.output, "write_run", unwritable)
    monkeypatch.chdir(tmp_path)  # whatever an abbreviated --out names stays in here
    argv = ["run", "demo", *(word for item in items for word in item)]
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    captured = capsys.readouterr()
    assert code in (0, 2), (argv, captured.err)
    assert "Traceback" not in captured.err, argv
    if code == 2 and not captured.err.startswith("usage:"):
        _one_line(captured.err)


def test_set_changes_a_scenario_setting_and_names_a_bad_key(
    tmp_path: Path, tiny_file: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    seen: list[Any] = []

    def simulate(scenario: Any, controller: str = "cbf", *args: Any, **kwargs: Any) -> Any:
        seen.append(scenario)
        raise KeyboardInterrupt  # stop after the scenario reached the simulator

    monkeypatch.setattr(hrcsafe.sim.loop, "simulate", simulate)
    argv = ["run", str(tiny_file), "--quiet", "--set", "controller.braking_check=false"]
    main([*argv, "--set", "tracking.mode=cameras", "--set", "duration_s=0.25"])
    capsys.readouterr()
    sc = seen[-1]
    assert sc.controller["braking_check"] is False
    assert sc.tracking.mode == "cameras" and sc.duration_s == 0.25
    # a bad key or value is the scenario's one-line error, naming the key
    assert main(["run", str(tiny_file), "--quiet", "--set", "controller.nokey=1"]) == 2
    assert "controller.nokey" in _one_line(capsys.readouterr().err)
    assert main(["run", str(tiny_file), "--quiet", "--set", "controller.alpha=-1"]) == 2
    assert "controller.alpha" in _one_line(capsys.readouterr().err)
    assert "TABLE.KEY=VALUE" in _usage_error(capsys, ["run", "demo", "--set", "controller"])


def test_the_demo_runs_the_cameras_and_writes_its_report_by_default(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch, stub_simulate
) -> None:
    """``hrcsafe demo``: the paper's whole system (cameras) unless told otherwise, the report
    in ./hrcsafe-demo, and its path printed at the end."""
    asked: list[Any] = []
    real = hrcsafe.sim.loop.simulate

    def simulate(scenario: Any, controller: str = "cbf", *args: Any, **kwargs: Any) -> Any:
        asked.append(kwargs.get("perception"))
        return real(scenario, controller, *args, **kwargs)

    monkeypatch.setattr(hrcsafe.sim.loop, "simulate", simulate)
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--quiet"]) == 0
    out = capsys.readouterr().out
    report = (tmp_path / "hrcsafe-demo" / "report.html").resolve()
    assert report.is_file()
    assert out.strip().splitlines()[-1] == f"report: {report}"
    assert asked == ["cameras"]
    # with --json the path goes to stderr and stdout stays one JSON object
    assert main(["demo", "--quiet", "--json", "--perception", "ground_truth"]) == 0
    captured = capsys.readouterr()
    json.loads(captured.out)
    assert f"report: {report}" in captured.err and asked[-1] == "ground_truth"
