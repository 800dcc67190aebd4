"""``shepherding report`` on a small real store: every figure and table is written, and the page loads in
headless Chromium with every image and section."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest

from shepherding.experiments.definitions import experiment, with_settings
from shepherding.experiments.store import Store
from shepherding.experiments.sweep import run_sweep

FIGURES = ["fig5a", "fig5b", "table3_fits", "fig6a", "fig6b", "fig6c", "fig7", "fig8", "fig9a", "fig9c"]
SECTIONS = ["config", "exp0", "exp1", "exp2", "claims", "files", "fig5a", "fig5b", "table3", "table3-points",
            "table3_fits", "fig6a", "fig6b", "fig6c", "fig7", "table4", "fig8", "fig9a", "phase", "fig9c",
            "claims-table"]  # fmt: skip
RATIOS, DOGS, DENSITIES, NS = (1.0, 2.0, 3.0), (1, 3), (0.0, 0.02, 0.04, 0.06), (10, 20)
NEGATIVE_ZERO = re.compile(r"(?<![\w.])-0(?:\.0+)?(?![\d.])")
# elements whose box reaches past the viewport's right edge and that no scrolling ancestor contains
WIDER_THAN_VIEWPORT = """(() => {
  const width = document.documentElement.clientWidth, out = [];
  for (const el of document.body.querySelectorAll("*")) {
    const r = el.getBoundingClientRect();
    if (r.width === 0 || (r.right <= width + 0.5 && r.left >= -0.5)) continue;
    let a = el.parentElement, scrolled = false;
    for (; a && a !== document.body; a = a.parentElement) {
      if (["auto", "scroll"].includes(getComputedStyle(a).overflowX)) { scrolled = true; break; }
    }
    if (!scrolled) out.push(el.tagName + (el.id ? "#" + el.id : "") + " " + Math.round(r.right));
  }
  return out;
})()"""


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """Three small stores as ``shepherding reproduce`` lays them out, then ``shepherding report`` on them."""
    out = tmp_path_factory.mktemp("reproduce")
    specs = {
        "exp0": experiment("exp0", "quick").replace(replicates=2, axes=(("n_sheep", NS),)),
        "exp1": experiment("exp1", "quick").replace(replicates=2, axes=(("speed_ratio", RATIOS),
                                                                        ("pattern", experiment("exp1").axes[1][1]))),
        "exp2": experiment("exp2", "quick").replace(replicates=2, axes=(("n_dogs", DOGS), ("density", DENSITIES),
                                                                        ("pattern", ("P1", "P2")))),
    }  # fmt: skip
    specs["exp0"] = with_settings(specs["exp0"], {"max_steps": 400})
    specs["exp2"] = with_settings(specs["exp2"], {"max_steps": 1500})
    for name, spec in specs.items():
        run_sweep(spec, out / name, workers=2)
    proc = subprocess.run([sys.executable, "-m", "shepherding", "report", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out, proc


def test_report_writes_every_figure_and_table(reproduced):
    out, proc = reproduced
    rep = out / "report"
    assert "claims:" in proc.stdout and (rep / "index.html").exists()
    for name in FIGURES:
        for ext in ("png", "svg"):
            path = rep / "figures" / f"{name}.{ext}"
            assert path.exists() and path.stat().st_size > 1000, path
        img = mpimg.imread(rep / "figures" / f"{name}.png")
        assert img.std() > 0.01, f"{name}.png is blank"
    t = {p.stem: pd.read_csv(p) for p in (rep / "tables").glob("*.csv")}
    assert len(t["exp1_table3"]) == 6 and set(t["exp1_table3"].pattern) == {f"P{i}" for i in range(1, 7)}
    assert len(t["exp1_means"]) == 6 * len(RATIOS)
    assert len(t["exp1_table3_points"]) == 6 * len(RATIOS)  # the ratios of the paper's table that were run
    assert len(t["exp1_dispersion"]) == 6 * 3
    assert len(t["exp0_fig5"]) == 3 * len(NS)
    assert len(t["exp2_table4"]) == 2 * 2 * len(DOGS)  # (P1, pooled) x (first crossing, last occurrence) x M
    assert len(t["exp2_success_by_pattern"]) == len(DOGS) * len(DENSITIES) * 2
    assert len(t["exp2_success_pooled"]) == len(DOGS) * len(DENSITIES)
    assert len(t["exp2_phase_transition"]) == len(DOGS)
    assert len(t["exp2_all_fail_P1"]) == len(DOGS)
    assert len(t["claims"]) == 3 + 7 + 20 and set(t["claims"].experiment) == {"exp0", "exp1", "exp2"}
    summary = json.loads((rep / "summary.json").read_text())
    assert sorted(summary["figures"]) == sorted(FIGURES)
    assert sum(summary["claims"].values()) == 30
    checked = summary["claims_checked"]
    assert len(checked) == 30 and {c["verdict"] for c in checked} <= {"holds", "does not hold", "cannot be checked"}
    assert sum(c["verdict"] == "holds" for c in checked) == summary["claims"]["holds"]
    cfg = t["configuration"]
    assert summary["runs"] == {name: int(n) for name, n in zip(cfg.experiment, cfg["runs stored"], strict=True)}
    html = (rep / "index.html").read_text()
    assert "http://" not in html.replace("http://www.w3.org", "") and "https://" not in html  # self-contained


def test_report_is_resumable_and_refuses_an_empty_folder(reproduced, tmp_path):
    out, _ = reproduced
    again = subprocess.run([sys.executable, "-m", "shepherding", "report", str(out)], capture_output=True, text=True)
    assert again.returncode == 0  # rebuilt from the stores, sample trajectories read from the cache
    empty = subprocess.run(
        [sys.executable, "-m", "shepherding", "report", str(tmp_path)], capture_output=True, text=True
    )
    assert empty.returncode == 2
    assert empty.stderr == (
        f"shepherding: error: {tmp_path}: no results of exp0, exp1 or exp2 here; run `shepherding reproduce --out "
        f"{tmp_path}` or `shepherding sweep exp1 --out {tmp_path}/exp1` first\n"
    )


def test_report_tables_have_no_negative_zero(reproduced):
    html = (reproduced[0] / "report" / "index.html").read_text()
    cells = re.findall(r"<td[^>]*>(.*?)</td>", html)
    assert cells and [c for c in cells if NEGATIVE_ZERO.search(c)] == []


def test_report_says_what_the_page_embeds(reproduced):
    rep = reproduced[0] / "report"
    html = (rep / "index.html").read_text()
    assert "self-contained page" not in html
    replays = sorted((rep / "replays").glob("*.html"))
    size = sum(p.stat().st_size for p in replays) / 1e6
    assert f"the {len(replays)} replays (<code>replays/</code>, {size:.1f} MB)" in html
    assert "it is not embedded in this page" in html


def test_report_page_has_nothing_wider_than_the_viewport(reproduced, browser_page):
    """At 1280 px, every element fits the viewport unless it sits in a horizontal scroll box (a wide table)."""
    page = browser_page.page
    page.goto((reproduced[0] / "report" / "index.html").as_uri())
    page.wait_for_load_state("load")
    assert page.evaluate("document.documentElement.scrollWidth <= document.documentElement.clientWidth")
    overflowing = page.evaluate(WIDER_THAN_VIEWPORT)
    assert overflowing == [], overflowing
    # Table 3 is one of the tables too wide for the page here: it scrolls in its own box instead
    box = page.evaluate(
        "(() => { const b = document.getElementById('table3-table').parentElement;"
        " return [getComputedStyle(b).overflowX, b.scrollWidth > b.clientWidth, b.getBoundingClientRect().right]; })()"
    )
    assert box[0] == "auto" and box[1] and box[2] <= 1280
    assert browser_page.errors == []


def test_report_page_loads_in_chromium(reproduced, browser_page):
    out, _ = reproduced
    page = browser_page.page
    page.goto((out / "report" / "index.html").as_uri())
    page.wait_for_load_state("load")
    missing = page.evaluate("ids => ids.filter(id => !document.getElementById(id))", SECTIONS)
    assert missing == []
    images = page.evaluate("[...document.images].map(i => [i.alt, i.complete && i.naturalWidth > 0])")
    assert len(images) >= len(FIGURES) and all(ok for _, ok in images), images
    assert page.locator("#claims-table tbody tr").count() == 30
    assert page.locator("#table3-table tbody tr").count() == 6
    replay = next(f for f in page.frames if "/replays/" in f.url)  # the embedded player of a sample run
    replay.wait_for_function("window.replay !== undefined && window.replay.framesDrawn > 0")
    assert replay.evaluate("replay.nSteps") > 0
    assert len(list((out / "report" / "replays").glob("*.html"))) == 6 * len(RATIOS) + 1  # Exp 1 samples + Exp 2
    browser_page.screenshot("report.png")
    assert browser_page.errors == []


def test_reproduce_runs_the_sweeps_then_the_report_and_resumes(tmp_path):
    cmd = [sys.executable, "-m", "shepherding", "reproduce", "--scale", "quick", "--only", "exp1", "--out",
           str(tmp_path), "--no-replays", "--profile", "paper"]  # fmt: skip
    first = subprocess.run(cmd, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    n = experiment("exp1", "quick").n_runs
    assert f"exp1: {n}/{n} runs stored ({n} this session" in first.stderr
    assert (tmp_path / "report" / "index.html").exists() and not (tmp_path / "report" / "replays").exists()
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 0 and f"exp1: {n}/{n} runs stored (0 this session" in again.stderr
    page = (tmp_path / "report" / "index.html").read_text()
    assert "Not run: no exp0 store found" in page and "Not run: no exp2 store found" in page


# The report's building blocks, without a store ------------------------------------------------------------------


def test_tables_print_negative_zero_as_zero():
    from shepherding.report.html import claims_table, table

    df = pd.DataFrame({"x": [-0.001, -0.0, -1.0, 0.004], "t": ["Spearman -0.00", "[-0.0, 2]", "-0.05", "P1-0"]})
    html = table(df)
    assert [float(v) for v in re.findall(r"<td class=\"\">(.*?)</td>", html)] == [0.0, 0.0, -1.0, 0.0]
    assert NEGATIVE_ZERO.findall(html) == [] and "-1.00" in html and "-0.05" in html and "P1-0" in html
    claims = pd.DataFrame([{"experiment": "exp2", "claim": "c", "reading": "r", "holds": True,
                            "evidence": "Spearman -0.00; slope -0.0"}])  # fmt: skip
    assert "Spearman 0.00; slope 0.0" in claims_table(claims)


def test_fig9a_draws_fits_only_where_they_are_completion_times():
    """A fit whose left segment starts at -1000 steps at 0% density: nothing is drawn below 0, and no fit beyond
    the densities it was fitted to."""
    from shepherding.report import figures as F

    dens = np.array([0.0, 0.01, 0.02, 0.03, 0.04])
    by_pattern = pd.DataFrame(
        {"pattern": "P1", "n_dogs": 1, "density": dens, "mean_steps": [100, 150, 900, 1900, 2000]}
    )
    phase = pd.DataFrame([{"n_dogs": 1, "breakpoint": 3.0, "intercept": -1000.0, "left_slope": 950.0,
                           "right_slope": 100.0, "rmse": 1.0}])  # fmt: skip
    fig = F.fig9a(by_pattern, phase)
    ax = fig.axes[0]
    fit = next(line for line in ax.lines if line.get_linestyle() == "--")
    x, y = np.asarray(fit.get_xdata(), float), np.asarray(fit.get_ydata(), float)
    assert np.nanmin(y) >= 0 and np.isnan(y[x < 1000 / 950]).all() and np.isfinite(y[x > 1.1]).all()
    assert x.min() >= 0 and x.max() <= 4
    assert ax.get_ylim()[0] == 0 and ax.get_ylim()[1] == pytest.approx(1.05 * 2000)


def test_publish_exp2_writes_the_docs_and_the_readme_section(reproduced, tmp_path, monkeypatch):
    """benchmarks/publish_exp2.py on a small Exp 2 store: a compacted copy, the summary, tables, figures, and the
    README's section between its markers (rewritten, the rest of the README untouched)."""
    out, _ = reproduced
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import publish_exp2

    readme = tmp_path / "README.md"
    readme.write_text(f"before\n{publish_exp2.BEGIN}\nstale\n{publish_exp2.END}\nafter\n")
    docs, images = tmp_path / "docs", tmp_path / "images"
    args = ["--store", str(out / "exp2"), "--docs", str(docs), "--images", str(images), "--readme", str(readme)]
    assert publish_exp2.main([*args, "--wall", "measured: 1 s"]) == 0
    copy, original = Store(docs / "exp2"), Store(out / "exp2")
    assert len(copy.shards()) == 1 and not (docs / "exp2" / "_lock").exists()
    key = ["run_id", "steps", "success", "fraction_in_goal"]
    pd.testing.assert_frame_equal(
        copy.read()[key].sort_values("run_id").reset_index(drop=True),
        original.read()[key].sort_values("run_id").reset_index(drop=True),
    )
    summary = json.loads((docs / "summary.json").read_text())
    assert summary["runs"] == {"exp2": len(original.read())} and summary["report_seconds"] > 0
    assert (docs / "tables" / "exp2_table4.csv").exists() and (docs / "tables" / "claims.csv").exists()
    for name in ("exp2-fig8.png", "exp2-fig9a.png", "exp2-fig9c.png"):
        assert (images / name).stat().st_size > 1000
    text = readme.read_text()
    assert text.startswith("before\n") and text.endswith("\nafter\n") and "stale" not in text
    section = text.split(publish_exp2.BEGIN)[1].split(publish_exp2.END)[0]
    assert "Table 4, first crossing" in section and "Table 4, last occurrence" in section
    assert "Phase transition (P1)" in section and "claims at paper scale" in section and "measured: 1 s" in section
    rows = [line for line in section.splitlines() if line.startswith(f"| {DOGS[0]} |")]
    assert len(rows) == 3  # Table 4 twice, the phase transition once
    assert (docs / "README.md").read_text().startswith("# Exp 2 at paper scale")
    assert publish_exp2.main(args) == 0  # again, in place: the store is already there and compacted
    assert len(Store(docs / "exp2").shards()) == 1
