"""Immutable parameters with the paper's defaults (docs/model.md#parameters): the field, the dispersion
sampling and the switches (docs/model.md#switches), and the validation every parameter class uses. Each
model's own parameters live with the model (``models/elfiqi/params.py``, ``models/strombom/params.py``).

Every numeric field declares its allowed range in its metadata; :func:`validate` checks all of them,
so an invalid value raises ``ValueError`` naming the field, the value and the range.  Every range is
finite (magnitudes up to ``limits.MAX_LENGTH`` = 1e4, positions within +-1e6; docs/limits.md), so valid
parameters keep the arithmetic finite; integer fields take integer-like numbers only (``numbers.Integral``,
not bool). Fields whose value is one of a few named readings declare ``choices``.

Symbol map (paper -> field):

============  =================================  ==========================
paper         meaning                            field
============  =================================  ==========================
S_pi          sheep step length                  ``SheepParams.speed``
R_pi_beta     sheep sensing range for dogs       ``SheepParams.dog_sensing_range``
R^s_pi_pi     cohesion (sensing) range           ``SheepParams.cohesion_range``
R^a_pi_pi     sheep-sheep avoidance range        ``SheepParams.avoidance_range``
R^a_pi_o      sheep obstacle range               ``SheepParams.obstacle_range``
W_pi_Lambda   cohesion weight                    ``SheepParams.w_cohesion``
W_pi_pi       sheep-sheep repulsion weight       ``SheepParams.w_avoidance``
W_pi_beta     repulsion-from-dog weight          ``SheepParams.w_dog``
W_pi_o        repulsion-from-obstacle weight     ``SheepParams.w_obstacle``
W_pi_v        previous-direction weight          ``SheepParams.w_inertia``
W_e_pi        sheep jitter weight                ``SheepParams.w_jitter``
eta           jitter amplitude                   ``SheepParams.jitter_amplitude``
R_beta_beta   dog-dog avoidance range            ``DogParams.avoidance_range``
W_beta_beta   dog-dog repulsion weight           ``DogParams.w_avoidance``
W_e_beta      dog jitter weight                  ``DogParams.w_jitter``
W_beta_o      dog-from-obstacle weight           ``DogParams.w_obstacle`` (used only when
                                                 ``Switches.dog_obstacle_repulsion``)
R2            dog-sheep stand-off                ``DogParams.r2``
R3            dog influence length               ``DogParams.r3``
R1 (= f_n)    flock radius R^a_pi_pi sqrt(2N)    derived: :func:`flock_radius`
k             M1 decay factor                    ``Switches.decay_k``
P_G, D        goal centre and radius             ``ArenaParams.goal``, ``ArenaParams.goal_radius``
I_Pi, I_B     sheep and dog start boxes          ``ArenaParams.sheep_box``, ``ArenaParams.dog_box``
============  =================================  ==========================
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any

from shepherding.limits import MAX_COORDINATE, MAX_LENGTH, MAX_STEPS

INF = math.inf
COORD = dict(lo=-MAX_COORDINATE, hi=MAX_COORDINATE)  # absolute positions


def _num(default: float, lo: float = 0.0, hi: float = MAX_LENGTH, *, lo_open: bool = False, doc: str = "") -> Any:
    # Every range is finite (default: magnitudes up to MAX_LENGTH), so arithmetic on valid values stays finite.
    return field(default=default, metadata={"range": (lo, hi, lo_open), "doc": doc})


def _choice(default: Any, choices: tuple, doc: str = "") -> Any:
    return field(default=default, metadata={"choices": choices, "doc": doc})


def _bound_text(v: float) -> str:
    if v in (INF, -INF):
        return "inf" if v > 0 else "-inf"
    return f"{int(v):,}" if float(v).is_integer() and abs(v) < 1e15 else f"{v:g}"


def _range_text(lo: float, hi: float, lo_open: bool) -> str:
    left = "(" if lo_open else "["
    right = ")" if hi == INF else "]"
    return f"{left}{_bound_text(lo)}, {_bound_text(hi)}{right}"


def check_number(name: str, value: Any, lo: float, hi: float = INF, lo_open: bool = False) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite real number inside the range."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}={value!r} is not a number; allowed range {_range_text(lo, hi, lo_open)}")
    if not math.isfinite(value) or value < lo or value > hi or (lo_open and value == lo):
        raise ValueError(f"{name}={value!r} is out of range; allowed range {_range_text(lo, hi, lo_open)}")


def check_integer(name: str, value: Any, lo: int, hi: int) -> int:
    """``value`` as an ``int`` if it is integer-like (``numbers.Integral``, not bool) inside ``[lo, hi]``;
    otherwise ``ValueError`` naming the field and the range (so 2.0, '3' and True are refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name}={value!r} is not an integer; allowed range {_range_text(lo, hi, False)}")
    value = int(value)
    if value < lo or value > hi:
        raise ValueError(f"{name}={value!r} is out of range; allowed range {_range_text(lo, hi, False)}")
    return value


def as_plain_number(value: Any) -> Any:
    """NumPy scalars as Python ``int``/``float`` (JSON and hashing see plain numbers); others unchanged."""
    if isinstance(value, numbers.Integral) and type(value) is not int and not isinstance(value, bool):
        return int(value)
    if isinstance(value, numbers.Real) and not isinstance(value, (int, float)):
        return float(value)
    return value


def check_choice(name: str, value: Any, choices: tuple) -> None:
    if value not in choices:
        allowed = ", ".join(repr(c) for c in choices)
        raise ValueError(f"{name}={value!r} is not allowed; choose one of {allowed}")


def validate(obj: Any, prefix: str = "") -> None:
    """Check every field of a parameter dataclass against its declared range or choices."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        name = f"{prefix}{f.name}"
        if "range" in f.metadata:
            lo, hi, lo_open = f.metadata["range"]
            if type(f.default) is int:
                value = check_integer(name, value, int(lo) + lo_open, int(hi))
            else:
                check_number(name, value, lo, hi, lo_open)
            plain = as_plain_number(value)
            if plain is not getattr(obj, f.name):  # np.int64(10) is stored as 10
                object.__setattr__(obj, f.name, plain)
        elif "choices" in f.metadata:
            check_choice(name, value, f.metadata["choices"])


class _Validated:
    """Base of every parameter dataclass: ``__post_init__`` checks each field's declared range or choices."""

    _prefix = ""

    def __post_init__(self) -> None:
        validate(self, self._prefix)

    def replace(self, **changes: Any):
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class ArenaParams(_Validated):
    """Arena, goal and start boxes (docs/model.md#parameters-arena, docs/model.md#field).

    Screen coordinates: +y points south.
    """

    _prefix = "arena."
    size: float = _num(50.0, lo_open=True, doc="L: side of the square field")
    goal_x: float = _num(25.0, **COORD)
    goal_y: float = _num(50.0, **COORD)
    goal_radius: float = _num(10.0, lo_open=True, doc="D: success distance")
    sheep_box_x: float = _num(20.0, **COORD)
    sheep_box_y: float = _num(20.0, **COORD)
    sheep_box_size: float = _num(10.0, lo_open=True, doc="side of I_Pi, split into 5x5 cells")
    dog_box_x: float = _num(15.0, **COORD)
    dog_box_y: float = _num(45.0, **COORD)
    dog_box_width: float = _num(20.0)
    dog_box_height: float = _num(5.0)
    dog_start_x: float = _num(25.0, **COORD, doc="fixed dog start (Exp 0/1: <25, 47>)")
    dog_start_y: float = _num(47.0, **COORD)
    obstacle_radius: float = _num(1.0, lo_open=True, doc="drawing radius; sets the area density reading")

    @property
    def goal(self) -> tuple[float, float]:
        return (self.goal_x, self.goal_y)


@dataclass(frozen=True)
class DispersionParams(_Validated):
    """Index of dispersion sampling (docs/model.md#metric-dispersion, paper Eq. 16). ``every=0`` switches it off."""

    _prefix = "dispersion."
    every: int = _num(10, hi=MAX_STEPS, doc="sample every k steps; 0 = off")
    n_quadrats: int = _num(100, lo=1, hi=10_000)
    quadrat_radius: float = _num(3.0, lo_open=True, doc="r_q (= R^s_pi_pi)")


@dataclass(frozen=True)
class Switches(_Validated):
    """Where the sources disagree, each a named reading. Defaults are the ``paper`` profile (docs/model.md#profiles).

    Each field has its own section under docs/model.md#switches (anchor ``switch-`` + the field's name), with its
    alternatives, their sources and the profiles' values.
    """

    _prefix = "switches."
    decay_k: float = _num(1.0, hi=100.0, doc="k in M1: 1 = paper profile, 2 = printed Eq. 1 / shipped configs")
    m2_normaliser: str = _choice("neighbours", ("neighbours", "N"), "1/sqrt(|K_i|) or 1/sqrt(N)")
    outer_circle: str = _choice("furthest", ("furthest", "fixed"), "max(furthest, R1)+R2+R3 or R1+R2+R3")
    circular_path: bool = _choice(True, (True, False), "circular-path approach on/off (docs/model.md#circular-path)")
    angle_wrap: bool = _choice(True, (True, False), "wrapped angle difference, or the code's raw atan2")
    # The paper's text reads as an exact bearing (docs/model.md#switch-bearing_quantised), but only the code's
    # quantised bearing reproduces Table 3 (P1, ratio 1 / 3: 87 / 58 steps quantised vs 569 / 140 exact;
    # paper 98 / 61), so the paper profile keeps the code's 0.1-rad steps (README, "Deviation from the printed
    # equations").
    bearing_quantised: bool = _choice(True, (True, False), "the code's 0.1-rad bearing steps (else exact)")
    formation_spacing: str = _choice("driving", ("driving", "all"), "pi/(2 M_driving) or (22/7)/(2 M)")
    formation_roles: str = _choice("relative", ("relative", "absolute"), "intended roles or absolute IDs")
    dog_obstacle_repulsion: bool = _choice(False, (True, False), "dogs repelled by obstacles (W_beta_o)")
    # Chosen by the calibration study (docs/profiles.md): count is nearest Table 4.
    obstacle_density_reading: str = _choice("count", ("count", "area"), "count per unit^2 or covered area")
    obstacle_lattice: bool = _choice(True, (True, False), "integer-lattice centres (code) or continuous")
    jitter: str = _choice("box", ("box", "unit"), "U(-eta,eta)^2 box jitter or a random unit vector")
    dog_step_clip: bool = _choice(False, (True, False), "clip the dog step to S_beta")
    strombom_variant: str = _choice("true", ("true", "authors-code"), "Strömbom 2014 or the code's variant")
    strombom_grazing: str = _choice("move", ("move", "stay"), "grazing agents move w.p. eta, or stay")
    # The authors' code has one avoidance range, Ra_pi_pi = 0.4, which its Strömbom configuration also uses
    # for f(N), the driving and collecting offsets and the stall radius (Config.xml; Behaviors.cpp).
    strombom_range: str = _choice(
        "strombom", ("strombom", "avoidance"), "r_a = strombom.interaction_range, or the code's R^a_pi_pi"
    )
    # The authors' code copies one seeded engine into each start generator (Sim.cpp), so their draws coincide.
    init_stream: str = _choice(
        "independent", ("independent", "shared"), "start draws: one stream in turn, or the code's shared copies"
    )


def flock_radius(n_sheep: int, avoidance_range: float = 0.4) -> float:
    """R1 = f_n = R^a_pi_pi * sqrt(2N) (paper Eq. 4)."""
    return avoidance_range * math.sqrt(2.0 * n_sheep)


# Public names for parameter classes outside this module (the models' and plug-in strategies' parameters).
param = _num
choice = _choice
Validated = _Validated
