"""``shepherding report DIR``: the paper's results beside ours, as one HTML page.

Reads the stores under DIR (``DIR/exp0``, ``DIR/exp1``, ``DIR/exp2``, as ``shepherding reproduce`` writes
them, or any folders whose manifests name those experiments), analyses them (``shepherding.analysis``),
draws the figures, checks the paper's claims and writes ``DIR/report/``: ``index.html``, ``figures/`` (PNG
and SVG), ``tables/`` (a CSV of every table), ``samples/`` (trajectories of the sample runs) and ``replays/``.
``index.html`` embeds its CSS and PNG figures and needs no network; the replays (about 1 MB each, so a page
holding them all would be tens of MB), SVGs and CSVs are separate files it links to, and the page says so.
"""

from __future__ import annotations

import errno
import json
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from shepherding.analysis import published as pub
from shepherding.analysis.claims import check_claims, claim_counts
from shepherding.analysis.dispersion import dispersion_values
from shepherding.analysis.paper import TABLE3_COLUMNS, analyse_exp0, analyse_exp1, analyse_exp2
from shepherding.analysis.thresholds import TARGETS
from shepherding.experiments.store import Store, StoreError
from shepherding.report import figures as F
from shepherding.report import samples
from shepherding.report.html import claims_table, esc, figure, page, table

EXPERIMENTS = ("exp0", "exp1", "exp2")
CAPTION = {
    "fig5a": "Fig. 5a: mean completion time (failures at 2000) against N, 95% bootstrap bands",
    "fig5b": "Fig. 5b: successful runs out of each condition's runs, 95% Wilson intervals",
    "table3_fits": "Table 3 fits drawn over our means (paper's parabola dashed)",
    "fig7": "Fig. 7: replicate 0 of each pattern (rows) at low, middle and high speed ratio (columns)",
    "fig8": "Fig. 8: success rate against obstacle density per number of dogs, one panel per pattern",
    "fig9a": "Fig. 9a: P1 mean completion time (failures at the cap) against density; dashed: two-segment fits",
    "fig9c": "Fig. 9c: success rate (all patterns) against number of dogs, per density",
}
TABLE4_NOTE = (
    "<p>First crossing = the largest density up to which every density meets the target (Table 4's definition); "
    "last occurrence = the largest density that meets it. '-' = none does; '>D' = even the largest tested density "
    "D does (the paper's '>10%'). Success rates pooled over the pattern set.</p>"
)
VERDICT = {True: "holds", False: "does not hold", None: "cannot be checked"}
TARGET_LABEL = {"sr100": "SR = 100%", "sr90": "SR >= 90%", "sr50": "SR >= 50%", "sr_gt0": "SR > 0"}


def find_stores(folder: str | Path) -> dict[str, Store]:
    """The stores of the paper's experiments under ``folder`` (itself, or one level down), by experiment."""
    folder = Path(folder)
    candidates = [folder, *sorted(p for p in folder.iterdir() if p.is_dir())] if folder.is_dir() else []
    found: dict[str, Store] = {}
    for path in candidates:
        store = Store(path)
        if not store.exists():
            continue
        name = store.manifest()["experiment"]["name"]
        if name in EXPERIMENTS and name not in found:
            found[name] = store
    return found


class Report:
    """Collects sections, figures and tables while the page is built."""

    def __init__(self, out: Path):
        self.out = out
        self.figdir = out / "figures"
        self.tabdir = out / "tables"
        self.tabdir.mkdir(parents=True, exist_ok=True)
        self.figures: dict[str, Path] = {}
        self.tables: dict[str, Path] = {}
        self.replays: list[Path] = []

    def fig(self, fig, name: str, caption: str) -> str:
        paths = F.save(fig, self.figdir, name)
        self.figures[name] = paths["png"]
        return figure(paths["png"], paths["svg"], name, caption)

    def csv(self, df: pd.DataFrame, name: str) -> str:
        path = self.tabdir / f"{name}.csv"
        df.to_csv(path, index=False)
        self.tables[name] = path
        return f'<p class="note">CSV: <a href="tables/{esc(path.name)}">{esc(path.name)}</a></p>'


def write_report(
    folder: str | Path,
    *,
    replays: bool = True,
    progress: Callable[[str], None] | None = None,
    out: str | Path | None = None,
) -> Path:
    """Analyse the stores under ``folder`` and write ``out/index.html`` (default ``folder/report``); returns its
    path. Only reads the stores, so they may be read-only (then pass ``out``)."""
    folder = Path(folder)
    target = Path(out) if out is not None else folder / "report"
    try:
        return _write_report(folder, target, replays, progress)
    except OSError as e:
        writing = e.errno in (errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOSPC, errno.EDQUOT)
        if not writing and not str(e.filename or "").startswith(str(target)):
            raise
        hint = "" if out is not None else "; pass --out DIR to write it elsewhere"
        raise StoreError(f"cannot write the report into {target}: {e.strerror or e}{hint}") from None


def _write_report(folder: Path, target: Path, replays: bool, progress: Callable[[str], None] | None) -> Path:
    say = progress or (lambda _msg: None)
    stores = find_stores(folder)
    if not stores:
        raise StoreError(
            f"{folder}: no results of exp0, exp1 or exp2 here; run `shepherding reproduce --out {folder}` "
            f"or `shepherding sweep exp1 --out {folder / 'exp1'}` first"
        )
    rep = Report(target)
    runs = {name: store.read() for name, store in stores.items()}
    analyses: dict[str, dict[str, pd.DataFrame]] = {}
    sections: list[tuple[str, str, str]] = [("config", "Run configuration", _config(stores, runs, rep))]

    say("exp0")
    if "exp0" in runs:
        analyses["exp0"] = analyse_exp0(runs["exp0"])
    sections.append(("exp0", "Exp 0: model comparison (Fig. 5)", _exp0(analyses.get("exp0"), rep)))
    say("exp1")
    if "exp1" in runs:
        analyses["exp1"] = analyse_exp1(runs["exp1"])
    sections.append(("exp1", "Exp 1: speed ratio x pattern (Table 3, Figs 6-7)",
                     _exp1(analyses.get("exp1"), runs.get("exp1"), stores.get("exp1"), rep, replays)))  # fmt: skip
    say("exp2")
    if "exp2" in runs:
        analyses["exp2"] = analyse_exp2(runs["exp2"])
    sections.append(("exp2", "Exp 2: dogs x obstacle density (Table 4, Figs 8-9)",
                     _exp2(analyses.get("exp2"), stores.get("exp2"), rep, replays)))  # fmt: skip
    say("claims")
    claims = check_claims(analyses)
    sections.append(("claims", "The paper's claims", _claims(claims, rep)))
    sections.append(("files", "Files", _files(rep)))
    intro = (
        '<p class="note">El-Fiqi et al. 2020, "The Limits of Reactive Shepherding Approaches for Swarm Guidance" '
        "(IEEE Access 8:214658): every table and figure of the paper's results beside ours, with the difference. "
        f"Stores read: {', '.join(f'<code>{esc(s.folder)}</code>' for s in stores.values())}.</p>"
        + _what_is_embedded(rep)
    )
    index = rep.out / "index.html"
    index.write_text(page("Reproduction report: the limits of reactive shepherding", sections, intro), "utf-8")
    (rep.out / "summary.json").write_text(
        json.dumps(
            {
                "experiments": sorted(stores),
                "claims": claim_counts(claims),
                "claims_checked": [
                    {
                        "experiment": c.experiment,
                        "claim": c.claim,
                        "reading": c.reading,
                        "verdict": VERDICT[c.holds if c.holds in (True, False) else None],
                        "evidence": c.evidence,
                    }
                    for c in claims.itertuples()
                ],
                "runs": {name: len(df) for name, df in runs.items()},
                "figures": sorted(rep.figures),
                "tables": sorted(rep.tables),
            },
            indent=2,
        )
    )
    return index


# --- sections ------------------------------------------------------------------------------------------------


def _config(stores: dict[str, Store], runs: dict[str, pd.DataFrame], rep: Report) -> str:
    rows, switch_rows = [], []
    for name, store in stores.items():
        m = store.manifest()
        df = runs[name]
        errors = int(df.error.notna().sum()) if "error" in df else 0
        rows.append(
            {
                "experiment": name,
                "folder": str(store.folder),
                "runs stored": len(df),
                "runs planned": m.get("total_runs"),
                "errors": errors,
                "replicates": m["experiment"].get("replicates"),
                "profile": ", ".join(sorted(df.profile.dropna().unique())) if len(df) else "-",
                "package": m.get("package_version"),
                "git commit": (m.get("git_commit") or "-")[:12] + (" (+ local changes)" if m.get("git_dirty") else ""),
                "created": m.get("created"),
            }
        )
        for col in sorted(c for c in df.columns if c.startswith("switches.")):
            switch_rows.append({"experiment": name, "switch": col[9:], "value": ", ".join(map(str, df[col].unique()))})
    cfg = pd.DataFrame(rows)
    sw = pd.DataFrame(switch_rows)
    axes = "".join(
        f"<li><b>{esc(n)}</b>: {esc(s.manifest()['experiment'].get('description', ''))}; axes "
        + ", ".join(f"{esc(k)} ({len(v)} values)" for k, v in s.manifest()["experiment"].get("axes", []))
        + "</li>"
        for n, s in stores.items()
    )
    sw_wide = sw.pivot_table(index="switch", columns="experiment", values="value", aggfunc="first").reset_index()
    return (
        table(cfg, "config-table") + rep.csv(cfg, "configuration") + f"<ul>{axes}</ul>"
        "<h3>Parameter switches</h3>" + table(sw_wide, "switches-table") + rep.csv(sw, "switches")
    )


def _missing(name: str) -> str:
    return (
        f'<p class="note">Not run: no {name} store found. Run <code>shepherding sweep {name} --out DIR/{name}</code> '
        "(or <code>shepherding reproduce</code>) and report again.</p>"
    )


def _exp0(a: dict | None, rep: Report) -> str:
    if a is None:
        return _missing("exp0")
    fig5 = a["fig5"]
    cols = ["variant", "n_sheep", "runs", "successes", "success_rate", "sr_lo", "sr_hi", "mean_steps", "mean_lo",
            "mean_hi", "max_steps_seen"]  # fmt: skip
    paper = pub.published()["exp0_comparison"]
    below = paper["proposed"]["all_runs_complete_below_steps"]
    strombom = esc(paper["strombom_n_half_and_three_quarter"]["claim"])
    note = (
        f"<p>Paper: the proposed model completes every run in fewer than {below} steps (success rate 100% at every "
        f'N); Strömbom "{strombom}". The checks are in <a href="#claims">the claims</a>.</p>'
    )
    return (
        note
        + rep.fig(F.fig5a(fig5), "fig5a", CAPTION["fig5a"])
        + rep.fig(F.fig5b(fig5), "fig5b", CAPTION["fig5b"])
        + table(fig5[cols], "fig5-table")
        + rep.csv(fig5, "exp0_fig5")
    )


def _exp1(a: dict | None, runs: pd.DataFrame | None, store: Store | None, rep: Report, replays: bool) -> str:
    if a is None:
        return _missing("exp1")
    t3 = a["table3"]
    wide = t3[["pattern"]].copy()
    for col in TABLE3_COLUMNS:
        wide[f"{col} ours"] = t3[col]
        wide[f"{col} paper"] = t3[f"paper_{col}"]
        wide[f"{col} diff"] = t3[f"diff_{col}"]
    wide["lin_rmse over runs"] = t3.lin_rmse_runs
    wide["par_rmse over runs"] = t3.par_rmse_runs
    html = [
        "<h3 id='table3'>Table 3: fits of mean completion time against speed ratio</h3>",
        "<p>y1 = a1 x + a2 (linear), y2 = a3 (x - a4)^2 + a5 (parabolic), least squares over the ratios of each "
        f"pattern ({int(t3.n_ratios.max())} ratios here; the paper's 41 at paper scale); diff = ours - paper. "
        "RMSE is over the per-ratio means (docs/model.md#metric-fits); the last two columns give the same curves' "
        "RMSE over the individual runs, which includes the run-to-run spread.</p>",
        table(wide, "table3-table"),
        rep.csv(t3, "exp1_table3"),
        "<h3 id='table3-points'>Mean completion time at selected ratios, ours beside the paper's parabola</h3>",
        table(a["table3_points"], "table3-points-table"),
        rep.csv(a["table3_points"], "exp1_table3_points"),
        rep.fig(
            F.fig_table3(a["means"], t3), "table3_fits", "Table 3 fits drawn over our means (paper's parabola dashed)"
        ),
        rep.csv(a["means"], "exp1_means"),
        "<h3 id='fig6'>Fig. 6: index of dispersion</h3>",
    ]
    if "dispersion" in a:
        values = dispersion_values(runs)
        for subset, letter, what in (("all", "a", "all samples"), ("top25", "b", "top 25%"), ("top5", "c", "top 5%")):
            html.append(
                rep.fig(F.fig6(values, subset), f"fig6{letter}", f"Fig. 6{letter}: index of dispersion, {what}")
            )
        html += [table(a["dispersion"], "dispersion-table"), rep.csv(a["dispersion"], "exp1_dispersion")]
    else:
        html.append('<p class="note">No dispersion samples in this store (written before they were stored).</p>')
    html.append("<h3 id='fig7'>Fig. 7: trajectory footprints of sample runs</h3>")
    picked = samples.pick_exp1(store)
    trajs = samples.trajectories(picked, rep.out / "samples")
    ratios = sorted({r.scenario.speed_ratio for r in picked})
    fig7 = F.fig7(trajs, [samples.label(r) for r in picked], ncols=len(ratios))
    html.append(rep.fig(fig7, "fig7", f"{CAPTION['fig7']}: {F.fig7_key(trajs)}"))
    if replays:
        html.append(_replays(rep, picked, trajs))
    return "".join(html)


def _replays(rep: Report, picked, trajs) -> str:
    try:
        from shepherding.viz import write_replay
    except ImportError:  # the viewer is part of the package; this only guards a partial install
        return ""
    links = []
    folder = rep.out / "replays"
    folder.mkdir(exist_ok=True)
    for r, tr in zip(picked, trajs, strict=True):
        name = f"{samples.label(r).replace(' ', '_').replace('=', '').replace('%', 'pc')}_{r.run_id[:8]}.html"
        path = write_replay(tr, folder / name, title=samples.label(r))
        rep.replays.append(path)
        links.append((samples.label(r), f"replays/{name}", path.stat().st_size))
    first = links[0][1] if links else ""
    items = "".join(f'<li><a href="{esc(href)}">{esc(lab)}</a> ({_size(size)})</li>' for lab, href, size in links)
    return (
        "<h3 id='replays'>Replays of the sample runs</h3><p>Each replay is an interactive player in a separate HTML "
        f"file under <code>replays/</code> ({len(links)} here, {_size(sum(s for *_, s in links))}), which holds its "
        "run and its player and needs no network; it is not embedded in this page."
        + (" The frame below loads the first." if first else "")
        + "</p>"
        f"<ul>{items}</ul>" + (f'<iframe title="replay" src="{esc(first)}"></iframe>' if first else "")
    )


def _size(n_bytes: int) -> str:
    return f"{n_bytes / 1e6:.1f} MB" if n_bytes >= 1e5 else f"{n_bytes / 1e3:.0f} kB"


def _what_is_embedded(rep: Report) -> str:
    """Which files the page holds and which it only links to (so a user knows what to copy)."""
    replays = sum(p.stat().st_size for p in rep.replays)
    separate = (
        "the SVG figures (<code>figures/</code>), the CSV tables (<code>tables/</code>), the sample runs' "
        "trajectories (<code>samples/</code>)"
    )
    if rep.replays:
        separate += f" and the {len(rep.replays)} replays (<code>replays/</code>, {_size(replays)})"
    return (
        '<p class="note">This page embeds its style and its PNG figures and needs no network; '
        f"{separate} are separate files beside it: copy the whole <code>report/</code> folder to keep its links.</p>"
    )


def _exp2(a: dict | None, store: Store | None, rep: Report, replays: bool) -> str:
    if a is None:
        return _missing("exp2")
    t4 = a["table4"]
    html = ["<h3 id='table4'>Table 4: obstacle-density thresholds (%) per number of dogs</h3>", TABLE4_NOTE]
    for definition in ("first_crossing", "last_occurrence"):
        for patterns in ("P1", "pooled"):
            sub = t4[(t4.definition == definition) & (t4.patterns == patterns)]
            if sub.empty:
                continue
            wide = sub[["n_dogs"]].copy()
            for t in TARGETS:
                wide[f"{TARGET_LABEL[t]} ours"] = sub[f"{t}_display"]
                wide[f"{TARGET_LABEL[t]} paper"] = sub[f"paper_{t}_display"]
                wide[f"{TARGET_LABEL[t]} diff"] = sub[f"diff_{t}"]
            html.append(
                f"<h4>{definition.replace('_', ' ')}, {'P1' if patterns == 'P1' else 'pooled over patterns'}</h4>"
            )
            html.append(table(wide, f"table4-{definition}-{patterns}", digits=1))
    html.append(rep.csv(t4, "exp2_table4"))
    html.append(rep.fig(F.fig8(a["success_by_pattern"]), "fig8", CAPTION["fig8"]))
    html.append(rep.csv(a["success_by_pattern"], "exp2_success_by_pattern"))
    html.append(rep.fig(F.fig9a(a["success_by_pattern"], a["phase"]), "fig9a", CAPTION["fig9a"]))
    html.append("<h3 id='phase'>The phase transition (P1)</h3>")
    pt = pub.published()["exp2_multi_dog"]["phase_transition"]
    brk = 100 * pt["fig9a_gradient_break_density"]
    html.append(
        f"<p>Paper: {esc(pt['abstract'])}; the gradient of Fig. 9a breaks at ≈{brk:g}% for 1-3 and 8-10 dogs; "
        f"{esc(pt['conclusion'])}.</p>"
    )
    if not a["phase"].empty:
        html += [table(a["phase"], "phase-table"), rep.csv(a["phase"], "exp2_phase_transition")]
    html.append("<h4>Density from which all P1 runs fail (Fig. 8a text)</h4>")
    html += [table(a["all_fail_P1"], "all-fail-table", digits=1), rep.csv(a["all_fail_P1"], "exp2_all_fail_P1")]
    html.append(rep.fig(F.fig9c(a["success_pooled"]), "fig9c", CAPTION["fig9c"]))
    html.append(rep.csv(a["success_pooled"], "exp2_success_pooled"))
    if replays and store is not None:
        picked = samples.pick_exp2(store)
        if picked:
            html.append(_replays(rep, picked, samples.trajectories(picked, rep.out / "samples")))
    return "".join(html)


def _claims(claims: pd.DataFrame, rep: Report) -> str:
    if claims.empty:
        return "<p>No experiment to check.</p>"
    c = claim_counts(claims)
    return (
        f"<p><b>{c['holds']}</b> hold, <b>{c['fails']}</b> do not hold, <b>{c['unchecked']}</b> cannot be checked "
        "from these runs "
        f"(out of {len(claims)}).</p>" + claims_table(claims) + rep.csv(claims, "claims")
    )


def _files(rep: Report) -> str:
    items = "".join(f'<li><a href="tables/{esc(p.name)}">{esc(p.name)}</a></li>' for p in rep.tables.values())
    figs = "".join(
        f'<li>{esc(n)}: <a href="figures/{esc(n)}.png">PNG</a> <a href="figures/{esc(n)}.svg">SVG</a></li>'
        for n in rep.figures
    )
    return f"<h3>Tables (CSV)</h3><ul>{items}</ul><h3>Figures</h3><ul>{figs}</ul>"
