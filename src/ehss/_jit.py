"""The one decorator every compiled law uses, and where compiled code is cached.

Laws are compiled with numba's ``njit(cache=True)`` and without its reference-counting runtime
(``_nrt=False``): they never allocate, and the closed-loop kernel calls them at every RK4 stage
with a dozen array arguments, where the atomic reference counts numba would otherwise emit cost
many times the arithmetic (``benchmarks/README.md``).

Compiled code is cached on disk, so a second process does not compile again. Numba keys its cache
on the defining file only, so a kernel that inlines a law from another file would keep a stale
copy after that file changed. Unless ``NUMBA_CACHE_DIR`` is set, ehss therefore caches under
``$XDG_CACHE_HOME/ehss/numba/<hash of the compiled sources>``: any change to a file holding
compiled code gives a fresh cache, and an unchanged installation reuses its compiled code.

Compiling faster without changing what is compiled (:func:`_fast_inlining`): numba inlines an
``inline="always"`` function at IR level by building the callee's IR afresh
(``InlineWorker.run_untyped_passes``) and then deep-copying it twice, block by block, each block
with its own copy of the whole variable scope (numba issue #8989; NVIDIA/numba-cuda#688 and
#689 measured and removed the same copies). The fresh IR belongs to nobody else, and the second
("unmutated original") copy is discarded by the one caller, so the copies change nothing but the
compile time, which they dominate here (``benchmarks/README.md``). ehss therefore lets
``inline_ir`` copy by identity while it inlines a fresh callee, and only on the numba sources
it was checked against (their hash, :data:`_AUDITED_INLINER`); the golden outputs are
bit-identical either way. ``EHSS_FAST_INLINE=0`` keeps numba's own copies.
"""

from __future__ import annotations

import hashlib
import os
import types
from pathlib import Path

import numba
from numba import njit
from numba import types as types_nb
from numba.extending import intrinsic
from numba.np.arrayobj import make_array


def _source_hash() -> str:
    root = Path(__file__).resolve().parent
    h = hashlib.sha256(numba.__version__.encode())
    for p in sorted(root.rglob("*.py")):
        text = p.read_bytes()
        # only the files that hold compiled code or declare the slots and codes it is
        # compiled against (their offsets are constants of the compiled code)
        marks = (b"@law", b"@inline_law", b"@njit", b"declare(", b"codes(")
        if any(m in text for m in marks) or p.name in ("_layout.py", "_slots.py"):
            h.update(str(p.relative_to(root)).encode())
            h.update(text)
    return h.hexdigest()[:16]


def _configure_cache() -> None:
    if numba.config.CACHE_DIR:  # the user chose a cache directory
        return
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    target = base / "ehss" / "numba" / _source_hash()
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError:  # not writable: keep numba's default (next to the sources)
        return
    numba.config.CACHE_DIR = str(target)


_configure_cache()

#: sha256[:16] of ``InlineWorker.inline_function`` + ``inline_ir`` sources that
#: :func:`_fast_inlining` was checked against (numba 0.68.1)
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
    """Make numba's IR inliner skip its redundant deep copies (module docstring); returns
    whether it did. Numba compiles under one global lock, so the swapped ``copy`` name is
    seen only by the inlining of that one fresh callee."""
    if os.environ.get("EHSS_FAST_INLINE", "1") == "0":
        return False
    import copy

    from numba.core import inline_closurecall as ic

    worker = ic.InlineWorker
    if getattr(worker.inline_function, "_ehss", False):
        return True
    if _inliner_hash(worker) not in _AUDITED_INLINER or getattr(ic, "copy", None) is not copy:
        return False

    def inline_function(self, caller_ir, block, i, function, arg_typs=None):
        callee_ir = self.run_untyped_passes(function)  # fresh: nobody else holds it
        ic.copy = _IdentityCopy
        try:
            return self.inline_ir(caller_ir, block, i, callee_ir,
                                  function.__code__.co_freevars, arg_typs=arg_typs)
        finally:
            ic.copy = copy

    inline_function._ehss = True
    inline_function.__doc__ = worker.inline_function.__doc__
    worker.inline_function = inline_function
    return True


FAST_INLINING = _fast_inlining()

law = njit(cache=True, _nrt=False, nogil=True)
"""Decorator for a compiled, non-allocating law (it releases the GIL: the simulator runs the
loop in a worker thread so that the main thread can take Ctrl-C and ask it to stop)."""

inline_law = njit(cache=True, _nrt=False, inline="always")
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


@intrinsic(prefer_literal=True)
def as_tuple(typingctx, arr, n):
    """``(arr[0], ..., arr[n - 1])`` for a literal ``n``: the kernel hands P and I to the laws
    as tuples, values that the stores into the workspace cannot alias, so LLVM keeps them in
    registers and hoists every parameter read out of the time loop (with arrays each read is
    repeated after every store). The caller guarantees ``n <= len(arr)`` (the vectors' sizes
    are :data:`ehss._slots.SIZE`)."""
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
