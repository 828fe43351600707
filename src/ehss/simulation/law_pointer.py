"""The development mode of plug-in laws: the loop calls the law through its compiled address, so
an edit of the law recompiles the law alone, not the loop.

By default (``link='inline'``) a plug-in controller or observer is compiled into a copy of the
whole loop (:mod:`ehss.simulation.family`): the fastest steps, but every edit of the law's file
compiles that copy afresh (15-25 s). With ``link='pointer'`` (``ehss.simulate(...,
link='pointer')``, ``with ehss.dev_laws():``, ``EHSS_DEV_LAWS=1``, ``ehss simulate --dev``):

* the loop is a *linked family*: the kernel's loop compiled with "one more controller" (and/or
  observer), :func:`linked_law` and its siblings, which pack the loop's record (the
  :class:`~ehss.controllers.base.Context` ``c`` or :class:`~ehss.observers.base.ObserverContext`
  ``o``: the addresses and lengths of its arrays, its scalars) into two small buffers on the
  stack and call the function whose address the run's switch vector holds
  (``I[I_LINK_CONTROLLER]``, ``I[I_LINK_OBSERVER]``, :data:`ehss.core.layout.LINK_I`). The
  address is runtime data, so this loop's code and its disk cache do not depend on the law: it
  compiles once per installation and *shape* of plug-in (controller with or without a
  projection; observer with or without its own derivative and discrete step);
* the law is compiled alone into an *entry* (:func:`entry`), a numba function of (op, words,
  floats) that rebuilds the same record from the buffers (arrays over the loop's own memory, as
  ``numba.carray`` makes them) and calls the user's law inlined; the loop calls it in numba's
  own calling convention, so an exception the law raises stops the run as it does inlined
  (its type, message and the line of the ``raise``). It is cached on
  disk under a hash of the law's file (:func:`ehss.simulation.dispatch.source_tag`), so an
  edit compiles only it (a fraction of a second), and an unchanged law loads.

The law sees the same arrays (the loop's own memory: what it writes goes where the inlined law
writes it) and the same values in the same order, so the results are bit-identical to the
inlined mode's (``tests/test_law_pointer.py``); the linked continuous loop holds the
parameters and switches as the arrays themselves, not as tuples (:data:`LOOP_GLOBALS`). What
it costs is a call the compiler cannot see through at every law evaluation (four per RK4 step
in the continuous loop, one per sample in the sampled one), the packing of the record, the
parameter reads the loop repeats after stores, and the optimisations lost across the call
(``benchmarks/bench_plugin_edit.py`` measures it in ns per step).

The development mode runs the single-run paths (:func:`ehss.simulate`, the RK4 loops and
``method='radau'``); :func:`ehss.simulate_batch`, the lane kernel and the real-time loop keep
the inlined mode, and the Python engine (``engine='python'``) runs the laws as Python either
way.
"""

from __future__ import annotations

import math
import os
from functools import cache

import numba
from llvmlite import ir
from numba import types as nt
from numba.extending import intrinsic

from ehss.controllers.base import Context, Estimates, Fed
from ehss.core import layout as L
from ehss.core.jit import NO_NRT, _as_array, inline_law, make_array, njit
from ehss.observers.base import ObserverContext, Readings, observer_deriv

try:  # private numba API (as make_array): an array over foreign memory without the runtime,
    # and the exception record and argument packing of numba's calling convention
    from numba.core import cgutils
    from numba.core.callconv import CPUCallConv, excinfo_t
    from numba.np.arrayobj import populate_array
except ImportError:  # the development mode then falls back to the inlined one (resolve)
    CPUCallConv = cgutils = excinfo_t = populate_array = None


def available() -> bool:
    """Whether this numba has the internals the development mode is built on
    (``numba.np.arrayobj.populate_array`` and ``make_array``, ``numba.core.cgutils``,
    ``numba.core.callconv``'s
    ``excinfo_t`` and its argument packer and return status); without them
    :func:`resolve` falls back to ``'inline'`` (the same results, a recompile per edit)."""
    return (populate_array is not None and make_array is not None and excinfo_t is not None
            and CPUCallConv is not None and cgutils is not None
            and all(hasattr(CPUCallConv, m) for m in ("_get_arg_packer", "_get_return_status")))

#: The two ways the loop reaches a plug-in's laws: compiled into it, or through an address.
LINKS = ("inline", "pointer")

# ----------------------------------------------------------------------------- the intrinsics
_I64 = ir.IntType(64)


def _stack_buffer(dtype):
    @intrinsic(prefer_literal=True)
    def stack_buffer(typingctx, n):
        """A pointer to ``n`` (a literal) uninitialised elements on the calling function's
        stack (allocated once, in its entry block, however often the call runs)."""
        if not isinstance(n, nt.IntegerLiteral):
            return None
        size = n.literal_value

        def codegen(context, builder, sig, args):
            return cgutils.alloca_once(builder, context.get_data_type(dtype), size=size)

        return nt.CPointer(dtype)(n), codegen

    return stack_buffer


_words = _stack_buffer(nt.int64)
_floats = _stack_buffer(nt.float64)


@intrinsic
def _address(typingctx, x):
    """The address of ``x``'s first element: an array's data, or a homogeneous tuple's values
    stored on the stack (the continuous loop's P and I, :func:`ehss.core.jit.as_tuple`)."""
    if isinstance(x, nt.Array) and x.layout == "C" and make_array is not None:
        def codegen(context, builder, sig, args):
            ary = make_array(sig.args[0])(context, builder, args[0])
            return builder.ptrtoint(ary.data, _I64)

        return nt.int64(x), codegen
    if isinstance(x, nt.UniTuple):
        def codegen(context, builder, sig, args):
            slot = cgutils.alloca_once(builder, context.get_value_type(sig.args[0]))
            builder.store(args[0], slot)
            elt = context.get_data_type(sig.args[0].dtype).as_pointer()
            return builder.ptrtoint(builder.bitcast(slot, elt), _I64)

        return nt.int64(x), codegen
    return None


_ENTRY_ARGS = (nt.int64, nt.CPointer(nt.int64), nt.CPointer(nt.float64))
#: The signature of an entry: (op, words, floats) -> float64.
ENTRY_SIGNATURE = nt.float64(*_ENTRY_ARGS)


@intrinsic
def _call(typingctx, addr, op, wp, fp):
    """``(*addr)(op, wp, fp)``: a call of the compiled entry at address ``addr`` in numba's own
    calling convention (:data:`ENTRY_SIGNATURE`), so that an exception the law raises comes
    back through the loop exactly as from an inlined law (its type, message and the run's
    stop)."""

    def codegen(context, builder, sig, args):
        cc = context.call_conv
        argtys = list(_ENTRY_ARGS)
        fnty = cc.get_function_type(nt.float64, argtys)
        retty = cc.get_return_type(nt.float64).pointee
        ret = cgutils.alloca_once(builder, retty)
        builder.store(cgutils.get_null_value(retty), ret)
        exc = cgutils.alloca_once(builder, ir.PointerType(excinfo_t))
        packed = list(cc._get_arg_packer(argtys).as_arguments(builder, list(args[1:])))
        code = builder.call(builder.inttoptr(args[0], fnty.as_pointer()), [ret, exc] + packed)
        status = cc._get_return_status(builder, code, builder.load(exc))
        with cgutils.if_unlikely(builder, status.is_error):
            cc.return_status_propagate(builder, status)
        return context.get_returned_value(builder, nt.float64, builder.load(ret))

    return nt.float64(nt.int64, *_ENTRY_ARGS), codegen


def _array_at(dtype):
    aty = nt.Array(dtype, 1, "C")

    @intrinsic
    def array_at(typingctx, addr, n):
        """The ``n`` elements at address ``addr`` as a C-contiguous array of ``dtype`` (what
        ``numba.carray`` makes, without numba's runtime, which the entries compile without)."""

        def codegen(context, builder, sig, args):
            lty = context.get_data_type(dtype)
            size = context.get_constant(nt.intp, context.get_abi_sizeof(lty))
            ary = make_array(aty)(context, builder)
            populate_array(ary, data=builder.inttoptr(args[0], lty.as_pointer()),
                           shape=[args[1]], strides=[size], itemsize=size, meminfo=None)
            return ary._getvalue()

        return aty(nt.int64, nt.int64), codegen

    return array_at


_f64_at = _array_at(nt.float64)
_i64_at = _array_at(nt.int64)

# ----------------------------------------------------------------------------- the loop's side
# The buffers: for each array its address and its length (words), then the scalars (floats).
# controller: words ref, X, dX, P, I, mem, aux; floats x1, x2, x3, d1, d2, rate1, h, valid
W_REF, W_X, W_DX, W_P, W_I, W_MEM, W_AUX = range(0, 14, 2)
C_WORDS, C_FLOATS = 14, 8
# observer: words X, P, I, inj, dX; floats y1, y2, y3, Q_L, T
W_OX, W_OP, W_OI, W_OINJ, W_ODX = range(0, 10, 2)
O_WORDS, O_FLOATS = 10, 5
#: The entries' operations (the first argument).
OP_LAW, OP_PROJECT = 0, 1
OP_INJECTIONS, OP_DERIV, OP_STEP = 0, 1, 2


@inline_law
def _put(w, k, a):
    w[k] = _address(a)
    w[k + 1] = len(a)


@inline_law
def linked_law(c):
    """The controller's law through ``I[I_LINK_CONTROLLER]`` (NaN when no address is set: the
    run diverges rather than jumping to nowhere)."""
    addr = c.I[L.I_LINK_CONTROLLER]
    if addr == 0:
        return math.nan
    w = _words(C_WORDS)
    f = _floats(C_FLOATS)
    _put(w, W_REF, c.ref)
    _put(w, W_X, c.X)
    _put(w, W_DX, c.dX)
    _put(w, W_P, c.P)
    _put(w, W_I, c.I)
    _put(w, W_MEM, c.mem)
    _put(w, W_AUX, c.aux)
    f[0] = c.x.x1
    f[1] = c.x.x2
    f[2] = c.x.x3
    f[3] = c.est.d1
    f[4] = c.est.d2
    f[5] = c.est.rate1
    f[6] = c.h
    f[7] = 1.0 if c.valid else 0.0
    return _call(addr, OP_LAW, w, f)


@inline_law
def linked_project(X, P, I):
    """The controller's projection through ``I[I_LINK_CONTROLLER]``."""
    addr = I[L.I_LINK_CONTROLLER]
    if addr == 0:
        return
    w = _words(C_WORDS)
    _put(w, W_X, X)
    _put(w, W_P, P)
    _put(w, W_I, I)
    _call(addr, OP_PROJECT, w, _floats(C_FLOATS))


@inline_law
def _observer_call(o, op, Q_L, T, dX):
    addr = o.I[L.I_LINK_OBSERVER]
    w = _words(O_WORDS)
    f = _floats(O_FLOATS)
    _put(w, W_OX, o.X)
    _put(w, W_OP, o.P)
    _put(w, W_OI, o.I)
    _put(w, W_OINJ, o.inj)
    _put(w, W_ODX, dX)
    f[0] = o.y.y1
    f[1] = o.y.y2
    f[2] = o.y.y3
    f[3] = Q_L
    f[4] = T
    return _call(addr, op, w, f)


@inline_law
def linked_injections(o):
    """The observer's injections through ``I[I_LINK_OBSERVER]`` (NaN when no address is set)."""
    if o.I[L.I_LINK_OBSERVER] == 0:
        for i in range(L.NO):
            o.inj[i] = math.nan
        return
    _observer_call(o, OP_INJECTIONS, 0.0, 0.0, o.X)


@inline_law
def linked_deriv(o, Q_L, dX):
    """The observer's own derivative through ``I[I_LINK_OBSERVER]``."""
    if o.I[L.I_LINK_OBSERVER] != 0:
        _observer_call(o, OP_DERIV, Q_L, 0.0, dX)


@inline_law
def linked_discrete_step(o, Q_L, T):
    """The observer's own sampled-mode step through ``I[I_LINK_OBSERVER]``."""
    if o.I[L.I_LINK_OBSERVER] != 0:
        _observer_call(o, OP_STEP, Q_L, T, o.X)


# ----------------------------------------------------------------------------- the law's side
@inline_law
def _f64(w, k):
    return _f64_at(w[k], w[k + 1])


@inline_law
def _i64(w, k):
    return _i64_at(w[k], w[k + 1])


@inline_law
def _no_project(X, P, I):
    return None


@inline_law
def _no_step(o, Q_L, T):
    return None


def _controller_entry(op, w, f):
    X = _f64(w, W_X)
    P = _f64(w, W_P)
    I = _i64(w, W_I)
    if op == OP_LAW:
        c = Context(Fed(f[0], f[1], f[2]), Estimates(f[3], f[4], f[5]), _f64(w, W_REF), X,
                    _f64(w, W_DX), P, I, _f64(w, W_MEM), f[6], f[7] != 0.0, _f64(w, W_AUX))
        return _LAW(c)  # noqa: F821 - bound by entry()
    _PROJECT(X, P, I)  # noqa: F821 - bound by entry()
    return 0.0


def _observer_entry(op, w, f):
    o = ObserverContext(_f64(w, W_OX), Readings(f[0], f[1], f[2]), _f64(w, W_OP),
                        _i64(w, W_OI), _f64(w, W_OINJ))
    if op == OP_INJECTIONS:
        _INJECTIONS(o)  # noqa: F821 - bound by entry()
    elif op == OP_DERIV:
        _DERIV(o, f[3], _f64(w, W_ODX))  # noqa: F821 - bound by entry()
    else:
        _STEP(o, f[3], f[4])  # noqa: F821 - bound by entry()
    return 0.0


def _bound(template, tag: str, names: dict):
    import types

    g = dict(template.__globals__)
    g.update(names)
    fn = types.FunctionType(template.__code__, g, template.__name__)
    fn.__qualname__ = f"{template.__qualname__}__{tag}"
    fn.__module__ = template.__module__
    return fn


class Entry:
    """A plug-in's laws compiled alone (:func:`entry`): ``dispatcher`` the compiled function
    (an ehss numba dispatcher, cached on disk; compiled, or loaded, when :attr:`address` is
    first read), ``what`` its description, ``tag`` the hash of the law's file it is cached
    under."""

    def __init__(self, dispatcher, what: str, tag: str):
        self.dispatcher, self.what, self.tag = dispatcher, what, tag
        self._address = None

    @property
    def address(self) -> int:
        """The address of the entry's compiled code (numba's calling convention)."""
        if self._address is None:
            self.dispatcher.compile(ENTRY_SIGNATURE)
            cres = self.dispatcher.overloads[ENTRY_SIGNATURE.args]
            self._address = int(cres.library.get_pointer_to_function(cres.fndesc.mangled_name))
        return self._address


@cache
def entry(cls) -> Entry:
    """The compiled entry of the plug-in class ``cls`` (a controller or an observer): its laws
    inlined into one function of (op, words, floats) (:data:`ENTRY_SIGNATURE`), named and
    cached under a hash of the files that define them."""
    from ehss.controllers.base import Controller
    from ehss.simulation.dispatch import source_tag

    if issubclass(cls, Controller):
        laws = (cls.law, cls.project)
        names = {"_LAW": cls.law, "_PROJECT": cls.project or _no_project}
        template = _controller_entry
    else:
        laws = (cls.injections, cls.deriv, cls.discrete_step)
        names = {"_INJECTIONS": cls.injections, "_DERIV": cls.deriv or observer_deriv,
                 "_STEP": cls.discrete_step or _no_step}
        template = _observer_entry
    tag = source_tag(*laws)
    fn = _bound(template, tag, names)
    return Entry(njit(cache=True, nogil=True, **NO_NRT)(fn),
                 f"the plug-in {cls.type_name}'s laws alone (development mode, link='pointer')",
                 tag)


# ----------------------------------------------------------------------------- the family
#: The globals a linked family's loop takes in place of the kernel's
#: (:func:`ehss.simulation.family.family`): the continuous loop hands the laws P and I as the
#: arrays themselves, not as tuples (:func:`ehss.core.jit.as_tuple`), so that a linked law gets
#: their addresses instead of a copy of 160 values at every call (the loop's parameter reads
#: are then repeated after stores, the cheaper of the two).
LOOP_GLOBALS = {"as_tuple": _as_array}


@cache
def linked_controller(has_project: bool) -> type:
    """The stand-in controller of a linked family: its law (and projection, when the plug-in
    has one) called through the address in I."""
    return type("LinkedController", (), {
        "type_name": "linked controller", "__module__": __name__, "loop_globals": LOOP_GLOBALS,
        "law": linked_law, "project": linked_project if has_project else None})


@cache
def linked_observer(has_deriv: bool, has_step: bool) -> type:
    """The stand-in observer of a linked family: injections (and derivative, discrete step,
    when the plug-in has them; else the design model (5) and forward Euler, inlined) called
    through the address in I."""
    return type("LinkedObserver", (), {
        "type_name": "linked observer", "__module__": __name__, "loop_globals": LOOP_GLOBALS,
        "injections": linked_injections, "deriv": linked_deriv if has_deriv else None,
        "discrete_step": linked_discrete_step if has_step else None})


def linked_key(scenario) -> tuple:
    """The :func:`ehss.simulation.family.family` key of the scenario's linked family: the
    stand-ins of :func:`linked_controller` / :func:`linked_observer` where a plug-in runs."""
    from ehss.simulation.family import family_key

    ctrl, obs = family_key(scenario)
    return (linked_controller(ctrl.project is not None) if ctrl is not None else None,
            linked_observer(obs.deriv is not None, obs.discrete_step is not None)
            if obs is not None else None)


def linked_family(scenario):
    """The compiled loop of ``scenario`` in the development mode: the built-in family when it
    has no plug-in, else the linked family of its plug-ins' shape (:func:`linked_key`)."""
    from ehss.simulation.family import family

    return family(linked_key(scenario))


def entries(scenario) -> list[Entry]:
    """The entries (:func:`entry`) of the scenario's plug-in controller and observer."""
    from ehss.simulation.family import family_key

    return [entry(cls) for cls in family_key(scenario) if cls is not None]


def bind(scenario, I) -> None:
    """Write the addresses of the scenario's plug-in entries into its switch vector ``I`` (for a
    run in this process only: an address means nothing in another one)."""
    from ehss.simulation.family import family_key

    ctrl, obs = family_key(scenario)
    I[L.I_LINK_CONTROLLER] = entry(ctrl).address if ctrl is not None else 0
    I[L.I_LINK_OBSERVER] = entry(obs).address if obs is not None else 0


def resolve(link: str | None) -> str:
    """The link mode of a run: ``link`` if given, else the one :func:`ehss.dev_laws` set, else
    'pointer' where the environment sets ``EHSS_DEV_LAWS=1``, else 'inline'."""
    from ehss.errors import ParameterError

    if link is None:
        link = _LINK.get()
    if link is None:
        link = "pointer" if os.environ.get("EHSS_DEV_LAWS", "") not in ("", "0") else "inline"
    if link not in LINKS:
        raise ParameterError(f"link must be one of {', '.join(map(repr, LINKS))}, got {link!r}",
                             field="link", value=link)
    if link == "pointer" and not available():
        import warnings

        warnings.warn("the development mode (link='pointer') needs numba internals this numba "
                      f"{numba.__version__} lacks (numba.np.arrayobj, numba.core.callconv): the "
                      "plug-in laws are compiled into the loop instead (link='inline': the same "
                      "results, each edit recompiles the loop)", RuntimeWarning, stacklevel=3)
        return "inline"
    return link


def _context_var():
    import contextvars

    return contextvars.ContextVar("ehss_link", default=None)


_LINK = _context_var()


def dev_laws():
    """``with ehss.dev_laws():`` :func:`ehss.simulate` calls plug-in laws through their address
    (``link='pointer'``, this module's docstring): an edit of a law recompiles the law alone,
    in about a second, at a cost per step (``benchmarks/bench_plugin_edit.py``). The same as
    ``EHSS_DEV_LAWS=1`` for a process, or ``ehss simulate --dev``."""
    import contextlib

    @contextlib.contextmanager
    def scope():
        token = _LINK.set("pointer")
        try:
            yield
        finally:
            _LINK.reset(token)

    return scope()


__all__ = ["ENTRY_SIGNATURE", "LINKS", "Entry", "available", "bind", "dev_laws", "entries", "entry",
           "linked_controller", "linked_family", "linked_key", "linked_observer", "resolve"]
