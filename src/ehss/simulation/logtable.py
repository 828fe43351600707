"""The logged signals of a scenario, derived from what its blocks declare: the simulator's own
columns (:data:`ehss.core.layout.LOG_CORE`), the controller's logged terms, the observer's logged
injections and the logged states of both (the kernel writes every candidate column; this says
which are signals, with their names and units)."""

from __future__ import annotations

import functools

from ehss.controllers.base import TERMS
from ehss.core import layout as L
from ehss.observers.base import INJ


def _blocks(controller, observer):
    out = [("A", TERMS)]
    if controller is not None and controller.terms is not None:
        out.append(("A", controller.terms))
    out.append(("O", INJ))
    if observer is not None and getattr(observer, "terms", None) is not None:
        out.append(("O", observer.terms))
    return out


def plant_signals(plant) -> tuple[tuple[str, str, int], ...]:
    """(name, unit, row of X) of the plant states beyond (5) that a run logs: the chamber
    pressures ``p1``, ``p2`` of the two-chamber model, with its cavity volumes ``V_cav1``,
    ``V_cav2`` when the cavitation floor is on, and the spool opening ``spool`` when the
    spool is modelled."""
    if plant is None:
        return ()
    out = []
    if plant.model == "two_chamber":
        out += [("p1", "Pa", L.X_P1), ("p2", "Pa", L.X_P2)]
        if plant.chambers.fluid.cavitation:
            out += [("V_cav1", "m^3", L.X_VC1), ("V_cav2", "m^3", L.X_VC2)]
    if plant.spool is not None:
        out.append(("spool", "V", L.X_SP))
    return tuple(out)


def sources(controller, observer, plant=None) -> list[tuple[str, str, int]]:
    """:func:`sources_of` the two blocks' classes, then the plant's :func:`plant_signals`."""
    return _sources(type(controller) if controller is not None else None,
                    type(observer) if observer is not None else None, plant_signals(plant))


def columns(controller, observer, plant=None) -> list[tuple[str, str, int]]:
    """(name, unit, log column) of every signal of a run with these blocks."""
    return _columns(type(controller) if controller is not None else None,
                    type(observer) if observer is not None else None, plant_signals(plant))


@functools.cache
def _sources(controller, observer, plant=()) -> list[tuple[str, str, int]]:
    """(name, unit, source code) of every logged term, injection and state of the two blocks,
    in log order; the code is ``LOG_SRC * vector + offset`` (:data:`ehss.core.layout.LOG_A` ...)."""
    out = []
    for vec, block in _blocks(controller, observer):
        code = L.LOG_A if vec == "A" else L.LOG_O
        for s, o in zip(block.slots, block.offsets, strict=True):
            if s.logged or (block is not TERMS and block is not INJ):
                out.append((s.name, s.unit, L.LOG_SRC * code + o))
    for comp in (controller, observer):
        st = getattr(comp, "states", None) if comp is not None else None
        if st is None:
            continue
        for s, o in zip(st.slots, st.offsets, strict=True):
            if s.logged:
                out.append((s.name, s.unit, L.LOG_SRC * L.LOG_X + o))
    for name, unit, row in plant:
        out.append((name, unit, L.LOG_SRC * L.LOG_X + row))
    if len(out) > L.NLC:
        raise ValueError(f"at most {L.NLC} logged terms and states per scenario, got "
                         f"{len(out)}")
    return out


@functools.cache
def _columns(controller, observer, plant=()) -> list[tuple[str, str, int]]:
    cols = [(n, u, i) for i, (n, u) in enumerate(L.LOG_CORE)]
    for k, (name, unit, _code) in enumerate(_sources(controller, observer, plant)):
        cols.append((name, unit, L.NL_CORE + k))
    names = [c[0] for c in cols]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"signal {dup[0]!r} is declared twice (rename one slot)")
    return cols
