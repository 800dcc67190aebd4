"""The leaderboard page of a suite run: one self-contained HTML file (docs/suite.md#report).

It reads what ``suite run`` wrote (``_suite.toml``, ``_strategies.json`` and one results store per strategy) and
writes, per task and tier, each strategy's success rate with its Wilson 95% interval and its mean completion time
with a percentile-bootstrap 95% interval (failures counted at the step cap, the paper's convention); a ranking
with a per-task win/loss table; a calibration plot of each task's intended reference success against the
reference's success measured on the evaluation seeds; and a replay of one run per task. Figures are PNG data URIs
and each replay page is embedded (base64) and opened in a frame on demand, so the page needs no other file and no
network.

Nothing here simulates except the replays: one run per task, re-simulated exactly from its seed.
"""

from __future__ import annotations

import base64
import io
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from shepherding.analysis.summary import condition_summary, wilson_interval
from shepherding.report.html import esc, number, table

REPLAY_STEPS = 1500  # a replay shows at most this many steps of its run (its first ones; the run is not changed)
N_BOOT = 2000


@dataclass(frozen=True)
class SuiteRun:
    """What one ``suite run`` folder holds, read and checked."""

    folder: Path
    suite: Any  # shepherding.suite.format.Suite
    strategies: dict[str, dict[str, Any]]  # slug -> {"strategy": name, "load": ..., "description", "skipped": [...]}
    runs: pd.DataFrame  # one row per stored run: slug, strategy, task, seed, success, steps, error


def read_suite_run(folder: str | Path) -> SuiteRun:
    """Read a ``suite run`` output folder; a missing or foreign folder is a ValueError naming what is missing."""
    from shepherding.experiments.store import Store
    from shepherding.suite.format import load_suite

    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder}: no such folder (give the --out folder of `shepherding suite run`)")
    suite_file, strategies_file = folder / "_suite.toml", folder / "_strategies.json"
    for f in (suite_file, strategies_file):
        if not f.is_file():
            raise ValueError(f"{folder}: not a suite run folder (no {f.name}); run `shepherding suite run` into it")
    suite = load_suite(suite_file)
    try:
        strategies = _strategy_entries(json.loads(strategies_file.read_text(encoding="utf-8")))
    except (json.JSONDecodeError, TypeError, KeyError, AttributeError) as e:
        raise ValueError(f"{strategies_file}: unreadable ({e})") from None
    frames = []
    for slug, entry in strategies.items():
        store = Store(folder / slug)
        if not store.exists():
            continue  # planned but not started: the page lists it without results
        df = store.read(columns=["variant", "seed", "success", "steps", "max_steps", "error"])
        df = df.rename(columns={"variant": "task"})
        # a run that is an error (no outcome) counts as a failure at the cap, as every failure does
        df["steps"] = df.steps.astype(float).fillna(df.max_steps.astype(float))
        df.insert(0, "strategy", entry["strategy"])
        df.insert(0, "slug", slug)
        frames.append(df)
    runs = (
        pd.concat(frames, ignore_index=True)
        if frames
        else pd.DataFrame(columns=["slug", "strategy", "task", "seed", "success", "steps", "max_steps", "error"])
    )
    return SuiteRun(folder, suite, strategies, runs)


def _strategy_entries(data: Any) -> dict[str, dict[str, Any]]:
    """``_strategies.json`` as slug -> entry (``strategy``, ``description``, ``skipped`` task names)."""
    items = data.get("strategies", data) if isinstance(data, dict) else data
    out: dict[str, dict[str, Any]] = {}
    if isinstance(items, dict):
        items = [{"slug": k, **(v if isinstance(v, dict) else {"strategy": v})} for k, v in items.items()]
    for entry in items:
        skipped = entry.get("skipped", [])
        skipped = [s["task"] if isinstance(s, dict) else s for s in skipped]
        out[entry["slug"]] = {
            "strategy": entry.get("name") or entry["strategy"],  # the name shown and matched to the reference
            "load": entry["strategy"],  # what Scenario(strategy=...) takes: a name, or a plug-in's file:Name
            "policy": entry.get("kind") == "policy",  # dogs moved by a model or a function (suite/policies.py)
            "description": entry.get("description", ""),
            "skipped": skipped,
        }
    return out


# --- statistics ------------------------------------------------------------------------------------------------


_COLUMNS = ["runs", "successes", "success_rate", "sr_lo", "sr_hi", "mean_steps", "mean_lo", "mean_hi"]


def task_table(run: SuiteRun) -> pd.DataFrame:
    """One row per (task, strategy): runs, successes, success rate [Wilson 95%], mean steps [bootstrap 95%]
    (failures at the cap), mean steps of the successful runs, errors; skipped pairs have no row."""
    tasks = {t.name: t for t in run.suite.tasks}
    runs = run.runs[run.runs.task.isin(tasks)]
    if runs.empty:
        return pd.DataFrame(columns=["task", "tier", "strategy", "slug", *_COLUMNS, "mean_steps_success", "errors"])
    df = condition_summary(runs, ["slug", "task"], n_boot=N_BOOT)
    errors = runs.groupby(["slug", "task"]).error.count()
    df["errors"] = [int(errors[(s, t)]) for s, t in zip(df.slug, df.task, strict=True)]
    df["tier"] = df.task.map(lambda t: tasks[t].tier)
    df["strategy"] = df.slug.map(lambda s: run.strategies[s]["strategy"])
    order = {t: i for i, t in enumerate(tasks)}
    df = df.sort_values("task", key=lambda c: c.map(order), kind="stable").reset_index(drop=True)
    return df[["task", "tier", "strategy", "slug", *_COLUMNS, "mean_steps_success", "errors"]]


def tier_table(run: SuiteRun) -> pd.DataFrame:
    """Per (tier, strategy): the runs of the tier's tasks pooled (Wilson and bootstrap intervals as per task)."""
    tiers = {t.name: t.tier for t in run.suite.tasks}
    runs = run.runs[run.runs.task.isin(tiers)].assign(tier=lambda d: d.task.map(tiers))
    if runs.empty:
        return pd.DataFrame()
    df = condition_summary(runs, ["tier", "slug"], n_boot=N_BOOT)
    df["tasks"] = [runs[(runs.tier == t) & (runs.slug == s)].task.nunique() for t, s in zip(df.tier, df.slug,
                                                                                        strict=True)]  # fmt: skip
    df["strategy"] = df.slug.map(lambda s: run.strategies[s]["strategy"])
    order = {t: i for i, t in enumerate(_tiers(run))}
    df = df.sort_values(["tier", "strategy"], key=lambda c: c.map(order) if c.name == "tier" else c)
    return df[["tier", "strategy", "tasks", *_COLUMNS]].reset_index(drop=True)


def _tiers(run: SuiteRun) -> list[str]:
    from shepherding.suite.format import TIERS

    present = {t.tier for t in run.suite.tasks}
    return [t for t in TIERS if t in present]


def _beats(a: Any, b: Any) -> int:
    """+1 if ``a`` did better on a task than ``b`` (higher success rate; equal rates: fewer mean steps), -1 if
    worse, 0 if level."""
    if a.success_rate != b.success_rate:
        return 1 if a.success_rate > b.success_rate else -1
    if a.mean_steps != b.mean_steps:
        return 1 if a.mean_steps < b.mean_steps else -1
    return 0


def ranking(run: SuiteRun, tasks: pd.DataFrame | None = None) -> pd.DataFrame:
    """Strategies ranked by mean success rate over every task of the suite (a task a strategy cannot run counts
    0: it does not solve it), then by mean of the per-task mean steps; with tasks run and tasks won outright."""
    tasks = task_table(run) if tasks is None else tasks
    n_tasks = len(run.suite.tasks)
    rows = []
    for slug, entry in run.strategies.items():
        mine = tasks[tasks.slug == slug] if not tasks.empty else tasks
        wins = 0
        for _task, g in tasks.groupby("task") if not tasks.empty else ():
            me = g[g.slug == slug]
            if me.empty or len(g) < 2:
                continue
            others = g[g.slug != slug]
            if all(_beats(me.iloc[0], o) > 0 for o in others.itertuples(index=False)):
                wins += 1
        rate = float(mine.success_rate.sum()) / n_tasks if n_tasks else math.nan
        rows.append(
            {
                "strategy": entry["strategy"],
                "mean_success": rate,
                "tasks_run": len(mine),
                "tasks": n_tasks,
                "tasks_won": wins,
                "mean_steps": float(mine.mean_steps.mean()) if len(mine) else math.nan,
                "runs": int(mine.runs.sum()) if len(mine) else 0,
                "errors": int(mine.errors.sum()) if len(mine) else 0,
            }
        )
    df = pd.DataFrame(rows)
    if df.empty:
        return df
    df = df.sort_values(["mean_success", "mean_steps"], ascending=[False, True], na_position="last")
    df.insert(0, "rank", range(1, len(df) + 1))
    return df.reset_index(drop=True)


def win_loss(run: SuiteRun, tasks: pd.DataFrame | None = None) -> pd.DataFrame:
    """Pairwise: for each strategy (row) against each other (column), 'W-L-T' over the tasks both ran."""
    tasks = task_table(run) if tasks is None else tasks
    names = [e["strategy"] for e in run.strategies.values()]
    out = pd.DataFrame("", index=names, columns=names)
    if tasks.empty:
        return out
    by = {(r.task, r.strategy): r for r in tasks.itertuples(index=False)}
    for a in names:
        for b in names:
            if a == b:
                out.loc[a, b] = "-"
                continue
            w = lo = t = 0
            for task in {k[0] for k in by}:
                if (task, a) in by and (task, b) in by:
                    s = _beats(by[(task, a)], by[(task, b)])
                    w, lo, t = w + (s > 0), lo + (s < 0), t + (s == 0)
            out.loc[a, b] = f"{w}-{lo}-{t}"
    return out


def calibration_table(folder: str | Path | SuiteRun) -> pd.DataFrame:
    """Each task's intended reference success (its target), the success the suite file states (measured on the
    build seeds) with the interval it states for the evaluation, and the reference's success measured on the
    evaluation seeds in this folder, with whether it lies in the stated interval (``within``)."""
    run = folder if isinstance(folder, SuiteRun) else read_suite_run(folder)
    reference = run.suite.reference
    mine = run.runs[run.runs.strategy == reference]
    rows = []
    for t in run.suite.tasks:
        g = mine[mine.task == t.name]
        ok = g.success.to_numpy(dtype=bool)
        ref = t.reference
        lo, hi = ref.interval if ref is not None else (math.nan, math.nan)
        measured = float(ok.mean()) if len(ok) else math.nan
        rows.append(
            {
                "task": t.name,
                "tier": t.tier,
                "target": t.target,
                "build_success": ref.success if ref is not None else math.nan,
                "build_runs": ref.runs if ref is not None else 0,
                "measured": measured,
                "runs": len(ok),
                "interval_lo": lo,
                "interval_hi": hi,
                "within": bool(lo <= measured <= hi) if len(ok) and ref is not None else None,
            }
        )
    return pd.DataFrame(rows)


# --- figures -------------------------------------------------------------------------------------------------


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _img(data: str, anchor: str, caption: str) -> str:
    return (
        f'<figure id="{esc(anchor)}"><img alt="{esc(caption)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{esc(caption)}</figcaption></figure>"
    )


def success_figure(run: SuiteRun, tasks: pd.DataFrame) -> str:
    """A dot plot, one row per task (the suite's order, top down): each strategy's success rate with its Wilson 95%
    interval, strategies a little apart within the row; a strategy that cannot run a task has no dot there."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [t.name for t in run.suite.tasks]
    strategies = [e["strategy"] for e in run.strategies.values()]
    fig, ax = plt.subplots(figsize=(7.5, 0.32 * len(names) + 1.4))
    y = np.arange(len(names))[::-1].astype(float)
    spread = 0.6 / max(len(strategies), 1)
    for k, s in enumerate(strategies):
        mine = tasks[tasks.strategy == s].set_index("task") if not tasks.empty else pd.DataFrame()
        rate = np.array([mine.success_rate.get(n, np.nan) if len(mine) else np.nan for n in names], dtype=float)
        lo = np.array([mine.sr_lo.get(n, np.nan) if len(mine) else np.nan for n in names], dtype=float)
        hi = np.array([mine.sr_hi.get(n, np.nan) if len(mine) else np.nan for n in names], dtype=float)
        yk = y + 0.3 - (k + 0.5) * spread
        ax.errorbar(rate, yk, xerr=np.vstack([rate - lo, hi - rate]), fmt="o", ms=4, lw=1, capsize=2, label=s)
    for t, yy in zip(run.suite.tasks, y, strict=True):  # the tier, faintly, behind each row
        if t.tier in ("hard", "beyond"):
            ax.axhspan(yy - 0.5, yy + 0.5, color="#000", alpha=0.035 if t.tier == "hard" else 0.07, lw=0)
    ax.set_yticks(y, [f"{t.name} ({t.tier})" for t in run.suite.tasks], fontsize=8)
    ax.set_ylim(-0.6, len(names) - 0.4)
    ax.set_xlim(-0.02, 1.02)
    ax.set_xlabel("success rate (Wilson 95%)")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, 1.0 + 0.9 / (0.32 * len(names) + 1.4)),
              ncols=min(len(strategies), 4), frameon=False)  # fmt: skip
    return _png(fig)


def calibration_figure(cal: pd.DataFrame, reference: str) -> str:
    """Intended (target) against measured reference success, with the stated intervals and Wilson intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 4.6))
    ax.plot([0, 1], [0, 1], color="#999", lw=1, ls="--", label="measured = intended")
    # tasks of one target are spread a little sideways so their bars do not hide each other
    offsets = cal.groupby("target").cumcount() - (cal.groupby("target").task.transform("count") - 1) / 2
    x = cal.target.to_numpy(dtype=float) + 0.012 * offsets.to_numpy(dtype=float)
    stated = cal.dropna(subset=["interval_lo"])
    xs = x[stated.index]
    ax.vlines(xs, stated.interval_lo, stated.interval_hi, color="#f0b429", lw=6, alpha=0.45, label="stated interval")
    have = cal[cal.runs > 0]
    if len(have):
        k = np.round(have.measured * have.runs).astype(int)
        lo, hi = wilson_interval(k.to_numpy(), have.runs.to_numpy())
        m = have.measured.to_numpy(dtype=float)
        inside = have.within.fillna(False).to_numpy(dtype=bool)
        xh = x[have.index]
        ax.errorbar(xh, m, yerr=[m - lo, hi - m], fmt="none", ecolor="#333", lw=1, capsize=2)
        ax.scatter(xh[inside], m[inside], color="#1b7f3b", zorder=3, label="measured (in interval)")
        if (~inside).any():
            ax.scatter(xh[~inside], m[~inside], color="#c0392b", marker="x", zorder=3, label="measured (outside)")
    ax.set_xlim(-0.05, 1.05)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("intended reference success (the task's target)")
    ax.set_ylabel(f"{reference}: measured success, evaluation seeds")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    return _png(fig)


# --- replays -------------------------------------------------------------------------------------------------


def _replay_pick(run: SuiteRun, task: str) -> tuple[str, int] | None:
    """(strategy, seed) of the run a task's replay shows: the reference's run (else the first strategy's) whose
    completion time is the median of its successful runs, or its first run if none succeeded."""
    runs = run.runs[run.runs.task == task]
    if runs.empty:
        return None
    ref = runs[runs.strategy == run.suite.reference]
    strategies = runs[~runs.slug.map(lambda slug: run.strategies[slug]["policy"])]  # a policy is not re-simulated
    if ref.empty and strategies.empty:
        return None
    g = ref if len(ref) else strategies[strategies.slug == strategies.slug.iloc[0]]
    ok = g[g.success]
    if len(ok):
        ok = ok.sort_values(["steps", "seed"])
        row = ok.iloc[(len(ok) - 1) // 2]
    else:
        row = g.sort_values("seed").iloc[0]
    return str(row.strategy), int(row.seed)


def _replay_page(run: SuiteRun, task, strategy: str, seed: int) -> tuple[str, int, bool]:
    """The replay HTML of one run (its first REPLAY_STEPS steps), the steps shown, and whether it was cut."""
    from shepherding.simulate import simulate
    from shepherding.viz.replay import replay_html

    load = next(e["load"] for e in run.strategies.values() if e["strategy"] == strategy)
    sc = task.scenario().replace(strategy=load)
    steps = int(run.runs[(run.runs.task == task.name) & (run.runs.strategy == strategy) & (run.runs.seed == seed)]
                .steps.iloc[0])  # fmt: skip
    cut = steps > REPLAY_STEPS
    if cut:  # the cap does not change the dynamics: the recorded steps are the run's first ones
        sc = sc.replace(max_steps=REPLAY_STEPS)
    tr = simulate(sc, [seed], record=True, allow_large=True).trajectories[0]
    title = f"{run.suite.name} / {task.name} ({task.tier}): {strategy}, seed {seed}"
    if cut:
        title += f", first {REPLAY_STEPS} of {steps} steps"
    return replay_html(tr, title=title), tr.steps, cut


_REPLAY_JS = """
<script>
function openReplay(i) {
  const data = document.getElementById("replay-data-" + i).textContent.trim();
  const bytes = Uint8Array.from(atob(data), c => c.charCodeAt(0));
  const frame = document.getElementById("replay-frame");
  frame.srcdoc = new TextDecoder().decode(bytes);
  frame.dataset.task = i;
  document.querySelectorAll("button.replay").forEach(b => b.classList.toggle("open", b.dataset.index == i));
  document.getElementById("replay-caption").textContent = document.getElementById("replay-title-" + i).textContent;
}
</script>
"""


def _replays(run: SuiteRun, progress: Callable[[str], None] | None) -> str:
    buttons, blobs = [], []
    for i, task in enumerate(run.suite.tasks):
        pick = _replay_pick(run, task.name)
        if pick is None:
            continue
        strategy, seed = pick
        if progress:
            progress(f"replay {i + 1}/{len(run.suite.tasks)}: {task.name}")
        page, steps, cut = _replay_page(run, task, strategy, seed)
        data = base64.b64encode(page.encode("utf-8")).decode("ascii")
        label = f"{task.name}: {strategy}, seed {seed}, {steps} steps" + (" (cut)" if cut else "")
        blobs.append(
            f'<script type="text/plain" id="replay-data-{i}">{data}</script>'
            f'<span hidden id="replay-title-{i}">{esc(label)}</span>'
        )
        buttons.append(f'<button class="replay" data-index="{i}" onclick="openReplay({i})">{esc(task.name)}</button>')
    if not buttons:
        return "<p>No runs stored yet: no replays.</p>"
    first = buttons[0].split('data-index="')[1].split('"')[0]
    return (
        "<p>One run per task: the reference's run (else the first strategy's; policies' runs are not replayed) whose "
        "completion time is the median of its successful runs (its first run if none succeeded), shown for at most "
        f"{REPLAY_STEPS} steps. Each replay is embedded in this page; "
        "a button opens it in the frame below.</p>"
        f'<div class="replays">{" ".join(buttons)}</div><p id="replay-caption" class="note"></p>'
        '<iframe id="replay-frame" title="replay"></iframe>'
        + "".join(blobs)
        + _REPLAY_JS
        + f"<script>openReplay({first});</script>"
    )


# --- the page ------------------------------------------------------------------------------------------------


def _interval(v: float, lo: float, hi: float, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{number(v, digits)} [{number(lo, digits)}, {number(hi, digits)}]"


def _task_section(run: SuiteRun, tasks: pd.DataFrame) -> str:
    strategies = [e["strategy"] for e in run.strategies.values()]
    rows = []
    for t in run.suite.tasks:
        row: dict[str, Any] = {"task": t.name, "tier": t.tier, "family": t.family,
                               "setting": f"{t.axis} = {t.value}", "target": t.target}  # fmt: skip
        for s in strategies:
            g = tasks[(tasks.task == t.name) & (tasks.strategy == s)] if not tasks.empty else tasks
            if g.empty:
                skipped = any(t.name in e["skipped"] for e in run.strategies.values() if e["strategy"] == s)
                row[f"{s}: success"] = "cannot run" if skipped else "not run"
                row[f"{s}: mean steps"] = "-"
                continue
            r = g.iloc[0]
            row[f"{s}: success"] = _interval(r.success_rate, r.sr_lo, r.sr_hi)
            row[f"{s}: mean steps"] = _interval(r.mean_steps, r.mean_lo, r.mean_hi, 0)
        rows.append(row)
    return table(pd.DataFrame(rows), anchor="task-table", digits=2)


def _tier_section(run: SuiteRun) -> str:
    tiers = tier_table(run)
    if tiers.empty:
        return "<p>No runs stored.</p>"
    shown = pd.DataFrame(
        {
            "tier": tiers.tier,
            "strategy": tiers.strategy,
            "tasks": tiers.tasks,
            "runs": tiers.runs,
            "success [95%]": [_interval(*v) for v in zip(tiers.success_rate, tiers.sr_lo, tiers.sr_hi, strict=True)],
            "mean steps [95%]": [
                _interval(*v, 0) for v in zip(tiers.mean_steps, tiers.mean_lo, tiers.mean_hi, strict=True)
            ],
        }
    )
    return table(shown, anchor="tier-table")


def _calibration_section(run: SuiteRun) -> str:
    cal = calibration_table(run)
    reference = run.suite.reference
    if not (run.runs.strategy == reference).any():
        return (
            f"<p>The reference strategy ({esc(reference)}) was not run in this folder, so the tasks' calibration "
            f"cannot be checked here: add <code>--strategy {esc(reference)}</code> to <code>suite run</code>.</p>"
        )
    within = cal.within.dropna()
    head = (
        f"<p>Each task was built so that the reference ({esc(reference)}) succeeds at its target rate. The suite file "
        "states, per task, the success the reference had on the build seeds and an interval in which its success on "
        f"the evaluation seeds should lie ({esc(_interval_kind(run))}). Here the reference was run on the evaluation "
        f"seeds: <b>{int(within.sum())} of {len(within)}</b> tasks lie within their stated interval.</p>"
    )
    shown = cal.assign(
        interval=[f"[{number(a)}, {number(b)}]" for a, b in zip(cal.interval_lo, cal.interval_hi, strict=True)]
    ).drop(columns=["interval_lo", "interval_hi"])
    return (
        head
        + _img(calibration_figure(cal, reference), "calibration-figure", CALIBRATION_CAPTION)
        + table(shown, anchor="calibration-table")
    )


CALIBRATION_CAPTION = (
    "Calibration: intended against measured reference success per task (bars: the stated intervals; whiskers: "
    "Wilson 95%)"
)


def _interval_kind(run: SuiteRun) -> str:
    kinds = {t.reference.interval_kind for t in run.suite.tasks if t.reference is not None}
    return "; ".join(sorted(kinds)) or "no intervals stated"


def write_suite_report(
    folder: str | Path | SuiteRun,
    html: str | Path | None = None,
    *,
    replays: bool = True,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Write the leaderboard page of a ``suite run`` folder (or of its :class:`SuiteRun`, read once by the caller;
    default ``FOLDER/report.html``) and return its path.

    The page is written under a temporary name and renamed, so a failed report leaves no half-written page."""
    from shepherding import __version__

    run = folder if isinstance(folder, SuiteRun) else read_suite_run(folder)
    target = Path(html) if html is not None else run.folder / "report.html"
    tasks = task_table(run)
    rank = ranking(run, tasks)
    wl = win_loss(run, tasks)
    suite = run.suite
    skipped = [
        f"{esc(e['strategy'])} cannot run {len(e['skipped'])} task(s): {esc(', '.join(e['skipped']))}"
        for e in run.strategies.values()
        if e["skipped"]
    ]
    intro = (
        f"<p>Suite <b>{esc(suite.name)}</b> version {esc(suite.version)}: {esc(suite.description)}</p>"
        f"<p>{len(suite.tasks)} tasks in tiers {esc(', '.join(_tiers(run)))}; {esc(suite.evaluation_runs)} evaluation "
        f"runs per task and strategy, on the suite's fixed evaluation seeds (the same for every strategy). "
        f"Strategies: {esc(', '.join(e['strategy'] for e in run.strategies.values()))}. "
        f"Report by shepherding {esc(__version__)}.</p>"
        + (f"<p class='note'>{'; '.join(skipped)} (a strategy's own limits).</p>" if skipped else "")
    )
    ranking_html = (
        "<p>Ranked by mean success rate over all tasks (a task a strategy cannot run counts as 0), then by the mean "
        "of its per-task mean completion times (steps; failures at the step cap). <i>Tasks won</i>: tasks where it "
        "beat every other strategy (higher success, or equal success and fewer mean steps).</p>"
        + table(rank, anchor="ranking-table", digits=3)
    )
    wl_html = (
        "<p>Row against column: tasks won-lost-level, over the tasks both ran (higher success wins; equal success: "
        "fewer mean steps).</p>" + table(wl.reset_index(names="strategy"), anchor="win-loss-table")
    )
    tasks_html = (
        "<p>Success rate with its Wilson 95% interval; mean completion time in steps (failures at the cap) with a "
        "percentile-bootstrap 95% interval.</p>"
        + _img(success_figure(run, tasks), "success-figure", "Success rate per task and strategy (Wilson 95%)")
        + _task_section(run, tasks)
    )
    sections = [
        ("ranking", "Ranking", ranking_html),
        ("tiers", "By tier", _tier_section(run)),
        ("tasks", "By task", tasks_html),
        ("win-loss", "Win/loss", wl_html),
        ("calibration", "Calibration of the tasks", _calibration_section(run)),
    ]
    if replays:
        sections.append(("replays", "Replays", _replays(run, progress)))
    from shepherding.report.html import page

    text = page(f"{suite.name}: leaderboard", sections, intro=intro)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(target)
    return target
