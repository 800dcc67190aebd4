"""docs/model.md, the model's specification, agrees with the code it documents.

Every switch has its own section (anchor, heading, fixed layout) whose profile values are those of
``shepherding.profiles``; the profile table matches the profiles; every row of the parameter tables names a real
field and quotes its actual default, and every parameter field has a row; every in-page link resolves; and the page
points at nothing outside the repository.
"""

from __future__ import annotations

import ast
import dataclasses
import re
from pathlib import Path

import pytest

from shepherding import ArenaParams, DispersionParams, DogParams, SheepParams, StrombomParams, Switches
from shepherding.init.families import InstanceParams
from shepherding.profiles import PROFILES, PURPOSE
from shepherding.scenario import Scenario

DOC_PATH = Path(__file__).resolve().parent.parent / "docs" / "model.md"
DOC = DOC_PATH.read_text(encoding="utf-8")
LINES = DOC.splitlines()

SWITCH_NAMES = [f.name for f in dataclasses.fields(Switches)]
# The classes whose fields the parameter tables document (the switches have their own sections).
PARAM_CLASSES = {
    cls.__name__: cls for cls in (SheepParams, DogParams, StrombomParams, ArenaParams, DispersionParams, InstanceParams)
}
SCENARIO_GROUPS = {"sheep", "dog", "strombom", "arena", "dispersion", "switches", "instance"}

ANCHOR = re.compile(r'^<a id="([^"]+)"></a>$')
PARAM_HEADER = "| symbol | meaning | field | default |"
PARAM_ROW = re.compile(
    r"^\| (?P<symbol>[^|]+?) \| (?P<meaning>[^|]+?) \| `(?P<cls>\w+)\.(?P<field>\w+)` \| `(?P<default>[^`]+)` \|$"
)
PROFILE_HEADER = "| setting | " + " | ".join(f"`{p}`" for p in PROFILES) + " |"
PROFILE_LINE = re.compile(r"^- \*\*Profiles:\*\* (.+)$")
PROFILE_ITEM = re.compile(r"`([\w-]+)` = `([^`]+)`")
SWITCH_ITEMS = ("- **Field:**", "- **Changes:**", "- **Values:**", "- **Profiles:**", "- **Notes:**")


def anchors() -> dict[str, int]:
    """Anchor id -> line index of its anchor line."""
    found: dict[str, int] = {}
    for i, line in enumerate(LINES):
        m = ANCHOR.match(line.strip())
        if m:
            assert m.group(1) not in found, f"anchor {m.group(1)!r} appears twice"
            found[m.group(1)] = i
    return found


def section(anchor: str) -> list[str]:
    """The lines from an anchor to the next anchor line."""
    start = anchors()[anchor]
    end = next((i for i in range(start + 1, len(LINES)) if ANCHOR.match(LINES[i].strip())), len(LINES))
    return LINES[start + 1 : end]


def table_rows(header: str) -> list[str]:
    """Body rows of every table whose header line is ``header``."""
    rows: list[str] = []
    for i, line in enumerate(LINES):
        if line.strip() != header:
            continue
        assert LINES[i + 1].startswith("|---"), f"table at line {i + 1} has no separator row"
        j = i + 2
        while j < len(LINES) and LINES[j].startswith("|"):
            rows.append(LINES[j])
            j += 1
    return rows


def literal(text: str):
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        pytest.fail(f"{text!r} in docs/model.md is not a Python literal")


def default_of(cls_name: str, field: str):
    if cls_name == "Scenario":
        fields = {f.name: f for f in dataclasses.fields(Scenario)}
        assert field in fields, f"Scenario has no field {field!r}"
        declared = fields[field].default  # as written, before __post_init__ resolves it ("auto")
        return getattr(Scenario(), field) if declared is dataclasses.MISSING else declared
    assert cls_name in PARAM_CLASSES, f"parameter table row names unknown class {cls_name!r}"
    cls = PARAM_CLASSES[cls_name]
    assert field in {f.name for f in dataclasses.fields(cls)}, f"{cls_name} has no field {field!r}"
    return getattr(cls(), field)


# --- (a) one section per switch ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", SWITCH_NAMES)
def test_every_switch_has_a_section_with_the_fixed_layout(name):
    found = anchors()
    assert f"switch-{name}" in found, f"docs/model.md has no anchor switch-{name}"
    body = [line for line in section(f"switch-{name}") if line.strip()]
    assert body and body[0].startswith("### "), f"switch-{name}: the anchor is not followed by a heading"
    assert f"`{name}`" in body[0], f"switch-{name}: the heading does not name the switch: {body[0]!r}"
    items = [next((line for line in body if line.startswith(item)), None) for item in SWITCH_ITEMS]
    missing = [item for item, line in zip(SWITCH_ITEMS, items, strict=True) if line is None]
    assert not missing, f"switch-{name}: missing {missing}"
    assert f"`Switches.{name}`" in items[0], f"switch-{name}: the Field item does not name Switches.{name}"


@pytest.mark.parametrize("name", SWITCH_NAMES)
def test_switch_section_profile_values_match_the_profiles(name):
    line = next(line for line in section(f"switch-{name}") if line.startswith("- **Profiles:**"))
    quoted = dict(PROFILE_ITEM.findall(PROFILE_LINE.match(line).group(1)))
    assert set(quoted) == set(PROFILES), f"switch-{name}: profiles quoted {sorted(quoted)}, defined {sorted(PROFILES)}"
    for profile, text in quoted.items():
        actual = PROFILES[profile][f"switches.{name}"]
        assert literal(text) == actual and type(literal(text)) is type(actual), (name, profile, text, actual)


def test_no_section_for_a_switch_that_does_not_exist():
    documented = {a.removeprefix("switch-") for a in anchors() if a.startswith("switch-")}
    assert documented <= set(SWITCH_NAMES), f"sections for unknown switches: {sorted(documented - set(SWITCH_NAMES))}"


# --- (b) the profile table ---------------------------------------------------------------------------------


def test_profile_table_names_every_profile_and_matches_it():
    assert any(line.strip() == PROFILE_HEADER for line in LINES), f"no profile table with header {PROFILE_HEADER!r}"
    rows = table_rows(PROFILE_HEADER)
    seen = set()
    for row in rows:
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        name = re.search(r"`(\w+)`", cells[0]).group(1)
        seen.add(name)
        key = f"switches.{name}" if name in SWITCH_NAMES else name
        default = getattr(Switches(), name) if name in SWITCH_NAMES else getattr(Scenario(), name)
        assert len(cells) == 1 + len(PROFILES), row
        for profile, cell in zip(PROFILES, cells[1:], strict=True):
            quoted = literal(re.match(r"`([^`]+)`", cell).group(1))
            assert quoted == PROFILES[profile].get(key, default), (name, profile, cell)
            if key not in PROFILES[profile]:
                assert "not set" in cell, f"{name} under {profile}: say that the profile leaves it at its default"
    every_key = {k.removeprefix("switches.") for settings in PROFILES.values() for k in settings}
    assert every_key <= seen, f"profile settings missing from the table: {sorted(every_key - seen)}"


def test_profile_purposes_are_listed():
    rows = table_rows("| profile | purpose |")
    names = {re.search(r"`([\w-]+)`", row).group(1) for row in rows}
    assert names == set(PROFILES) == set(PURPOSE)


# --- (c) self-contained ------------------------------------------------------------------------------------


def test_doc_points_at_nothing_outside_the_repository():
    assert ".." + "/shared" not in DOC  # split so that tests/test_self_contained.py does not flag this file
    assert "S" + "PEC" not in DOC
    codes = re.findall(r"\bA\d+\b", DOC)
    assert not codes, f"ambiguity codes a reader cannot look up: {codes}"
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", DOC):
        if "://" in target:
            continue
        assert not target.startswith(("/", "..")), f"link leaves the repository: {target}"
        assert (DOC_PATH.parent / target).exists(), f"link to a missing file: {target}"


def test_every_in_page_link_resolves():
    found = anchors()
    broken = sorted({t for t in re.findall(r"\]\(#([^)]+)\)", DOC) if t not in found})
    assert not broken, f"links to missing anchors: {broken}"


def test_sections_the_readme_and_code_cite_exist():
    required = {"contents", "sheep-forces", "single-dog", "circular-path", "multi-dog", "formation", "obstacles",
                "strombom", "strombom-authors-code", "patterns", "metrics", "experiments", "profiles", "parameters",
                "switches", "environment", "termination", "update-order", "instance-families",
                "parameters-instance"}  # fmt: skip
    assert required <= set(anchors()), sorted(required - set(anchors()))


# --- (d) the parameter tables ------------------------------------------------------------------------------


def parameter_rows() -> list[re.Match]:
    rows = table_rows(PARAM_HEADER)
    bad = [row for row in rows if not PARAM_ROW.match(row)]
    assert not bad, f"parameter rows not in the fixed format `| symbol | meaning | `Class.field` | `default` |`: {bad}"
    return [PARAM_ROW.match(row) for row in rows]


def test_every_parameter_row_quotes_the_actual_default():
    rows = parameter_rows()
    assert len(rows) >= 50, f"only {len(rows)} parameter rows found"
    for m in rows:
        actual = default_of(m["cls"], m["field"])
        quoted = literal(m["default"])
        assert quoted == actual, f"{m['cls']}.{m['field']}: docs/model.md says {quoted!r}, the code has {actual!r}"
        assert isinstance(quoted, bool) == isinstance(actual, bool), f"{m['cls']}.{m['field']}: bool vs number"


def test_every_parameter_field_has_exactly_one_row():
    documented = [f"{m['cls']}.{m['field']}" for m in parameter_rows()]
    duplicates = sorted({d for d in documented if documented.count(d) > 1})
    assert not duplicates, f"parameters documented twice: {duplicates}"
    expected = {f"{name}.{f.name}" for name, cls in PARAM_CLASSES.items() for f in dataclasses.fields(cls)}
    expected |= {f"Scenario.{f.name}" for f in dataclasses.fields(Scenario) if f.name not in SCENARIO_GROUPS}
    missing = sorted(expected - set(documented))
    assert not missing, f"parameters without a row in docs/model.md: {missing}"
