"""The edit-run loop of a plug-in law: ``ehss simulate`` of a 0.2 s plug-in scenario in fresh
processes, warm and after an edit of one constant of the law, in the development mode
(``--dev``: the law linked by address, :mod:`ehss.simulation.law_pointer`) and in the default
one (inlined); then the cost per step of the two modes on a longer run.

    python benchmarks/bench_plugin_edit.py [--repeat 3] [--steps 500000] [--figures]

A 20-line PD law (written to a temporary folder with its TOML file) is run by
``python -m ehss simulate CONFIG --out DIR --overwrite -q`` (``--no-figures`` unless
``--figures``: drawing costs both modes the same); each "edit" rewrites one constant of the law
(a value not run before, so its compiled code is not in the cache: what a user's edit is).
Both modes are warmed first (their loops compiled or loaded); each mode has its own copy of
the law (a folder of its own), so a warm rerun runs the law that mode ran last. Rows are
interleaved (warm default, warm dev, edited dev, edited default, ...) and each figure is the best of
``--repeat``; the target is edited dev - warm dev <= 1 s. The per-step cost is measured in
one fresh process for the PD law, tests/plugins/pid_plugin.py and examples/custom_controller.py
(continuous loop, dt = 1 us; sampled loop, T_s = 1 ms), interleaved, their results compared bit
for bit. The first line names the CPU and its load.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine  # noqa: E402

ROOT = Path(__file__).parents[1]

LAW = '''\
"""A PD position law as a plug-in (benchmarks/bench_plugin_edit.py edits EDIT_ME)."""
from dataclasses import dataclass
from typing import ClassVar

import ehss.plugins as pl

GAINS = pl.controller_params("BenchPD", [
    pl.Slot("kp", "m^2/s", "proportional gain", default=0.0188, check="positive"),
    pl.Slot("kd", "m^2", "derivative gain", default=1e-6, check="nonnegative")])
G, R, T, D = GAINS.at, pl.REF, pl.TERMS, pl.DESIGN


@pl.law
def bench_pd(c):
    e, de = c.ref[R.yd] - c.x.x1, c.ref[R.dyd] - c.x.x2
    ff = {edit!r} * c.P[D.m_th3] / c.P[D.m_th5] * c.ref[R.dyd]  # EDIT_ME
    Q = c.P[G.kp] * e + c.P[G.kd] * de + ff
    c.aux[T.z1], c.aux[T.z2], c.aux[T.Q_cmd] = -e, -de, Q
    return Q


@pl.register_controller
@dataclass(frozen=True)
class BenchPD(pl.Controller):
    kp: float = GAINS.field("kp")
    kd: float = GAINS.field("kd")
    type_name: ClassVar[str] = "BenchPD"
    params: ClassVar = GAINS
    law: ClassVar = bench_pd
'''

CONFIG = '''\
reference = [{ type = "Sine", amplitude = 0.01, frequency = 1.0 }]

[controller]
law = "bench_pd:BenchPD"
kb = 0.01

[sim]
duration = 0.2
dt = 1e-5
log_rate = 1000.0
'''


def per_step(folder: str, steps: int, repeat: int) -> None:
    """The per-step rows (run in a fresh child process: ``--per-step FOLDER``)."""
    import dataclasses

    import numpy as np

    import ehss

    sys.path[:0] = [folder, str(ROOT / "tests" / "plugins"), str(ROOT / "examples")]
    from bench_pd import BenchPD
    from custom_controller import SlidingMode
    from pid_plugin import PIDPlugin

    def scenario(ctrl, mode, n):
        if mode == "continuous":
            sim = ehss.SimSettings(duration=n * 1e-6, dt=1e-6, log_rate=1e3)
        else:
            sim = ehss.SimSettings(duration=n * 1e-5, dt=1e-5, log_rate=1e3, mode="sampled",
                                   Ts=1e-3)
        return dataclasses.replace(ehss.paper_setup("OCNCS", sim=sim), controller=ctrl)

    for ctrl in (BenchPD(), PIDPlugin(), SlidingMode()):
        for mode in ("continuous", "sampled"):
            sc = scenario(ctrl, mode, steps)
            short = scenario(ctrl, mode, steps // 100)
            ref = {k: ehss.simulate(short, link=k) for k in ("inline", "pointer")}
            same = all(np.array_equal(ref["inline"][n], ref["pointer"][n])
                       for n in ref["inline"].names)
            best = {"inline": 1e9, "pointer": 1e9}
            for _ in range(repeat):
                for link in ("inline", "pointer"):  # interleaved
                    t0 = time.perf_counter()
                    ehss.simulate(sc, link=link)
                    best[link] = min(best[link], time.perf_counter() - t0)
            n = sc.sim.steps
            a, b = best["inline"] / n * 1e9, best["pointer"] / n * 1e9
            print(f"| {type(ctrl).__name__} | {mode} | {n} | {a:.0f} | {b:.0f} | {b - a:+.0f} "
                  f"| {b / a:.2f} | {'yes' if same else 'NO'} |", flush=True)


def write_law(folder: Path, edit: float) -> None:
    (folder / "bench_pd.py").write_text(LAW.format(edit=edit))
    for pyc in (folder / "__pycache__").glob("bench_pd*.pyc"):
        pyc.unlink()  # a fresh import, as after an edit (the .py's mtime may not have moved)


def run(root: Path, dev: bool, figures: bool) -> float:
    folder = root / ("dev" if dev else "default")  # each mode edits its own copy of the law
    cmd = [sys.executable, "-m", "ehss", "simulate", str(folder / "bench.toml"), "--out",
           str(folder / "out"), "--overwrite", "-q"]
    cmd += [] if figures else ["--no-figures"]
    cmd += ["--dev"] if dev else []
    env = {k: v for k, v in os.environ.items() if k != "EHSS_DEV_LAWS"}
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, cwd=folder)
    return time.perf_counter() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steps", type=int, default=500_000,
                    help="steps of the per-step runs (continuous: dt = 1 us)")
    ap.add_argument("--figures", action="store_true", help="let ehss simulate draw figures")
    ap.add_argument("--skip-default-edit", action="store_true",
                    help="skip the default mode's edited rerun (about 20 s each)")
    ap.add_argument("--per-step", default=None, metavar="FOLDER", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.per_step:
        per_step(args.per_step, args.steps, args.repeat)
        return
    print(machine(), flush=True)
    edit = [1.0]

    def edited(folder, dev):
        edit[0] += 1e-6 * (1 + (time.time_ns() % 997))  # a value not compiled before
        write_law(folder / ("dev" if dev else "default"), edit[0])
        return run(folder, dev, args.figures)

    with tempfile.TemporaryDirectory(prefix="ehss_bench_edit_") as tmp:
        folder = Path(tmp)
        for mode in ("dev", "default"):
            (folder / mode).mkdir()
            (folder / mode / "bench.toml").write_text(CONFIG)
            write_law(folder / mode, edit[0])
        t_first = {"dev": run(folder, True, args.figures),
                   "default": run(folder, False, args.figures)}
        print(f"warm-up (loops compiled or loaded): dev {t_first['dev']:.1f} s, default "
              f"{t_first['default']:.1f} s", flush=True)
        rows = {"warm default": [], "warm dev": [], "edited dev": [], "edited default": []}
        print("| rep | warm default [s] | warm dev [s] | edited dev [s] | edited default [s] |")
        print("|---|---|---|---|---|")
        for r in range(args.repeat):
            rows["warm default"].append(run(folder, False, args.figures))
            rows["warm dev"].append(run(folder, True, args.figures))
            rows["edited dev"].append(edited(folder, True))
            if not args.skip_default_edit:
                rows["edited default"].append(edited(folder, False))
            print(f"| {r + 1} | " + " | ".join(
                f"{v[-1]:.2f}" if v else "-" for v in rows.values()) + " |", flush=True)
        best = {k: min(v) if v else float("nan") for k, v in rows.items()}
        print(f"best of {args.repeat}: warm default {best['warm default']:.2f} s, warm dev "
              f"{best['warm dev']:.2f} s ({best['warm dev'] / best['warm default']:.2f}x), "
              f"edited dev {best['edited dev']:.2f} s (+{best['edited dev'] - best['warm dev']:.2f}"
              f" s over warm dev; target <= 1 s), edited default {best['edited default']:.2f} s "
              f"(+{best['edited default'] - best['warm default']:.2f} s)", flush=True)
        print(f"\nper step (best of {args.repeat} interleaved, one fresh process; ns/step):")
        print("| law | loop | steps | inline [ns/step] | pointer [ns/step] | difference | ratio "
              "| same bits |")
        print("|---|---|---|---|---|---|---|---|")
        env = {k: v for k, v in os.environ.items() if k != "EHSS_DEV_LAWS"}
        subprocess.run([sys.executable, __file__, "--per-step", str(folder / "dev"), "--steps",
                        str(args.steps), "--repeat", str(args.repeat)], check=True, env=env)


if __name__ == "__main__":
    main()
