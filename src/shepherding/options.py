"""The scenario options every simulating command shares (``run``, ``animate``), and turning them into a Scenario.

Below both ``cli.py`` and ``viz/cli.py``, so neither imports the other for them.
"""

from __future__ import annotations

from typing import Any

import click

from shepherding.init.patterns import PATTERNS
from shepherding.limits import MAX_DOGS, MAX_SHEEP, MAX_STEPS
from shepherding.profiles import DEFAULT_PROFILE, PROFILES, qualify
from shepherding.registry import MODELS


def _parse_value(text: str) -> Any:
    low = text.strip().lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_sets(items: tuple[str, ...] | list[str]) -> dict[str, Any]:
    """``["switches.decay_k=2", "dog.r2=5"]`` -> ``{"switches.decay_k": 2, "dog.r2": 5}``."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise click.BadParameter(f"{item!r} is not KEY=VALUE", param_hint="'--set'")
        key, value = item.split("=", 1)
        out[qualify(key.strip())] = _parse_value(value)
    return out


def _parse_cells(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(c) for c in text.replace(" ", "").split(",") if c)
    except ValueError:
        raise click.BadParameter(
            f"{text!r} is not a comma-separated list of cells 0..24", param_hint="'--cells'"
        ) from None


class CaselessChoice(click.Choice):
    """A case-insensitive choice whose help and errors show the choices as written (P1|...|P6), not casefolded."""

    def __init__(self, choices) -> None:
        super().__init__(list(choices), case_sensitive=False)

    def get_metavar(self, param: click.Parameter, ctx: click.Context | None = None) -> str:
        return f"[{'|'.join(map(str, self.choices))}]"

    def get_invalid_choice_message(self, value: Any, ctx: click.Context | None = None) -> str:
        return f"{value!r} is not one of {', '.join(map(repr, self.choices))} (any case)."


PROFILE_OPTION = click.option(
    "--profile", type=click.Choice(list(PROFILES)), default=DEFAULT_PROFILE, show_default=True,
    help="Reading of the paper: every switch at once (paper = the published results; docs/model.md#profiles).",
)  # fmt: skip
SET_OPTION = click.option(
    "--set", "sets", multiple=True, metavar="KEY=VALUE",
    help="Override a switch or any parameter on top of the profile, e.g. --set decay_k=2 --set dog.r2=5.",
)  # fmt: skip


def scenario_options(f):
    """The scenario options shared by every command that simulates."""
    options = [
        click.option("--model", type=click.Choice(list(MODELS)), default="elfiqi", show_default=True,
                     help="The flock (and its own dogs): the paper's proposed model or the Strömbom 2014 baseline."),
        click.option("--strategy", default="auto", show_default=True, metavar="NAME|FILE.py:NAME",
                     help="The dogs' strategy: the model's own (auto), a registered name (see `shepherding "
                          "strategies`), 'path/to/file.py:Name' or 'module:Name' (docs/model.md#strategy-contract). "
                          "Its parameters: --set strategy_params.FIELD=VALUE."),
        click.option("--sheep", type=click.IntRange(1, MAX_SHEEP), default=100, show_default=True,
                     help="Number of sheep N."),
        click.option("--dogs", type=click.IntRange(1, MAX_DOGS), default=1, show_default=True,
                     help="Number of sheepdogs M."),
        click.option("--speed-ratio", type=click.FloatRange(min=0.0, min_open=True), default=1.5, show_default=True,
                     help="Dog/sheep speed ratio S_beta/S_pi."),
        click.option("--pattern", type=CaselessChoice(PATTERNS), default="P1",
                     show_default=True, help="Initial sheep pattern."),
        click.option("--cells", default=None, help="Custom start cells 0..24 of the 5x5 grid, e.g. '0,4,20,24'."),
        click.option("--density", type=click.FloatRange(0.0, 1.0), default=0.0, show_default=True,
                     help="Obstacle density rho (0.01 = 1%)."),
        click.option("--max-steps", type=click.IntRange(1, MAX_STEPS), default=2000, show_default=True,
                     help="Step cap T_max."),
        click.option("--dog-start", type=click.Choice(["auto", "fixed", "box"]), default="auto", show_default=True,
                     help="Dog start: fixed <25,47>, uniform in the dog box, or auto (fixed for one dog)."),
        PROFILE_OPTION,
        SET_OPTION,
    ]  # fmt: skip
    for option in reversed(options):
        f = option(f)
    return f


def build_scenario(
    model, strategy, sheep, dogs, speed_ratio, pattern, cells, density, max_steps, dog_start, profile, sets
):
    from shepherding.scenario import Scenario

    changes: dict[str, Any] = dict(
        profile=profile,
        model=model,
        strategy=strategy,
        n_sheep=sheep,
        n_dogs=dogs,
        speed_ratio=speed_ratio,
        pattern=_parse_cells(cells) if cells else pattern.upper(),
        density=density,
        max_steps=max_steps,
        **({} if dog_start == "auto" else {"dog_start": dog_start}),  # "auto" lets the profile decide
    )
    changes.update(parse_sets(sets))
    # a field given with --set is reported as the user typed it, not as the option it would otherwise come from
    typed = {qualify(item.split("=", 1)[0].strip()): item for item in sets}
    try:
        return Scenario().replace(**changes)
    except ValueError as e:
        field = str(e).split("=", 1)[0].split(" ", 1)[0]
        if field in typed:
            hint = f"'--set {typed[field]}'"
        else:
            hint = OPTION_OF_FIELD.get(field) or ("'--set'" if sets or "." in field else None)
        raise click.BadParameter(str(e), param_hint=hint) from None


OPTION_OF_FIELD = {
    "model": "'--model'",
    "strategy": "'--strategy'",
    "n_sheep": "'--sheep'",
    "n_dogs": "'--dogs'",
    "speed_ratio": "'--speed-ratio'",
    "pattern": "'--pattern' / '--cells'",
    "density": "'--density'",
    "max_steps": "'--max-steps'",
    "dog_start": "'--dog-start'",
    "profile": "'--profile'",
}
