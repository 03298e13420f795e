"""A self-contained HTML report of one scenario and its runs, with an interactive 3-D replay.

:func:`write_report` writes ``report.html``: one file that needs no network (no CDN scripts, no
web fonts; the figures are embedded as base64 ``data:`` URIs; all CSS and JavaScript inline).
It holds

* the scenario (name, description and every parameter, as a table);
* a summary table of the runs side by side (one column per run, contacts in red);
* the controller and loop settings of every run (``dataclasses.asdict``), side by side;
* the figures (given PNG files, or the standard ones of :mod:`hrcsafe.report.figures`);
* a 3-D replay of each run drawn on a ``<canvas>`` by a small inline renderer: robot capsules,
  the human capsules as the controller saw them, the closest robot-human pair per frame, the
  nominal path and the executed end-effector trace; play/pause, a time slider, a separation
  timeline, mouse-drag orbit and wheel zoom.

The page is assembled from package data in ``hrcsafe/report/assets/``: ``report.html`` (the
page template, with ``@@NAME@@`` placeholders), ``report.css`` (its stylesheet) and
``replay.js`` (the replay's renderer); the stylesheet and the script are inlined into the page.
This module prepares the tables and the figures and fills the template; the replay's data come
from :mod:`hrcsafe.report.replay`.

The replay data are downsampled to :data:`REPLAY_FPS` frames per simulated second and rounded to
millimetres, so that a 10-s run adds a few hundred kilobytes.  The page exposes a small API for
tests, ``window.hrcsafeReplay`` (``play()``, ``pause()``, ``setFrame(i)``, ``selectRun(name)``,
``frame``, ``nFrames``, ``playing``, ``runs``), and sets ``document.body.dataset.replayReady``
to ``"1"`` once initialised.
"""

from __future__ import annotations

import base64
import dataclasses
import functools
import html
import json
import math
import re
import tempfile
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.report.replay import REPLAY_FPS, replay_data, replay_payload
from hrcsafe.robot.model import RobotModel
from hrcsafe.sim.loop import RunResult
from hrcsafe.sim.scenario import Scenario

__all__ = [
    "REPLAY_FPS",
    "flatten",
    "format_value",
    "replay_data",
    "scenario_parameters",
    "write_report",
]

#: A placeholder of the page template (``assets/report.html``): ``@@NAME@@``.
_PLACEHOLDER = re.compile(r"@@([A-Z][A-Z0-9_]*)@@")


# --------------------------------------------------------------------------------------------
# values and tables
# --------------------------------------------------------------------------------------------


def _plain(obj: Any) -> Any:
    """``obj`` as JSON-able plain data (dataclasses, arrays and transforms unpacked)."""
    if isinstance(obj, RigidTransform):
        return {
            "xyz": [float(v) for v in obj.translation],
            "rpy_deg": [round(math.degrees(a), 6) + 0.0 for a in obj.rpy],
        }
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    return obj


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings flattened to dotted keys (``{"a": {"b": 1}}`` -> ``{"a.b": 1}``)."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and v:
            out.update(flatten(v, f"{key}."))
        else:
            out[key] = v
    return out


def scenario_parameters(scenario: Scenario) -> dict[str, Any]:
    """Every parameter of ``scenario`` as flat ``dotted.key -> plain value`` rows.

    Values are as parsed (units in the keys' names and in ``docs/scenarios.md``); the file's raw
    data (``raw``) is left out.
    """
    plain = _plain(scenario)
    plain.pop("raw", None)
    return flatten(plain)


def format_value(v: Any) -> str:
    """A short human-readable rendering of a summary or settings value.

    Floats get 4 significant digits, ``None`` is an em dash, booleans are yes/no, sequences are
    bracketed lists.
    """
    if v is None:
        return "—"
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        f = float(v)
        if not math.isfinite(f):
            return str(f)
        if f == 0.0:
            return "0"
        return f"{f:.4g}"
    if isinstance(v, list | tuple | np.ndarray):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return json.dumps(_plain(v))
    return str(v)


def _is_contact(key: str, v: Any) -> bool:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    if key.endswith("contact_steps"):
        return v > 0
    if key == "min_separation_m":
        return v <= 0.0
    return False


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------


def _standard_figures(
    scenario: Scenario, runs: Mapping[str, RunResult], tmp: Path
) -> dict[str, list[Path]]:
    """Render the standard PNG figures of every run into ``tmp``, grouped by kind.

    Grouping by kind puts the same figure of the runs side by side.  The link-distance figure
    is left out for runs without barrier rows (controller ``none``).
    """
    from hrcsafe.report.figures import (
        plot_distances,
        plot_end_effector,
        plot_links_3d,
        plot_separation,
    )
    from hrcsafe.report.output import nominal_link_midpoints

    nominal = nominal_link_midpoints(scenario)
    groups = {
        "separation": "True separation",
        "distances": "Link-human distances (controller's view)",
        "end_effector": "End effector: nominal vs executed",
        "links_3d": "Link paths (3-D)",
    }
    out: dict[str, list[Path]] = {g: [] for g in groups.values()}
    for name, res in runs.items():
        log, ds = res.log, res.controller_settings.ds
        label = f"{scenario.name}, {name}, preset {res.summary.get('preset', '?')}"
        tag = "".join(c if c.isalnum() or c in "-_" else "_" for c in name)
        links = tuple(i for i in (1, 2, 4) if i < len(log.robot_capsule_names))
        out[groups["separation"]].append(
            plot_separation(log, ds, tmp / f"{tag}_separation.png", f"True separation ({label})")
        )
        if np.isfinite(log.link_distance).any():
            out[groups["distances"]].append(
                plot_distances(
                    log, ds, tmp / f"{tag}_distances.png", f"Link-human distances ({label})"
                )
            )
        out[groups["end_effector"]].append(
            plot_end_effector(
                log, tmp / f"{tag}_end_effector.png", f"End effector: nominal vs executed ({label})"
            )
        )
        out[groups["links_3d"]].append(
            plot_links_3d(log, nominal, links, tmp / f"{tag}_links_3d.png", f"Link paths ({label})")
        )
    return {g: v for g, v in out.items() if v}


def _data_uri(path: Path) -> str:
    mime = {
        ".png": "image/png",
        ".jpg": "image/jpeg",
        ".jpeg": "image/jpeg",
        ".svg": "image/svg+xml",
        ".gif": "image/gif",
        ".webp": "image/webp",
    }.get(path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


# --------------------------------------------------------------------------------------------
# HTML pieces
# --------------------------------------------------------------------------------------------


def _e(s: Any) -> str:
    return html.escape(str(s), quote=True)


def _side_by_side(
    columns: list[str], rows: list[dict[str, Any]], *, highlight: bool = False, diff: bool = False
) -> str:
    """A table, one row per key, one column per run."""
    keys: list[str] = []
    for r in rows:
        keys.extend(k for k in r if k not in keys)
    head = "".join(f"<th>{_e(c)}</th>" for c in columns)
    body = []
    for k in keys:
        vals = [r.get(k) for r in rows]
        differs = diff and len({json.dumps(_plain(v), sort_keys=True) for v in vals}) > 1
        cells = []
        for v in vals:
            cls = []
            if highlight and _is_contact(k, v):
                cls.append("bad")
            elif highlight and k.endswith("contact_steps") and v == 0:
                cls.append("good")
            if differs:
                cls.append("diff")
            attr = f' class="{" ".join(cls)}"' if cls else ""
            full = json.dumps(_plain(v)) if isinstance(v, float) else ""
            tip = f' title="{_e(full)}"' if full else ""
            cells.append(f"<td{attr}{tip}>{_e(format_value(v))}</td>")
        rowcls = ' class="diffrow"' if differs else ""
        body.append(f"<tr{rowcls}><th scope='row'><code>{_e(k)}</code></th>{''.join(cells)}</tr>")
    return (
        f"<table class='grid'><thead><tr><th>key</th>{head}</tr></thead>"
        f"<tbody>{''.join(body)}</tbody></table>"
    )


def _cards(runs: Mapping[str, RunResult]) -> str:
    out = []
    for name, res in runs.items():
        s = res.summary
        contacts = int(s.get("contact_steps") or 0)
        sep = s.get("min_separation_m")
        dt = res.loop_settings.sim_dt
        if contacts:
            verdict = f"CONTACT: {contacts} steps ({contacts * dt:.3g} s)"
            cls = "card bad"
        else:
            verdict = "no contact"
            cls = "card good"
        done = (
            f"task done in {format_value(s.get('task_time_s'))} s"
            if s.get("task_completed")
            else "task not completed"
        )
        out.append(
            f"<div class='{cls}'><div class='card-name'>{_e(name)}</div>"
            f"<div class='card-verdict'>{_e(verdict)}</div>"
            f"<div>min separation <b>{_e(format_value(sep))} m</b></div>"
            f"<div>{_e(done)}</div>"
            f"<div class='muted'>preset {_e(s.get('preset', '?'))}, "
            f"{_e(s.get('perception', '?'))}, {_e(format_value(s.get('control_rate_hz')))} Hz"
            f"</div></div>"
        )
    return "<div class='cards'>" + "".join(out) + "</div>"


def _figures_html(figs: Mapping[str, list[Path]]) -> str:
    parts = []
    for group, paths in figs.items():
        if not paths:
            continue
        items = []
        for p in paths:
            p = Path(p)
            items.append(
                f"<figure><img alt='{_e(p.stem)}' src='{_data_uri(p)}'>"
                f"<figcaption>{_e(p.name)}</figcaption></figure>"
            )
        parts.append(f"<h3>{_e(group)}</h3><div class='figs'>{''.join(items)}</div>")
    return "".join(parts) or "<p class='muted'>No figures.</p>"


def _json_script(data: Any) -> str:
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return text.replace("</", "<\\/").replace("<!--", "<\\!--")


def write_report(
    out_dir: Path,
    scenario: Scenario,
    runs: dict[str, RunResult],
    figures: dict[str, list[Path]] | None = None,
    title: str | None = None,
) -> Path:
    """Write ``out_dir/report.html``: a self-contained report of ``scenario`` and its ``runs``.

    Parameters
    ----------
    out_dir : Path
        Output folder (created if needed).
    scenario : Scenario
        The scenario that was run.
    runs : dict of str to RunResult
        The runs, by label (e.g. the controller name); one column / replay each, in this order.
    figures : dict of str to list of Path, optional
        PNG (or JPEG/SVG) files to embed, grouped under headings (e.g. by run label).  ``None``
        renders the standard figures of :mod:`hrcsafe.report.figures` for every run; ``{}``
        embeds none.
    title : str, optional
        Page title (default ``"hrcsafe report: <scenario name>"``).

    Returns
    -------
    Path
        The written ``report.html``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    title = title or f"hrcsafe report: {scenario.name}"
    robot = RobotModel.load(scenario.robot.name, scenario.robot.capsule_file or None)
    sk = default_skeleton()

    if figures is None:
        with tempfile.TemporaryDirectory() as tmp:
            fig_html = _figures_html(_standard_figures(scenario, runs, Path(tmp)))
    else:
        fig_html = _figures_html(figures)

    names = list(runs)
    replay = replay_payload(runs, robot.capsules.radius, sk)
    summaries = [flatten(runs[n].summary) for n in names]
    params = scenario_parameters(scenario)
    param_rows = "".join(
        f"<tr><th scope='row'><code>{_e(k)}</code></th><td><code>{_e(_compact(v))}</code></td></tr>"
        for k, v in params.items()
    )
    csets = [dataclasses.asdict(runs[n].controller_settings) for n in names]
    lsets = [dataclasses.asdict(runs[n].loop_settings) for n in names]
    raw = json.dumps({n: runs[n].summary for n in names}, indent=2, default=_plain)

    body = _fill(
        _asset("report.html"),
        {
            "TITLE": _e(title),
            "CSS": _asset("report.css"),
            "SCENARIO_NAME": _e(scenario.name),
            "SCENARIO_DESC": _e(scenario.description or "(no description)"),
            "RUN_LIST": _e(", ".join(names) or "none"),
            "DURATION": _e(format_value(scenario.duration_s)),
            "CARDS": _cards(runs),
            "SUMMARY": _side_by_side(names, summaries, highlight=True),
            "RAW_SUMMARY": _e(raw),
            "FIGURES": fig_html,
            "PARAMS": f"<table class='grid params'><tbody>{param_rows}</tbody></table>",
            "CSETTINGS": _side_by_side(names, csets, diff=True),
            "LSETTINGS": _side_by_side(names, lsets, diff=True),
            "DATA": _json_script(replay),
            "JS": _asset("replay.js"),
        },
    )
    path = out_dir / "report.html"
    path.write_text(body, encoding="utf-8")
    return path


def _compact(v: Any) -> str:
    if isinstance(v, str):
        return v
    return json.dumps(v, separators=(", ", ": "))


# --------------------------------------------------------------------------------------------
# page template, CSS and the replay renderer (package data)
# --------------------------------------------------------------------------------------------


@functools.cache
def _asset(name: str) -> str:
    """The text of ``hrcsafe/report/assets/<name>`` (the page template, CSS or JavaScript)."""
    return resources.files("hrcsafe.report").joinpath(f"assets/{name}").read_text(encoding="utf-8")


def _fill(template: str, values: Mapping[str, str]) -> str:
    """``template`` with every ``@@NAME@@`` replaced by ``values["NAME"]``, in one pass.

    The inserted text is not searched for placeholders again.  Raises :class:`KeyError` for a
    placeholder without a value and :class:`ValueError` for a value without a placeholder.
    """
    unused = set(values) - set(_PLACEHOLDER.findall(template))
    if unused:
        raise ValueError(f"no placeholder for {sorted(unused)} in the report template")
    return _PLACEHOLDER.sub(lambda m: values[m.group(1)], template)
