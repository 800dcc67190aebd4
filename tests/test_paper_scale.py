"""The shipped paper-scale Exp 2 results: the store in docs/paper-scale/exp2 is whole and valid, and the README's
and docs' tables are what benchmarks/publish_exp2.py makes from it (regenerated, not typed in)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from shepherding.experiments import experiment
from shepherding.experiments.store import Store

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs" / "paper-scale"
STORE = DOCS / "exp2"


def test_the_shipped_store_is_the_whole_experiment_compacted():
    store = Store(STORE)
    manifest = store.manifest()
    assert manifest["scale"] == "paper" and manifest["experiment"] == experiment("exp2", "paper").to_dict()
    df = store.read(columns=["run_id", "n_dogs", "density", "pattern", "error"])
    assert len(df) == manifest["total_runs"] == 91_800 and df.run_id.is_unique and df.error.isna().all()
    assert df.groupby(["n_dogs", "density", "pattern"]).size().eq(30).all()
    size = sum(p.stat().st_size for p in store.shards())
    assert size <= 25e6 and len(store.shards()) <= 3


def test_the_summary_and_tables_are_the_stores(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import publish_exp2

    readme = tmp_path / "README.md"
    readme.write_text(f"{publish_exp2.BEGIN}\n{publish_exp2.END}\n")
    docs = tmp_path / "docs"
    args = ["--store", str(STORE), "--docs", str(docs), "--images", str(tmp_path / "img"), "--readme", str(readme)]
    assert publish_exp2.main(args) == 0
    rows = [line for line in readme.read_text().splitlines() if line.startswith("| ") and "---" not in line]
    assert len(rows) > 40
    for shipped in (ROOT / "README.md", DOCS / "README.md"):
        text = shipped.read_text(encoding="utf-8")
        missing = [row for row in rows if row not in text.replace("](../", "](docs/")]
        assert not missing, f"{shipped.name} differs from publish_exp2.py's output:\n" + "\n".join(missing[:5])
    ours, shipped = json.loads((docs / "summary.json").read_text()), json.loads((DOCS / "summary.json").read_text())
    for key in ("claims", "claims_checked", "runs", "tables", "figures"):
        assert ours[key] == shipped[key], key
    for csv in (docs / "tables").glob("*.csv"):
        if csv.name != "configuration.csv":  # it names the folder the store was read from
            # the same table; fitted numbers to 1e-9 relative: least squares' last bits follow the CPU's BLAS
            # kernels (an AVX2 host and an AVX-512 one differ there), and the tables print every digit
            made, kept = pd.read_csv(csv), pd.read_csv(DOCS / "tables" / csv.name)
            pd.testing.assert_frame_equal(made, kept, check_exact=False, rtol=1e-9, atol=0.0, obj=csv.name)


@pytest.mark.parametrize("name", ["exp2-fig8.png", "exp2-fig9a.png", "exp2-fig9c.png"])
def test_the_figures_are_shipped(name):
    assert (ROOT / "docs" / "images" / name).stat().st_size > 10_000
