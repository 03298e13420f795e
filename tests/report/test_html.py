"""The self-contained HTML report: content, self-containment and the 3-D replay in a browser."""

from __future__ import annotations

import base64
import dataclasses
import html
import io
import json
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hrcsafe.report.html import REPLAY_FPS, flatten, format_value, replay_data, write_report
from hrcsafe.robot.model import RobotModel
from hrcsafe.sim.loop import RunResult, simulate
from hrcsafe.sim.scenario import Scenario, load_scenario

pytestmark = pytest.mark.slow  # reports of closed-loop runs

DURATION = 2.0
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario("demo").with_changes(duration_s=DURATION)


@pytest.fixture(scope="module")
def runs(scenario: Scenario) -> dict[str, RunResult]:
    return {c: simulate(scenario, c) for c in ("cbf", "none")}


@pytest.fixture(scope="module")
def report(
    tmp_path_factory: pytest.TempPathFactory, scenario: Scenario, runs: dict[str, RunResult]
) -> Path:
    return write_report(tmp_path_factory.mktemp("report"), scenario, runs)


def _embedded_data(text: str) -> dict[str, Any]:
    m = re.search(r'<script type="application/json" id="hrcsafe-data">(.*?)</script>', text, re.S)
    assert m is not None
    return json.loads(m.group(1).replace("<\\/", "</"))


def test_report_is_self_contained(report: Path) -> None:
    assert report.name == "report.html"
    text = report.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    # nothing fetched from anywhere: no remote or external src/href, no external scripts/styles
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", text, re.I)
    assert "http://" not in text and "https://" not in text
    assert not re.search(r"<script[^>]*\bsrc=", text, re.I)
    assert not re.search(r"<link[^>]*stylesheet", text, re.I)
    assert "@import" not in text and "url(" not in text
    # figures are embedded PNGs
    images = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", text)
    assert len(images) >= 4
    assert all(base64.b64decode(b)[:8] == b"\x89PNG\r\n\x1a\n" for b in images)
    assert report.stat().st_size < 3e6


def test_report_contains_scenario_settings_and_summary(
    report: Path, scenario: Scenario, runs: dict[str, RunResult]
) -> None:
    text = report.read_text(encoding="utf-8")
    assert scenario.name in text
    assert scenario.description.split(";")[0] in text
    for key in ("human.target_xyz", "path.waypoints", "robot.base_xyz", "tracking.mode"):
        assert f"<code>{key}</code>" in text
    for res in runs.values():
        for k, v in dataclasses.asdict(res.controller_settings).items():
            assert f"<code>{k}</code>" in text
            assert html.escape(format_value(v)) in text
        for k in dataclasses.asdict(res.loop_settings):
            assert f"<code>{k}</code>" in text
        for k, v in flatten(res.summary).items():
            assert f"<code>{k}</code>" in text
            assert format_value(v) in text
    # the raw summaries are embedded verbatim (JSON)
    m = re.search(r'<pre id="raw-summary">(.*?)</pre>', text, re.S)
    assert m is not None
    raw = json.loads(html.unescape(m.group(1)))
    assert raw == {n: json.loads(json.dumps(r.summary)) for n, r in runs.items()}


def test_contacts_are_highlighted(
    tmp_path: Path, scenario: Scenario, runs: dict[str, RunResult]
) -> None:
    base = runs["cbf"]
    hit = dataclasses.replace(
        base, summary={**base.summary, "contact_steps": 37, "min_separation_m": -0.0123}
    )
    safe = dataclasses.replace(
        base, summary={**base.summary, "contact_steps": 0, "min_separation_m": 0.25}
    )
    p = write_report(tmp_path, scenario, {"safe": safe, "hit": hit}, figures={}, title="T")
    text = p.read_text(encoding="utf-8")
    assert "<title>T</title>" in text
    assert '<td class="bad">37</td>' in text
    assert re.search(r'<td class="bad"[^>]*>-0.0123</td>', text)
    assert '<td class="good">0</td>' in text
    assert "CONTACT: 37 steps" in text
    assert "data:image" not in text and "No figures." in text


def test_explicit_figures_are_embedded(
    tmp_path: Path, scenario: Scenario, runs: dict[str, RunResult]
) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 1))
    ax.plot([0, 1], [0, 1])
    png = tmp_path / "mine.png"
    fig.savefig(png)
    plt.close(fig)
    p = write_report(tmp_path / "out", scenario, runs, figures={"my group": [png]})
    text = p.read_text(encoding="utf-8")
    assert "<h3>my group</h3>" in text
    assert base64.b64encode(png.read_bytes()).decode() in text
    assert text.count("data:image/png;base64,") == 1


def test_replay_data_downsampled_and_consistent(runs: dict[str, RunResult], report: Path) -> None:
    data = _embedded_data(report.read_text(encoding="utf-8"))
    assert [r["name"] for r in data["runs"]] == ["cbf", "none"]
    assert len(data["skeleton"]["proximal"]) == 12
    rr = RobotModel.load("ur5").capsules.radius
    for r in data["runs"]:
        n = len(r["t"])
        assert abs(n - DURATION * REPLAY_FPS) <= 0.1 * DURATION * REPLAY_FPS
        assert np.all(np.diff(r["t"]) > 0)
        assert len(r["ra"]) == len(r["rb"]) == len(r["human"]) == len(r["pair"]) == n
        assert len(r["mode"]) == n and set(r["mode"]) <= {"q", "f", "b"}
        assert len(r["ra"][0]) == 3 * len(r["robotNames"])
        assert len(r["human"][0]) == 17 * 3
        assert all(isinstance(v, int) for v in r["ra"][0])  # rounded to mm
    # closest pair from the logged capsules vs the true separation (ground-truth perception)
    d = replay_data(runs["none"], rr)
    pair = np.array([p[0] if p else np.nan for p in d["pair"]], float)
    sep = np.array([np.nan if v is None else v for v in d["sep"]], float)
    ok = np.isfinite(pair) & np.isfinite(sep)
    assert ok.sum() > 10
    assert np.max(np.abs(pair[ok] - sep[ok])) <= 2.0  # mm
    # the closest pair's surface points are that far apart (mm rounding aside)
    for p in d["pair"]:
        if p is not None and p[0] > 5:
            gap = np.linalg.norm(np.subtract(p[3:6], p[6:9]))
            assert abs(gap - p[0]) <= 3.0


# --------------------------------------------------------------------------------------------
# browser test
# --------------------------------------------------------------------------------------------


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


def test_replay_in_headless_chromium(report: Path) -> None:
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright (pip install playwright) is not installed"
    )
    exe = _chromium()
    if exe is None:
        pytest.skip("no Chromium found (apt-get install chromium)")
    import matplotlib.image as mpimg

    errors: list[str] = []
    with sync_api.sync_playwright() as p:
        try:
            browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        except Exception as exc:  # pragma: no cover - depends on the machine
            pytest.skip(f"cannot launch Chromium at {exe}: {exc}")
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.on(
                "console",
                lambda m: errors.append(f"console: {m.text}") if m.type == "error" else None,
            )
            page.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))
            page.on(
                "request",
                lambda r: None if r.url.startswith(("file:", "data:")) else errors.append(r.url),
            )
            page.goto(report.resolve().as_uri())
            page.wait_for_function("document.body.dataset.replayReady === '1'", timeout=10_000)
            api = "window.hrcsafeReplay"
            assert page.evaluate(f"{api}.runs") == ["cbf", "none"]
            n = page.evaluate(f"{api}.nFrames")
            assert n > 50
            assert page.evaluate(f"{api}.frame") == 0
            page.evaluate(f"{api}.play()")
            page.wait_for_timeout(1000)
            assert page.evaluate(f"{api}.playing") is True
            f1 = page.evaluate(f"{api}.frame")
            assert f1 > 5, f"replay did not advance: frame {f1}"
            page.evaluate(f"{api}.pause()")
            page.evaluate(f"{api}.setFrame({n // 2})")
            assert page.evaluate(f"{api}.frame") == n // 2
            page.evaluate(f"{api}.selectRun('none')")
            assert page.evaluate(f"{api}.run") == "none"
            assert page.evaluate(f"{api}.frame") == n // 2
            hud = page.inner_text("#hud")
            assert "separation" in hud and "t = " in hud
            page.evaluate(f"{api}.setFrame({api}.nFrames + 10)")
            assert page.evaluate(f"{api}.frame") == page.evaluate(f"{api}.nFrames") - 1
            page.evaluate(f"{api}.setFrame({n // 2})")
            shot = page.locator("#replay-canvas").screenshot()
        finally:
            browser.close()
    assert not errors, errors
    img = mpimg.imread(io.BytesIO(shot), format="png")[..., :3]
    assert img.shape[0] > 200 and img.shape[1] > 400
    assert float(img.std()) > 0.05
    q = np.round(img.reshape(-1, 3) * 255).astype(int)
    assert len(np.unique(q // 8, axis=0)) > 50

    def near(rgb: tuple[int, int, int]) -> int:
        return int(np.sum(np.all(np.abs(q - np.array(rgb)) < 20, axis=1)))

    assert near((0x4F, 0x78, 0xA8)) > 500  # robot capsules drawn
    assert near((0xE0, 0xA9, 0x6D)) > 500  # human capsules drawn
