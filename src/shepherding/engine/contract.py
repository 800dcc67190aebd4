"""The two pieces the episode loop is built from: a flock (how the sheep move) and a dog strategy (how the
dogs move), each a few Numba functions with a fixed signature (docs/model.md#strategy-contract).

:mod:`shepherding.engine.compose` builds one kernel per (flock, strategy) pair, with both step functions
inlined into the loop, so a plug-in strategy runs at the speed of a built-in one.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# The flock's step: read the state at t, write the sheep's new positions and headings (synchronous update).
FLOCK_ARGS = (
    "world", "params", "flags", "x", "y", "vx", "vy", "bx", "by", "ox", "oy", "grid",
    "us", "ug", "nx", "ny", "nvx", "nvy", "scratch", "iscratch",
)  # fmt: skip

# The strategy's step: read the state at t, write each dog's target, mode, chased sheep and new position.
STRATEGY_ARGS = (
    "world", "params", "flags", "x", "y", "vx", "vy", "bx", "by", "ox", "oy",
    "cx", "cy", "far", "spread", "draws", "scratch", "iscratch",
    "tx", "ty", "mode", "chased", "nbx", "nby",
)  # fmt: skip


# The strategy's walk (optional): move each dog one step towards a given target ``tx, ty``, as the strategy's
# own dogs move towards theirs (the environments' ``waypoint`` actions, docs/environments.md#actions).
WALK_ARGS = (
    "world", "params", "flags", "x", "y", "bx", "by", "ox", "oy",
    "cx", "cy", "spread", "draws", "tx", "ty", "nbx", "nby",
)  # fmt: skip


class StrategyError(ValueError):
    """A dog strategy that cannot be loaded, checked or run; the message names the strategy."""


def _source_of(fn: Any) -> Path | None:
    try:
        return Path(inspect.getfile(getattr(fn, "py_func", fn))).resolve()
    except (TypeError, OSError):
        return None


def source_hash(paths: list[Path]) -> str:
    """Short SHA-256 of the given files' bytes (the identity of a strategy's code)."""
    h = hashlib.sha256()
    for p in paths:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def check_step(kind: str, name: str, fn: Any, expected: tuple[str, ...], label: str = "step") -> None:
    """``fn`` (the ``label`` field) must be a Numba dispatcher taking exactly the contract's positional arguments."""
    py = getattr(fn, "py_func", None)
    if py is None or not hasattr(fn, "compile"):
        what = type(fn).__name__
        raise StrategyError(f"{kind} {name!r}: {label} must be an @njit function, got {what}")
    try:
        params = list(inspect.signature(py).parameters.values())
    except (TypeError, ValueError) as e:  # pragma: no cover (Numba dispatchers always have a signature)
        raise StrategyError(f"{kind} {name!r}: cannot read step's signature ({e})") from None
    plain = all(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty for p in params)
    if not plain or len(params) != len(expected):
        got = ", ".join(p.name for p in params)
        raise StrategyError(
            f"{kind} {name!r}: {label}({got}) has the wrong signature; it must take {len(expected)} positional "
            f"arguments: {label}({', '.join(expected)}) (docs/model.md#strategy-contract)"
        )


@dataclass(frozen=True)
class Flock:
    """How the sheep move: ``step`` (Numba, :data:`FLOCK_ARGS`), ``pack(scenario) -> (floats, ints)`` for its
    parameter rows, and ``reference(scenario, state, us, ug) -> (sheep, heading)`` in NumPy.

    ``draws`` U[0,1) numbers per sheep are drawn before the dogs' draws (``us`` (N, draws)) and
    ``late_draws`` after them (``ug`` (N, late_draws)); ``scratch`` float rows and ``iscratch`` int rows of
    length N are handed to each step."""

    name: str
    step: Any
    pack: Callable[[Any], tuple[Any, Any]]
    reference: Callable[..., tuple[Any, Any]]
    draws: int = 2
    late_draws: int = 0
    scratch: int = 2
    iscratch: int = 1

    def __post_init__(self) -> None:
        check_step("flock", self.name, self.step, FLOCK_ARGS)

    @property
    def source_files(self) -> list[Path]:
        path = _source_of(self.step)
        return [path] if path else []


@dataclass(frozen=True)
class Strategy:
    """A dog strategy (docs/model.md#strategy-contract).

    Args:
        name: short name, as stored with each run (``--strategy NAME`` for a registered one).
        step: an ``@njit`` function taking :data:`STRATEGY_ARGS`: reads the state at t, writes each dog's
            target ``tx, ty``, ``mode`` (0 collecting, >= 1 driving), ``chased`` sheep (-1 for none) and new
            position ``nbx, nby``.
        params: a frozen dataclass of the strategy's parameters (its defaults are the strategy's), or None.
        pack: ``pack(scenario, params) -> (floats, ints)``, the rows ``step`` reads as ``params`` and ``flags``;
            by default every field of ``params`` in declaration order as a float (bools as 0/1) and no ints.
        reference: optional NumPy version of one step, ``reference(scenario, params, state, draws) ->
            (new dog positions (M,2), targets (M,2), modes (M,))``, for tests.
        draws: U[0,1) numbers per dog per step (``draws`` (M, draws)).
        scratch, iscratch: float and int scratch rows of length max(N, M) handed to each step.
        dogs: (fewest, most) dogs the strategy herds with; None for no upper limit.
        walk: optional ``@njit`` function taking :data:`WALK_ARGS`: each dog's step towards the given targets
            ``tx, ty``, by the strategy's own locomotion, into ``nbx, nby`` (its ``draws`` are the step's). The
            environments' ``waypoint`` actions use it; a strategy without one walks straight at S_beta there.
        circles: optional viewer hook ``circles(scenario, params, sheep (F,N,2), centres (F,2)) ->
            [(label, radii (F,))]``: circles round the flock centre that ``animate`` and the replay draw.
        description: one line for ``shepherding strategies``.
    """

    name: str
    step: Any
    params: type | None = None
    pack: Callable[[Any, Any], tuple[Any, Any]] | None = None
    reference: Callable[..., tuple[Any, Any, Any]] | None = None
    draws: int = 2
    scratch: int = 2
    iscratch: int = 2
    dogs: tuple[int, int | None] = (1, None)
    walk: Any = None
    circles: Callable[..., Any] | None = None
    description: str = ""
    ref: str = field(default="", compare=False)  # how another process finds it again (set by the registry)
    source: tuple[str, ...] = field(default=(), compare=False)  # files its code comes from

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise StrategyError(f"a strategy needs a non-empty name, got {self.name!r}")
        check_step("strategy", self.name, self.step, STRATEGY_ARGS)
        if self.walk is not None:
            check_step("strategy", self.name, self.walk, WALK_ARGS, "walk")
        if self.params is not None and not (isinstance(self.params, type) and dataclasses.is_dataclass(self.params)):
            raise StrategyError(f"strategy {self.name!r}: params must be a dataclass type, got {self.params!r}")
        for what in ("draws", "scratch", "iscratch"):
            v = getattr(self, what)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 64:
                raise StrategyError(f"strategy {self.name!r}: {what}={v!r} must be an integer in [0, 64]")
        lo, hi = self.dogs
        if lo < 1 or (hi is not None and hi < lo):
            raise StrategyError(f"strategy {self.name!r}: dogs={self.dogs!r} must be (fewest >= 1, most or None)")
        if not self.source:
            path = _source_of(self.step)
            object.__setattr__(self, "source", (str(path),) if path else ())

    @functools.cached_property
    def source_hash(self) -> str:
        """Hash of the files the strategy's code comes from (stored with each run): read once, when first asked,
        so it names the code this process loaded and compiled, not a later edit of the file."""
        files = [Path(p) for p in self.source if Path(p).is_file()]
        return source_hash(files) if files else ""

    def default_params(self) -> Any:
        return None if self.params is None else self.params()

    def make_params(self, value: Any) -> Any:
        """The strategy's parameters from None (defaults), a mapping of field values, or an instance."""
        if self.params is None:
            if value in (None, {}, ""):
                return None
            raise StrategyError(
                f"strategy {self.name!r} takes no strategy_params (its parameters come from the scenario), "
                f"got {value!r}"
            )
        if isinstance(value, str):  # the stored form (Scenario.to_dict)
            try:
                value = json.loads(value) if value.strip() else None
            except json.JSONDecodeError as e:
                raise StrategyError(f"strategy {self.name!r}: strategy_params {value!r} is not JSON ({e})") from None
        if value is None:
            return self.params()
        if isinstance(value, self.params):
            return value
        if isinstance(value, dict):
            known = {f.name for f in dataclasses.fields(self.params)}
            unknown = sorted(set(value) - known)
            if unknown:
                raise StrategyError(
                    f"strategy {self.name!r}: unknown parameter(s) {', '.join(unknown)}; known: "
                    f"{', '.join(sorted(known)) or '(none)'}"
                )
            try:
                return self.params(**value)
            except (TypeError, ValueError) as e:
                raise StrategyError(f"strategy {self.name!r}: {e}") from None
        raise StrategyError(
            f"strategy {self.name!r}: strategy_params must be a dict or a {self.params.__name__}, got {value!r}"
        )

    def pack_rows(self, scenario: Any, params: Any) -> tuple[list[float], list[int]]:
        """The float and int rows of one scenario (``pack`` or the default packing)."""
        if self.pack is not None:
            floats, ints = self.pack(scenario, params)
            return list(map(float, floats)), list(map(int, ints))
        if params is None:
            return [], []
        out = []
        for f in dataclasses.fields(params):
            v = getattr(params, f.name)
            if isinstance(v, (bool, int, float)):
                out.append(float(v))
            else:
                raise StrategyError(
                    f"strategy {self.name!r}: parameter {f.name}={v!r} is not a number; give the strategy a "
                    "pack() that turns it into numbers"
                )
        return out, []


def slots(params: type) -> Any:
    """A named tuple of each field's index in the default packing, for ``params[S.field]`` inside ``step``."""
    if not (isinstance(params, type) and dataclasses.is_dataclass(params)):
        raise StrategyError(f"slots() needs a dataclass type, got {params!r}")
    from collections import namedtuple

    names = [f.name for f in dataclasses.fields(params)]
    return namedtuple(f"{params.__name__}Slots", names)(*range(len(names)))


@dataclass(frozen=True)
class Model:
    """A flock and the strategy its dogs follow unless a scenario names another: what ``--model NAME`` picks."""

    name: str
    flock: Flock
    strategy: Strategy
    description: str
