"""Compile (and cache) the kernels most test files share, for :mod:`conftest`'s warm-up before
the xdist workers start: ``python tests/_warm_kernels.py loop`` the continuous-time loop
(``ehss cache warm``) and the real-time target's fused tick; ``... later`` the sampled-data
loop, the command filters' start and the stiff integrator
(:func:`ehss.paper.warmup.compile_later_kernels`). Nothing is written but numba's cache."""

import sys


def loop() -> None:
    import ehss
    from ehss.cli.tools import cache_warm
    from ehss.plant import Bench
    from ehss.realtime.bench import BenchCore
    from ehss.realtime.links import MockBackend
    from ehss.realtime.runtime import RtSettings, Target

    cache_warm()
    # the real-time target's tick (tests/test_rt_*.py), as tests/test_rt_loop.py builds it
    sc = ehss.Scenario(
        controller=ehss.OCNCS.paper_experiment(feed="measured", use_estimates=True),
        observer=ehss.ESMO.paper_experiment(), plant=ehss.Plant(input="valve"),
        sim=ehss.SimSettings(duration=0.01, dt=1e-4, mode="sampled", Ts=1e-3,
                             log_rate=1000.0),
        bench=Bench(), seed=3)
    Target(sc, RtSettings.from_table({"paced": False}, sc), MockBackend(BenchCore(sc, ())),
           None).run(ticks=5)


def later() -> None:
    from ehss.paper.warmup import compile_later_kernels

    compile_later_kernels()


if __name__ == "__main__":
    {"loop": loop, "later": later}[sys.argv[1]]()
