"""The ``hrcsafe`` command line: a thin layer over the library.

The contract of every command:

* ``--json`` prints exactly one JSON object on stdout and nothing else there; progress and logs
  go to stderr.
* Errors of the package (:class:`~hrcsafe.errors.HrcsafeError`) and files that cannot be read or
  written (``OSError``, ``UnicodeError``) are reported as one line on stderr,
  ``hrcsafe: error: ...`` (``cannot write <path>: <reason>`` for the files of ``--out``), with
  exit status 2.
* Bad arguments are refused where they enter: the numeric ones by their argparse ``type``
  (ranges :data:`MAX_RUNS`, :data:`MAX_WORKERS`, :data:`SEED_LIMIT`), with argparse's usage
  error and exit status 2; combinations (``--address`` without ``--backend dask``) after parsing,
  as a :class:`~hrcsafe.errors.ConfigError`.
* Outputs: a command computes, then writes its files under ``--out``, then prints its summary
  (the JSON object or the table).  When writing fails the summary is printed all the same, the
  error follows as one line on stderr and the exit status is 2: a finished run is never lost to
  an unwritable ``--out``, and when the summary appears the files it describes are complete.
  ``campaign`` and ``validate-tracking`` write some files while they compute (the failing
  variants, the figures), so they check first that ``--out`` can be written, before any work.
* A bug (any other exception) gives exit status 1 and the line ``hrcsafe: internal error: <type>:
  <message> (please report; run with -v for the traceback)``; ``-v`` adds the traceback.
  Ctrl-C gives exit status 130 and the line ``hrcsafe: interrupted``.
"""

from __future__ import annotations

import argparse
import copy
import json
import logging
import math
import os
import sys
import tempfile
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hrcsafe.errors import ConfigError, HrcsafeError, OutputError

#: Largest ``campaign --runs``.
MAX_RUNS = 100_000
#: Largest ``campaign --workers``.
MAX_WORKERS = 256
#: Seeds are integers in ``[0, SEED_LIMIT)``.
SEED_LIMIT = 2**32

#: Exit statuses.
EXIT_OK, EXIT_BUG, EXIT_ERROR, EXIT_INTERRUPTED = 0, 1, 2, 130

_log = logging.getLogger("hrcsafe.cli")


def _error_path(exc: BaseException) -> str | None:
    """The file named by an ``OSError`` (``None`` when it names none)."""
    name = getattr(exc, "filename", None)
    if isinstance(name, (str, bytes, os.PathLike)):
        return os.fsdecode(name)
    return None


def _error_reason(exc: BaseException) -> str:
    """What went wrong, without the file name (the messages name it first)."""
    path = _error_path(exc)
    if isinstance(exc, FileExistsError) and path and os.path.lexists(path):
        if not os.path.isdir(path):
            return "a file of that name exists (a folder is needed)"
    strerror = getattr(exc, "strerror", None)
    return _one_line(strerror if isinstance(strerror, str) and strerror else str(exc))


def _output_error(exc: OSError | UnicodeError, out: Path) -> OutputError:
    """The error for ``exc`` raised while writing under ``out``."""
    return OutputError(_error_path(exc) or str(out), _error_reason(exc))


def _one_line(text: object) -> str:
    """``text`` on one line (messages of other libraries may span several)."""
    return " ".join(line.strip() for line in str(text).splitlines() if line.strip())


def _is_under(path: str, folder: str | None) -> bool:
    if not folder:
        return False
    try:
        return Path(os.path.abspath(path)).is_relative_to(os.path.abspath(folder))
    except ValueError:
        return False


def _file_error_message(exc: OSError | UnicodeError, out: str | None) -> str:
    """One line for an ``OSError`` or ``UnicodeError`` that escaped a command."""
    path = _error_path(exc)
    reason = _error_reason(exc)
    if path is not None:
        verb = "write" if _is_under(path, out) else "access"
        return f"cannot {verb} {path}: {reason}"
    if isinstance(exc, UnicodeError):
        return f"text cannot be encoded or decoded: {reason}"
    if isinstance(exc, BrokenPipeError):
        return f"cannot write stdout: {reason} (its reader has gone)"
    return reason


def _check_writable(out: Path) -> None:
    """Create ``out`` and check that a file can be written in it (before a long computation
    that writes there)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        # the probe file's own name would only confuse: name the folder
        path = str(out) if isinstance(exc, PermissionError) else _error_path(exc) or str(out)
        raise OutputError(path, _error_reason(exc)) from exc


def _finish(out: str | None, write: Callable[[Path], None], show: Callable[[], None]) -> int:
    """Write a finished command's files under ``out`` (when given), then show its summary.

    A failure while writing is held until the summary has been shown, then raised for
    :func:`main` to report (an ``OSError`` or ``UnicodeError`` as :class:`OutputError`).
    """
    failure: Exception | None = None
    if out:
        try:
            write(Path(out))
        except (OSError, UnicodeError) as exc:
            failure = _output_error(exc, Path(out))
            failure.__cause__ = exc
        except Exception as exc:
            failure = exc
    show()
    if failure is not None:
        raise failure
    return EXIT_OK


def _in_range(convert: Callable[[str], Any], lo: Any, hi: Any, what: str) -> Callable[[str], Any]:
    """An argparse ``type``: ``convert(text)`` within ``[lo, hi]`` (NaN and junk refused)."""
    expected = f"{what} from {lo:g} to {hi:g}"

    def parse(text: str) -> Any:
        try:
            value = convert(text)
        except ValueError:
            value = None
        if value is None or not lo <= value <= hi:  # NaN fails the comparison
            raise argparse.ArgumentTypeError(f"{text!r} is invalid: expected {expected}")
        return value

    return parse


def _int_in(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer in ``[lo, hi]``."""
    return _in_range(int, lo, hi, "an integer")


def _float_in(lo: float, hi: float) -> Callable[[str], float]:
    """An argparse ``type``: a finite number in ``[lo, hi]``."""
    return _in_range(float, lo, hi, "a number")


def _setting(text: str) -> tuple[str, Any]:
    """An argparse ``type``: ``TABLE.KEY=VALUE`` (the value in TOML: ``false``, ``0.2``,
    ``"cameras"``, ``[1, 2]``; a bare word is a string)."""
    import tomllib

    key, sep, value = text.partition("=")
    parts = key.strip().split(".")
    if not sep or not all(p.strip() for p in parts) or len(parts) > 5:
        raise argparse.ArgumentTypeError(
            f"{text!r} is invalid: expected TABLE.KEY=VALUE (for instance "
            "controller.braking_check=false or tracking.mode=cameras)"
        )
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return key.strip(), parsed


def _with_settings(scenario: Any, settings: list[tuple[str, Any]] | None) -> Any:
    """``scenario`` with the ``--set`` values in place, parsed and checked again (an unknown
    key or a bad value is the scenario's ``ConfigError``, naming the key)."""
    if not settings:
        return scenario
    from hrcsafe.sim.scenario import parse_data

    raw = copy.deepcopy(scenario.raw)
    for key, value in settings:
        *tables, name = key.split(".")
        node = raw
        for t in tables:
            child = node.setdefault(t, {})
            if not isinstance(child, dict):
                raise ConfigError(key, value, f"a key of a table ({t!r} is not a table)")
            node = child
        node[name] = value
    return parse_data(raw, f"{scenario.source} with --set")


def _out_dir(text: str) -> str:
    """An argparse ``type``: a non-empty folder path."""
    if not text.strip() or "\0" in text:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: expected a folder path")
    return text


def _address(text: str) -> str:
    """An argparse ``type``: a Dask scheduler address (non-empty, no spaces)."""
    if not text or any(c.isspace() for c in text) or "\0" in text:
        raise argparse.ArgumentTypeError(
            f"{text!r} is invalid: expected a Dask scheduler address (tcp://host:port)"
        )
    return text


def _progress_factory(enabled: bool, label: str) -> Any:
    """A ``progress(t, duration)`` callback drawing a rich progress bar on stderr."""
    if not enabled:
        return None, None
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(
        TextColumn(f"[bold]{label}"),
        BarColumn(),
        TextColumn("{task.fields[sim]:.1f}/{task.total:.1f} s simulated"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    )
    task: list[Any] = []

    def cb(t: float, duration: float) -> None:
        if not task:
            prog.start()
            task.append(prog.add_task(label, total=duration, sim=0.0))
        prog.update(task[0], completed=t, sim=t)
        if t >= duration:
            prog.stop()

    return cb, prog


def _run(args: argparse.Namespace, scenario_name: str) -> int:
    from hrcsafe.sim.loop import simulate
    from hrcsafe.sim.scenario import load_scenario

    scenario = _with_settings(load_scenario(scenario_name), args.set)
    cb, prog = _progress_factory(not args.quiet and sys.stderr.isatty(), scenario.name)
    log = _mcap_log(args.log, scenario, args)
    try:
        result = simulate(
            scenario,
            args.controller,
            args.preset,
            perception=args.perception,
            progress=cb,
            observers=() if log is None else (log,),
        )
    finally:
        if prog is not None:
            prog.stop()
        if log is not None:
            log.close()

    written: list[Path] = []

    def write(out: Path) -> None:
        from hrcsafe.report.output import write_run

        files = write_run(out, scenario, result)
        _write_report(out, scenario, {result.summary["controller"]: result}, [files])
        written.append(out / "report.html")

    def show() -> None:
        if args.json:
            print(json.dumps(result.summary, sort_keys=False))
        else:
            _print_summary(result.summary)
        if written:
            # the way to the figures and the 3-D replay (stderr: stdout stays one JSON object)
            print(f"report: {written[0].resolve()}", file=sys.stderr if args.json else sys.stdout)

    return _finish(args.out, write, show)


def _mcap_log(path: str | None, scenario: Any, args: argparse.Namespace) -> Any:
    """The ``--log`` MCAP observer of a run (``None`` without ``--log``)."""
    if not path:
        return None
    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.io.mcap_log import McapLog
    from hrcsafe.io.mcap_replay import run_metadata
    from hrcsafe.robot.model import RobotModel
    from hrcsafe.settings import controller_settings

    robot = RobotModel.load(scenario.robot.name, scenario.robot.capsule_file or None)
    cset = controller_settings(args.preset, scenario.controller)
    meta = run_metadata(scenario, args.controller, args.preset, cset)
    return McapLog(path, robot, default_skeleton(), metadata=meta)


def _replay(args: argparse.Namespace) -> int:
    from hrcsafe.io.mcap_replay import replay

    overrides: dict[str, Any] = {}
    for key, value in args.set or []:
        table, _, name = key.partition(".")
        if table != "controller" or not name or "." in name:
            raise ConfigError(key, value, "a controller setting (controller.KEY=VALUE)")
        overrides[name] = value
    res = replay(args.log, args.controller, overrides or None, args.perception)
    out = res._asdict()
    if args.json:
        print(json.dumps(out))
    else:
        how = (
            f"the estimator on the logged frames ({res.estimator_updates} updates; human "
            f"state: largest difference {res.human_max_abs_diff:.3g} m, "
            f"{res.human_mismatches} cycles differ)"
            if res.perception == "estimator"
            else "the logged human state"
        )
        print(
            f"replayed {res.cycles} cycles of {args.log} through {how} and {res.controller} "
            f"({res.skipped} without a joint state skipped): largest difference "
            f"{res.max_abs_diff:.3g} rad/s^2, {res.mode_mismatches} cycles in another mode"
        )
    return EXIT_OK


def _live(args: argparse.Namespace) -> int:
    from hrcsafe.cell.config import load_live_config
    from hrcsafe.cell.live import run_live

    config = load_live_config(args.config)
    status = None if args.quiet else sys.stderr
    summary = run_live(
        config, duration_s=args.duration, shadow=args.shadow, log_path=args.log, status=status
    )
    if args.json:
        print(json.dumps(summary))
    else:
        _print_summary(summary)
    return EXIT_OK


def _calibrate(args: argparse.Namespace) -> int:
    from hrcsafe.cell.calibrate import calibration_summary, output_path, run_calibrate
    from hrcsafe.cell.config import load_live_config
    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.io.calibration_file import write_calibration

    config = load_live_config(args.config)
    path = output_path(config, args.out)
    _check_writable(Path(path).parent)  # before the person stands still for nothing
    status = None if args.quiet else sys.stderr
    result = run_calibrate(config, standing_s=args.standing_s, status=status)
    skeleton = default_skeleton()
    summary = calibration_summary(result, path, skeleton)

    def write(out: Path) -> None:
        write_calibration(out, result.calibration, skeleton)

    def show() -> None:
        if args.json:
            print(json.dumps(summary))
        else:
            _print_calibration(summary)

    return _finish(path, write, show)


def _print_calibration(summary: dict[str, Any]) -> None:
    """The text form of ``hrcsafe calibrate``: each camera's pose, the secondary cameras'
    eq. 18 residuals, the bone lengths."""
    print(
        f"calibration of {', '.join(summary['cameras'])} from {summary['standing_s']:g} s of "
        f"the person standing still (marker: {summary['marker']}, main camera "
        f"{summary['main']}) -> {summary['file']}"
    )
    for cid, cam in summary["cameras"].items():
        xyz = ", ".join(f"{x:.3f}" for x in cam["translation_m"])
        rpy = ", ".join(f"{a:.1f}" for a in cam["rpy_deg"])
        print(
            f"  camera {cid}: {summary['frames'][cid]} frames, at [{xyz}] m, "
            f"rpy [{rpy}] deg in the robot base frame"
        )
    for cid, r in summary["secondary"].items():
        print(
            f"  eq. 18 {cid} -> {summary['main']}: rms residual {r['rms_residual_m'] * 1e3:.1f} "
            f"mm, max {r['max_residual_m'] * 1e3:.1f} mm over {r['n_points']} joint pairs"
        )
    bones = ", ".join(
        f"{name} {'-' if v is None else f'{v:.3f}'}"
        for name, v in summary["bone_lengths_m"].items()
    )
    print(f"  bone lengths [m] (the bone ending at each joint): {bones}")


def _publish_skeleton(args: argparse.Namespace) -> int:
    from hrcsafe.cell.publisher import run_publisher

    def ready() -> None:
        if args.wait_epoch:
            print("ready", flush=True)
        elif not args.quiet:
            _say(f"hrcsafe publish-skeleton: publishing {args.source}")

    def read_epoch() -> float:
        line = sys.stdin.readline().split()
        try:
            if len(line) != 2 or line[0] != "epoch":
                raise ValueError(line)
            epoch = float(line[1])
            if not math.isfinite(epoch):
                raise ValueError(line)
        except ValueError:
            raise ConfigError(
                "publish-skeleton.stdin", " ".join(line), "a line 'epoch <system time in s>'"
            ) from None
        return epoch

    topics: dict[str, str] = {}
    for item in args.topic or ():
        cid, sep, topic = item.partition("=")
        if not (sep and cid and topic) or cid in topics:
            raise ConfigError(
                "publish-skeleton.topic", item, "CAMERA=TOPIC, once per camera, both non-empty"
            )
        topics[cid] = topic
    stats = run_publisher(
        args.source,
        args.camera or (),
        connect=args.connect or (),
        listen=args.listen or (),
        topic_prefix=args.topic_prefix,
        topics=topics,
        domain_id=args.domain_id,
        epoch=args.epoch,
        read_epoch=read_epoch if args.wait_epoch else None,
        ready=ready,
    )
    if args.json:
        print(json.dumps(stats.as_dict()))
    elif not args.quiet:
        _say(f"hrcsafe publish-skeleton: {stats.as_dict()}")
    return EXIT_OK


def _print_summary(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"hrcsafe run: {summary['scenario']} ({summary['controller']}, "
        f"preset {summary['preset']})"
    )
    table.add_column("key")
    table.add_column("value", justify="right")
    for k, v in summary.items():
        if isinstance(v, float):
            v = f"{v:.4g}"
        elif isinstance(v, dict):
            v = ", ".join(
                f"{a}={b:.4g}" if isinstance(b, float) else f"{a}={b}" for a, b in v.items()
            )
        table.add_row(k, str(v))
    Console().print(table)


def _compare(args: argparse.Namespace) -> int:
    from hrcsafe.sim.compare import COMPARE_KEYS, compare, comparison_summary, parse_controllers
    from hrcsafe.sim.scenario import load_scenario

    scenario = _with_settings(load_scenario(args.scenario), args.set)
    names = parse_controllers(args.controllers)
    cb, prog = _progress_factory(not args.quiet and sys.stderr.isatty(), scenario.name)
    try:
        runs = compare(
            scenario,
            names,
            args.preset,
            perception=args.perception,
            progress=None
            if cb is None
            else (lambda n, t, d: cb(t + names.index(n) * d, d * len(names))),
        )
    finally:
        if prog is not None:
            prog.stop()

    def write(out: Path) -> None:
        from hrcsafe.report.output import write_run

        written = [write_run(out, scenario, result, single=False) for result in runs.values()]
        (out / "comparison.json").write_text(
            json.dumps(comparison_summary(scenario, runs), indent=2)
        )
        _write_report(out, scenario, runs, written)

    def show() -> None:
        if args.json:
            print(json.dumps(comparison_summary(scenario, runs)))
            return
        rows = [(key, [runs[n].summary.get(key) for n in names]) for key in COMPARE_KEYS]
        _print_controller_table(
            f"hrcsafe compare: {scenario.name} (preset {args.preset})", names, rows
        )

    return _finish(args.out, write, show)


def _print_controller_table(
    title: str, names: list[str], rows: list[tuple[str, list[Any]]]
) -> None:
    """A terminal table with one column per controller."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    table.add_column("")
    for n in names:
        table.add_column(n, justify="right")
    for key, values in rows:
        table.add_row(key, *[f"{v:.3f}" if isinstance(v, float) else str(v) for v in values])
    Console().print(table)


def _write_report(
    out: Path, scenario: Any, runs: dict[str, Any], written: list[dict[str, Any]]
) -> None:
    """``report.html`` with every run of this command, embedding the PNGs already written."""
    from hrcsafe.report.html import write_report

    figures: dict[str, list[Path]] = {}
    for files in written:
        for key, path in files.items():
            if str(path).endswith(".png"):
                figures.setdefault(key.replace("_", " "), []).append(Path(path))
    write_report(out, scenario, runs, figures=figures)


def _campaign(args: argparse.Namespace) -> int:
    from hrcsafe.sim.campaign import run_campaign
    from hrcsafe.sim.compare import parse_controllers
    from hrcsafe.sim.faults import FAULTS
    from hrcsafe.sim.scenario import load_scenario

    _check_backend(args.backend, args.address)
    scenario = _with_settings(load_scenario(args.scenario), args.set)
    names = parse_controllers(args.controllers)
    out = Path(args.out) if args.out else None
    if out is not None:
        _check_writable(out)
    progress = None
    prog = None
    if not args.quiet:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        prog = Progress(
            TextColumn(f"[bold]campaign {scenario.name}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=Console(stderr=True),
        )
        total = args.runs * (len(FAULTS) if args.faults else 1)
        task = prog.add_task("runs", total=total)
        prog.start()

        def progress(done: int, total: int) -> None:
            prog.update(task, completed=done)

    try:
        result = run_campaign(
            scenario,
            args.runs,
            names,
            seed=args.seed,
            workers=args.workers,
            preset=args.preset,
            perception=args.perception,
            backend=args.backend,
            address=args.address,
            out_dir=out,
            progress=progress,
            faults=args.faults,
        )
    finally:
        if prog is not None:
            prog.stop()

    def write(out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "campaign.json").write_text(json.dumps(result, indent=2))
        if args.faults:
            from hrcsafe.report.figures import plot_fault_matrix

            plot_fault_matrix(result["faults"], out / "fault_matrix.png")

    def show() -> None:
        if args.json:
            print(json.dumps(result))
            return
        if args.faults:
            _print_fault_table(result, names, args)
            return
        keys = (
            "runs",
            "contact_runs",
            "robot_caused_contact_runs",
            "task_completion_rate",
            "task_completion_rate_person_left",
            "task_time_ratio_median",
            "task_delay_s_median",
            "stopped_s_total",
            "qp_failure_runs",
        )
        per = result["controllers"]
        rows = [(key, [per[n][key] for n in names]) for key in keys]
        rows += [
            (
                f"robot-caused contact runs, {b} m/s",
                [per[n]["by_human_speed_mps"][b]["robot_caused_contact_runs"] for n in names],
            )
            for b in per[names[0]]["by_human_speed_mps"]
        ]
        rows += [
            (f"min_separation_m {q}", [per[n]["min_separation_m"][q] for n in names])
            for q in ("min", "p01", "median")
        ]
        _print_controller_table(
            f"hrcsafe campaign: {scenario.name}, {args.runs} runs, seed {args.seed}", names, rows
        )

    return _finish(args.out, write, show)


def _print_fault_table(result: dict[str, Any], names: list[str], args: argparse.Namespace) -> None:
    """The fault matrix as a table: per fault and controller, contact runs (robot-caused) and
    the time to standstill."""
    rows = []
    for kind, per in result["faults"].items():
        cells = []
        for n in names:
            e = per[n]
            tts = e["time_to_stop_s"]
            stop = "-" if tts["max"] is None else f"{tts['median']:.2f}/{tts['max']:.2f}"
            cells.append(f"{e['contact_runs']} ({e['robot_caused_contact_runs']}) stop {stop}")
        rows.append((kind, cells))
    _print_controller_table(
        f"hrcsafe campaign --faults: {result['scenario']}, {args.runs} runs per fault, seed "
        f"{args.seed}; contact runs (robot-caused), time to standstill median/max [s]",
        names,
        rows,
    )


def _check_backend(backend: str, address: str | None) -> None:
    """``--address`` goes with ``--backend dask`` (and that needs an installed Dask)."""
    if backend != "dask":
        if address is not None:
            raise ConfigError("address", address, "no address unless --backend dask")
        return
    if address is None:
        raise ConfigError("address", address, "the scheduler address of a Dask cluster")
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        raise ConfigError(
            "backend", backend, "an installed Dask (pip install 'hrcsafe[dask]')"
        ) from None


def _validate_tracking(args: argparse.Namespace) -> int:
    from hrcsafe.experiments.tracking_validation import tracking_experiments

    out = Path(args.out) if args.out else None
    if out is not None:
        _check_writable(out)
    if not args.quiet and sys.stderr.isatty():
        print("hrcsafe: running the Section 7.1 tracking experiments ...", file=sys.stderr)
    process: dict[str, Any] = {}
    for key, value in args.set or []:
        parts = key.split(".")
        if (
            parts[:2] != ["tracking", "process"]
            or len(parts) != 4
            or parts[2]
            not in (
                "lkf",
                "ekf",
            )
        ):
            raise ConfigError(
                key, value, "a process setting (tracking.process.lkf.KEY or .ekf.KEY = VALUE)"
            )
        process.setdefault(parts[2], {})[parts[3]] = value
    result = tracking_experiments(
        out, seed=args.seed, quick=args.quick, preset=args.preset, process=process
    )

    def write(out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "tracking.json").write_text(json.dumps(result, indent=2))

    return _finish(args.out, write, lambda: _print_tracking(result, args.json))


def _print_tracking(result: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(result))
        return
    from rich.console import Console
    from rich.table import Table

    v = result["validation"]
    table = Table(title="Section 7.1.1: filter vs exact Puma 260 derivatives")
    for col in ("signal", "rmse", "lag [s]", "Savitzky-Golay rmse"):
        table.add_column(col, justify="right")
    signals = (
        "wrist_velocity",
        "wrist_acceleration",
        "elbow_angular_velocity",
        "elbow_angular_acceleration",
    )
    for key in signals:
        sig = v[key]
        table.add_row(
            f"{key} [{sig['unit']}]",
            f"{sig['rmse']:.4g}",
            f"{sig['lag_s']:.3f}",
            f"{sig['savgol_rmse']:.4g}",
        )
    Console().print(table)
    Console().print(
        f"wrist position rmse: raw {v['position_rmse_raw_m'] * 1e3:.2f} mm, filtered "
        f"{v['position_rmse_filtered_m'] * 1e3:.2f} mm"
    )
    occ = {k: x for k, x in result["occlusion"].items() if k not in ("figures", "settings")}
    Console().print_json(json.dumps(occ, default=str))


def _bench(args: argparse.Namespace) -> int:
    from hrcsafe.bench import format_table, run_bench

    cb = None
    if not args.quiet and sys.stderr.isatty():

        def cb(stage: str, fraction: float) -> None:
            print(f"[{fraction:4.0%}] {stage}", file=sys.stderr)

    result = run_bench(quick=args.quick, progress=cb)
    print(json.dumps(result) if args.json else format_table(result))
    return 0


def _scenarios(args: argparse.Namespace) -> int:
    from hrcsafe.sim.scenario import builtin_scenarios, load_scenario

    rows = [(n, load_scenario(n).description) for n in builtin_scenarios()]
    if args.json:
        print(json.dumps({n: d for n, d in rows}))
    else:
        for n, d in rows:
            print(f"{n:12s} {d}")
    return 0


def _add_verbose(p: argparse.ArgumentParser) -> None:
    """``-v`` after the command too (``hrcsafe run demo -v``)."""
    p.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=argparse.SUPPRESS,
        help="log to stderr (-vv: debug), and show the traceback of an internal error",
    )


#: Where ``hrcsafe demo`` writes its report unless ``--out`` says otherwise.
DEMO_OUT = "hrcsafe-demo"


def _add_run_options(p: argparse.ArgumentParser, demo: bool = False) -> None:
    p.add_argument(
        "--controller",
        default="cbf",
        choices=["cbf", "ssm", "zones", "none"],
        help="cbf: barrier functions; ssm: ISO/TS 15066 speed and separation monitoring; "
        "zones: green/yellow/red zones; none: the nominal controller alone",
    )
    p.add_argument(
        "--preset",
        default="default",
        choices=["default", "paper"],
        help="settings preset (paper: Table 1 exactly)",
    )
    p.add_argument(
        "--perception",
        default="cameras" if demo else None,
        choices=["ground_truth", "cameras"],
        help="human input: true capsules or the camera tracking chain "
        + (
            "(default: cameras, the paper's whole system: two simulated cameras, calibration, "
            "the filter bank and Skeleton Bones)"
            if demo
            else "(default: the scenario's tracking.mode)"
        ),
    )
    p.add_argument(
        "--out",
        default=DEMO_OUT if demo else None,
        type=_out_dir,
        help="directory for the run's data, figures and report.html"
        + (f" (default: ./{DEMO_OUT})" if demo else ""),
    )
    p.add_argument(
        "--log",
        default=None,
        type=_out_dir,
        metavar="FILE.mcap",
        help="write every cycle (joint states, commands, the human state, barrier rows, the "
        "3-D scene) to an MCAP file that Foxglove opens (hrcsafe.io.mcap_log)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_set(p)
    _add_verbose(p)


def _add_set(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--set",
        action="append",
        type=_setting,
        metavar="TABLE.KEY=VALUE",
        help="change one scenario setting (repeatable; docs/scenarios.md lists the keys), "
        "for instance --set controller.braking_check=false",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hrcsafe",
        description="Safety barrier functions and multi-camera human tracking for robots "
        "sharing their workspace with people.",
    )
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        help="log to stderr (-vv: debug), and show the traceback of an internal error",
    )
    seed = _int_in(0, SEED_LIMIT - 1)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help="the paper's Section 7.2 experiment in simulation")
    _add_run_options(p, demo=True)
    p = sub.add_parser("run", help="run a scenario (a TOML file or a built-in name)")
    p.add_argument("scenario")
    _add_run_options(p)
    p = sub.add_parser("compare", help="several controllers on identical inputs, side by side")
    p.add_argument("scenario")
    p.add_argument(
        "--controllers",
        default="cbf,ssm,zones,none",
        help="comma-separated list of cbf, ssm, zones, none",
    )
    p.add_argument("--preset", default="default", choices=["default", "paper"])
    p.add_argument("--perception", default=None, choices=["ground_truth", "cameras"])
    p.add_argument(
        "--out", default=None, type=_out_dir, help="directory for figures, data and report.html"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_set(p)
    _add_verbose(p)
    p = sub.add_parser("campaign", help="Monte Carlo safety campaign over randomised variants")
    p.add_argument("scenario")
    p.add_argument(
        "--runs",
        type=_int_in(1, MAX_RUNS),
        default=50,
        help=f"number of randomised variants (1 to {MAX_RUNS})",
    )
    p.add_argument("--controllers", default="cbf,ssm", help="comma-separated controllers")
    p.add_argument(
        "--workers",
        type=_int_in(1, MAX_WORKERS),
        default=2,
        help=f"worker processes (process backend, 1 to {MAX_WORKERS})",
    )
    p.add_argument("--seed", type=seed, default=0, help="campaign seed (0 to 2**32 - 1)")
    p.add_argument("--preset", default="default", choices=["default", "paper"])
    p.add_argument("--perception", default="cameras", choices=["ground_truth", "cameras"])
    p.add_argument(
        "--backend",
        default="process",
        choices=["process", "dask"],
        help="local processes, or a Dask cluster (needs hrcsafe[dask] and --address)",
    )
    p.add_argument(
        "--address",
        default=None,
        type=_address,
        help="Dask scheduler address (tcp://host:port; only with --backend dask)",
    )
    p.add_argument(
        "--out", default=None, type=_out_dir, help="directory for campaign.json and failing runs"
    )
    p.add_argument(
        "--faults",
        action="store_true",
        help="run every variant under each fault of the fault matrix (docs/safety.md)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_set(p)
    _add_verbose(p)
    p = sub.add_parser(
        "validate-tracking",
        help="the paper's Section 7.1 tracking experiments (Puma 260, occlusion)",
    )
    p.add_argument(
        "--out", default=None, type=_out_dir, help="directory for the figures and tracking.json"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--seed", type=seed, default=0, help="camera seed (0 to 2**32 - 1)")
    p.add_argument("--quick", action="store_true", help="a shortened sequence (for tests)")
    p.add_argument(
        "--preset",
        default="default",
        choices=["default", "paper"],
        help="the filters' process noise (paper: the paper's Q)",
    )
    p.add_argument(
        "--set",
        action="append",
        type=_setting,
        metavar="tracking.process.lkf.KEY=VALUE",
        help="change one process setting over the preset's (repeatable; also .ekf.KEY), for "
        "instance --set tracking.process.lkf.noise_level_max=1000",
    )
    p.add_argument("--quiet", action="store_true")
    _add_verbose(p)
    p = sub.add_parser("bench", help="benchmark the safety cycle, the tracker and the simulator")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quick", action="store_true", help="fewer cycles and shorter runs")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    _add_verbose(p)
    p = sub.add_parser(
        "replay",
        help="re-run the estimator and the safety filter on an MCAP log's inputs, compare",
    )
    p.add_argument("log", help="an MCAP file written with --log")
    p.add_argument(
        "--perception",
        default="auto",
        choices=["auto", "estimator", "logged"],
        help="the filter's human state: the estimator re-run on the logged camera frames, the "
        "logged state, or (auto, default) the first when the log has the frames",
    )
    p.add_argument(
        "--controller",
        default=None,
        choices=["cbf", "ssm", "zones", "none"],
        help="replay through another controller (default: the log's)",
    )
    p.add_argument(
        "--set",
        action="append",
        type=_setting,
        metavar="controller.KEY=VALUE",
        help="replay with a controller setting changed (repeatable)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    _add_verbose(p)
    p = sub.add_parser("live", help="the safety runtime of a cell on the wall clock (docs/live.md)")
    p.add_argument("config", help="a live configuration (TOML; examples/live-loopback.toml)")
    p.add_argument(
        "--duration",
        type=_float_in(0.0, 86400.0),
        default=None,
        help="run this long [s] (default: the configuration's duration_s; 0: until Ctrl-C)",
    )
    p.add_argument(
        "--shadow", action="store_true", help="read the arm and run the chain, never command it"
    )
    p.add_argument("--log", default=None, metavar="FILE.mcap", help="MCAP log (overrides [log])")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.add_argument("--quiet", action="store_true", help="no status line")
    _add_verbose(p)
    p = sub.add_parser(
        "calibrate",
        help="a live cell's calibration from the person standing still (docs/live.md)",
    )
    p.add_argument("config", help="a live configuration (TOML; examples/live-loopback.toml)")
    p.add_argument(
        "--out",
        default=None,
        type=_out_dir,
        metavar="FILE",
        help="the calibration file to write (default: the configuration's [calibration] file)",
    )
    p.add_argument(
        "--standing-s",
        type=_float_in(0.5, 60.0),
        default=None,
        metavar="S",
        help="record the person standing still this long [s] (above 0.5; default: the "
        "configuration's calibration.standing_s, 3)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    _add_verbose(p)
    p = sub.add_parser(
        "publish-skeleton",
        help="play a recorded person as skeleton cameras over Zenoh (a loop-back test)",
    )
    p.add_argument("source", help="a scenario (name or .toml) or a Vicon recording (name or .csv)")
    p.add_argument(
        "--camera", action="append", help="a camera of the scenario to play (default: all)"
    )
    p.add_argument("--connect", action="append", help="a Zenoh endpoint to connect to")
    p.add_argument("--listen", action="append", help="a Zenoh endpoint to listen on")
    p.add_argument("--topic-prefix", default="hrcsafe/skeleton", help="topics <prefix>/<camera>")
    p.add_argument(
        "--topic",
        action="append",
        metavar="CAMERA=TOPIC",
        help="the topic of one camera, instead of <prefix>/<camera> (repeatable)",
    )
    p.add_argument(
        "--domain-id",
        type=_int_in(0, 232),
        default=0,
        help="the ROS 2 domain of the topics' key expressions (rmw_zenoh; default 0)",
    )
    p.add_argument(
        "--epoch",
        type=_float_in(0.0, 1e11),
        default=None,
        help="the cameras' time 0 (system time [s])",
    )
    p.add_argument(
        "--wait-epoch",
        action="store_true",
        help="print 'ready', then read 'epoch <t>' from stdin (the live runtime does this)",
    )
    p.add_argument("--json", action="store_true", help="print the counts as JSON at the end")
    p.add_argument("--quiet", action="store_true")
    _add_verbose(p)
    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.add_argument("--json", action="store_true")
    _add_verbose(p)
    return parser


_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "demo": lambda args: _run(args, "demo"),
    "replay": _replay,
    "live": _live,
    "calibrate": _calibrate,
    "publish-skeleton": _publish_skeleton,
    "run": lambda args: _run(args, args.scenario),
    "compare": _compare,
    "campaign": _campaign,
    "validate-tracking": _validate_tracking,
    "bench": _bench,
    "scenarios": _scenarios,
}


def _say(line: str) -> None:
    """One line on stderr (nothing when stderr itself is gone)."""
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _silence_stdout() -> None:
    """After a broken pipe on stdout: point it at devnull so that the interpreter's last flush
    does not complain again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def main(argv: list[str] | None = None) -> int:
    """Run the ``hrcsafe`` command ``argv`` (default: ``sys.argv[1:]``); the exit status.

    Bad arguments raise ``SystemExit(2)`` from argparse (after its usage message); every other
    outcome is returned (module docstring).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    level = (
        logging.WARNING
        if args.verbose == 0
        else (logging.INFO if args.verbose == 1 else logging.DEBUG)
    )
    logging.basicConfig(
        level=level, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s"
    )
    logging.getLogger("hrcsafe").setLevel(logging.ERROR if args.verbose == 0 else level)
    command = _COMMANDS.get(args.command)
    if command is None:
        parser.error(f"unknown command {args.command!r}")
    try:
        if args.command not in ("scenarios",):
            from hrcsafe._jit import load_kernels

            load_kernels()  # from a cold cache: compiled in two processes at once
        return command(args)
    except KeyboardInterrupt:
        _say("hrcsafe: interrupted")
        return EXIT_INTERRUPTED
    except HrcsafeError as exc:
        _log.debug("the error's traceback", exc_info=exc)
        _say(f"hrcsafe: error: {_one_line(exc)}")
        return EXIT_ERROR
    except (OSError, UnicodeError) as exc:
        if isinstance(exc, BrokenPipeError):
            _silence_stdout()
        _log.debug("the error's traceback", exc_info=exc)
        _say(f"hrcsafe: error: {_file_error_message(exc, getattr(args, 'out', None))}")
        return EXIT_ERROR
    except Exception as exc:
        if args.verbose:
            try:
                traceback.print_exception(exc, file=sys.stderr)
            except (OSError, ValueError):
                pass
        message = _one_line(exc)
        what = f"{type(exc).__name__}: {message}" if message else type(exc).__name__
        _say(f"hrcsafe: internal error: {what} (please report; run with -v for the traceback)")
        return EXIT_BUG


if __name__ == "__main__":
    sys.exit(main())
