"""Named slots: how a component declares its parameters, states and signals once, and how the
flat vectors the compiled code works on are derived from those declarations.

The compiled laws work on a few flat float64 vectors (as an FMU works on value references and a
Simulink S-function on its work vectors):

========  ======================================================================================
``P``     parameters: simulator settings, the true plant, the design model, the bench, the
          controller's and the observer's gains
``I``     integer switches (modes, dispatch codes, step counts)
``X``     the joint state: plant, observer, controller (and the plant's own extra states)
``A``     the controller's internal terms (z_i, alpha_i, ...), written by the law, logged
``O``     the observer's injections, written by the law, logged
========  ======================================================================================

Each vector is cut into *regions* in a fixed order with a fixed capacity (:data:`REGIONS`). A
component declares its slots by name (with unit and meaning) in the file that defines it,
through :func:`declare`; the declaration returns a :class:`Block` whose ``.at`` holds the
**absolute** offsets as attributes, computed from the region's base and the order of the names.
The laws read ``P[G.k1]`` with ``G = GAINS.at`` a module global: numba resolves the attribute to
a constant at compile time, so a named read costs what ``P[22]`` did. No offset is written by
hand anywhere.

Two kinds of region:

* *shared* regions (the simulator, the plant, the bench, the design model, the interface every
  observer and controller fills) are filled by consecutive declarations;
* *component* regions (``controller``, ``observer``, ...) hold one component at a time: every
  controller's own slots start at the region's base, since a scenario has one controller.
  Components of one role therefore overlap, and a user's plug-in gets the same offsets in every
  process, whatever else was imported (what makes its compiled code cacheable).

Capacities are the only sizes written here; a declaration that does not fit raises at import,
naming the region and its capacity.
"""

from __future__ import annotations

import dataclasses
import types
from collections import namedtuple
from dataclasses import dataclass, field

from ehss.errors import ParameterError


@dataclass(frozen=True)
class Slot:
    """One named entry: ``name``, ``unit`` (SI, '-' for dimensionless, '' for codes) and
    ``doc`` (what it means, with the paper's equation where there is one). For parameters,
    ``default`` is the value the component's dataclass field takes (the field is made from
    the slot, :meth:`Block.field`: a gain is declared once) and ``check`` one of 'finite',
    'positive', 'nonnegative' (validated when the component is built)."""

    name: str
    unit: str = "-"
    doc: str = ""
    default: float | None = None
    check: str = "finite"
    logged: bool = False  # states: also logged as a result signal


def slot(name: str, unit: str = "-", doc: str = "", default: float | None = None,
         check: str = "finite", logged: bool = False) -> Slot:
    return Slot(name, unit, doc, default, check, logged)


#: vector -> ((region, capacity, kind), ...) in offset order; kind 'shared' or 'component'.
#: Every component region comes after the shared regions of its vector (in X all but the
#: plant's extra rows, kept last so that a run without them integrates only its first rows):
#: every offset, the shared ones the laws compile as constants and a plug-in's own (its
#: region's base plus its position), follows from these constants alone, the same in every
#: process whatever is imported.
REGIONS: dict[str, tuple[tuple[str, int, str], ...]] = {
    "P": (
        ("sim", 2, "shared"),
        ("plant", 38, "shared"),
        ("design", 5, "shared"),
        ("controller.common", 4, "shared"),
        ("bench", 29, "shared"),
        ("controller", 32, "component"),
        ("observer", 16, "component"),
    ),
    "I": (
        ("sim", 9, "shared"),
        ("bench", 6, "shared"),
        ("plant", 7, "shared"),
        ("controller.common", 9, "shared"),
        ("observer.common", 1, "shared"),
        ("log", 32, "shared"),
        ("link", 2, "shared"),
        ("observer", 4, "component"),
        ("controller", 4, "component"),
    ),
    # plant and observer first: the plain RK4 loop of the kernel integrates only these. (The
    # plant's extra rows stay last, after the component regions, so that a run without them
    # integrates only its first rows; their offsets are fixed by the capacities, constants.)
    "X": (
        ("plant", 3, "shared"),
        ("observer.common", 5, "shared"),
        ("controller", 12, "component"),
        ("observer", 4, "component"),
        ("plant.extra", 6, "shared"),
    ),
    "A": (
        ("controller.common", 9, "shared"),
        ("controller", 12, "component"),
    ),
    "O": (
        ("observer.common", 5, "shared"),
        ("observer", 8, "component"),
    ),
}
"""Shared regions are exactly as large as the core's declarations; component regions are sized
for realistic user laws, well beyond the largest built-in block (RABC: 7 gains, 7 states):
controllers 32 parameters, 12 states, 12 terms, 4 switches (a fourth-order adaptive
backstepping law has some 30 gains and 12 states); observers 16 parameters, 4 states beyond the
five estimates, 8 injections beyond the five shared, 4 switches. A run pays little for the slots
its blocks leave unused: unused parameters are never read, the continuous loop integrates only
the rows of X its blocks use (I[I_NXA]), and the log holds only the declared signals
(:data:`ehss.core.layout.NLC` columns at most: 32, room for the 12 logged terms and
injections every run has, a controller's 12 own terms and 8 logged states or plant signals).
The two-chamber plant's rows come after the component regions: its runs integrate two ranges,
the leading rows [0, I[I_LIVE_FRONT]) and the plant's extra rows [X_PLANT_EXTRA, I[I_NXA])
(RK4 and Radau), not the unused capacity between them. What the capacity of X still costs: a
lane group's buffer holds every row of X and P (``benchmarks/README.md`` has the figures)."""


class _Region:
    def __init__(self, vector: str, name: str, base: int, capacity: int, kind: str):
        self.vector, self.name, self.base, self.capacity, self.kind = (
            vector, name, base, capacity, kind)
        self.used = 0  # shared regions: slots handed out so far
        self.entries: list[tuple[int, Slot, str]] = []  # (offset, slot, owner)


def _build_regions() -> dict[str, dict[str, _Region]]:
    out: dict[str, dict[str, _Region]] = {}
    for vec, regions in REGIONS.items():
        base = 0
        out[vec] = {}
        for name, cap, kind in regions:
            out[vec][name] = _Region(vec, name, base, cap, kind)
            base += cap
    return out


_REGIONS = _build_regions()

#: Length of each vector (the sum of its regions' capacities).
SIZE: dict[str, int] = {v: sum(c for _, c, _ in r) for v, r in REGIONS.items()}


def region(vector: str, name: str) -> tuple[int, int]:
    """(base, capacity) of a region."""
    r = _REGIONS[vector][name]
    return r.base, r.capacity


@dataclass(frozen=True)
class Block:
    """The slots one component declared in one region of one vector.

    ``at`` holds the absolute offsets as attributes named by the slots (a module object, see
    :func:`_offsets`); ``slots`` the declarations in order; ``owner`` who declared them.
    """

    vector: str
    region: str
    owner: str
    slots: tuple[Slot, ...]
    at: tuple = field(repr=False)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.slots)

    @property
    def offsets(self) -> tuple[int, ...]:
        return self.at.__offsets__

    def __len__(self) -> int:
        return len(self.slots)

    def __getitem__(self, name: str) -> int:
        return getattr(self.at, name)

    def unit(self, name: str) -> str:
        return self.slots[self.names.index(name)].unit

    def slot(self, name: str) -> Slot:
        """The declaration of slot ``name``."""
        if name not in self.names:
            raise ParameterError(f"{self.owner}: no slot {name!r} in {self.vector}:"
                                 f"{self.region}; declared: {', '.join(self.names)}", field=name)
        return self.slots[self.names.index(name)]

    def field(self, name: str):
        """The dataclass field of parameter slot ``name``, made from its declaration: the
        slot's default (none: a required field), and the slot itself in the field's metadata
        (``metadata["slot"]``), which registering the class checks. A gain is declared once::

            GAINS = declare("P", "controller", "BC", (Slot("k1", "1/s", "gain", default=319.0,
                                                            check="positive"),))

            class BC(Controller):
                k1: float = GAINS.field("k1")
        """
        s = self.slot(name)
        if s.default is None:
            return dataclasses.field(metadata={"slot": s})
        return dataclasses.field(default=s.default, metadata={"slot": s})

    def pack(self, vec, values) -> None:
        """Write ``values`` (a mapping name -> value, every slot named) into ``vec``."""
        missing = [n for n in self.names if n not in values]
        if missing:
            raise ParameterError(f"{self.owner}: no value for {', '.join(missing)}",
                                 field=missing[0])
        for s, o in zip(self.slots, self.offsets, strict=True):
            vec[o] = values[s.name]

    def unpack(self, vec) -> dict:
        return {s.name: vec[o] for s, o in zip(self.slots, self.offsets, strict=True)}


def declare(vector: str, region_name: str, owner: str, slots) -> Block:
    """Declare ``slots`` (Slot objects, or (name, unit, doc) tuples) of component ``owner`` in
    a region of ``vector``; returns the :class:`Block` with their absolute offsets."""
    if vector not in _REGIONS or region_name not in _REGIONS[vector]:
        valid = ", ".join(f"{v}:{r}" for v in _REGIONS for r in _REGIONS[v])
        raise ParameterError(f"no region {vector}:{region_name}; valid: {valid}")
    reg = _REGIONS[vector][region_name]
    items = tuple(s if isinstance(s, Slot) else Slot(*s) for s in slots)
    names = [s.name for s in items]
    for n in names:
        if not n.isidentifier() or n.startswith("_"):
            raise ParameterError(f"{owner}: slot name {n!r} must be an identifier without a "
                                 "leading underscore", field=n)
    if len(set(names)) != len(names):
        raise ParameterError(f"{owner}: a slot name is declared twice in {vector}:{region_name}")
    start = reg.base + (reg.used if reg.kind == "shared" else 0)
    end = start + len(items)
    if end > reg.base + reg.capacity:
        raise ParameterError(
            f"{owner}: {len(items)} slots do not fit region {vector}:{region_name} "
            f"(capacity {reg.capacity}, {start - reg.base} already used)")
    if reg.kind == "shared":
        taken = {s.name for _, s, _ in reg.entries}
        clash = sorted(taken & set(names))
        if clash:
            raise ParameterError(f"{owner}: {vector}:{region_name} already has {clash[0]}")
        reg.used += len(items)
    offsets = tuple(range(start, end))
    for o, s in zip(offsets, items, strict=True):
        reg.entries.append((o, s, owner))
    return Block(vector, region_name, owner, items, _offsets(owner, vector, names, offsets))


def _offsets(owner: str, vector: str, names, offsets):
    """The offsets as attributes of a module object: numba resolves ``m.name`` of a global
    module to its integer at compile time (as for ``ehss.core.layout.P_TH1``), so ``P[G.k1]``
    becomes a constant index, which it does not prove for a namedtuple's field (a tuple read
    at a run-time index, which costs compile time on the kernel's parameter tuple)."""
    at = types.ModuleType(f"ehss.slots.{owner}.{vector}")
    for n, o in zip(names, offsets, strict=True):
        setattr(at, n, o)
    at.__all__ = tuple(names)
    at.__offsets__ = tuple(offsets)
    return at


def codes(owner: str, names) -> tuple:
    """Integer codes 0, 1, ... for a closed set of choices (signal kinds, modes), as a
    namedtuple (numba compiles it as constants)."""
    names = tuple(names)
    return namedtuple("".join(ch if ch.isalnum() else "_" for ch in owner), names)(
        *range(len(names)))


def packed(owner: str, blocks) -> tuple[tuple, int]:
    """Consecutive blocks of a flat buffer, declared by name and length: ``blocks`` is
    ((name, length), ...) in order; returns (a namedtuple of each block's first offset, the
    total length). How a private work buffer (the lane kernel's rows) is laid out without an
    offset written by hand."""
    names = tuple(n for n, _ in blocks)
    starts = []
    at = 0
    for _, n in blocks:
        starts.append(at)
        at += int(n)
    nt = namedtuple("".join(ch if ch.isalnum() else "_" for ch in owner), names)(*starts)
    return nt, at


def table(vector: str) -> list[tuple[int, str, str, Slot]]:
    """Every declared slot of ``vector``: (offset, region, owner, slot), by offset (components
    of one region share offsets)."""
    out = []
    for reg in _REGIONS[vector].values():
        for o, s, owner in reg.entries:
            out.append((o, reg.name, owner, s))
    return sorted(out, key=lambda e: (e[0], e[2]))


def validate(owner: str, block: Block, values) -> None:
    """Check a component's parameter values against their declarations (ParameterError)."""
    from ehss.core.validate import finite, nonnegative, positive

    checks = {"finite": finite, "positive": positive, "nonnegative": nonnegative}
    for s in block.slots:
        v = values[s.name]
        fn = checks.get(s.check)
        if fn is None:
            raise ParameterError(f"{owner}.{s.name}: unknown check {s.check!r}")
        fn(s.name, v)


def gains_of(obj, block: Block | None) -> dict:
    """The values of a component's parameter slots, from its dataclass fields of the same
    names (name -> float); empty without a block."""
    if block is None:
        return {}
    return {n: float(getattr(obj, n)) for n in block.names}


def check_gains(obj, block: Block | None) -> None:
    """Validate a component's parameter fields against their slots (:func:`validate`)."""
    if block is not None:
        validate(obj.type_name, block, {n: getattr(obj, n) for n in block.names})


class Registry:
    """The components of one role (controllers, observers) by name and by dispatch code: a
    class's code is its registration order (0: none), which is what the kernel dispatches on.
    ``law_attr`` names the compiled function every registered class must carry."""

    def __init__(self, role: str, law_attr: str):
        self.role = role
        self.law_attr = law_attr
        self.by_name: dict[str, type] = {}
        self.by_code: list = [None]

    def register(self, cls):
        from dataclasses import fields

        name = cls.type_name
        if not isinstance(name, str) or not name or name == "none":
            raise ParameterError(f"{cls.__name__}: set type_name to a unique name")
        old = self.by_name.get(name)
        if old is not None and old is not cls and (
                getattr(old, "import_path", None) is None
                or old.import_path != getattr(cls, "import_path", None)):
            raise ParameterError(f"a {self.role} named {name!r} is already registered "
                                 f"({old.__module__}.{old.__qualname__})", field="type")
        if getattr(cls, self.law_attr, None) is None:
            raise ParameterError(f"{cls.__name__}: no compiled {self.law_attr} "
                                 "(class attribute)")
        if cls.params is not None:
            have = {f.name: f for f in fields(cls)}
            for s in cls.params.slots:
                if s.name not in have:
                    raise ParameterError(f"{cls.__name__}: parameter slot {s.name!r} has no "
                                         "dataclass field of that name")
                if have[s.name].metadata.get("slot") is not s:
                    raise ParameterError(
                        f"{cls.__name__}.{s.name}: make the field from its slot, "
                        f"'{s.name}: float = <params>.field({s.name!r})', so that its default "
                        "and check are declared once (in the Slot)", field=s.name)
        if old is not None:  # the same plug-in imported again (a reloaded module)
            cls.kind = old.kind
            self.by_code[old.kind] = cls
        else:
            cls.kind = len(self.by_code)
            self.by_code.append(cls)
        self.by_name[name] = cls
        return cls


class Component:
    """What every controller and observer class shares (a mixin of their frozen dataclasses):
    validation of its parameter fields against its slots, their values, the registry of its
    role (the class attribute ``_registry``), and empty defaults for its own checks, initial
    states and switches."""

    params = None
    _registry: Registry | None = None

    def _check_component(self) -> None:
        check_gains(self, self.params)
        self._validate()

    def _validate(self):
        pass

    @classmethod
    def registry(cls) -> dict[str, type]:
        return dict(cls._registry.by_name)

    def gains(self) -> dict:
        """The values of the block's own parameter slots (name -> value)."""
        return gains_of(self, self.params)

    def initial_states(self, plant) -> dict:
        """Initial values of the block's own states (name -> value); zero unless overridden."""
        return {}

    def switch_values(self) -> dict:
        return {}
