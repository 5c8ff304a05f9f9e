"""`sensorless report`: one self-contained HTML page that headless Chromium loads without
console errors or network requests, with every figure decoding and the saved numbers in it."""

from __future__ import annotations

import json
import re
import shutil
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from sensorless import ConfigError, scenarios
from sensorless.cli import main
from sensorless.report import page
from sensorless.simulate import simulate

ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"  # git-ignored
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """A reproduce-like folder (the three paper runs, 3 s so that the change at 2.5 s is in
    it), a run folder, and a compare folder, all short."""
    root = tmp_path_factory.mktemp("report")
    paper = root / "paper"
    for name in scenarios.PAPER:
        simulate(scenarios.load(name, ["duration=3.0"])).save(paper / name)
    assert main(["compare", "paper-fig2-3", "--estimators", "gpi-k2", "momentum", "--quiet",
                 "--sensing", "ideal", "--set", "duration=0.8", "--out", str(root / "cmp")]) == 0
    return {"paper": paper, "run": paper / "paper-fig2-3", "compare": root / "cmp"}


class _Refs(HTMLParser):
    """Every URL the page refers to (src, href, srcset, and url(...) in styles)."""

    def __init__(self):
        super().__init__()
        self.urls, self.images = [], 0

    def handle_starttag(self, tag, attrs):
        self.images += tag == "img"
        for name, value in attrs:
            if name in ("src", "href", "srcset", "poster", "data") and value is not None:
                self.urls.append(value)


def _refs(text):
    parser = _Refs()
    parser.feed(text)
    parser.urls += re.findall(r"url\(([^)]*)\)", text)
    return parser


def test_page_is_self_contained_and_holds_the_saved_numbers(folders):
    text = page(folders["run"])
    refs = _refs(text)
    assert refs.images == 2 and all(u.startswith("data:image/png;base64,") for u in refs.urls)
    assert "Content-Security-Policy" in text and "default-src 'none'" in text
    # the tip error of the 0.5-2.5 s window, computed here from the CSV, is in the table
    data = np.loadtxt(folders["run"] / "timeseries.csv", delimiter=",", skiprows=1)
    header = (folders["run"] / "timeseries.csv").read_text().split("\n", 1)[0].split(",")
    c = {n: data[:, i] for i, n in enumerate(header)}
    window = (c["t"] >= 0.5) & (c["t"] < 2.5)
    tip_mm = 1e3 * np.max(np.hypot(c["x"] - c["x_des"], c["y"] - c["y_des"])[window])
    assert f"<td>{tip_mm:.3f}</td>" in text
    assert "Euclidean distance" in text  # the definition is stated beside the table
    # the resolved scenario and the provenance are in the page
    assert "omega0 = 50.0" in text
    version = json.loads((folders["run"] / "run.json").read_text())["provenance"]["version"]
    assert f"<td class=\"l\">{version}</td>" in text


def test_compare_folder_gets_its_tables(folders):
    text = page(folders["compare"])
    assert "window: after startup" in text
    assert text.count("<td class=\"l\">gpi-k2</td>") == 1
    assert "<td class=\"l\">momentum</td>" in text
    assert "Euclidean norm of the commanded torque vector" in text


def test_report_of_an_empty_folder_is_a_usage_error(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sensorless: error: RUN_DIR: ") and err.count("\n") == 1
    assert not list(tmp_path.iterdir())


needs_chromium = pytest.mark.skipif(
    CHROMIUM is None or CHROMEDRIVER is None,
    reason="headless Chromium is not installed (.ci/run installs Debian's 'chromium' and "
           "'chromium-driver')")


def load_in_chromium(html_path, screenshot, monkeypatch):
    """Open html_path in headless Chromium: (per image (complete, naturalWidth), console
    errors and warnings, every URL requested); a full-page screenshot to `screenshot`."""
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is in the test extra")
    from selenium.webdriver.chrome.service import Service

    monkeypatch.setenv("SE_AVOID_STATS", "true")  # selenium itself sends nothing either
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    profile = tempfile.mkdtemp(prefix="sensorless-chromium-")
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 f"--user-data-dir={profile}", "--window-size=1280,2000"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        driver.get(html_path.as_uri())
        sizes = driver.execute_script(
            "return Array.from(document.images).map(i => [i.complete, i.naturalWidth]);")
        errors = [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]
        requests = [json.loads(e["message"])["message"] for e in driver.get_log("performance")]
        urls = [m["params"]["request"]["url"] for m in requests
                if m["method"] == "Network.requestWillBeSent"]
        screenshot.parent.mkdir(exist_ok=True)  # the whole page, for a person to look at
        height = driver.execute_script("return document.documentElement.scrollHeight;")
        driver.set_window_size(1280, min(int(height), 16000))
        driver.save_screenshot(str(screenshot))
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)
    return sizes, errors, urls


def assert_loads_cleanly(html_path, screenshot, monkeypatch):
    """No console error, every image decodes, no network request, a rendered page."""
    expected_images = _refs(html_path.read_text()).images
    sizes, errors, urls = load_in_chromium(html_path, screenshot, monkeypatch)
    assert errors == []
    assert len(sizes) == expected_images and all(done and width > 0 for done, width in sizes)
    # the browser's own pages (chrome://...) aside, nothing but the file and data: URIs
    network = [u for u in urls if u.split(":", 1)[0] in ("http", "https", "ws", "wss", "ftp")]
    assert network == [] and html_path.as_uri() in urls
    assert screenshot.stat().st_size > 10_000  # a rendered page, not blank


@needs_chromium
def test_chromium_loads_the_page_without_errors_or_requests_and_decodes_every_image(folders,
                                                                                   monkeypatch):
    assert main(["report", str(folders["paper"]), "--quiet"]) == 0
    html_path = folders["paper"] / "report.html"
    assert _refs(html_path.read_text()).images >= 3  # Figs. 2, 3 and 4
    assert_loads_cleanly(html_path, ARTIFACTS / "report.png", monkeypatch)


def test_parquet_tables_without_a_study_are_not_a_sweep(tmp_path):
    """A sweep folder is study.json + results/chunk-*.parquet (its combined page:
    tests/test_sweep_writers.py); Parquet files alone are someone else's tables."""
    pa = pytest.importorskip("pyarrow", reason="sweeps store Parquet; pyarrow is optional")
    import pyarrow.parquet as pq

    (tmp_path / "results").mkdir()
    pq.write_table(pa.table({"observer.omega0": [25.0, 50.0], "status": ["ok"] * 2}),
                   tmp_path / "results" / "part-0.parquet")
    with pytest.raises(ConfigError, match="nothing to report"):
        page(tmp_path)


def _compare_folder(folder, name, value_of):
    """A compare folder as `compare` writes it (its scenario.toml, comparison.csv with one
    row), without running anything: value_of(key) is the row's figure."""
    from sensorless.compare import FIGURES, csv_text
    from sensorless.configio import dumps_scenario

    base = scenarios.load(name)
    folder.mkdir()
    (folder / "scenario.toml").write_text(dumps_scenario(base))
    header = csv_text([], base).strip().split(",")
    keys = {key for key, _, _ in FIGURES}
    row = {h: repr(value_of(h.split(".", 1)[1])) if "." in h and h.split(".", 1)[1] in keys
           else "" for h in header}
    row.update(scenario=name, estimator="gpi-k2", controller="adaptive-hybrid",
               observer_model="nominal", status="complete")
    (folder / "comparison.csv").write_text(",".join(header) + "\n"
                                           + ",".join(row[h] for h in header) + "\n")


def _headings_and_cells(html):
    head = re.findall(r"<th[^>]*>([^<]*)</th>", html)
    cells = re.findall(r"<td[^>]*>([^<]*)</td>", html)
    return head, dict(zip(head, cells))


@pytest.mark.parametrize("name, spatial, m", [("paper-fig2-3", False, 1),
                                              ("panda-table-circle", True, 1),
                                              ("panda-groove", True, 2)])
def test_compare_report_names_the_figures_of_the_scenarios_geometry(name, spatial, m, tmp_path):
    from sensorless.report import compare_section

    orientation = 2.3456e-4  # deg: a 3-D arm's orientation error, far below 1e-3
    _compare_folder(tmp_path / "cmp", name,
                    lambda key: orientation if key == "max_abs_orientation_error_deg" else 1.0)
    head, cells = _headings_and_cells(compare_section(tmp_path / "cmp"))
    column = [h for h in head if "orientation" in h or "phi_tool" in h]
    assert len(column) == 1
    if spatial:  # the rotation angle of R_d^T R, not a planar arm's phi_tool
        assert column == ["max orientation error (angle of R_d^T R) deg"]
        assert "max tip error (x, y, z) mm" in head
        assert not any("phi" in h for h in head)
    else:
        assert column == ["max |phi_tool error| deg"]
    assert cells[column[0]] == "0.0002"  # as many decimals as comparison.md: not 0.000
    assert any("any constraint" in h for h in head) == (m > 1)
