"""The live simulator's controls: every parameter of a :class:`~shepherding.Scenario` the page can set, with its
kind, range or choices, documentation, and whether a change applies from the next step (``live``) or starts
the run again (``reset``).

The list is read from the parameter dataclasses themselves (their fields' ``range``/``choices`` metadata), so
a new parameter or switch shows up on the page without touching this module; the page builds its forms from
it. A change is validated by ``Scenario.replace`` like any other, so the page's errors are the package's own.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from shepherding import registry
from shepherding.init.dogs import DOG_STARTS
from shepherding.init.patterns import PATTERNS
from shepherding.limits import MAX_LENGTH
from shepherding.params import check_integer, check_number
from shepherding.profiles import PROFILES
from shepherding.scenario import MODELS, Scenario

# Limits of one live session (stated in docs/serve.md): a browser tab draws every agent each frame.
LIVE_MAX_SHEEP = 5_000
LIVE_MAX_DOGS = 100
LIVE_MAX_OBSTACLES = 5_000
LIVE_MAX_STEPS = 10**6

# Fields that set the start state, the state's shape or the compiled kernel: a change starts the run again.
RESET_FIELDS = frozenset(
    {
        "model",
        "strategy",
        "n_sheep",
        "n_dogs",
        "pattern",
        "density",
        "dog_start",
        "arena.size",
        "arena.sheep_box_x",
        "arena.sheep_box_y",
        "arena.sheep_box_size",
        "arena.dog_box_x",
        "arena.dog_box_y",
        "arena.dog_box_width",
        "arena.dog_box_height",
        "arena.dog_start_x",
        "arena.dog_start_y",
        "arena.obstacle_radius",
        "switches.obstacle_density_reading",
        "switches.obstacle_lattice",
        "switches.init_stream",
    }
)
GROUPS = ("sheep", "dog", "strombom", "arena", "dispersion", "switches")


@dataclass(frozen=True)
class Control:
    """One settable parameter: ``name`` as ``Scenario.replace`` takes it (``speed_ratio``, ``sheep.w_dog``)."""

    name: str
    kind: str  # "int", "float", "bool", "choice", "pattern"
    group: str  # "run" for the Scenario's own fields, else the parameter group
    applies: str  # "live" (from the next step) or "reset" (the run starts again)
    doc: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[Any, ...] = ()

    def as_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "kind": self.kind, "group": self.group, "applies": self.applies}
        if self.doc:
            out["doc"] = self.doc
        if self.lo is not None:
            out["lo"], out["hi"], out["loOpen"] = self.lo, self.hi, self.lo_open
        if self.choices:
            out["choices"] = list(self.choices)
        return out

    def check(self, value: Any) -> Any:
        """``value`` in this control's type (an int for an int field given 3.0 by a browser), or ValueError."""
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ValueError(f"{self.name}={value!r} must be true or false")
            return value
        if self.kind == "int":
            if isinstance(value, float) and value.is_integer():
                value = int(value)  # a browser's number input sends 3 as 3.0 at times
            return check_integer(self.name, value, int(self.lo) + self.lo_open, int(self.hi))
        if self.kind == "float":
            check_number(self.name, value, self.lo, self.hi, self.lo_open)
            return value
        if self.kind == "pattern":
            if isinstance(value, str):
                if value not in PATTERNS:
                    raise ValueError(f"pattern={value!r} is not one of {', '.join(PATTERNS)} (or a list of cells)")
                return value
            if not isinstance(value, list) or not value or len(value) > 25:
                raise ValueError("pattern must be a name (P1..P6) or a list of 1 to 25 cells 0..24")
            if any(isinstance(c, bool) or not isinstance(c, int) or not 0 <= c <= 24 for c in value):
                raise ValueError("pattern: cells must be integers 0..24")
            return tuple(value)
        if value not in self.choices:
            allowed = ", ".join(map(repr, self.choices))
            raise ValueError(f"{self.name}={value!r} is not allowed; choose one of {allowed}")
        return value


def _field_control(name: str, group: str, f: dataclasses.Field, default: Any) -> Control | None:
    applies = "reset" if name in RESET_FIELDS else "live"
    doc = f.metadata.get("doc", "")
    if "range" in f.metadata:
        lo, hi, lo_open = f.metadata["range"]
        kind = "int" if type(default) is int else "float"
        return Control(name, kind, group, applies, doc, float(lo), float(hi), bool(lo_open))
    if "choices" in f.metadata:
        choices = tuple(f.metadata["choices"])
        if set(choices) == {True, False}:
            return Control(name, "bool", group, applies, doc)
        return Control(name, "choice", group, applies, doc, choices=choices)
    return None


def controls(scenario: Scenario) -> list[Control]:
    """Every control of ``scenario``: its own fields, then each parameter group's, then its strategy's."""
    strategies = sorted({*registry.available(), scenario.strategy})
    out = [
        Control("model", "choice", "run", "reset", "the flock (and its own dogs)", choices=MODELS),
        Control("strategy", "choice", "run", "reset", "the dogs' strategy", choices=tuple(strategies)),
        Control("n_sheep", "int", "run", "reset", "N", 1.0, float(LIVE_MAX_SHEEP)),
        Control("n_dogs", "int", "run", "reset", "M", 1.0, float(LIVE_MAX_DOGS)),
        Control("speed_ratio", "float", "run", "live", "S_beta / S_pi", 0.0, MAX_LENGTH, True),
        Control(
            "pattern", "pattern", "run", "reset", "P1..P6 or cells 0..24 of the 5x5 start grid", choices=tuple(PATTERNS)
        ),
        Control("density", "float", "run", "reset", "obstacle density rho", 0.0, 1.0),
        Control(
            "dog_start", "choice", "run", "reset", "fixed <25,47>, uniform in the dog box, or auto", choices=DOG_STARTS
        ),
        Control("max_steps", "int", "run", "live", "T_max, the step cap", 1.0, float(LIVE_MAX_STEPS)),
        Control(
            "profile", "choice", "run", "live", "a reading of the paper: sets the switches", choices=tuple(PROFILES)
        ),
    ]
    for group in GROUPS:
        params = getattr(scenario, group)
        for f in dataclasses.fields(params):
            c = _field_control(f"{group}.{f.name}", group, f, getattr(type(params)(), f.name))
            if c is not None:
                out.append(c)
    sp = scenario.strategy_params
    if sp is not None and dataclasses.is_dataclass(sp):
        for f in dataclasses.fields(sp):
            c = _field_control(f"strategy_params.{f.name}", "strategy_params", f, f.default)
            if c is not None:
                out.append(c)
    return out


def values(scenario: Scenario) -> dict[str, Any]:
    """The current value of every control (JSON-ready: the pattern's cells as a list)."""
    out: dict[str, Any] = {}
    for c in controls(scenario):
        if "." in c.name:
            group, field = c.name.split(".", 1)
            out[c.name] = getattr(getattr(scenario, group), field)
        else:
            v = getattr(scenario, c.name)
            out[c.name] = list(v) if isinstance(v, tuple) else v
    return out
