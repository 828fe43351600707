"""ehss.core.jit: ehss's compiled functions and what they leave of numba alone.

The faster IR inliner (numba's inliner without the two redundant deep copies of a callee IR it
has just built) is taken while ehss compiles its own functions, for its own callees, and
nowhere else: numba's method is back after each of ehss's compiles, and a user's function goes
through numba's own code. The golden test holds the real kernels bit-identical; here: which path
is taken, each inlined call site gets its own fresh IR, and nested inlines with loops, branches
and a callee inlined at several sites compute what the Python functions compute.

Also here: ehss's disk cache is set per function (numba.config untouched, a user's cache=True
function caches where numba puts it, NUMBA_CACHE_DIR keeps priority), and every private numba
name ehss imports has a fallback that runs when the name is hidden.
"""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numba import njit
from numba.core import inline_closurecall as ic

from ehss.core import cache as _cache
from ehss.core import jit as _jit

ROOT = Path(__file__).resolve().parents[1]


def _leaf(x, n):
    s = 0.0
    for i in range(n):
        if x > i:
            s += math.sin(x - i)
        else:
            s -= x * i
    return s


def _py_outer(x, n):
    def mid(x, n):
        return _leaf(x, n) + _leaf(-x, n + 1)

    a, b = mid(x, n), mid(x + 1.0, n)
    return a * b + _leaf(a, 2)


def _chain(jit):
    """leaf, middle (inlining leaf twice) and outer (inlining middle twice and leaf once), each
    a fresh function (so compiled, and inlined, where it is called), made by ``jit``."""
    ns = {"math": math}
    exec(textwrap.dedent('''
        def leaf(x, n):
            s = 0.0
            for i in range(n):
                if x > i:
                    s += math.sin(x - i)
                else:
                    s -= x * i
            return s

        def middle(x, n):
            return leaf_(x, n) + leaf_(-x, n + 1)

        def outer(x, n):
            a = middle_(x, n)
            b = middle_(x + 1.0, n)
            return a * b + leaf_(a, 2)
    '''), ns)
    ns["leaf_"] = jit(inline="always")(ns["leaf"])
    ns["middle_"] = jit(inline="always")(ns["middle"])
    return jit()(ns["outer"])


def _numbas_own() -> bool:
    f = ic.InlineWorker.__dict__["inline_function"]
    return (f.__module__ == "numba.core.inline_closurecall"
            and f.__qualname__ == "InlineWorker.inline_function"
            and not getattr(f, "_ehss", False))


class _CountingCopy:
    """Stands in for inline_closurecall's ``copy`` module: counts numba's own deep copies."""

    def __init__(self):
        self.copied = []

    def deepcopy(self, x, memo=None):
        self.copied.append(type(x).__name__)
        return copy.deepcopy(x, memo)


def _spy(monkeypatch):
    """(identity copies, numba's copies, callees whose IR was built, the inliner seen then)."""
    identity, numbas, built, seen = [], _CountingCopy(), [], []
    monkeypatch.setattr(_jit._IdentityCopy, "deepcopy",
                        staticmethod(lambda x, memo=None: identity.append(type(x).__name__) or x))
    monkeypatch.setattr(ic, "copy", numbas)
    monkeypatch.setattr(_jit, "copy", numbas)  # what the fast path puts back after a callee
    run = ic.InlineWorker.run_untyped_passes

    def record(self, func, enable_ssa=False):
        built.append(func.__name__)
        seen.append(ic.InlineWorker.inline_function)
        return run(self, func, enable_ssa)

    monkeypatch.setattr(ic.InlineWorker, "run_untyped_passes", record)
    return identity, numbas.copied, built, seen


@pytest.mark.skipif(not _jit.FAST_INLINING, reason="numba's inliner is not the audited one")
def test_ehss_compiles_take_the_fast_inliner_and_copy_nothing(monkeypatch):
    assert _numbas_own()  # import ehss installed nothing
    identity, numbas, built, seen = _spy(monkeypatch)
    f = _chain(_jit.njit)
    assert f(2.5, 5) == pytest.approx(_py_outer(2.5, 5), rel=1e-12)
    # every inlined call site built its callee's IR afresh; the copies were identities
    assert built.count("middle") == 2 and built.count("leaf") >= 3
    assert identity and set(identity) == {"Block"} and not numbas
    assert all(s is _jit._fast_inline_function for s in seen)  # installed while compiling
    assert _numbas_own() and _jit._depth == 0  # numba's method is back after the compile


def test_a_users_functions_go_through_numbas_inliner(monkeypatch):
    # ehss compiled a kernel in this process (a cached law, loaded or compiled: both go
    # through the dispatcher's compile)
    from ehss.plant.rng import mix64

    mix64(np.uint64(1))
    assert _numbas_own()
    identity, numbas, built, seen = _spy(monkeypatch)
    f = _chain(njit)  # the user's own functions
    assert f(2.5, 5) == pytest.approx(_py_outer(2.5, 5), rel=1e-12)
    assert built.count("middle") == 2 and not identity
    assert numbas and "Block" in numbas  # numba's two deep copies, as without ehss
    assert all(s is ic.InlineWorker.inline_function and _numbas_own() for s in seen)


@pytest.mark.skipif(not _jit.FAST_INLINING, reason="numba's inliner is not the audited one")
def test_a_users_callee_inside_an_ehss_compile_takes_numbas_path(monkeypatch):
    identity, numbas, built, _ = _spy(monkeypatch)
    user_leaf = njit(inline="always")(lambda x: x * 2.0 + 1.0)

    def ehss_fn(x):
        return user_leaf(x) - 1.0

    assert _jit.njit(ehss_fn)(3.0) == 6.0
    assert built == ["<lambda>"] and numbas and not identity


def test_nested_inlines_compute_what_python_computes():
    f = _chain(_jit.njit)
    xs = np.linspace(-3.0, 3.0, 13)
    for n in (0, 1, 4):
        np.testing.assert_allclose([f(x, n) for x in xs], [_py_outer(x, n) for x in xs],
                                   rtol=1e-12, atol=1e-15)


def test_the_guard_takes_only_the_audited_inliner(monkeypatch):
    class Other:  # another numba's inliner: other sources
        def inline_function(self, caller_ir, block, i, function, arg_typs=None):
            return None

        def inline_ir(self, caller_ir, block, i, callee_ir, callee_freevars, arg_typs=None):
            return None

    assert _jit._inliner_hash(Other) not in _jit._AUDITED_INLINER
    monkeypatch.setattr(ic, "InlineWorker", Other)
    assert _jit._fast_inlining() is False
    monkeypatch.undo()
    monkeypatch.setenv("EHSS_FAST_INLINE", "0")
    assert _jit._fast_inlining() is False


def test_fast_inline_off_compiles_with_numbas_inliner(monkeypatch):
    monkeypatch.setattr(_jit, "FAST_INLINING", False)
    identity, numbas, built, seen = _spy(monkeypatch)
    f = _chain(_jit.njit)
    assert f(1.5, 3) == pytest.approx(_py_outer(1.5, 3), rel=1e-12)
    assert not identity and numbas and all(s is ic.InlineWorker.inline_function for s in seen)


# ------------------------------------------------------------------------------ the cache
def _child(code: str, tmp_path: Path, env: dict | None = None, prelude: str = "",
           timeout: int = 240) -> dict:
    """Run ``code`` in a fresh interpreter (cwd ``tmp_path``, on the path; XDG_CACHE_HOME
    there too; ``prelude`` before anything); it prints one JSON line, returned."""
    full = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    full.update({"XDG_CACHE_HOME": str(tmp_path / "xdg"), "PYTHONPATH": os.pathsep.join(
        [str(tmp_path), str(ROOT / "tests" / "golden"), full.get("PYTHONPATH", "")])})
    full.update(env or {})
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(prelude) + textwrap.dedent(code)],
                         cwd=tmp_path, env=full, capture_output=True, text=True,
                         timeout=timeout)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


_MODULES = {
    "usermod.py": "from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x + 1\n",
    "ehssmod.py": "from ehss.core.jit import njit\n\n@njit(cache=True)\ndef g(x):\n"
                  "    return x + 2\n",
}

_CACHE_CHILD = """
    import json, numba
    from numba.core import inline_closurecall as ic

    def state():
        return ({k: repr(v) for k, v in vars(numba.config).items() if k.isupper()},
                ic.InlineWorker.inline_function)

    before, seen = numba.config.CACHE_DIR, state()
    import ehss, ehss.simulation, ehss.realtime, ehss.study, ehss.cli, usermod, ehssmod
    from ehss.core import cache as _cache
    assert usermod.f(1) == 2 and ehssmod.g(1) == 3
    assert state() == seen  # all of numba's configuration, and numba's inliner
    print(json.dumps({"before": before, "after": numba.config.CACHE_DIR,
                      "user": usermod.f.stats.cache_path, "ehss": ehssmod.g.stats.cache_path,
                      "expected": str(_cache.current_dir())}))
"""


def test_import_ehss_leaves_numbas_cache_location_alone(tmp_path):
    for name, text in _MODULES.items():
        (tmp_path / name).write_text(text)
    got = _child(_CACHE_CHILD, tmp_path)
    assert got["after"] == got["before"]
    # the user's function: numba's own in-tree cache, next to its source
    assert got["user"] == str(tmp_path / "__pycache__")
    assert any((tmp_path / "__pycache__").glob("usermod.f-*.nbi"))
    # ehss's: its own folder, per function
    ehss_dir = Path(got["ehss"])
    assert ehss_dir.parent == Path(got["expected"])
    assert ehss_dir.parent.parent == tmp_path / "xdg" / "ehss" / "numba"
    assert any(ehss_dir.glob("ehssmod.g-*.nbi"))


def test_numba_cache_dir_keeps_priority(tmp_path):
    for name, text in _MODULES.items():
        (tmp_path / name).write_text(text)
    user = tmp_path / "mine"
    got = _child(_CACHE_CHILD, tmp_path, env={"NUMBA_CACHE_DIR": str(user)})
    assert got["after"] == got["before"] == str(user)
    assert Path(got["user"]).parent == user and Path(got["ehss"]).parent == user
    assert got["expected"] == str(user)
    assert not (tmp_path / "xdg" / "ehss").exists()


def test_cache_report_without_ehss_locator(monkeypatch, tmp_path):
    """Where numba lacks the locator classes, ehss's functions cache where numba puts them,
    and the report says so (and counts numba's files only, not Python's)."""
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(_cache, "_function_cache_class", lambda: None)
    assert _cache.function_cache(_leaf) is None and not _cache.own_location()
    assert _cache.current_dir() == Path(_cache.__file__).resolve().parents[1]
    subdirs = _cache._package_subdirs(_cache.current_dir())
    assert subdirs and all(d.name == "__pycache__" for d in subdirs)
    info = _cache.cache_info()
    assert info.chosen_by == "numba's default" and info.stale == []
    fake = tmp_path / "__pycache__"
    fake.mkdir()
    (fake / "m.f-1.py311.nbi").write_bytes(b"i")
    (fake / "m.cpython-311.pyc").write_bytes(b"p")
    assert [p.name for p in _cache._files(fake)] == ["m.f-1.py311.nbi"]


# ------------------------------------------------------------- private numba names hidden
#: Run first in a child: every private numba name ehss imports fails to import for ehss's
#: modules (numba itself still has them).
_HIDE = """
    import builtins
    HIDDEN = {("numba.np.arrayobj", "make_array"), ("numba.np.arrayobj", "populate_array"),
              ("numba.core", "cgutils"), ("numba.core", "inline_closurecall"),
              ("numba.core.compiler_lock", None), ("numba.core.caching", None),
              ("numba.core.cpu", None), ("numba.core.callconv", None)}
    _import = builtins.__import__

    def _hiding(name, globals=None, locals=None, fromlist=(), level=0):
        if str((globals or {}).get("__name__", "")).startswith("ehss"):
            for mod, attr in HIDDEN:
                if name == mod and (attr is None or attr in (fromlist or ())):
                    raise ImportError(f"hidden by the test: {mod} {attr or ''}")
        return _import(name, globals, locals, fromlist, level)

    builtins.__import__ = _hiding
"""


@pytest.mark.slow
def test_every_private_numba_name_hidden_the_fallbacks_run_bit_identical(tmp_path):
    """With every private numba name hidden, ehss takes each fallback (as_tuple returns the
    array, lane_view slices, numba's inliner, its runtime on, numba's cache locators) and a
    golden case is still bit-identical (compiled cold, in its own cache)."""
    code = """
        import json
        from ehss.core import cache as _cache, jit as _jit
        from ehss.simulation import lanes
        from numba.core import inline_closurecall as ic
        taken = {"as_tuple": _jit.as_tuple is _jit._as_array,
                 "lane_view": lanes.lane_view is lanes._lane_slice,
                 "inliner": not _jit.FAST_INLINING and _jit._ic is None,
                 "nrt": _jit.NO_NRT == {} and "_nrt" not in lanes._sine_row.targetoptions,
                 "locator": not _cache.own_location(),
                 "dev_mode": not __import__("ehss.simulation.law_pointer",
                                            fromlist=["available"]).available()}
        from cases import cases, fingerprint, run
        got = fingerprint(run(cases()["law:PID"]))
        info = _cache.cache_info()
        print(json.dumps({"taken": taken, "got": got, "functions": info.functions,
                          "numbas_inliner": ic.InlineWorker.inline_function.__module__}))
    """
    got = _child(code, tmp_path, env={"NUMBA_CACHE_DIR": str(tmp_path / "nc")}, prelude=_HIDE,
                 timeout=900)
    assert all(got["taken"].values()), got["taken"]
    assert got["numbas_inliner"] == "numba.core.inline_closurecall"
    assert got["functions"] > 0  # the report finds ehss's functions where numba put them
    golden = json.loads((ROOT / "tests" / "golden" / "golden.json").read_text())
    want = golden["cases"]["law:PID"]
    assert got["got"]["status"] == want["status"] and got["got"]["n"] == want["n"]
    signals = got["got"]["signals"]  # (less the constant theta_hat columns, test_golden.py)
    assert set(signals) <= set(want["signals"]) and len(signals) >= len(want["signals"]) - 3
    assert signals == {k: want["signals"][k] for k in signals}


def test_the_fallbacks_compute_what_the_fast_paths_compute():
    """as_tuple's and lane_view's fallbacks give the same values as the intrinsics."""
    from ehss.simulation import lanes

    tup, arr = _jit._as_tuple_intrinsic(), _jit._as_array

    @njit
    def both(P):
        a, b = tup(P, 5), arr(P, 5)
        return a[0] + 2.0 * a[4], b[0] + 2.0 * b[4]

    assert both(np.arange(6.0)) == (8.0, 8.0)
    lv, ls = lanes._lane_view, lanes._lane_slice

    @njit
    def views(B, start, n):
        return lv(B, start, n).copy(), ls(B, start, n).copy()

    B = np.arange(lanes.LANES * 7, dtype=np.float64)
    v, s = views(B, 3, 5)
    np.testing.assert_array_equal(v, s)
    np.testing.assert_array_equal(v, B[3 : 3 + 5 * lanes.LANES : lanes.LANES])


def test_nrt_option_falls_back_to_numbas_default(monkeypatch):
    from numba.core import cpu

    assert _jit._nrt_off() == {"_nrt": False}
    monkeypatch.setattr(cpu, "CPUTargetOptions", type("NoNrt", (), {}))
    assert _jit._nrt_off() == {}
    assert _jit.njit(cache=False, **_jit._nrt_off())(lambda x: x * 3.0)(2.0) == 6.0


def test_every_compiled_function_of_ehss_is_made_by_ehss_njit():
    """numba's own jit decorators appear nowhere in src/ehss but in ehss.core.jit (a function made
    by them would cache beside the sources and compile with numba's inliner)."""
    import ast

    src = ROOT / "src" / "ehss"
    found = []
    for path in sorted(src.rglob("*.py")):
        if path.relative_to(src).as_posix() == "core/jit.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("numba"):
                found += [f"{path.name}:{node.lineno}" for a in node.names
                          if a.name in ("jit", "njit", "generated_jit", "vectorize")]
            if (isinstance(node, ast.Attribute) and node.attr in ("jit", "njit")
                    and isinstance(node.value, ast.Name) and node.value.id == "numba"):
                found.append(f"{path.name}:{node.lineno}")
    assert not found, found
    from ehss.plant.rng import mix64
    from ehss.simulation import lanes

    assert isinstance(mix64, _jit.Dispatcher) and isinstance(lanes._sine_row, _jit.Dispatcher)


@pytest.mark.parametrize("in_thread", [False, True])
def test_an_ehss_compile_runs_in_the_stack_room_once(in_thread):
    """A cold compile (in the main thread and in a worker, as the simulator's) runs below one
    frame of ehss.core.jit.in_stack_room, its nested compiles below the same one."""
    import threading

    from numba.core import event

    seen = []

    class Probe(event.Listener):
        def on_start(self, ev):
            py = ev.data["dispatcher"].py_func
            rooms = sum(f.f_code is _jit._stack_room.__code__ for f in _walk(sys._getframe()))
            seen.append((py.__name__, rooms))

        def on_end(self, ev):
            pass

    inner = _jit.njit(lambda x: x + 1.0)

    def outer(x):
        return inner(x) * 2.0

    f = _jit.njit(outer)
    out = []
    with event.install_listener("numba:compile", Probe()):
        if in_thread:
            t = threading.Thread(target=lambda: out.append(f(1.5)))
            t.start()
            t.join()
        else:
            out.append(f(1.5))
    assert out == [5.0]
    # the outer compile and the nested one run inside one room (not one room each)
    assert [s[0] for s in seen] == ["outer", "<lambda>"]
    assert [s[1] for s in seen] == [1, 1]
    assert not getattr(_jit._room, "busy", False)
    assert _jit.in_stack_room(len, (1, 2)) == 2
    assert _jit._stack_room.__code__.co_stacksize == _jit.STACK_ROOM_SLOTS


def _walk(f):
    while f is not None:
        yield f
        f = f.f_back


def test_each_compile_logs_what_and_how_long(caplog):
    import logging

    def twice_plus_one(x):
        return 2.0 * x + 1.0

    f = _jit.njit(twice_plus_one)
    with caplog.at_level(logging.DEBUG, logger="ehss"):
        assert f(1.5) == 4.0
        assert f(2.5) == 6.0  # compiled already: no second record
    lines = [r.getMessage() for r in caplog.records if "twice_plus_one" in r.getMessage()]
    assert len(lines) == 1, lines
    assert lines[0].startswith("compiled ") and lines[0].endswith(" CPU-s)")
    assert f"{__name__}.test_each_compile_logs_what_and_how_long.<locals>.twice_plus_one in " \
        in lines[0]
