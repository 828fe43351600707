"""Start-up: the compiled kernels are cached on disk (numba ``cache=True``), so a second process
runs the paper reproduction without compiling again.

    python benchmarks/bench_startup.py [--duration 5] [--dt 1e-6] [--api]

Runs the four paper controllers in fresh processes, each with ``NUMBA_CACHE_DIR`` pointing to
one new temporary directory: first "cold" (empty cache: everything compiles), then "warm" twice
(the cache the cold run wrote). The workload is ``ehss reproduce --sensitivity none
--no-figures`` (``ehss.cli.main``) when that exists, else (or with ``--api``) the four
``ehss.paper_setup`` scenarios through ``ehss.simulate``; the script says which. Each child also
reports how many numba compilations it did (cache misses over every dispatcher) and the wall
time of ``import ehss``. A second pair with ``--duration 0.01`` isolates the start-up cost from
the simulation itself.

Last line: cold / warm wall time of the full workload.
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import tempfile
from pathlib import Path

from _common import machine, parse_tag, run_child

PRELUDE = """
import gc, sys, time
t0 = time.perf_counter()
import ehss
t_import = time.perf_counter() - t0
"""

COUNT = """
from numba.core.dispatcher import Dispatcher
disp = [o for o in gc.get_objects() if isinstance(o, Dispatcher)]
print('COMPILED', sum(sum(d.stats.cache_misses.values()) for d in disp))
print('LOADED', sum(sum(d.stats.cache_hits.values()) for d in disp))
print('IMPORT', t_import)
print('WORK', t_work)
"""

CLI = PRELUDE + """
from ehss.cli.main import main
t1 = time.perf_counter()
rc = main(['reproduce', '--out', {out!r}, '--duration', '{duration}', '--dt', '{dt}',
           '--sensitivity', 'none', '--no-figures', '-q'])
t_work = time.perf_counter() - t1
assert rc in (0, 1), rc
""" + COUNT

API = PRELUDE + """
t1 = time.perf_counter()
sim = ehss.SimSettings(duration={duration}, dt={dt}, log_rate=1000.0)
for name in ehss.CONTROLLERS:
    ehss.simulate(ehss.paper_setup(name, sim=sim), raise_on_failure=False).metrics()
t_work = time.perf_counter() - t1
""" + COUNT


def main(argv=None) -> float:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--dt", type=float, default=1e-6)
    ap.add_argument("--api", action="store_true", help="use the API even if the CLI exists")
    args = ap.parse_args(argv)
    has_cli = importlib.util.find_spec("ehss.cli.main") is not None and not args.api
    if has_cli:
        try:
            from ehss.cli.main import main as cli_main
        except ImportError:
            cli_main = None
        has_cli = callable(cli_main)
    print(machine())
    print("workload: " + ("`ehss reproduce --sensitivity none --no-figures` (ehss.cli.main)"
                          if has_cli else "the 4 paper_setup scenarios via ehss.simulate"))
    ratio = 0.0
    for duration in (0.01, args.duration):
        cache = Path(tempfile.mkdtemp(prefix="ehss-numba-cache-"))
        out = Path(tempfile.mkdtemp(prefix="ehss-reproduce-"))
        try:
            code = (CLI if has_cli else API).format(out=str(out), duration=duration, dt=args.dt)
            rows = []
            for label in ("cold", "warm", "warm"):
                text, wall = run_child(code, env={"NUMBA_CACHE_DIR": str(cache)})
                rows.append((label, wall, parse_tag(text, "IMPORT"), parse_tag(text, "WORK"),
                             int(parse_tag(text, "COMPILED")), int(parse_tag(text, "LOADED"))))
            print(f"4 paper controllers, {duration} s at dt = {args.dt} s:")
            for label, wall, imp, work, comp, loaded in rows:
                print(f"  {label}: {wall:7.2f} s process wall (import ehss {imp:5.2f} s, "
                      f"work {work:7.2f} s); {comp} compilations, {loaded} loaded from cache")
            warm = min(r[1] for r in rows[1:])
            ratio = rows[0][1] / warm
            print(f"  cold - warm = {rows[0][1] - warm:.2f} s of compilation saved by the cache")
        finally:
            shutil.rmtree(cache, ignore_errors=True)
            shutil.rmtree(out, ignore_errors=True)
    print(f"headline: cold {rows[0][1]:.2f} s / warm {warm:.2f} s = {ratio:.2f}x "
          f"({args.duration} s runs; warm run compiled {rows[1][4]} functions)")
    return ratio


if __name__ == "__main__":
    main()
