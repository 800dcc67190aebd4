"""The README's code blocks run as written, in a folder laid out as the quick start leaves it.

Every ```python block runs on its own in a fresh interpreter (so each carries its imports); the ```sql block runs
in DuckDB; every `shepherding` command of a ```bash block is parsed by the real CLI (options, types, choices).
The default run executes the cheap commands; the `slow` run executes the quick start itself and every command
that takes minutes rather than hours. A block that cannot run here says why in an HTML comment just above it:
``<!-- not run: REASON -->``; the commands skipped because they take hours are listed below, with the reason.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import click
import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"

# Commands parsed but never executed by a test, with why. Anything else in a bash block is executed by one of the
# tests below (cheap ones by default, the rest in the slow run).
NOT_EXECUTED = {
    "shepherding reproduce --scale paper --out paper": "Exp 2 at paper scale takes hours",
    "shepherding sweep exp2 --scale paper --out results/exp2 --dask tcp://10.1.2.3:8786": "needs a Dask cluster",
    "shepherding sweep examples/exp2-p1-10seeds.toml --out study/exp2": "about 15 minutes",
    "shepherding report study": "needs the 15-minute study above",
    "shepherding serve": "serves until Ctrl-C (tests/test_serve.py starts it)",
    "shepherding serve --dogs 3 --density 0.03 --dog-start box --seed 4 --port 9000 --no-browser": "serves until "
    "Ctrl-C (tests/test_serve.py starts it)",
}
# Non-shepherding commands: the environment under test was installed by them, or they are the tests themselves.
TOOLING = (
    "python -m pip",
    "python -m pytest",
    "python3 -m venv",
    ". .venv/bin/activate",
    "ruff ",
    "python benchmarks/",
    "python examples/",
)
# Executed in the default run: seconds each once the kernels are compiled.
CHEAP = ("shepherding run ", "shepherding status ")


@dataclass
class Block:
    lang: str
    code: str
    line: int
    skip: str | None


def readme_blocks() -> list[Block]:
    lines = README.read_text(encoding="utf-8").splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = re.match(r"^```(\w*)\s*$", lines[i])
        if not m:
            i += 1
            continue
        start, lang = i, m.group(1)
        j = i + 1
        while not lines[j].startswith("```"):
            j += 1
        prev = lines[start - 1].strip() if start else ""
        skip = re.match(r"<!-- not run: (.+) -->", prev)
        blocks.append(Block(lang, "\n".join(lines[start + 1 : j]) + "\n", start + 1, skip.group(1) if skip else None))
        i = j + 1
    return blocks


def _strip_comment(line: str) -> str:
    """Drop a trailing ``# comment`` that is outside quotes."""
    for i, ch in enumerate(line):
        if ch == "#" and (i == 0 or line[i - 1].isspace()):
            head = line[:i]
            if head.count("'") % 2 == 0 and head.count('"') % 2 == 0:
                return head.strip()
    return line.strip()


def shell_commands() -> list[str]:
    """Each command of the bash blocks as written (comments stripped, `&&` chains split), with
    `python -m shepherding` spelled `shepherding`."""
    out = []
    for b in readme_blocks():
        if b.lang != "bash" or b.skip:
            continue
        for raw in b.code.splitlines():
            for part in _strip_comment(raw).split(" && "):
                if part.strip():
                    out.append(part.strip().replace("python -m shepherding", "shepherding", 1))
    return out


def _substitute(cmd: str) -> str:
    """Replace each (possibly quoted) ``$(...)`` by a plain word: for parsing, its value is any string."""
    while (i := cmd.find("$(")) >= 0:
        depth, j = 0, i + 1
        for j in range(i + 1, len(cmd)):
            depth += {"(": 1, ")": -1}.get(cmd[j], 0)
            if depth == 0:
                break
        quoted = i > 0 and cmd[i - 1] == '"' and j + 1 < len(cmd) and cmd[j + 1] == '"'
        cmd = cmd[: i - quoted] + "SUBSTITUTED" + cmd[j + 1 + quoted :]
    return cmd


def _env() -> dict[str, str]:
    env = dict(os.environ)
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else src
    return env


def _shepherding(cmd: str, cwd: Path, timeout: float) -> subprocess.CompletedProcess:
    """Run a README command line in bash, as a user would, with this interpreter's `python` and `shepherding`."""
    env = _env()
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    line = cmd.replace("shepherding", f"{shlex.quote(sys.executable)} -m shepherding", 1)
    return subprocess.run(["bash", "-c", line], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def _write_named_files(workdir: Path) -> None:
    """TOML blocks whose first line is ``# NAME.toml`` are the files the commands beside them use."""
    for b in readme_blocks():
        first = b.code.splitlines()[0] if b.code.strip() else ""
        m = re.match(r"#\s*([\w.-]+\.toml)\s*$", first)
        if b.lang == "toml" and m:
            (workdir / m.group(1)).write_text(b.code, encoding="utf-8")


def _workdir(tmp: Path) -> Path:
    (tmp / "examples").symlink_to(ROOT / "examples")
    _write_named_files(tmp)
    return tmp


@pytest.fixture(scope="module")
def quick_workdir(tmp_path_factory) -> Path:
    """What the Python blocks need of the quick start (`results/exp1`), without the rest of it."""
    work = _workdir(tmp_path_factory.mktemp("readme"))
    proc = _shepherding("shepherding sweep exp1 --scale quick --out results/exp1", work, 600)
    assert proc.returncode == 0, proc.stderr
    return work


def test_blocks_are_found_and_skips_say_why():
    blocks = readme_blocks()
    langs = {b.lang for b in blocks}
    assert {"python", "bash", "toml", "sql"} <= langs
    for b in blocks:
        if b.skip is not None:
            assert len(b.skip) > 10, f"README line {b.line}: a skipped block must say why"
    # the quick start is the first bash block and holds the README's two set-up commands
    first = next(b for b in blocks if b.lang == "bash")
    assert "reproduce --scale quick" in first.code and "pytest" in first.code


def test_every_command_parses():
    from shepherding.cli import app as main

    cmds = shell_commands()
    assert len(cmds) > 20
    checked = 0
    for cmd in cmds:
        if not cmd.startswith("shepherding "):
            assert cmd.startswith(TOOLING), f"README command not covered by the tests: {cmd}"
            continue
        args = shlex.split(_substitute(cmd))[1:]
        ctx = main.make_context("shepherding", list(args), resilient_parsing=False)
        with warnings.catch_warnings():  # click 8.2 folds protected_args into args
            warnings.simplefilter("ignore", DeprecationWarning)
            name, sub, rest = main.resolve_command(ctx, [*ctx.protected_args, *ctx.args])
        assert sub is not None, cmd
        try:
            sub.make_context(name, rest, parent=ctx)  # raises click.UsageError on a bad option, type or choice
        except click.BadParameter as e:
            # a folder the quick start or an earlier command creates: the option and its type parsed
            if "does not exist" not in str(e):
                raise
        checked += 1
    assert checked > 15
    assert set(NOT_EXECUTED) <= set(cmds), set(NOT_EXECUTED) - set(cmds)


PY_BLOCKS = [b for b in readme_blocks() if b.lang == "python"]


@pytest.mark.parametrize("block", [pytest.param(b, id=f"line{b.line}") for b in PY_BLOCKS])
def test_python_block_runs(block: Block, quick_workdir: Path):
    if block.skip:
        pytest.skip(block.skip)
    proc = subprocess.run(
        [sys.executable, "-c", block.code],
        cwd=quick_workdir,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, f"README line {block.line}:\n{proc.stderr[-3000:]}"


def test_sql_block_runs(quick_workdir: Path):
    duckdb = pytest.importorskip("duckdb")
    sql = [b for b in readme_blocks() if b.lang == "sql"]
    assert sql
    for b in sql:
        rows = duckdb.sql(b.code.replace("results/", str(quick_workdir / "results") + "/")).fetchall()
        assert rows


@pytest.mark.parametrize("cmd", [c for c in shell_commands() if c.startswith(CHEAP)])
def test_cheap_command_runs(cmd: str, quick_workdir: Path):
    proc = _shepherding(cmd, quick_workdir, 300)
    assert proc.returncode == 0, f"{cmd}\n{proc.stderr[-2000:]}"


@pytest.mark.slow
def test_every_command_runs(tmp_path: Path):
    """The quick start, then every README command in order, except those in NOT_EXECUTED (hours)."""
    work = _workdir(tmp_path)
    cmds = [c for c in shell_commands() if c.startswith("shepherding ")]
    quick = "shepherding reproduce --scale quick --out results"
    assert quick in cmds
    cmds.remove(quick)
    for cmd in [quick, *cmds]:
        if cmd in NOT_EXECUTED:
            continue
        proc = _shepherding(cmd, work, 1800)
        assert proc.returncode == 0, f"{cmd}\n{proc.stderr[-2000:]}"


@pytest.mark.slow
def test_measured_tables_are_the_scripts_output(tmp_path: Path):
    """Every table row `benchmarks/readme_tables.py` prints (Exp 0 and Exp 1 at paper scale) is in the README as
    printed: the README's measured tables are regenerated by the script, not typed in."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "readme_tables.py"), "--out", str(tmp_path)],
        env=_env(), capture_output=True, text=True, timeout=1800,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = [line for line in proc.stdout.splitlines() if line.startswith("| ") and not line.startswith("|---")]
    assert len(rows) > 30
    readme = README.read_text(encoding="utf-8")
    missing = [row for row in rows if row not in readme]
    assert not missing, "README tables differ from benchmarks/readme_tables.py:\n" + "\n".join(missing[:10])
