"""A runnable description of one experimental condition: model, sizes, parameters, start and cap."""

from __future__ import annotations

import dataclasses
import json
import numbers
from dataclasses import dataclass, field
from typing import Any

from shepherding import registry
from shepherding.engine.contract import Strategy, StrategyError
from shepherding.init.dogs import DOG_STARTS
from shepherding.init.families import InstanceParams, check_instance, obstacle_total, resolve_goal
from shepherding.init.obstacles import obstacle_count
from shepherding.init.patterns import pattern_cells
from shepherding.limits import MAX_DOGS, MAX_LENGTH, MAX_SHEEP, MAX_STEPS
from shepherding.models.elfiqi.params import DogParams, SheepParams
from shepherding.models.strombom.params import StrombomParams
from shepherding.params import (
    ArenaParams,
    DispersionParams,
    Switches,
    as_plain_number,
    check_choice,
    check_integer,
    check_number,
    flock_radius,
)
from shepherding.profiles import DEFAULT_PROFILE, PROFILES, check_profile, profile_switches

MODELS = tuple(registry.MODELS)


@dataclass(frozen=True)
class Scenario:
    """One condition of an experiment; run it over many seeds with :func:`shepherding.simulate`.

    Args:
        model: ``"elfiqi"`` (the paper's proposed model, docs/model.md#elfiqi) or ``"strombom"`` (the 2014
            baseline, docs/model.md#strombom): the flock, and the dogs unless ``strategy`` names others.
        n_sheep: N.
        n_dogs: M (Strömbom's shepherd herds alone: M must be 1 under its strategy).
        speed_ratio: S_beta / S_pi; the dog speed is ``speed_ratio * sheep.speed``.
        pattern: ``"P1"``..``"P6"`` or a list of cells 0..24 of the 5x5 start grid.
        density: obstacle density rho in [0, 1] (read per ``switches.obstacle_density_reading``).
        max_steps: T_max, the step cap.
        dog_start: ``"fixed"`` (<25,47>), ``"box"`` (uniform in I_B) or ``"auto"`` (fixed if M=1).
        profile: the reading of the paper (``paper``, ``paper-text``, ``authors-code``; docs/model.md#profiles). With
            default ``switches`` it sets them; ``replace(profile=...)`` applies it under other changes.
        strategy: the dogs' strategy (docs/model.md#strategy-contract): ``"auto"`` (the model's own, stored as
            its name), a registered name (``"elfiqi"``, ``"strombom"``, ...), ``"path/to/file.py:Name"`` or
            ``"package.module:Name"``. Any strategy herds either flock.
        strategy_params: the strategy's parameters: None (its defaults), a dict of field values or an instance
            of its parameter class. The built-in strategies take theirs from ``dog``/``strombom`` and the
            switches, and no ``strategy_params``.
        instance: the instance family (docs/instances.md): obstacle layout, sheep start and goal; the defaults are
            the paper's. Under ``instance.goal="bearing"`` the arena's goal fields are derived from it (any given
            ``arena.goal_x/goal_y`` are overwritten). Refused under ``switches.init_stream="shared"``.
    """

    model: str = "elfiqi"
    n_sheep: int = 100
    n_dogs: int = 1
    speed_ratio: float = 1.5
    pattern: str | tuple[int, ...] = "P1"
    density: float = 0.0
    max_steps: int = 2000
    dog_start: str = "auto"
    sheep: SheepParams = field(default_factory=SheepParams)
    dog: DogParams = field(default_factory=DogParams)
    strombom: StrombomParams = field(default_factory=StrombomParams)
    arena: ArenaParams = field(default_factory=ArenaParams)
    dispersion: DispersionParams = field(default_factory=DispersionParams)
    switches: Switches = field(default_factory=Switches)
    profile: str = DEFAULT_PROFILE
    strategy: str = "auto"
    strategy_params: Any = None
    instance: InstanceParams = field(default_factory=InstanceParams)

    def __post_init__(self) -> None:
        check_profile(self.profile)
        if self.profile != DEFAULT_PROFILE and self.switches == Switches():
            # Scenario(profile="x") takes that profile's switches (explicit Switches win)
            object.__setattr__(self, "switches", profile_switches(self.profile))
            if self.dog_start == "auto" and "dog_start" in PROFILES[self.profile]:
                object.__setattr__(self, "dog_start", PROFILES[self.profile]["dog_start"])
        check_choice("model", self.model, MODELS)
        for name, hi in (("n_sheep", MAX_SHEEP), ("n_dogs", MAX_DOGS), ("max_steps", MAX_STEPS)):
            object.__setattr__(self, name, check_integer(name, getattr(self, name), 1, hi))
        check_number("speed_ratio", self.speed_ratio, 0.0, MAX_LENGTH, lo_open=True)
        check_number("density", self.density, 0.0, 1.0)
        for name in ("speed_ratio", "density"):
            object.__setattr__(self, name, as_plain_number(getattr(self, name)))
        check_choice("dog_start", self.dog_start, DOG_STARTS)
        if not isinstance(self.pattern, str):
            try:
                cells = tuple(self.pattern)
            except TypeError:
                raise ValueError(f"pattern={self.pattern!r} is neither a pattern name nor a list of cells") from None
            if any(isinstance(c, bool) or not isinstance(c, numbers.Integral) for c in cells):
                raise ValueError(f"pattern={self.pattern!r}: cells must be integers 0..24")
            object.__setattr__(self, "pattern", tuple(int(c) for c in cells))
        pattern_cells(self.pattern)
        self._check_strategy()
        kinds = {
            "sheep": SheepParams,
            "dog": DogParams,
            "strombom": StrombomParams,
            "arena": ArenaParams,
            "dispersion": DispersionParams,
            "switches": Switches,
            "instance": InstanceParams,
        }
        for name, kind in kinds.items():
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        self._check_instance()

    def _check_instance(self) -> None:
        if self.switches.init_stream == "shared" and not self.instance.is_default:
            # the shared stream replays the authors' code's draw order, which knows only the paper's instances
            default = InstanceParams()
            name = next(f.name for f in dataclasses.fields(default)
                        if getattr(self.instance, f.name) != getattr(default, f.name))  # fmt: skip
            raise ValueError(
                f"instance.{name}={getattr(self.instance, name)!r} is not available under switches.init_stream="
                f"'shared' (the authors' start order knows only the paper's instances); use init_stream="
                f"'independent', or instance.{name}={getattr(default, name)!r}"
            )
        check_instance(self.instance, self.arena, self.sheep.avoidance_range)
        object.__setattr__(self, "arena", resolve_goal(self.instance, self.arena))

    def _check_strategy(self) -> None:
        if isinstance(self.strategy, Strategy):
            registry.register(self.strategy, replace_existing=True)
            object.__setattr__(self, "strategy", self.strategy.name)
        if self.strategy == "auto":
            object.__setattr__(self, "strategy", registry.MODELS[self.model].strategy.name)
        try:
            spec = registry.strategy(self.strategy)
            object.__setattr__(self, "strategy_params", spec.make_params(self.strategy_params))
        except StrategyError as e:
            raise ValueError(str(e)) from None
        lo, hi = spec.dogs
        if not lo <= self.n_dogs <= (hi if hi is not None else self.n_dogs):
            most = "alone" if hi == 1 else f"with {lo} to {hi if hi is not None else 'any number of'} dogs"
            raise ValueError(
                f"n_dogs={self.n_dogs} with strategy {spec.name!r}: it herds {most}"
                + (" (the 2014 baseline has one shepherd)" if spec.name == "strombom" else "")
            )

    # Derived quantities -------------------------------------------------------------------------
    @property
    def dog_speed(self) -> float:
        """S_beta."""
        return self.speed_ratio * self.sheep.speed

    @property
    def r1(self) -> float:
        """R1 = f_n = R^a_pi_pi sqrt(2N) (Eq. 4)."""
        return flock_radius(self.n_sheep, self.sheep.avoidance_range)

    @property
    def n_density_obstacles(self) -> int:
        """Obstacles the density asks for (placed uniformly, or in clusters under ``instance.obstacles``)."""
        return obstacle_count(self.density, self.switches.obstacle_density_reading, self.arena)

    @property
    def n_obstacles(self) -> int:
        """K: every obstacle of a run (under ``instance.obstacles="wall"``, the density's plus the wall's)."""
        return obstacle_total(self.instance, self.n_density_obstacles, self.arena)

    @property
    def cells(self) -> tuple[int, ...]:
        return pattern_cells(self.pattern)

    @property
    def pattern_name(self) -> str:
        return self.pattern if isinstance(self.pattern, str) else "cells:" + "-".join(map(str, self.pattern))

    @property
    def strombom_ra(self) -> float:
        """Strömbom's r_a: ``strombom.interaction_range``, or R^a_pi_pi under ``switches.strombom_range="avoidance"``
        (the authors' code, whose one range Ra_pi_pi = 0.4 serves both models)."""
        if self.switches.strombom_range == "avoidance":
            return self.sheep.avoidance_range
        return self.strombom.interaction_range

    @property
    def strombom_neighbours(self) -> int:
        return self.strombom.neighbours(self.n_sheep)

    @property
    def dog_strategy(self) -> Strategy:
        """The :class:`~shepherding.engine.contract.Strategy` the dogs follow."""
        return registry.strategy(self.strategy)

    @property
    def strategy_is_native(self) -> bool:
        """Whether the dogs follow the model's own strategy with its own parameters (the paper's runs)."""
        return self.strategy == registry.MODELS[self.model].strategy.name and self.strategy_params is None

    @property
    def shape_key(self) -> tuple[str, str, int, int, int]:
        """Scenarios with equal keys can share one kernel batch."""
        return (self.model, self.dog_strategy.ref or self.strategy, self.n_sheep, self.n_dogs, self.n_obstacles)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with fields changed; dotted names reach nested parameters: ``switches.decay_k=2``.

        ``profile=NAME`` first applies that profile's settings, then the other changes on top.
        """
        if "profile" in changes:
            name = changes.pop("profile")
            check_profile(name)
            base = dataclasses.replace(self, profile=name, switches=profile_switches(name))
            extra = {k: v for k, v in PROFILES[name].items() if not k.startswith("switches.")}
            return base.replace(**{**extra, **changes})
        if "strategy" in changes and any(k.startswith("strategy_params.") for k in changes):
            # the new strategy's parameters, then its fields on top
            fields = {k: v for k, v in changes.items() if k.startswith("strategy_params.")}
            rest = {k: v for k, v in changes.items() if k not in fields}
            return self.replace(**rest).replace(**fields)
        nested: dict[str, dict[str, Any]] = {}
        flat: dict[str, Any] = {}
        for key, value in changes.items():
            if "." in key:
                group, name = key.split(".", 1)
                nested.setdefault(group, {})[name] = value
            else:
                flat[key] = value
        if "strategy" in flat and "strategy_params" not in flat:
            flat["strategy_params"] = None  # the old strategy's parameters do not carry over
        if "model" in flat and "strategy" not in flat and self.strategy_is_native:
            flat["strategy"] = "auto"  # the new model's own dogs
        goal_given = "arena" in flat or bool({"goal_x", "goal_y"} & set(nested.get("arena", {})))
        if self.instance.goal == "bearing" and not goal_given:
            # leaving goal="bearing": the arena's goal was derived, so it goes back to the arena's default
            goal = nested.get("instance", {}).get("goal", getattr(flat.get("instance"), "goal", "bearing"))
            if goal != "bearing":
                base = ArenaParams()
                nested.setdefault("arena", {}).update(goal_x=base.goal_x, goal_y=base.goal_y)
        known_fields = {f.name for f in dataclasses.fields(self)}
        for key in flat:
            if key not in known_fields:
                raise ValueError(f"{key} is not a parameter; known: {', '.join(sorted(known_fields))}")
        for group, values in nested.items():
            current = getattr(self, group, None)
            if group == "strategy_params" and current is None:
                raise ValueError(f"strategy {self.strategy!r} takes no strategy_params (its parameters come from "
                                 "the scenario's groups and switches)")  # fmt: skip
            if not dataclasses.is_dataclass(current):
                raise ValueError(f"{group!r} is not a parameter group of Scenario")
            known = {f.name for f in dataclasses.fields(current)}
            for name in values:
                if name not in known:
                    raise ValueError(f"{group}.{name} is not a parameter; known: {', '.join(sorted(known))}")
            flat[group] = dataclasses.replace(current, **values)
        return dataclasses.replace(self, **flat)

    def __reduce__(self) -> tuple:
        # A plug-in's parameter class lives in a module loaded from its file, which another process (a sweep's
        # worker) has not imported: pickle the parameters as their JSON text, rebuilt there by the strategy.
        state = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if state["strategy_params"] is not None:
            state["strategy_params"] = strategy_params_text(state["strategy_params"])
        return (_unpickle_scenario, (state,))

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Scenario:
        """The Scenario a :meth:`to_dict` describes (derived entries such as ``strategy_source`` are ignored)."""
        d = {k: v for k, v in values.items() if k not in DERIVED_KEYS}
        if isinstance(d.get("pattern"), list):
            d["pattern"] = tuple(d["pattern"])
        return cls().replace(**d)

    def to_dict(self) -> dict[str, Any]:
        """Flat ``{name: value}`` of every parameter (nested groups as ``group.name``)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "strategy_params":
                out[f.name] = strategy_params_text(value)
                out["strategy_source"] = "" if self.strategy_is_native else self.dog_strategy.source_hash
            elif dataclasses.is_dataclass(value):
                for g in dataclasses.fields(value):
                    out[f"{f.name}.{g.name}"] = getattr(value, g.name)
            else:
                out[f.name] = value if not isinstance(value, tuple) else list(value)
        return out


def _unpickle_scenario(state: dict[str, Any]) -> Scenario:
    """The Scenario of :meth:`Scenario.__reduce__`, as it was (already validated, so not validated again)."""
    sc = object.__new__(Scenario)
    for name, value in state.items():
        object.__setattr__(sc, name, value)
    if isinstance(sc.strategy_params, str):
        object.__setattr__(sc, "strategy_params", registry.strategy(sc.strategy).make_params(sc.strategy_params))
    return sc


# Entries of Scenario.to_dict() that are derived, not parameters: the hash of a strategy's code.
DERIVED_KEYS = ("strategy_source",)


def strategy_params_text(params: Any) -> str:
    """A strategy's parameters as canonical JSON ('' for none): how they are stored and hashed."""
    if params is None:
        return ""
    return json.dumps(dataclasses.asdict(params), sort_keys=True, separators=(",", ":"), default=str)
