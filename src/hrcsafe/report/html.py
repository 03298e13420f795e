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

The replay data are downsampled to :data:`REPLAY_FPS` frames per simulated second and rounded to
millimetres, so that a 10-s run adds a few hundred kilobytes.  The page exposes a small API for
tests, ``window.hrcsafeReplay`` (``play()``, ``pause()``, ``setFrame(i)``, ``selectRun(name)``,
``frame``, ``nFrames``, ``playing``, ``runs``), and sets ``document.body.dataset.replayReady``
to ``"1"`` once initialised.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import json
import math
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrcsafe.geometry.capsules import capsule_pair_distances
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.robot.model import RobotModel
from hrcsafe.sim.loop import RunResult
from hrcsafe.sim.scenario import Scenario

FloatArray = NDArray[np.float64]

__all__ = [
    "REPLAY_FPS",
    "flatten",
    "format_value",
    "replay_data",
    "scenario_parameters",
    "write_report",
]

#: Frames per second of simulated time in the 3-D replay.
REPLAY_FPS = 40.0

_MODE_CODE = {"qp": "q", "fallback": "f", "brake": "b"}


# --------------------------------------------------------------------------------------------
# values and tables
# --------------------------------------------------------------------------------------------


def _plain(obj: Any) -> Any:
    """``obj`` as JSON-able plain data (dataclasses, arrays and transforms unpacked)."""
    if isinstance(obj, RigidTransform):
        R = np.asarray(obj.rotation, dtype=float)
        rpy = (
            math.atan2(R[2, 1], R[2, 2]),
            -math.asin(max(-1.0, min(1.0, float(R[2, 0])))),
            math.atan2(R[1, 0], R[0, 0]),
        )
        return {
            "xyz": [float(v) for v in obj.translation],
            "rpy_deg": [round(math.degrees(a), 6) + 0.0 for a in rpy],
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
# replay data
# --------------------------------------------------------------------------------------------


def _mm(a: Any) -> list[Any]:
    """Metres to integer millimetres (``None`` for non-finite values), flattened."""
    arr = np.asarray(a, dtype=float).ravel()
    ok = np.isfinite(arr)
    vals = np.where(ok, np.round(arr * 1000.0), 0.0).astype(np.int64).tolist()
    return [v if k else None for v, k in zip(vals, ok.tolist(), strict=True)]


def replay_data(
    result: RunResult,
    robot_radius: FloatArray,
    skeleton: Skeleton | None = None,
    fps: float = REPLAY_FPS,
) -> dict[str, Any]:
    """The downsampled, mm-rounded data of the 3-D replay of one run (JSON-able).

    Parameters
    ----------
    result : RunResult
        The run.
    robot_radius : FloatArray, shape (n_robot_capsules,)
        Robot capsule radii [m].
    skeleton : Skeleton, optional
        The human skeleton (default: :func:`~hrcsafe.human.skeleton.default_skeleton`).
    fps : float
        Frames per second of simulated time (at most one frame per controller cycle).

    Returns
    -------
    dict
        ``t`` (frame times [s]), ``ra``/``rb`` (robot capsule axis end points [mm], flat per
        frame), ``human`` (17 x 3 joint positions [mm] per frame, ``null`` where invalid),
        ``pair`` (per frame ``[distance, robot capsule, human capsule, x1, y1, z1, x2, y2, z2]``:
        the closest pair's surface points [mm], robot first; ``null`` without a valid human),
        ``sep`` (true separation [mm] at the frame time), ``mode`` (one letter per frame:
        ``q``/``f``/``b``), ``ee`` [mm], ``nominal`` (path [mm]) and the static metadata.
    """
    sk = skeleton or default_skeleton()
    log = result.log
    rr = np.asarray(robot_radius, dtype=float)
    n = len(log.ct)
    period = float(np.median(np.diff(log.ct))) if n > 1 else 1.0
    step = max(1, round(1.0 / (fps * period))) if period > 0 else 1
    idx = np.arange(0, n, step)
    t = log.ct[idx]
    # true separation at the frame times (sim rate, scored after each step)
    sep_vals = np.full(len(idx), np.nan)
    if log.t.size:
        at = np.clip(np.searchsorted(log.t, t), 0, log.t.size - 1)
        sep_vals = log.separation[at]
    pairs: list[list[Any] | None] = []
    for k in idx:
        ra, rb = log.capsule_a[k], log.capsule_b[k]
        hp = log.human_positions[k]
        jv: NDArray[np.bool_] = np.asarray(np.isfinite(hp).all(axis=1), dtype=bool)
        cv = sk.capsule_valid(jv)
        if not cv.any() or not (np.isfinite(ra).all() and np.isfinite(rb).all()):
            pairs.append(None)
            continue
        ha, hb = sk.capsule_endpoints(hp)
        cp = capsule_pair_distances(ra, rb, rr, ha, hb, sk.capsule_radius, cv)
        i, j = np.unravel_index(int(np.argmin(cp.distance)), cp.distance.shape)
        nrm = cp.normal[i, j]
        p_r = cp.p_robot[i, j] - rr[i] * nrm
        p_h = cp.p_human[i, j] + sk.capsule_radius[j] * nrm
        d = _mm([cp.distance[i, j]])[0]
        pairs.append([d, int(i), int(j), *_mm(p_r), *_mm(p_h)])
    nominal = log.nominal_path
    if len(nominal) > 200:
        nominal = nominal[np.linspace(0, len(nominal) - 1, 200).round().astype(int)]
    cset = result.controller_settings
    return {
        "name": str(result.summary.get("controller", "run")),
        "t": [round(float(v), 4) for v in t],
        "duration": float(result.summary.get("duration_s", log.t[-1] if log.t.size else 0.0)),
        "ds": _mm([cset.ds])[0],
        "robotNames": list(log.robot_capsule_names),
        "robotRadius": _mm(rr),
        "ra": [_mm(log.capsule_a[k]) for k in idx],
        "rb": [_mm(log.capsule_b[k]) for k in idx],
        "human": [_mm(log.human_positions[k]) for k in idx],
        "pair": pairs,
        "sep": _mm(sep_vals),
        "mode": "".join(_MODE_CODE.get(str(m), "q") for m in log.mode[idx]),
        "ee": [_mm(log.ee[k]) for k in idx],
        "nominal": _mm(nominal),
        "contact": bool(result.summary.get("contact_steps", 0)),
    }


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
    replay = {
        "skeleton": {
            "names": list(sk.capsule_names),
            "joints": list(sk.joint_names),
            "proximal": [int(v) for v in sk.capsule_proximal],
            "distal": [int(v) for v in sk.capsule_distal],
            "radius": _mm(sk.capsule_radius),
        },
        "runs": [{**replay_data(runs[n], robot.capsules.radius, sk), "name": n} for n in names],
    }
    summaries = [flatten(runs[n].summary) for n in names]
    params = scenario_parameters(scenario)
    param_rows = "".join(
        f"<tr><th scope='row'><code>{_e(k)}</code></th><td><code>{_e(_compact(v))}</code></td></tr>"
        for k, v in params.items()
    )
    csets = [dataclasses.asdict(runs[n].controller_settings) for n in names]
    lsets = [dataclasses.asdict(runs[n].loop_settings) for n in names]
    raw = json.dumps({n: runs[n].summary for n in names}, indent=2, default=_plain)

    body = _PAGE
    subs = {
        "@@TITLE@@": _e(title),
        "@@CSS@@": _CSS,
        "@@SCENARIO_NAME@@": _e(scenario.name),
        "@@SCENARIO_DESC@@": _e(scenario.description or "(no description)"),
        "@@RUN_LIST@@": _e(", ".join(names) or "none"),
        "@@DURATION@@": _e(format_value(scenario.duration_s)),
        "@@CARDS@@": _cards(runs),
        "@@SUMMARY@@": _side_by_side(names, summaries, highlight=True),
        "@@RAW_SUMMARY@@": _e(raw),
        "@@FIGURES@@": fig_html,
        "@@PARAMS@@": f"<table class='grid params'><tbody>{param_rows}</tbody></table>",
        "@@CSETTINGS@@": _side_by_side(names, csets, diff=True),
        "@@LSETTINGS@@": _side_by_side(names, lsets, diff=True),
        "@@DATA@@": _json_script(replay),
        "@@JS@@": _JS,
    }
    for k, v in subs.items():
        body = body.replace(k, v)
    path = out_dir / "report.html"
    path.write_text(body, encoding="utf-8")
    return path


def _compact(v: Any) -> str:
    if isinstance(v, str):
        return v
    return json.dumps(v, separators=(", ", ": "))


# --------------------------------------------------------------------------------------------
# page template, CSS and the replay renderer
# --------------------------------------------------------------------------------------------

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>@@TITLE@@</title>
<link rel="icon" href="data:,">
<style>@@CSS@@</style>
</head>
<body>
<header>
  <h1>@@TITLE@@</h1>
  <p class="desc"><b>@@SCENARIO_NAME@@</b>: @@SCENARIO_DESC@@</p>
  <p class="muted">runs: @@RUN_LIST@@ &middot; simulated @@DURATION@@ s</p>
  <nav><a href="#summary">Summary</a><a href="#replay">3-D replay</a>
  <a href="#figures">Figures</a><a href="#scenario">Scenario</a>
  <a href="#settings">Settings</a></nav>
</header>
<main>
<section id="summary">
  <h2>Summary</h2>
  @@CARDS@@
  @@SUMMARY@@
  <details><summary>raw summary JSON</summary><pre id="raw-summary">@@RAW_SUMMARY@@</pre></details>
</section>
<section id="replay">
  <h2>3-D replay</h2>
  <div class="replay">
    <div class="toolbar">
      <span id="run-buttons" class="seg"></span>
      <button id="play" type="button" class="primary">&#9654; play</button>
      <button id="restart" type="button">&#8634;</button>
      <label>speed <select id="speed">
        <option value="0.25">0.25&times;</option><option value="0.5">0.5&times;</option>
        <option value="1" selected>1&times;</option><option value="2">2&times;</option>
      </select></label>
      <label><input id="loop" type="checkbox"> loop</label>
      <button id="view-reset" type="button">reset view</button>
      <button id="view-top" type="button">top</button>
      <button id="view-side" type="button">side</button>
    </div>
    <div class="stage">
      <canvas id="replay-canvas" width="960" height="540"></canvas>
      <div id="hud" class="hud"></div>
      <div class="legend">
        <span><i style="background:#4f78a8"></i>robot</span>
        <span><i style="background:#e0a96d"></i>human (as seen by the controller)</span>
        <span><i style="background:#d62728"></i>closest pair</span>
        <span><i style="background:#999"></i>nominal path</span>
        <span><i style="background:#2ca02c"></i>end effector</span>
        <span class="muted">drag: rotate &middot; wheel: zoom &middot; space: play</span>
      </div>
    </div>
    <input id="slider" type="range" min="0" max="0" value="0" step="1">
    <canvas id="timeline" width="960" height="110"></canvas>
    <div class="muted small">timeline: true separation (black), D<sub>s</sub> (dashed),
    QP fallback (red band), brake (grey band); click to seek.</div>
  </div>
</section>
<section id="figures">
  <h2>Figures</h2>
  @@FIGURES@@
</section>
<section id="scenario">
  <h2>Scenario parameters</h2>
  @@PARAMS@@
</section>
<section id="settings">
  <h2>Settings</h2>
  <p class="muted">Values that differ between runs are highlighted.</p>
  <div class="two">
    <div><h3>Controller settings</h3>@@CSETTINGS@@</div>
    <div><h3>Loop settings</h3>@@LSETTINGS@@</div>
  </div>
</section>
</main>
<footer class="muted">generated by hrcsafe &middot; self-contained page (no network)</footer>
<script type="application/json" id="hrcsafe-data">@@DATA@@</script>
<script>@@JS@@</script>
</body>
</html>
"""

_CSS = """
:root { --fg:#1d232b; --muted:#66707c; --line:#d8dde3; --bg:#f6f7f9; --card:#fff;
  --bad:#c62828; --badbg:#fde7e7; --good:#1b7f3b; --goodbg:#e6f4ea; --accent:#2f6db5; }
* { box-sizing: border-box; }
body { margin:0; font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,
  sans-serif; color:var(--fg); background:var(--bg); }
header { background:#fff; border-bottom:1px solid var(--line); padding:14px 28px 8px; }
h1 { margin:0 0 4px; font-size:22px; }
h2 { font-size:18px; margin:0 0 10px; border-bottom:1px solid var(--line); padding-bottom:4px; }
h3 { font-size:15px; margin:14px 0 6px; }
.desc { margin:2px 0; font-size:15px; }
.muted { color:var(--muted); }
.small { font-size:12px; }
nav { margin-top:6px; }
nav a { color:var(--accent); text-decoration:none; margin-right:16px; font-weight:600; }
main { padding:8px 28px 28px; max-width:1500px; }
section { background:var(--card); border:1px solid var(--line); border-radius:8px;
  padding:14px 18px; margin:14px 0; }
table.grid { border-collapse:collapse; font-size:13px; margin:6px 0; }
table.grid th, table.grid td { border:1px solid var(--line); padding:3px 10px; text-align:left;
  vertical-align:top; }
table.grid thead th { background:#eef1f5; }
table.grid tbody th { font-weight:normal; background:#fafbfc; }
table.grid td { font-variant-numeric: tabular-nums; min-width:90px; }
table.params td code { white-space:pre-wrap; word-break:break-word; }
td.bad { background:var(--badbg); color:var(--bad); font-weight:700; }
td.good { background:var(--goodbg); color:var(--good); font-weight:600; }
td.diff { background:#fff6d6; }
.cards { display:flex; flex-wrap:wrap; gap:12px; margin-bottom:10px; }
.card { border:1px solid var(--line); border-left:6px solid var(--good); border-radius:6px;
  padding:8px 14px; min-width:220px; background:#fff; }
.card.bad { border-left-color:var(--bad); background:var(--badbg); }
.card-name { font-weight:700; font-size:16px; }
.card.bad .card-verdict { color:var(--bad); font-weight:700; }
.card.good .card-verdict { color:var(--good); font-weight:700; }
details { margin-top:8px; }
pre { background:#f3f5f8; padding:8px; border-radius:4px; font-size:12px; overflow:auto;
  max-height:320px; }
.figs { display:grid; grid-template-columns:repeat(auto-fill,minmax(460px,1fr)); gap:12px; }
figure { margin:0; border:1px solid var(--line); border-radius:6px; padding:6px;
  background:#fff; }
figure img { width:100%; height:auto; display:block; }
figcaption { font-size:12px; color:var(--muted); text-align:center; }
.two { display:flex; flex-wrap:wrap; gap:24px; }
.replay { max-width:1100px; }
.toolbar { display:flex; flex-wrap:wrap; gap:8px; align-items:center; margin-bottom:8px; }
button, select { font:inherit; padding:3px 10px; border:1px solid #b9c1cb; border-radius:4px;
  background:#fff; cursor:pointer; }
button.primary { background:var(--accent); color:#fff; border-color:var(--accent);
  min-width:86px; }
.seg button { border-radius:0; margin-right:-1px; }
.seg button:first-child { border-radius:4px 0 0 4px; }
.seg button:last-child { border-radius:0 4px 4px 0; }
.seg button.active { background:#1d232b; color:#fff; border-color:#1d232b; }
.seg button.contact::after { content:" \\26A0"; color:#e53935; }
.stage { position:relative; }
#replay-canvas { width:100%; aspect-ratio:16/9; display:block; border:1px solid var(--line);
  border-radius:6px; background:#eef2f6; cursor:grab; touch-action:none; }
.hud { position:absolute; left:10px; top:10px; background:rgba(255,255,255,.88);
  border:1px solid var(--line); border-radius:6px; padding:6px 10px; font-size:13px;
  font-variant-numeric: tabular-nums; pointer-events:none; min-width:250px; }
.hud .big { font-size:18px; font-weight:700; }
.hud .bad { color:var(--bad); font-weight:700; }
.hud .warn { color:#b26a00; font-weight:700; }
.hud .ok { color:var(--good); font-weight:700; }
.legend { display:flex; flex-wrap:wrap; gap:14px; font-size:12px; margin:4px 2px; }
.legend i { display:inline-block; width:12px; height:12px; border-radius:6px;
  vertical-align:-2px; margin-right:4px; }
#slider { width:100%; margin:6px 0 2px; }
#timeline { width:100%; height:110px; display:block; border:1px solid var(--line);
  border-radius:4px; background:#fff; cursor:pointer; }
footer { padding:0 28px 20px; font-size:12px; }
"""

_JS = r"""
(function () {
  "use strict";
  var DATA = JSON.parse(document.getElementById("hrcsafe-data").textContent);
  var SK = DATA.skeleton;
  var canvas = document.getElementById("replay-canvas");
  var ctx = canvas.getContext("2d");
  var tl = document.getElementById("timeline");
  var tctx = tl.getContext("2d");
  var hud = document.getElementById("hud");
  var slider = document.getElementById("slider");
  var playBtn = document.getElementById("play");
  var speedSel = document.getElementById("speed");
  var loopBox = document.getElementById("loop");
  var MODES = { q: "qp", f: "fallback", b: "brake" };

  function toM(v) { return v === null ? null : v / 1000; }
  function pts(flat) {
    var out = [];
    for (var i = 0; i + 2 < flat.length; i += 3) {
      if (flat[i] === null || flat[i + 1] === null || flat[i + 2] === null) out.push(null);
      else out.push([flat[i] / 1000, flat[i + 1] / 1000, flat[i + 2] / 1000]);
    }
    return out;
  }

  var RUNS = DATA.runs.map(function (r) {
    var n = r.t.length;
    var frames = [];
    for (var k = 0; k < n; k++) {
      var p = r.pair[k];
      frames.push({
        ra: pts(r.ra[k]), rb: pts(r.rb[k]), human: pts(r.human[k]), ee: pts(r.ee[k])[0],
        pair: p ? { d: p[0] / 1000, i: p[1], j: p[2], a: [p[3] / 1000, p[4] / 1000, p[5] / 1000],
                    b: [p[6] / 1000, p[7] / 1000, p[8] / 1000] } : null,
        sep: toM(r.sep[k]), mode: MODES[r.mode.charAt(k)] || "qp"
      });
    }
    return { name: r.name, t: r.t, frames: frames, ds: r.ds / 1000, contact: r.contact,
             names: r.robotNames, radius: r.robotRadius.map(toM), nominal: pts(r.nominal),
             duration: r.duration };
  });
  var HR = SK.radius.map(toM);

  // ---- scene bounds and camera ------------------------------------------------------------
  var lo = [1e9, 1e9, 1e9], hi = [-1e9, -1e9, -1e9], floorZ = 0;
  function grow(p) {
    if (!p) return;
    for (var a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], p[a]); hi[a] = Math.max(hi[a], p[a]); }
  }
  RUNS.forEach(function (r) {
    r.frames.forEach(function (f, k) {
      if (k % 5 === 0) { f.ra.forEach(grow); f.rb.forEach(grow); f.human.forEach(grow); }
    });
    r.nominal.forEach(grow);
  });
  if (lo[0] > hi[0]) { lo = [-0.5, -0.5, 0]; hi = [0.5, 0.5, 1]; }
  floorZ = Math.min(0, lo[2]);
  var center = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2];
  var extent = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 0.5);
  var VIEW0 = { yaw: -2.1, pitch: 0.38, dist: 1.55 * extent + 0.3 };
  var cam = { yaw: VIEW0.yaw, pitch: VIEW0.pitch, dist: VIEW0.dist, target: center.slice() };
  var basis = null;

  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) {
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  }
  function norm(a) {
    var l = Math.hypot(a[0], a[1], a[2]) || 1;
    return [a[0] / l, a[1] / l, a[2] / l];
  }

  var W = 960, H = 540, F = 800;
  function setupCamera() {
    var cp = Math.cos(cam.pitch);
    var eye = [cam.target[0] + cam.dist * cp * Math.cos(cam.yaw),
               cam.target[1] + cam.dist * cp * Math.sin(cam.yaw),
               cam.target[2] + cam.dist * Math.sin(cam.pitch)];
    var fwd = norm(sub(cam.target, eye));
    var right = norm(cross(fwd, [0, 0, 1]));
    var up = cross(right, fwd);
    basis = { eye: eye, f: fwd, r: right, u: up };
    F = 0.5 * H / Math.tan(0.5 * 40 * Math.PI / 180);
  }
  function proj(p) {
    var d = sub(p, basis.eye);
    var z = dot(d, basis.f);
    if (z < 0.05) return null;
    return { x: W / 2 + F * dot(d, basis.r) / z, y: H / 2 - F * dot(d, basis.u) / z, z: z };
  }

  function resize() {
    var dpr = window.devicePixelRatio || 1;
    var w = Math.max(200, canvas.clientWidth || 960), h = Math.max(120, canvas.clientHeight || 540);
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    W = w; H = h;
    var tw = Math.max(200, tl.clientWidth || 960), th = Math.max(40, tl.clientHeight || 90);
    tl.width = Math.round(tw * dpr); tl.height = Math.round(th * dpr);
    tctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    tl._w = tw; tl._h = th;
  }

  // ---- drawing -----------------------------------------------------------------------------
  function shade(hex, f) {
    var n = parseInt(hex.slice(1), 16);
    var c = [(n >> 16) & 255, (n >> 8) & 255, n & 255].map(function (v) {
      v = f >= 0 ? v + (255 - v) * f : v * (1 + f);
      return Math.max(0, Math.min(255, Math.round(v)));
    });
    return "rgb(" + c[0] + "," + c[1] + "," + c[2] + ")";
  }
  function drawCapsule(a, b, r, color) {
    var w = Math.max(2, F * r / a.z + F * r / b.z);
    ctx.lineCap = "round";
    ctx.beginPath(); ctx.moveTo(a.x, a.y); ctx.lineTo(b.x, b.y);
    ctx.strokeStyle = shade(color, -0.35); ctx.lineWidth = w; ctx.stroke();
    ctx.strokeStyle = color; ctx.lineWidth = Math.max(1, w - 3); ctx.stroke();
    var o = w * 0.14;
    ctx.beginPath(); ctx.moveTo(a.x - o, a.y - o); ctx.lineTo(b.x - o, b.y - o);
    ctx.strokeStyle = shade(color, 0.45); ctx.lineWidth = w * 0.25; ctx.stroke();
  }
  function polyline(points, color, width, dash) {
    ctx.beginPath();
    var pen = false;
    for (var i = 0; i < points.length; i++) {
      var q = points[i] ? proj(points[i]) : null;
      if (!q) { pen = false; continue; }
      if (pen) ctx.lineTo(q.x, q.y); else ctx.moveTo(q.x, q.y);
      pen = true;
    }
    ctx.setLineDash(dash || []); ctx.strokeStyle = color; ctx.lineWidth = width;
    ctx.lineCap = "round";
    ctx.stroke(); ctx.setLineDash([]);
  }
  function drawGrid() {
    var s = 0.25;
    var x0 = Math.floor((lo[0] - 0.5) / s) * s, x1 = Math.ceil((hi[0] + 0.5) / s) * s;
    var y0 = Math.floor((lo[1] - 0.5) / s) * s, y1 = Math.ceil((hi[1] + 0.5) / s) * s;
    var gc = "#cfd6de";
    for (var x = x0; x <= x1 + 1e-9; x += s) polyline([[x, y0, floorZ], [x, y1, floorZ]], gc, 1);
    for (var y = y0; y <= y1 + 1e-9; y += s) polyline([[x0, y, floorZ], [x1, y, floorZ]], gc, 1);
    // robot base frame axes
    polyline([[0, 0, 0], [0.2, 0, 0]], "#d62728", 2);
    polyline([[0, 0, 0], [0, 0.2, 0]], "#2ca02c", 2);
    polyline([[0, 0, 0], [0, 0, 0.2]], "#1f77b4", 2);
    // pedestal from the floor to the robot base
    if (floorZ < -0.05) polyline([[0, 0, floorZ], [0, 0, 0]], "#b7c0ca", 10);
  }

  var state = { run: 0, frame: 0, playing: false, simT: 0, last: null };
  function run() { return RUNS[state.run]; }

  function fmt(v, d) { return v === null || v === undefined ? "–" : v.toFixed(d); }

  function draw() {
    if (!RUNS.length) return;
    setupCamera();
    var r = run(), f = r.frames[state.frame];
    ctx.clearRect(0, 0, W, H);
    var g = ctx.createLinearGradient(0, 0, 0, H);
    g.addColorStop(0, "#f7f9fb"); g.addColorStop(1, "#e3e9ef");
    ctx.fillStyle = g; ctx.fillRect(0, 0, W, H);
    drawGrid();
    polyline(r.nominal, "#8c8c8c", 1.5, [6, 4]);
    var trace = [];
    for (var k = 0; k <= state.frame; k++) trace.push(r.frames[k].ee);
    polyline(trace, "#2ca02c", 2);

    var prims = [];
    var closeI = f.pair ? f.pair.i : -1, closeJ = f.pair ? f.pair.j : -1;
    var hit = f.pair && f.pair.d <= 0;
    for (var i = 0; i < f.ra.length; i++) {
      var a = f.ra[i] && proj(f.ra[i]), b = f.rb[i] && proj(f.rb[i]);
      if (!a || !b) continue;
      var col = i === closeI ? "#6f96c8" : "#4f78a8";
      if (i === closeI && hit) col = "#d62728";
      prims.push({ z: (a.z + b.z) / 2, a: a, b: b, r: r.radius[i], c: col });
    }
    for (var j = 0; j < SK.proximal.length; j++) {
      var pa = f.human[SK.proximal[j]], pb = f.human[SK.distal[j]];
      if (!pa || !pb) continue;
      var qa = proj(pa), qb = proj(pb);
      if (!qa || !qb) continue;
      var hc = j === closeJ ? (hit ? "#d62728" : "#eb9a55") : "#e0a96d";
      prims.push({ z: (qa.z + qb.z) / 2, a: qa, b: qb, r: HR[j], c: hc });
    }
    prims.sort(function (u, v) { return v.z - u.z; });
    prims.forEach(function (p) { drawCapsule(p.a, p.b, p.r, p.c); });

    if (f.pair) {
      var A = proj(f.pair.a), B = proj(f.pair.b);
      if (A && B) {
        ctx.beginPath(); ctx.moveTo(A.x, A.y); ctx.lineTo(B.x, B.y);
        ctx.strokeStyle = "#d62728"; ctx.lineWidth = 2.5; ctx.setLineDash([]); ctx.stroke();
        [A, B].forEach(function (P) {
          ctx.beginPath(); ctx.arc(P.x, P.y, 4, 0, 2 * Math.PI);
          ctx.fillStyle = "#d62728"; ctx.fill();
        });
        var mx = (A.x + B.x) / 2 + 8, my = (A.y + B.y) / 2 - 8;
        var label = (f.pair.d * 1000).toFixed(0) + " mm";
        ctx.font = "bold 13px system-ui, sans-serif";
        var tw = ctx.measureText(label).width;
        ctx.fillStyle = "rgba(255,255,255,0.85)"; ctx.fillRect(mx - 3, my - 13, tw + 6, 17);
        ctx.fillStyle = "#b71c1c"; ctx.fillText(label, mx, my);
      }
    }
    updateHud(r, f);
    drawTimeline();
  }

  function updateHud(r, f) {
    var t = r.t[state.frame];
    var sepCls = f.sep === null ? "" : f.sep <= 0 ? "bad" : f.sep < r.ds ? "warn" : "ok";
    var s = "<div class='big'>t = " + t.toFixed(3) + " s " +
      "<span class='muted' style='font-size:13px'>/ " + r.duration.toFixed(2) + " s</span></div>";
    s += "<div>true separation: <span class='" + sepCls + "'>" +
      (f.sep === null ? "no human" : fmt(f.sep, 3) + " m") + "</span>" +
      (f.sep !== null && f.sep <= 0 ? " <span class='bad'>CONTACT</span>" : "") + "</div>";
    if (f.pair) {
      s += "<div>closest: " + esc(r.names[f.pair.i] || "?") + " &harr; " +
        esc(SK.names[f.pair.j] || "?") + " (" + fmt(f.pair.d, 3) + " m)</div>";
    } else {
      s += "<div>closest: –</div>";
    }
    var mc = f.mode === "qp" ? "ok" : f.mode === "fallback" ? "bad" : "warn";
    s += "<div>run <b>" + esc(r.name) + "</b> &middot; mode <span class='" + mc + "'>" + f.mode +
      "</span> &middot; frame " + (state.frame + 1) + "/" + r.frames.length + "</div>";
    hud.innerHTML = s;
  }
  function esc(s) {
    return String(s).replace(/[&<>"']/g, function (c) {
      return { "&": "&amp;", "<": "&lt;", ">": "&gt;", "\"": "&quot;", "'": "&#39;" }[c];
    });
  }

  function drawTimeline() {
    var r = run(), w = tl._w || 960, h = tl._h || 90;
    tctx.clearRect(0, 0, w, h);
    tctx.fillStyle = "#fff"; tctx.fillRect(0, 0, w, h);
    var n = r.frames.length, T = Math.max(r.t[n - 1] || 1, 1e-6);
    var vals = r.frames.map(function (f) { return f.sep; });
    var fin = vals.filter(function (v) { return v !== null; });
    var ymax = Math.min(1.5, Math.max(3 * r.ds, fin.length ? Math.max.apply(null, fin) : 1));
    var ymin = Math.min(-0.02, fin.length ? Math.min.apply(null, fin) : 0);
    var L = 44, R = 8, Tp = 6, B = 16;
    function X(t) { return L + (w - L - R) * t / T; }
    function Y(v) { return Tp + (h - Tp - B) * (ymax - Math.min(ymax, v)) / (ymax - ymin); }
    var k = 0;
    while (k < n) {  // merged spans of non-QP modes
      var m = r.frames[k].mode, k1 = k;
      while (k1 + 1 < n && r.frames[k1 + 1].mode === m) k1++;
      if (m !== "qp") {
        var xa = X(r.t[k]), xb = k1 + 1 < n ? X(r.t[k1 + 1]) : w - R;
        tctx.fillStyle = m === "fallback" ? "rgba(214,39,40,0.18)" : "rgba(0,0,0,0.12)";
        tctx.fillRect(xa, Tp, Math.max(1, xb - xa), h - Tp - B);
      }
      k = k1 + 1;
    }
    tctx.strokeStyle = "#ccc"; tctx.lineWidth = 1; tctx.beginPath();
    tctx.moveTo(L, Y(0)); tctx.lineTo(w - R, Y(0)); tctx.stroke();
    tctx.setLineDash([5, 4]); tctx.strokeStyle = "#c62828"; tctx.beginPath();
    tctx.moveTo(L, Y(r.ds)); tctx.lineTo(w - R, Y(r.ds)); tctx.stroke(); tctx.setLineDash([]);
    tctx.strokeStyle = "#1d232b"; tctx.lineWidth = 1.5; tctx.beginPath();
    var pen = false;
    for (k = 0; k < n; k++) {
      var v = vals[k];
      if (v === null) { pen = false; continue; }
      if (pen) tctx.lineTo(X(r.t[k]), Y(v)); else tctx.moveTo(X(r.t[k]), Y(v));
      pen = true;
    }
    tctx.stroke();
    for (k = 0; k < n; k++) {
      if (vals[k] !== null && vals[k] <= 0) {
        tctx.fillStyle = "#d62728"; tctx.fillRect(X(r.t[k]) - 1, Y(vals[k]) - 1, 3, 3);
      }
    }
    tctx.fillStyle = "#66707c"; tctx.font = "11px system-ui, sans-serif";
    tctx.fillText(ymax.toFixed(2) + " m", 2, Tp + 9);
    tctx.fillText("0", 2, Y(0) + 4);
    if (Y(0) - Y(r.ds) > 11) tctx.fillText("Ds", 2, Y(r.ds) + 4);
    else tctx.fillText("Ds", 14, Y(r.ds) + 1);
    for (var s = 0; s <= T + 1e-9; s += T > 12 ? 2 : 1) {
      tctx.fillText(s.toFixed(0) + " s", X(s) - 6, h - 3);
    }
    var cx = X(r.t[state.frame]);
    tctx.strokeStyle = "#2f6db5"; tctx.lineWidth = 2; tctx.beginPath();
    tctx.moveTo(cx, 0); tctx.lineTo(cx, h - B + 2); tctx.stroke();
    tl._X = X; tl._L = L; tl._R = R; tl._T = T;
  }

  // ---- playback ----------------------------------------------------------------------------
  function setFrame(i) {
    if (!RUNS.length) return;
    var n = run().frames.length;
    i = Math.max(0, Math.min(n - 1, Math.round(Number(i) || 0)));
    state.frame = i; state.simT = run().t[i];
    slider.value = String(i);
    draw();
  }
  function frameAt(t) {
    var ts = run().t, lo_ = 0, hi_ = ts.length - 1;
    while (lo_ < hi_) {
      var mid = (lo_ + hi_ + 1) >> 1;
      if (ts[mid] <= t) lo_ = mid; else hi_ = mid - 1;
    }
    return lo_;
  }
  function tick(now) {
    if (!state.playing) return;
    if (state.last === null) state.last = now;
    var dt = Math.min(0.1, (now - state.last) / 1000);
    state.last = now;
    var r = run(), tEnd = r.t[r.t.length - 1];
    state.simT += dt * parseFloat(speedSel.value || "1");
    if (state.simT > tEnd) {
      if (loopBox.checked) state.simT = 0;
      else {
        state.simT = tEnd; state.frame = r.t.length - 1; slider.value = String(state.frame);
        draw(); pause(); return;
      }
    }
    var k = frameAt(state.simT);
    if (k !== state.frame) { state.frame = k; slider.value = String(k); draw(); }
    window.requestAnimationFrame(tick);
  }
  function play() {
    if (!RUNS.length || state.playing) return;
    var r = run();
    if (state.frame >= r.t.length - 1) { state.frame = 0; state.simT = 0; }
    state.simT = r.t[state.frame];
    state.playing = true; state.last = null;
    playBtn.innerHTML = "&#10074;&#10074; pause";
    window.requestAnimationFrame(tick);
  }
  function pause() {
    state.playing = false;
    playBtn.innerHTML = "&#9654; play";
  }
  function selectRun(which) {
    var i = typeof which === "number" ? which
      : RUNS.map(function (r) { return r.name; }).indexOf(String(which));
    if (i < 0 || i >= RUNS.length) return;
    var t = RUNS.length ? run().t[state.frame] : 0;
    state.run = i;
    slider.max = String(run().frames.length - 1);
    var btns = document.querySelectorAll("#run-buttons button");
    for (var b = 0; b < btns.length; b++) btns[b].classList.toggle("active", b === i);
    setFrame(frameAt(t || 0));
    state.simT = run().t[state.frame];
  }

  // ---- UI wiring ---------------------------------------------------------------------------
  var rb = document.getElementById("run-buttons");
  RUNS.forEach(function (r, i) {
    var b = document.createElement("button");
    b.type = "button"; b.textContent = r.name;
    if (r.contact) { b.classList.add("contact"); b.title = "this run has contacts"; }
    b.addEventListener("click", function () { selectRun(i); });
    rb.appendChild(b);
  });
  playBtn.addEventListener("click", function () { if (state.playing) pause(); else play(); });
  document.getElementById("restart").addEventListener("click", function () { setFrame(0); });
  slider.addEventListener("input", function () { setFrame(parseInt(slider.value, 10)); });
  function setView(y, p, d) {
    cam.yaw = y; cam.pitch = p; cam.dist = d; cam.target = center.slice(); draw();
  }
  function onClick(id, fn) { document.getElementById(id).addEventListener("click", fn); }
  onClick("view-reset", function () { setView(VIEW0.yaw, VIEW0.pitch, VIEW0.dist); });
  onClick("view-top", function () { setView(-Math.PI / 2, 1.5, VIEW0.dist); });
  onClick("view-side", function () { setView(-Math.PI / 2, 0.05, VIEW0.dist); });

  var drag = null;
  canvas.addEventListener("pointerdown", function (e) {
    drag = { x: e.clientX, y: e.clientY, yaw: cam.yaw, pitch: cam.pitch };
    if (canvas.setPointerCapture) canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", function (e) {
    if (!drag) return;
    cam.yaw = drag.yaw - (e.clientX - drag.x) * 0.008;
    cam.pitch = Math.max(-0.2, Math.min(1.55, drag.pitch + (e.clientY - drag.y) * 0.008));
    draw();
  });
  function endDrag() { drag = null; }
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", endDrag);
  canvas.addEventListener("dblclick", function () { setView(VIEW0.yaw, VIEW0.pitch, VIEW0.dist); });
  canvas.addEventListener("wheel", function (e) {
    e.preventDefault();
    cam.dist = Math.max(0.5, Math.min(20, cam.dist * Math.exp(e.deltaY * 0.001)));
    draw();
  }, { passive: false });
  function seek(e) {
    if (!tl._X) return;
    var rect = tl.getBoundingClientRect();
    var x = e.clientX - rect.left;
    var t = (x - tl._L) / ((tl._w || 960) - tl._L - tl._R) * tl._T;
    setFrame(frameAt(Math.max(0, t)));
  }
  var tlDrag = false;
  tl.addEventListener("pointerdown", function (e) { tlDrag = true; seek(e); });
  tl.addEventListener("pointermove", function (e) { if (tlDrag) seek(e); });
  window.addEventListener("pointerup", function () { tlDrag = false; });
  document.addEventListener("keydown", function (e) {
    var tag = (e.target && e.target.tagName) || "";
    if (tag === "INPUT" || tag === "SELECT" || tag === "TEXTAREA" || tag === "BUTTON") return;
    if (e.key === " ") { e.preventDefault(); if (state.playing) pause(); else play(); }
    else if (e.key === "ArrowRight") setFrame(state.frame + 1);
    else if (e.key === "ArrowLeft") setFrame(state.frame - 1);
  });
  window.addEventListener("resize", function () { resize(); draw(); });

  window.hrcsafeReplay = {
    play: play, pause: pause, setFrame: setFrame, selectRun: selectRun,
    get frame() { return state.frame; },
    get nFrames() { return RUNS.length ? run().frames.length : 0; },
    get playing() { return state.playing; },
    get run() { return RUNS.length ? run().name : null; },
    runs: RUNS.map(function (r) { return r.name; })
  };
  resize();
  if (RUNS.length) selectRun(0);
  else hud.textContent = "no runs";
  document.body.dataset.replayReady = "1";
})();
"""
