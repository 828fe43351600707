"""The decorators every compiled function of ehss uses, and the compiler they run in.

Laws are compiled with numba's ``njit(cache=True)`` and without its reference-counting runtime
(``_nrt=False``, :data:`NO_NRT`): they never allocate, and the closed-loop kernel calls them at
every RK4 stage with a dozen array arguments, where the atomic reference counts numba would
otherwise emit cost many times the arithmetic (``benchmarks/README.md``).

Every compiled function of ehss is made by :func:`njit` (``law`` and ``inline_law`` are two of
its settings): a numba dispatcher (:class:`Dispatcher`) that differs from numba's own in two
things only, both confined to ehss's functions, so that importing ehss changes nothing for the
rest of the process:

* its disk cache sits in ehss's folder (:func:`ehss.core.cache.function_cache`: a locator set per
  function, after the user's ``NUMBA_CACHE_DIR``; ``numba.config`` is left alone);
* it compiles with a faster IR inliner (below), installed on numba's ``InlineWorker`` only for
  the duration of its own compilation, under numba's compiler lock, and taken only for ehss's
  own callees; numba's method is back as soon as that compile returns.

Compiling faster without changing what is compiled: numba inlines an ``inline="always"``
function at IR level by building the callee's IR afresh (``InlineWorker.run_untyped_passes``)
and then deep-copying it twice, block by block, each block with its own copy of the whole
variable scope (numba issue #8989; NVIDIA/numba-cuda#688 and #689 measured and removed the same
copies). The fresh IR belongs to nobody else, and the second ("unmutated original") copy is
discarded by the one caller, so the copies change nothing but the compile time, which they
dominate here (``benchmarks/README.md``). While ehss compiles, ``inline_ir`` therefore copies by
identity when it inlines a fresh callee of ehss, and only on the numba sources it was checked
against (their hash, :data:`_AUDITED_INLINER`); the golden outputs are bit-identical either way.
``EHSS_FAST_INLINE=0`` keeps numba's own copies.

Compiling without thrashing the interpreter's frame stack: numba's compiler is deeply
recursive Python, and CPython (3.11 on) keeps a thread's frames in 16 KiB chunks that it maps
when a call crosses the end of one and unmaps as soon as that call returns. Where the
compiler's hot loops call across such a boundary, every call maps and unmaps a page range: a
cold compile of the sampled-data loop in the simulator's worker thread made 1.2 million such
pairs (12 s of system time and about as much again of user time on a 2-core AMD EPYC), and
whether a boundary falls in a hot spot depends only on how deep the compile starts. An ehss
compile that starts outside any other in its thread therefore runs inside a frame
(:func:`in_stack_room`) so large that the interpreter gives it a 2 MiB chunk of its own,
whose free half holds the compiler's whole recursion; the compiled code is the same.

numba's private names used here (``numba.core.inline_closurecall``, ``numba.core.compiler_lock``,
``numba.np.arrayobj.make_array``, the ``_nrt`` option; ``numba.core.caching`` in
:mod:`ehss.core.cache`) are each imported behind a guard with a slower but equal fallback (no fast
inliner, :func:`as_tuple` returning the array, numba's runtime on, numba's cache location);
``tests/test_jit.py`` hides each one and runs the fallback.

What was compiled, and for how long: every compilation of an ehss function logs one DEBUG
record on the ``ehss`` logger (``ehss -v ...`` prints them): its qualified name, whether it was
compiled or loaded from the disk cache, its wall and CPU seconds (those of the functions it
compiled on the way included; they log lines of their own first). ``ehss cache info --verbose``
lists what is cached.
"""

from __future__ import annotations

import copy
import hashlib
import logging
import os
import threading
import time
import types
import weakref

import numba
from numba import types as types_nb
from numba.extending import intrinsic

from ehss.core import cache as _cache

try:  # private numba API: the array structure of an argument, for as_tuple
    from numba.np.arrayobj import make_array
except ImportError:  # fallback: as_tuple returns the array itself
    make_array = None

try:  # private numba API: the IR inliner and the lock every compilation holds
    from numba.core import inline_closurecall as _ic
    from numba.core.compiler_lock import global_compiler_lock as _compiler_lock
except ImportError:  # fallback: numba's own inliner
    _ic = _compiler_lock = None


def _nrt_off() -> dict:
    """``{"_nrt": False}`` where numba takes the (private) option, else ``{}``: numba's
    default, its reference-counting runtime on (slower, the same results)."""
    try:
        from numba.core.cpu import CPUTargetOptions
    except ImportError:
        return {}
    return {"_nrt": False} if hasattr(CPUTargetOptions, "_nrt") else {}


#: the option that compiles without numba's runtime, or nothing where numba no longer takes it
NO_NRT = _nrt_off()

#: sha256[:16] of ``InlineWorker.inline_function`` + ``inline_ir`` sources that the fast
#: inliner was checked against (numba 0.68.1)
_AUDITED_INLINER = frozenset({"1052507e1b16a791"})


class _IdentityCopy:
    """Stands in for the ``copy`` module inside numba's ``inline_ir`` while it inlines a callee
    whose IR was just built for it: its two defensive deep copies become the IR itself."""

    @staticmethod
    def deepcopy(x, memo=None):
        return x


def _inliner_hash(worker) -> str | None:
    """sha256[:16] of ``worker.inline_function`` + ``inline_ir`` sources (None: no source)."""
    import inspect

    try:
        src = inspect.getsource(worker.inline_function) + inspect.getsource(worker.inline_ir)
    except (OSError, TypeError):
        return None
    return hashlib.sha256(src.encode()).hexdigest()[:16]


def _fast_inlining() -> bool:
    """Whether ehss's compiles may take the fast inliner: not turned off by
    ``EHSS_FAST_INLINE=0``, numba's inliner there and its sources the audited ones."""
    if os.environ.get("EHSS_FAST_INLINE", "1") == "0" or _ic is None:
        return False
    return (_inliner_hash(_ic.InlineWorker) in _AUDITED_INLINER
            and getattr(_ic, "copy", None) is copy)


FAST_INLINING = _fast_inlining()

#: numba's own ``InlineWorker.inline_function`` (what is installed outside ehss's compiles)
_NUMBA_INLINE = _ic.InlineWorker.inline_function if _ic is not None else None

#: the Python functions of ehss's dispatchers: the callees the fast inliner takes
_OWN: weakref.WeakSet = weakref.WeakSet()

_depth = 0  # ehss compiles in progress (nested ones included), under the compiler lock


def _fast_inline_function(self, caller_ir, block, i, function, arg_typs=None):
    """``InlineWorker.inline_function`` while ehss compiles: a callee of ehss's is inlined
    from its fresh IR without the two deep copies; any other goes through numba's method."""
    if function not in _OWN:
        return _NUMBA_INLINE(self, caller_ir, block, i, function, arg_typs=arg_typs)
    callee_ir = self.run_untyped_passes(function)  # fresh: nobody else holds it
    _ic.copy = _IdentityCopy
    try:
        return self.inline_ir(caller_ir, block, i, callee_ir,
                              function.__code__.co_freevars, arg_typs=arg_typs)
    finally:
        _ic.copy = copy


_fast_inline_function._ehss = True


def _numba_dispatcher_class() -> type:
    """numba's CPU dispatcher class, as ``numba.njit`` makes it (no private import)."""

    def probe():  # pragma: no cover - never called
        return None

    return type(numba.njit(probe))


def _stack_room(fn, arg):
    return fn(arg)


#: value-stack slots of :func:`in_stack_room`'s frame: 1.1 MiB of 8-byte slots, more than half of
#: the 2 MiB chunk the interpreter then allocates (its chunks grow by doubling from 16 KiB), so
#: the other 0.9 MiB (several thousand frames) is free for the calls below it. The slots are
#: never initialised: only the pages the nested frames use are ever touched.
STACK_ROOM_SLOTS = 140_000
_stack_room.__code__ = _stack_room.__code__.replace(co_stacksize=STACK_ROOM_SLOTS)


def in_stack_room(fn, arg):
    """``fn(arg)`` called from a frame that has a 2 MiB chunk of the interpreter's frame stack
    to itself, so that the frames of the call (numba's compiler) never cross a chunk boundary
    (module docstring: a thrash of map/unmap pairs otherwise). The result is ``fn(arg)``'s."""
    return _stack_room(fn, arg)


_log = logging.getLogger("ehss")

_room = threading.local()  # per thread: whether an ehss compile is under way in it


class Dispatcher(_numba_dispatcher_class()):
    """numba's dispatcher for ehss's compiled functions: its disk cache in ehss's folder
    (:func:`ehss.core.cache.function_cache`) and its compilations with the fast inliner (module
    docstring), which it installs on numba's ``InlineWorker`` only while it compiles, in the
    room of :func:`in_stack_room`."""

    def enable_caching(self):
        cache = _cache.function_cache(self.py_func)
        if cache is None:  # numba lacks the locator machinery: its own location
            super().enable_caching()
        else:
            self._cache = cache

    def compile(self, sig):
        if not _log.isEnabledFor(logging.DEBUG):
            return self._compile_in_room(sig)
        hits = sum(self._cache_hits.values())
        w0, c0 = time.perf_counter(), time.thread_time()
        out = self._compile_in_room(sig)
        wall, cpu = time.perf_counter() - w0, time.thread_time() - c0
        if wall > 1e-3:  # (not an overload numba had compiled already)
            how = "loaded from the cache" if sum(self._cache_hits.values()) > hits else "compiled"
            py = self.py_func
            _log.debug("%s %s.%s in %.2f s (%.2f CPU-s)", how, py.__module__, py.__qualname__,
                       wall, cpu)
        return out

    def _compile_in_room(self, sig):
        if getattr(_room, "busy", False):  # a nested compile: already in the room
            return self._compile(sig)
        _room.busy = True
        try:
            return in_stack_room(self._compile, sig)
        finally:
            _room.busy = False

    def _compile(self, sig):
        if not FAST_INLINING:
            return super().compile(sig)
        global _depth
        with _compiler_lock:
            _depth += 1
            if _depth == 1:
                _ic.InlineWorker.inline_function = _fast_inline_function
            try:
                return super().compile(sig)
            finally:
                _depth -= 1
                if _depth == 0:
                    _ic.InlineWorker.inline_function = _NUMBA_INLINE


def njit(function=None, *, cache: bool = False, **options):
    """``numba.njit`` for ehss's own functions (same options): the function becomes an
    ehss :class:`Dispatcher`. ``njit(f)``, ``njit(**options)(f)``."""

    def wrap(fn):
        if numba.config.DISABLE_JIT:
            return fn
        # what numba.jit adds to the options of every nopython function
        targetoptions = {**options, "nopython": True, "boundscheck": options.get("boundscheck")}
        disp = Dispatcher(py_func=fn, locals={}, targetoptions=targetoptions)
        _OWN.add(fn)
        if cache:
            disp.enable_caching()
        return disp

    return wrap if function is None else wrap(function)


law = njit(cache=True, nogil=True, **NO_NRT)
"""Decorator for a compiled, non-allocating law (it releases the GIL: the simulator runs the
loop in a worker thread so that the main thread can take Ctrl-C and ask it to stop)."""

inline_law = njit(cache=True, inline="always", **NO_NRT)
"""Decorator for a tiny helper that is inlined into its callers at numba IR level."""


def rebind(dispatcher, overrides: dict, tag: str):
    """A compiled copy of ``dispatcher`` whose global names in ``overrides`` mean something
    else (another law, another compiled copy): how one definition of the loop runs a law that
    is not known when the loop is written (the registries' dispatch, a user's plug-in).

    The copy has the same code and options, globals ``overrides`` on top of the original's,
    and the qualified name ``<name>__<tag>``, which keys numba's disk cache (that key holds
    the file, the name and the argument types, not the globals), so ``tag`` must change
    whenever the overrides do (:func:`ehss.simulation.dispatch.source_tag`).
    """
    py = dispatcher.py_func
    g = dict(py.__globals__)
    g.update(overrides)
    fn = types.FunctionType(py.__code__, g, py.__name__, py.__defaults__, py.__closure__)
    fn.__qualname__ = f"{py.__qualname__}__{tag}"
    fn.__module__ = py.__module__
    fn.__doc__ = py.__doc__
    opts = {k: v for k, v in dispatcher.targetoptions.items() if k != "nopython"}
    return njit(cache=True, **opts)(fn)


def rebind_all(namespace: dict, names, overrides: dict, tag: str) -> dict:
    """Rebind every compiled function of ``names`` (in ``namespace``) that refers, directly or
    through another one of them, to a name in ``overrides``; returns name -> copy (the
    overrides included). Each copy is made after the copies of the functions it calls."""
    refs = {n: set(namespace[n].py_func.__code__.co_names) for n in names}
    need = set(overrides)
    grow = True
    while grow:
        grow = False
        for n in names:
            if n not in need and refs[n] & need:
                need.add(n)
                grow = True
    out = dict(overrides)
    todo = [n for n in names if n in need and n not in overrides]
    while todo:
        ready = [n for n in todo if not (refs[n] & (set(todo) - {n}))]
        if not ready:  # pragma: no cover - compiled code cannot recurse this way
            raise RuntimeError(f"circular references among {todo}")
        for n in ready:
            out[n] = rebind(namespace[n], {k: v for k, v in out.items() if k in refs[n]}, tag)
            todo.remove(n)
    return out


def _as_tuple_intrinsic():
    @intrinsic(prefer_literal=True)
    def as_tuple(typingctx, arr, n):
        """``(arr[0], ..., arr[n - 1])`` for a literal ``n``: the kernel hands P and I to the
        laws as tuples, values that the stores into the workspace cannot alias, so LLVM keeps
        them in registers and hoists every parameter read out of the time loop (with arrays each
        read is repeated after every store). The caller guarantees ``n <= len(arr)`` (the
        vectors' sizes are :data:`ehss.core.slots.SIZE`)."""
        if not isinstance(n, types_nb.IntegerLiteral) or getattr(arr, "layout", "") != "C":
            return None
        N = n.literal_value
        ret = types_nb.UniTuple(arr.dtype, N)

        def codegen(context, builder, sig, args):
            ary = make_array(sig.args[0])(context, builder, args[0])
            vals = [builder.load(builder.gep(ary.data, [context.get_constant(types_nb.intp, i)]))
                    for i in range(N)]
            return context.make_tuple(builder, ret, vals)

        return ret(arr, n), codegen

    return as_tuple


@inline_law
def _as_array(arr, n):
    """:func:`as_tuple`'s fallback where numba lacks ``make_array``: the array itself (the
    same values at the same indices; the parameter reads stay in the loop)."""
    return arr


as_tuple = _as_array if make_array is None else _as_tuple_intrinsic()
