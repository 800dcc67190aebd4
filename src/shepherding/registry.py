"""The one registry: model names to models, flock names to flocks, strategy names to dog strategies.

A *model* is a flock with the dog strategy it was published with (``elfiqi``: the paper's sheep and dogs;
``strombom``: the 2014 agents and shepherd). Any strategy can herd any flock:
``Scenario(model="strombom", strategy="elfiqi")`` sets the paper's dogs on Strömbom's agents.

A strategy is named in one of four ways (docs/model.md#strategy-contract):

- a registered name: the built-ins of ``STRATEGY_HOMES`` below (one line each), or any :func:`register`-ed one;
- ``path/to/file.py:Name``: the :class:`~shepherding.engine.contract.Strategy` called ``Name`` in that file;
- ``package.module:Name``: the same from an importable module;
- an installed package's entry point in the group ``shepherding.strategies`` (its name is the strategy's).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.metadata
import importlib.util
import sys
from dataclasses import replace
from pathlib import Path
from types import ModuleType

from shepherding.engine.contract import Flock, Model, Strategy, StrategyError

# The models, one line each: name -> where its Model lives (its flock, own strategy and description).
MODEL_HOMES: dict[str, str] = {
    "elfiqi": "shepherding.models.elfiqi:MODEL",
    "strombom": "shepherding.models.strombom:MODEL",
}
# The built-in strategies, one line each: name -> where its Strategy lives.
STRATEGY_HOMES: dict[str, str] = {
    "elfiqi": "shepherding.models.elfiqi.dogs:STRATEGY",
    "strombom": "shepherding.models.strombom.shepherd:STRATEGY",
}


def _load(home: str) -> object:
    module, _, attr = home.partition(":")
    return getattr(importlib.import_module(module), attr)


MODELS: dict[str, Model] = {name: _load(home) for name, home in MODEL_HOMES.items()}  # type: ignore[misc]
FLOCKS: dict[str, Flock] = {m.flock.name: m.flock for m in MODELS.values()}
STRATEGIES: dict[str, Strategy] = {}  # by name: the built-ins once loaded, and the register()-ed
ENTRY_POINT_GROUP = "shepherding.strategies"
_LOADED: dict[str, Strategy] = {}  # references resolved in this process


def model(name: str) -> Model:
    try:
        return MODELS[name]
    except (KeyError, TypeError):
        raise ValueError(f"model={name!r} is not allowed; choose one of {', '.join(map(repr, MODELS))}") from None


def flock(name: str) -> Flock:
    return model(name).flock


def register(strategy: Strategy, *, replace_existing: bool = False) -> Strategy:
    """Make ``strategy`` available by its name in this process (``Scenario(strategy=name)``)."""
    if not isinstance(strategy, Strategy):
        raise StrategyError(f"register() takes a Strategy, got {type(strategy).__name__}")
    if strategy.name in STRATEGY_HOMES:
        raise StrategyError(f"strategy {strategy.name!r} is a built-in name; give yours another")
    if strategy.name in STRATEGIES and not replace_existing and STRATEGIES[strategy.name] != strategy:
        raise StrategyError(f"strategy {strategy.name!r} is already registered; pass replace_existing=True")
    if not strategy.ref:
        strategy = replace(strategy, ref=_importable_ref(strategy))
    STRATEGIES[strategy.name] = strategy
    return strategy


def _importable_ref(strategy: Strategy) -> str:
    """``module:attr`` where a fresh process finds this very strategy, or '' (then it compiles in-process)."""
    mod = getattr(strategy.step.py_func, "__module__", None)
    module = sys.modules.get(mod or "")
    if module is None or mod == "__main__" or mod.startswith("shepherding_plugin_"):
        return ""
    for attr, value in vars(module).items():
        if value is strategy or (isinstance(value, Strategy) and value.name == strategy.name):
            return f"{mod}:{attr}"
    return ""


def strategy(ref: str | Strategy) -> Strategy:
    """The strategy a reference names (see the module docstring); ``StrategyError`` naming it otherwise."""
    if isinstance(ref, Strategy):
        return ref
    if not isinstance(ref, str) or not ref.strip():
        raise StrategyError(f"strategy={ref!r} is not a strategy name or 'file.py:Name'")
    ref = ref.strip()
    if ref in STRATEGIES:
        return STRATEGIES[ref]
    if ref in STRATEGY_HOMES:
        found = _load(STRATEGY_HOMES[ref])
        if not isinstance(found, Strategy) or found.name != ref:
            raise StrategyError(f"strategy {ref!r}: {STRATEGY_HOMES[ref]} is not the Strategy named {ref!r}")
        STRATEGIES[ref] = replace(found, ref=ref)
        return STRATEGIES[ref]
    if ref in _LOADED:
        return _LOADED[ref]
    if ":" in ref:
        where, _, attr = ref.rpartition(":")
        if where.endswith(".py") or "/" in where or "\\" in where:
            found = _from_file(ref, Path(where), attr)
        else:
            found = _from_module(ref, where, attr)
    else:
        found = _from_entry_point(ref)
    _LOADED[ref] = found
    return found


def _check_loaded(ref: str, value: object, where: str, attr: str, canonical: str, files: tuple[str, ...]) -> Strategy:
    if not isinstance(value, Strategy):
        raise StrategyError(
            f"strategy {ref!r}: {where}:{attr} is a {type(value).__name__}, not a shepherding.strategies.Strategy"
        )
    return replace(value, ref=canonical, source=files or value.source)


def _from_file(ref: str, path: Path, attr: str) -> Strategy:
    path = path.expanduser()
    if not path.is_file():
        raise StrategyError(f"strategy {ref!r}: file {str(path)!r} not found")
    path = path.resolve()
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:10]
    name = f"shepherding_plugin_{path.stem}_{digest}"
    module = sys.modules.get(name) or _import_file(ref, name, path)
    if not hasattr(module, attr):
        found = [k for k, v in vars(module).items() if isinstance(v, Strategy)]
        listing = f"strategies there: {', '.join(found)}" if found else "it defines no Strategy"
        raise StrategyError(f"strategy {ref!r}: {path.name} has no {attr!r} ({listing})")
    return _check_loaded(ref, getattr(module, attr), path.name, attr, f"{path}:{attr}", (str(path),))


def _import_file(ref: str, name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise StrategyError(f"strategy {ref!r}: {path} is not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except StrategyError as e:
        del sys.modules[name]
        raise StrategyError(f"strategy {ref!r}: {e}") from None
    except Exception as e:
        del sys.modules[name]
        raise StrategyError(f"strategy {ref!r}: importing {path.name} failed: {type(e).__name__}: {e}") from None
    return module


def _from_module(ref: str, where: str, attr: str) -> Strategy:
    try:
        module = importlib.import_module(where)
    except StrategyError as e:
        raise StrategyError(f"strategy {ref!r}: {e}") from None
    except Exception as e:
        raise StrategyError(f"strategy {ref!r}: importing {where} failed: {type(e).__name__}: {e}") from None
    if not hasattr(module, attr):
        raise StrategyError(f"strategy {ref!r}: module {where} has no {attr!r}")
    path = getattr(module, "__file__", None)
    return _check_loaded(ref, getattr(module, attr), where, attr, ref, (str(Path(path).resolve()),) if path else ())


def _from_entry_point(ref: str) -> Strategy:
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == ref:
            try:
                value = ep.load()
            except Exception as e:
                raise StrategyError(f"strategy {ref!r}: loading entry point {ep.value} failed: {e}") from None
            where, _, attr = ep.value.partition(":")
            module = sys.modules.get(where)
            path = getattr(module, "__file__", None)
            files = (str(Path(path).resolve()),) if path else ()
            return _check_loaded(ref, value, where, attr, ep.value, files)
    known = ", ".join(sorted({*STRATEGY_HOMES, *STRATEGIES})) + "".join(
        f", {ep.name}" for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    )
    raise StrategyError(f"strategy {ref!r} is unknown; choose one of {known}, or name a file as 'path/to/file.py:Name'")


def available() -> dict[str, str]:
    """Every strategy known by name here (built-in, registered, installed), with its description."""
    out = {name: strategy(name).description for name in STRATEGY_HOMES}
    out.update({name: s.description for name, s in STRATEGIES.items()})
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        out.setdefault(ep.name, f"installed: {ep.value}")
    return out
