"""Publish Exp 2 at paper scale into the repository: the store, the report's summary and tables, the figures, and
the Markdown tables of the README.

    python benchmarks/publish_exp2.py --store results/exp2 [--docs docs/paper-scale] [--images docs/images]

1. Copies the store at ``--store`` (a finished or partial ``shepherding sweep exp2 --scale paper``) into
   ``DOCS/exp2`` compacted (``shepherding compact``: a few zstd shards, the same rows), unless it is already there.
2. Writes the report (``shepherding report``, without replays) into a temporary folder, timed, and copies
   ``summary.json`` and the CSV tables into ``DOCS/``, and Figs. 8, 9a and 9c into ``IMAGES/exp2-*.png``.
3. Writes ``DOCS/README.md``: Table 4 under both threshold definitions, P1 and pooled, beside the paper's; the
   phase transition beside the paper's; the claims checklist with its verdicts; and the run's provenance (the
   sessions of the manifest). The main README's Exp 2 section is the same Markdown, between the markers
   ``<!-- exp2-paper-scale:begin -->`` and ``<!-- exp2-paper-scale:end -->``, which this script rewrites.

``--wall "TEXT"`` adds the measured wall time of the sweep (the sum of its sessions) to the provenance line.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from shepherding.analysis import published as pub
from shepherding.analysis.thresholds import TARGETS
from shepherding.experiments.store import MANIFEST, Store
from shepherding.report.paper import write_report

ROOT = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- exp2-paper-scale:begin -->", "<!-- exp2-paper-scale:end -->"
LABEL = {"sr100": "SR = 100%", "sr90": "SR ≥ 90%", "sr50": "SR ≥ 50%", "sr_gt0": "SR > 0"}
FIGURES = {"fig8": "exp2-fig8.png", "fig9a": "exp2-fig9a.png", "fig9c": "exp2-fig9c.png"}
VERDICT = {"holds": "holds", "does not hold": "**does not hold**", "cannot be checked": "cannot be checked"}


def publish_store(source: Path, target: Path) -> str:
    """Copy ``source`` into ``target`` compacted; returns what was done, in words."""
    if source.resolve() != target.resolve():
        src = Store(source)
        src.manifest()
        scan = src.scan()
        if scan.problems:
            sys.exit(f"{source}: {src.problem_text(scan.problems)}")
        if target.exists():
            shutil.rmtree(target)
        target.mkdir(parents=True)
        shutil.copy2(source / MANIFEST, target / MANIFEST)
        for shard in scan.shards:
            shutil.copy2(shard, target / shard.name)
    store = Store(target)
    with store.locked():
        done = store.compact()
    (target / "_lock").unlink(missing_ok=True)  # an empty lock file; the next writer creates it again
    return str(done)


def threshold(v: str) -> str:
    """A Table 4 display value ('1', '0.8', '>10', '-', '') with one decimal, as the paper prints them."""
    v = str(v).strip()
    if v in ("", "-", "nan", "None"):
        return "-"
    above = v.startswith(">")
    try:
        x = float(v.lstrip(">"))
    except ValueError:
        return v
    return (">" if above else "") + (f"{x:g}" if above and x == int(x) else f"{x:.1f}")


def cell(values: list[str]) -> str:
    return " / ".join(threshold(v) for v in values)


def table4_markdown(t4: pd.DataFrame) -> str:
    out = []
    for definition, title in (
        ("first_crossing", "first crossing (Table 4's definition: every density up to it meets the target)"),
        ("last_occurrence", "last occurrence (the largest density that meets the target)"),
    ):
        sub = t4[t4.definition == definition]
        p1 = sub[sub.patterns == "P1"].set_index("n_dogs")
        pooled = sub[sub.patterns == "pooled"].set_index("n_dogs")
        out.append(f"**Table 4, {title}.** Density thresholds (%), each cell P1 / pooled over P1-P6 / paper.\n")
        out.append("| M | " + " | ".join(LABEL[t] for t in TARGETS) + " |")
        out.append("|---|" + "---|" * len(TARGETS))
        for m in sorted(p1.index):
            cells = [cell([str(p1.at[m, f"{t}_display"]), str(pooled.at[m, f"{t}_display"]),
                           str(p1.at[m, f"paper_{t}_display"])]) for t in TARGETS]  # fmt: skip
            out.append(f"| {m} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def _num(v, digits: int = 1) -> str:
    return "-" if v is None or pd.isna(v) else f"{v:.{digits}f}"


def phase_markdown(phase: pd.DataFrame) -> str:
    pt = pub.published()["exp2_multi_dog"]["phase_transition"]
    lines = [
        f"**Phase transition (P1).** The paper: {pt['abstract']}; Fig. 9a's gradient breaks at density "
        f"≈{100 * pt['fig9a_gradient_break_density']:g}% for 1-3 and 8-10 dogs; {pt['conclusion']}. Ours: a "
        "continuous two-segment least-squares fit of P1's mean completion time (failures at the cap) against "
        "density, per number of dogs, with the breakpoint's 95% interval from resampling the runs of each density; "
        "and the two density readings of the text. Densities in %, slopes in steps per % of density.\n",
        "| M | breakpoint [95% interval] | slope below / above | SR < 90% from (ours / paper) | "
        "mean ≤ 2000 steps up to (ours / paper) |",
        "|---|---|---|---|---|",
    ]
    for r in phase.itertuples():
        lines.append(
            f"| {r.n_dogs} | {_num(r.breakpoint)} [{_num(r.bp_lo)}, {_num(r.bp_hi)}] | "
            f"{_num(r.left_slope, 0)} / {_num(r.right_slope, 0)} | "
            f"{_num(r.sr_below_90_from)} / {_num(r.paper_sr_below_90_from)} | "
            f"{_num(r.mean_le_2000_up_to)} / {_num(r.paper_mean_le_2000_up_to)} |"
        )
    return "\n".join(lines) + "\n"


def claims_markdown(summary: dict) -> str:
    exp2 = [c for c in summary["claims_checked"] if c["experiment"] == "exp2"]
    counts = {v: sum(c["verdict"] == v for c in exp2) for v in VERDICT}
    lines = [
        f"**The paper's Exp 2 claims at paper scale:** {counts['holds']} hold, {counts['does not hold']} do not "
        f"hold, {counts['cannot be checked']} cannot be checked.\n",
        "| claim | our reading | verdict | evidence |",
        "|---|---|---|---|",
    ]
    for c in exp2:
        row = [c["claim"], c["reading"], VERDICT[c["verdict"]], c["evidence"]]
        lines.append("| " + " | ".join(str(v).replace("|", "\\|").replace("\n", " ") for v in row) + " |")
    return "\n".join(lines) + "\n"


def provenance(store: Store, runs: int, wall: str | None) -> str:
    m = store.manifest()
    sessions = m.get("sessions", [])
    commits = sorted({str(s.get("git_commit") or "?")[:7] for s in sessions})
    text = (
        f"{runs:,} of {m['total_runs']:,} runs ({m['experiment']['replicates']} replicates of every condition), "
        f"`paper` profile, swept in {len(sessions)} session(s) at commit(s) {', '.join(f'`{c}`' for c in commits)} "
        f"on {m.get('machine', {}).get('cpus', '?')} cores"
    )
    if wall:
        text += f"; {wall}"
    return text + "."


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", type=Path, required=True, help="the Exp 2 store (paper scale)")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "paper-scale")
    ap.add_argument("--images", type=Path, default=ROOT / "docs" / "images")
    ap.add_argument("--readme", type=Path, default=ROOT / "README.md")
    ap.add_argument("--wall", default=None, help="the measured wall time of the sweep, in words")
    args = ap.parse_args(argv)
    docs, images = args.docs, args.images
    docs.mkdir(parents=True, exist_ok=True)
    images.mkdir(parents=True, exist_ok=True)
    print(f"store: {publish_store(args.store, docs / 'exp2')}")
    store = Store(docs / "exp2")
    with tempfile.TemporaryDirectory() as tmp:
        top = Path(tmp)
        (top / "exp2").symlink_to((docs / "exp2").resolve(), target_is_directory=True)
        started = time.perf_counter()
        index = write_report(top, replays=False, out=top / "report")
        took = time.perf_counter() - started
        rep = index.parent
        summary = json.loads((rep / "summary.json").read_text())
        summary["report_seconds"] = round(took, 1)
        (docs / "summary.json").write_text(json.dumps(summary, indent=2, ensure_ascii=False) + "\n")
        tables = docs / "tables"
        shutil.rmtree(tables, ignore_errors=True)
        shutil.copytree(rep / "tables", tables)
        for name, file in FIGURES.items():
            shutil.copy2(rep / "figures" / f"{name}.png", images / file)
        t4 = pd.read_csv(tables / "exp2_table4.csv", dtype=str).astype({"n_dogs": int})
        phase = pd.read_csv(tables / "exp2_phase_transition.csv")
    print(f"report: {took:.1f} s")
    runs = summary["runs"]["exp2"]
    body = "\n".join(
        [
            provenance(store, runs, args.wall),
            "",
            table4_markdown(t4),
            phase_markdown(phase),
            claims_markdown(summary),
            "Figs. 8, 9a and 9c: " + ", ".join(f"[{n}](docs/images/{f})" for n, f in FIGURES.items()) + ". "
            "The CSV tables and `summary.json` are in [docs/paper-scale/](docs/paper-scale/); the store is "
            "`docs/paper-scale/exp2` (rebuild the whole report in seconds with "
            "`shepherding report docs/paper-scale --out exp2-report`).",
        ]
    )
    page = "# Exp 2 at paper scale\n\n" + body.replace("](docs/", "](../") + "\n\n"
    page += "![Fig. 8](../images/exp2-fig8.png)\n\n![Fig. 9a](../images/exp2-fig9a.png)\n\n"
    page += "![Fig. 9c](../images/exp2-fig9c.png)\n"
    (docs / "README.md").write_text(page)
    readme = args.readme.read_text()
    if BEGIN in readme and END in readme:
        head, rest = readme.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        args.readme.write_text(f"{head}{BEGIN}\n{body}\n{END}{tail}")
        print(f"{args.readme}: Exp 2 section rewritten")
    else:
        print(f"{args.readme}: no {BEGIN} marker; the section is in {docs / 'README.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
