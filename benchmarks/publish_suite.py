"""Publish a suite run's leaderboard into the repository: its figures (docs/images/SUITE-*.png), its tables
(docs/suites/SUITE/*.csv) and the README's section between ``<!-- SUITE-leaderboard:begin/end -->``.

    shepherding suite run limits-v1 --strategy elfiqi --strategy strombom \\
        --strategy examples/strategies/behind.py:Behind \\
        --policy behind-policy=examples/policies/behind_flock.py:act --out lb
    python benchmarks/publish_suite.py --run lb --wall "5 min 18 s"
"""

from __future__ import annotations

import argparse
import base64
import re
from pathlib import Path

from shepherding.suite.report import (
    calibration_figure,
    calibration_table,
    ranking,
    read_suite_run,
    success_figure,
    task_table,
    tier_table,
)

ROOT = Path(__file__).resolve().parents[1]


def _md(rows: list[list[str]], head: list[str]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def section(run, wall: str | None) -> str:
    suite = run.suite
    rank = ranking(run)
    cal = calibration_table(run)
    tiers = tier_table(run)
    n_within = int(cal.within.dropna().sum())
    rank_md = _md(
        [[str(r.rank), f"`{r.strategy}`", f"{r.mean_success:.3f}", f"{r.tasks_run}/{r.tasks}", str(r.tasks_won),
          f"{r.mean_steps:,.0f}"] for r in rank.itertuples(index=False)],
        ["rank", "strategy", "mean success over the tasks", "tasks run", "tasks won", "mean steps"],
    )  # fmt: skip
    tier_names = list(dict.fromkeys(tiers.tier))
    strategies = list(rank.strategy)
    cells = {(r.tier, r.strategy): f"{r.success_rate:.2f} [{r.sr_lo:.2f}, {r.sr_hi:.2f}]" for r in tiers.itertuples()}
    tier_md = _md(
        [[f"`{s}`", *[cells.get((t, s), "-") for t in tier_names]] for s in strategies],
        ["success [Wilson 95%]", *[f"{t} ({(cal.tier == t).sum()} tasks)" for t in tier_names]],
    )
    cal_md = _md(
        [[f"`{r.task}`", r.tier, f"{r.target:g}", f"{r.build_success:.2f}", f"{r.measured:.2f}",
          f"[{r.interval_lo:.2f}, {r.interval_hi:.2f}]", "yes" if r.within else "**no**"]
         for r in cal.itertuples(index=False)],
        ["task", "tier", "aimed at", "build seeds", "evaluation seeds", "stated interval", "within"],
    )  # fmt: skip
    took = f" It took {wall} on 2 cores." if wall else ""
    level = 1 - (1 - suite.interval_level) / len(suite.tasks)
    build_runs = suite.built.get("build_runs", "the")
    return f"""<!-- {suite.name}-leaderboard:begin -->
{suite.name} v{suite.version}, {len(suite.tasks)} tasks, {suite.evaluation_runs} evaluation runs per task and
strategy: the paper's dogs (`elfiqi`, the reference), Strömbom's shepherd (it herds alone, so it cannot run the
three-dog tasks, which count 0 for it), the example plug-in `behind` and the same behaviour as a policy,
`behind-policy` (`examples/policies/behind_flock.py`, through the stepping core).{took} Tables:
`docs/suites/{suite.name}/`.

{rank_md}

{tier_md}

![{suite.name}: success per task](docs/images/{suite.name}-success.png)

**Calibration** (the acceptance check of the suite): the reference's success on the evaluation seeds lies within
the interval the suite file states for **{n_within} of {len(cal)}** tasks. The intervals are {100 * level:.1f}%
beta-binomial prediction intervals from the build seeds' {build_runs} runs, Bonferroni over the {len(cal)} tasks, so
all hold together with probability {suite.interval_level:.0%}.

![{suite.name}: calibration](docs/images/{suite.name}-calibration.png)

<details><summary>Every task: aimed at, measured on the build seeds and on the evaluation seeds</summary>

{cal_md}

</details>
<!-- {suite.name}-leaderboard:end -->"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", required=True, help="the --out folder of `shepherding suite run`")
    ap.add_argument("--wall", default=None, help="the run's wall time, as text for the README")
    ap.add_argument("--no-readme", action="store_true", help="write the figures and tables only")
    args = ap.parse_args()
    run = read_suite_run(args.run)
    name = run.suite.name
    images = ROOT / "docs" / "images"
    images.mkdir(parents=True, exist_ok=True)
    tasks = task_table(run)
    (images / f"{name}-success.png").write_bytes(base64.b64decode(success_figure(run, tasks)))
    cal = calibration_table(run)
    (images / f"{name}-calibration.png").write_bytes(base64.b64decode(calibration_figure(cal, run.suite.reference)))
    tables = ROOT / "docs" / "suites" / name
    tables.mkdir(parents=True, exist_ok=True)
    ranking(run, tasks).to_csv(tables / "ranking.csv", index=False)
    tasks.to_csv(tables / "tasks.csv", index=False)
    tier_table(run).to_csv(tables / "tiers.csv", index=False)
    cal.to_csv(tables / "calibration.csv", index=False)
    text = section(run, args.wall)
    if args.no_readme:
        print(text)
        return
    readme = ROOT / "README.md"
    old = readme.read_text(encoding="utf-8")
    mark = re.escape(name)
    pattern = re.compile(rf"<!-- {mark}-leaderboard:begin -->.*?<!-- {mark}-leaderboard:end -->", re.S)
    if not pattern.search(old):
        raise SystemExit(f"README.md has no <!-- {name}-leaderboard:begin/end --> markers")
    readme.write_text(pattern.sub(lambda _: text, old), encoding="utf-8")
    print(f"wrote docs/images/{name}-*.png, {tables.relative_to(ROOT)}/*.csv and the README section")


if __name__ == "__main__":
    main()
