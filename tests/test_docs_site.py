"""The documentation site builds in MkDocs' strict mode (no broken link or reference, no
warning) with every tutorial's code executed, and its pages render in headless Chromium
with no console error and every image decoded.

The build is one module-scoped fixture: it runs every tutorial (short runs; most of its
time is loading the compiled loops, shared with the rest of the suite through numba's
on-disk cache)."""

from __future__ import annotations

import functools
import http.server
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "test-artifacts"  # git-ignored: screenshots for a person to look at
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("*.md"))

pytest.importorskip("mkdocs", reason="the docs site needs the docs extra (in the test extra)")
pytest.importorskip("material", reason="the docs site needs mkdocs-material")
pytest.importorskip("mkdocstrings_handlers.python", reason="the docs site needs mkdocstrings-python")
pytest.importorskip("markdown_exec", reason="the tutorials need markdown-exec")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site built by `mkdocs build --strict` into a temporary folder: (folder, log)."""
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1", MPLBACKEND="Agg")
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                           "-f", str(ROOT / "mkdocs.yml"), "-d", str(out)],
                          cwd=tmp_path_factory.mktemp("cwd"), env=env,
                          capture_output=True, text=True, timeout=1800)
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-4000:]
    print(f"mkdocs build --strict: {time.perf_counter() - start:.1f} s")
    return out, log


def test_the_site_builds_strictly_with_no_warning(site):
    out, log = site
    assert not re.search(r"^(WARNING|ERROR)\b", log, flags=re.M), log[-4000:]
    assert (out / "index.html").is_file() and (out / "objects.inv").is_file()


def test_every_page_of_the_nav_is_built(site):
    out, _ = site
    import yaml

    class _Loader(yaml.SafeLoader):
        pass

    # mkdocs.yml may hold !!python/name tags (none today); read nav only
    _Loader.add_multi_constructor("tag:yaml.org,2002:python/", lambda loader, suffix, node: None)
    config = yaml.load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"), Loader=_Loader)

    def pages(nav):
        for entry in nav:
            value = next(iter(entry.values())) if isinstance(entry, dict) else entry
            if isinstance(value, list):
                yield from pages(value)
            else:
                yield value

    sources = list(pages(config["nav"]))
    # every Markdown page under docs/ is in the nav (none orphaned)
    on_disk = {p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")}
    assert on_disk == set(sources), on_disk ^ set(sources)
    for source in sources:
        built = out / (source[:-3] + "/index.html" if not source.endswith("index.md")
                       else source[:-2] + "html")
        assert built.is_file(), source


def test_every_tutorial_ran_its_code(site):
    out, _ = site
    assert len(TUTORIALS) >= 5
    for tutorial in TUTORIALS:
        text = tutorial.read_text(encoding="utf-8")
        assert re.search(r'```python exec="1" source="above"', text), f"{tutorial.name} executes nothing"
        page = (out / "tutorials" / tutorial.stem / "index.html").read_text(encoding="utf-8")
        # markdown-exec renders a failing block's traceback into the page (and strict mode
        # fails on its warning); a tutorial's printed output is on the page
        assert "Traceback (most recent call last)" not in page, tutorial.name
    reproduce = (out / "tutorials" / "reproduce-the-paper" / "index.html").read_text(encoding="utf-8")
    # the paper's table, computed at build time: the 0.5-2.5 s window's 0.118 N force error
    assert re.search(r"0\.5-2\.5\s+\|\s+0\.118", reproduce)
    assert "data:image/png;base64," in reproduce  # Fig. 3, drawn at build time


def test_the_cli_reference_is_generated_from_the_parser(site):
    out, _ = site
    from sensorless.cli import _parser

    page = (out / "reference" / "cli" / "index.html").read_text(encoding="utf-8")
    (subcommands,) = [a for a in _parser()._actions if a.__class__.__name__ == "_SubParsersAction"]
    assert len(subcommands.choices) >= 10
    for name, sub in subcommands.choices.items():
        assert f"sensorless {name}" in page
        for action in sub._actions:  # every option of every command is on the page
            for flag in action.option_strings:
                assert flag in page, (name, flag)


def test_the_api_reference_documents_every_public_name(site):
    out, _ = site
    import sensorless

    page = (out / "reference" / "api" / "index.html").read_text(encoding="utf-8")
    for name in sensorless.__all__:
        obj = getattr(sensorless, name)
        path = obj.__name__ if hasattr(obj, "__path__") or type(obj).__name__ == "module" \
            else f"{obj.__module__}.{obj.__qualname__}"
        assert f'id="{path}"' in page, name


def test_the_exit_codes_page_matches_the_cli():
    from sensorless import cli

    text = (ROOT / "docs" / "reference" / "exit-codes.md").read_text(encoding="utf-8")
    documented = {int(m) for m in re.findall(r"^\| (\d+) \|", text, flags=re.M)}
    codes = {value for key, value in vars(cli).items() if key.startswith("EXIT_")}
    assert documented == codes | {0, 1}


needs_chromium = pytest.mark.skipif(
    CHROMIUM is None or CHROMEDRIVER is None,
    reason="headless Chromium is not installed (.ci/run installs Debian's 'chromium' and "
           "'chromium-driver')")


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.fixture(scope="module")
def served(site):
    """The built site over HTTP on 127.0.0.1 (search runs in a web worker, which file://
    pages may not start)."""
    out, _ = site
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                             functools.partial(_Quiet, directory=str(out)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/"
    server.shutdown()
    server.server_close()


@needs_chromium
@pytest.mark.parametrize("page", ["", "tutorials/reproduce-the-paper/", "reference/api/"])
def test_pages_render_in_chromium_without_errors_and_with_every_image(served, page, monkeypatch):
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is in the test extra")
    from selenium.webdriver.chrome.service import Service

    monkeypatch.setenv("SE_AVOID_STATS", "true")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    profile = tempfile.mkdtemp(prefix="sensorless-chromium-")
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 f"--user-data-dir={profile}", "--window-size=1280,1600"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        driver.get(served + page)
        # wait until every image has loaded or failed (complete), at most 10 s
        for _ in range(100):
            if driver.execute_script("return Array.from(document.images).every(i => i.complete);"):
                break
            time.sleep(0.1)
        images = driver.execute_script(
            "return Array.from(document.images).map(i => [i.currentSrc.slice(0, 80), i.complete, i.naturalWidth]);")
        title = driver.title
        errors = [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]
        requests = [json.loads(e["message"])["message"] for e in driver.get_log("performance")]
        urls = [m["params"]["request"]["url"] for m in requests
                if m["method"] == "Network.requestWillBeSent"]
        ARTIFACTS.mkdir(exist_ok=True)
        height = driver.execute_script("return document.documentElement.scrollHeight;")
        driver.set_window_size(1280, min(int(height), 12000))
        shot = ARTIFACTS / f"docs-{page.strip('/').replace('/', '-') or 'home'}.png"
        driver.save_screenshot(str(shot))
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)
    assert errors == [], errors
    assert "sensorless" in title
    if page in ("", "tutorials/reproduce-the-paper/"):
        assert images, "the page shows a figure"
    assert all(done and width > 0 for _, done, width in images), images
    # the site makes no request outside itself (no web fonts, no CDN)
    outside = [u for u in urls if u.split(":", 1)[0] in ("http", "https", "ws", "wss")
               and not u.startswith(served)]
    assert outside == [], outside
    assert shot.stat().st_size > 10_000  # a rendered page, not blank


def test_python_m_sensorless_docs_finds_the_repository_site(monkeypatch, tmp_path, capsys):
    from sensorless import docs

    monkeypatch.chdir(ROOT)  # run in the repository, as the docs say
    assert docs.config_file() == ROOT / "mkdocs.yml"
    monkeypatch.chdir(tmp_path)
    if docs.config_file() is None:  # an installed (not editable) package, elsewhere
        assert docs.main(["build"]) == 2
        assert capsys.readouterr().err.startswith("sensorless: error: no mkdocs.yml here")
