"""The suite's leaderboard page in headless Chromium: a clean console, every figure and every replay loads, and
the ranking has a row per strategy (El-Fiqi, Strömbom, the example plug-in)."""

from __future__ import annotations

from pathlib import Path

import pytest

from shepherding.suite.format import load_suite
from shepherding.suite.report import calibration_table, ranking, read_suite_run, write_suite_report
from shepherding.suite.run import run_suite

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = Path(__file__).parent / "artifacts"
PLUGIN = f"{ROOT / 'examples' / 'strategies' / 'behind.py'}:Behind"

SUITE = """
[suite]
name = "browser-test"
version = 1
description = "Two small tasks for the report's browser test"
reference = "elfiqi"
evaluation_runs = 4
interval_level = 0.95

[suite.built]
package_version = "test"
commit = ""
date = "2026-12-15"
how = "written by hand for a test"
build_runs = 4

[[tasks]]
name = "open-field"
tier = "easy"
family = "ratio"
description = "ten sheep, one dog, no obstacles"
target = 0.9
axis = "speed_ratio"
value = 2.0

[tasks.settings]
n_sheep = 10
n_dogs = 1
speed_ratio = 2.0
max_steps = 300
"dispersion.every" = 0

[tasks.reference]
strategy = "elfiqi"
success = 1.0
runs = 4
seeds = "build"
interval = [0.0, 1.0]
interval_kind = "test interval"
mean_steps = 100.0

[[tasks]]
name = "two-dogs-obstacles"
tier = "hard"
family = "density"
description = "two dogs among obstacles"
target = 0.1
axis = "density"
value = 0.02

[tasks.settings]
n_sheep = 10
n_dogs = 2
density = 0.02
dog_start = "box"
max_steps = 300
"dispersion.every" = 0

[tasks.reference]
strategy = "elfiqi"
success = 0.25
runs = 4
seeds = "build"
interval = [0.0, 1.0]
interval_kind = "test interval"
mean_steps = 250.0
"""

IMAGES_LOADED = """() => Array.from(document.images).every(im => im.complete && im.naturalWidth > 0)"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("suite")
    suite_file = folder / "browser-test.toml"
    suite_file.write_text(SUITE, encoding="utf-8")
    out = folder / "run"
    run_suite(load_suite(suite_file), ["elfiqi", "strombom", PLUGIN], out, workers=1)
    return out, write_suite_report(out)


def test_report_tables_have_every_strategy(report):
    out, _ = report
    run = read_suite_run(out)
    rank = ranking(run)
    assert sorted(rank.strategy) == sorted(["elfiqi", "strombom", "behind"])
    assert list(rank["rank"]) == [1, 2, 3]
    # Strömbom's shepherd herds alone: it cannot run the two-dog task, which counts 0 for it
    strombom = rank[rank.strategy == "strombom"].iloc[0]
    assert strombom.tasks_run == 1 and strombom.tasks == 2
    cal = calibration_table(out)
    assert list(cal.task) == ["open-field", "two-dogs-obstacles"] and (cal.runs == 4).all()
    assert cal.within.all()  # the intervals are [0, 1] here; the real suite's are checked in the suite tests


def test_report_loads_in_chromium_with_every_figure_and_replay(browser_page, report):
    _, path = report
    text = path.read_text(encoding="utf-8")
    assert "http://" not in text and "https://" not in text  # needs no network
    page = browser_page.page
    page.goto(path.as_uri())
    page.wait_for_load_state("load")
    assert page.evaluate(IMAGES_LOADED)
    assert page.locator("figure img").count() == 2  # success per task, calibration
    rows = page.locator("#ranking-table tbody tr")
    assert rows.count() == 3
    names = sorted(rows.nth(i).locator("td").nth(1).inner_text() for i in range(3))
    assert names == ["behind", "elfiqi", "strombom"]
    buttons = page.locator("button.replay")
    assert buttons.count() == 2  # one replay per task
    for i in range(buttons.count()):
        buttons.nth(i).click()
        frame = page.frame_locator("#replay-frame")
        page.wait_for_function(
            """i => { const f = document.getElementById('replay-frame');
                      return f.dataset.task == i && f.contentWindow.replay !== undefined
                             && f.contentWindow.replay.framesDrawn > 0; }""",
            arg=buttons.nth(i).get_attribute("data-index"),
        )
        assert frame.locator("canvas").count() >= 1
    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "suite-report.png"), full_page=True)
    assert browser_page.errors == []
