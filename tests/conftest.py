"""Shared fixtures: a headless Chromium page (Debian ``chromium`` driven by Playwright).

Browser tests skip when Playwright or ``/usr/bin/chromium`` is missing, unless ``SHEPHERDING_REQUIRE_BROWSER=1``
(set by ``.ci/run``), in which case a missing browser is a failure rather than a silent skip.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

CHROMIUM = os.environ.get("SHEPHERDING_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-dev-shm-usage",
    "--disable-background-networking",
    "--disable-extensions",
    "--no-first-run",
]


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the built-in kernels the suite runs, several at once (one per core), before the first test needs
    one: each compiles single-threaded in a child process, and the tests then load them from Numba's cache."""
    if os.environ.get("SHEPHERDING_NO_WARMUP") == "1" or os.environ.get("PYTEST_XDIST_WORKER"):
        return  # under pytest-xdist the controller compiles them once, before its workers start
    from shepherding import Scenario
    from shepherding.kernels import compile_missing

    elfiqi, strombom = Scenario(), Scenario(model="strombom")
    cross = [Scenario(strategy="strombom"), Scenario(model="strombom", strategy="elfiqi")]
    jobs = [(sc, dtype, ("run_batch",)) for sc in (elfiqi, strombom) for dtype in ("float64", "float32")]
    jobs += [(sc, "float64", ("run_batch",)) for sc in cross]
    jobs += [(sc, "float64", ("advance_batch", "expert_batch")) for sc in (elfiqi, strombom)]
    compile_missing(jobs, workers=os.cpu_count() or 2)


@pytest.hookimpl(optionalhook=True)  # a hook of pytest-xdist: no error where it is not installed
def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """``-n auto`` (the default run): one worker per core, at most 8. Each worker imports Numba and its tests
    start kernels and sweeps on every core, so more workers than that only crowd a big machine."""
    return max(1, min(os.cpu_count() or 1, 8))


ARTIFACTS = Path(os.environ.get("SHEPHERDING_TEST_ARTIFACTS", Path(__file__).parent / "artifacts"))


@dataclass
class BrowserPage:
    """A Playwright page plus every console error, page error and failed request seen on it."""

    page: object
    errors: list[str] = field(default_factory=list)

    def screenshot(self, name: str) -> Path:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        path = ARTIFACTS / name
        self.page.screenshot(path=str(path), full_page=True)
        return path


def _browser_unavailable() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed"
    if not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        return f"no Chromium at {CHROMIUM} (apt-get install chromium)"
    return None


@pytest.fixture(scope="session")
def _browser() -> Iterator[object]:
    why = _browser_unavailable()
    if why is not None:
        if os.environ.get("SHEPHERDING_REQUIRE_BROWSER") == "1":
            pytest.fail(f"browser tests required but unavailable: {why}")
        pytest.skip(why)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture
def browser_page(_browser) -> Iterator[BrowserPage]:
    """A fresh page; the test reads ``.errors`` after loading to assert a clean console."""
    context = _browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    bp = BrowserPage(page)
    page.on("console", lambda msg: bp.errors.append(f"console: {msg.text}") if msg.type == "error" else None)
    page.on("pageerror", lambda exc: bp.errors.append(f"pageerror: {exc}"))
    page.on("requestfailed", lambda req: bp.errors.append(f"requestfailed: {req.url}"))
    try:
        yield bp
    finally:
        context.close()
