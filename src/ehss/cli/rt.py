"""``ehss rt run|check`` (the real-time target) and ``ehss bench serve`` (the simulated bench).

::

    ehss bench serve examples/bench.toml --port 47010            # terminal 1: the bench
    ehss rt run examples/bench.toml --backend udp --port 47010 --out out/rt   # terminal 2
    ehss rt check examples/bench.toml --duration 10              # timing of this machine
    ehss rt run examples/bench.toml --host-link 47011 ...         # wait for a host's start
    ehss rt monitor --port 47011                                  # watch it live

The scenario file is the one ``ehss simulate`` reads; its optional ``[rt]`` table holds the
target's settings (:class:`ehss.realtime.runtime.RtSettings`) and safety limits
(:class:`ehss.realtime.safety.SafetyLimits`); ``ehss simulate`` ignores that table.

Exit codes of ``rt run``: 0 the run ended in STOPPED; 1 it ended in FAULT (the log, the
faults and the result are still written), or ``--resume`` finished a killed run from its log;
2 a bad command line or configuration, a bad ``--inject`` spec, a port that cannot be bound, an
``--out`` that holds another run (nothing is written); 130 Ctrl-C, 143 SIGTERM (the loop
writes 0 V and stops at once; the log, rt_summary.json, result.npz, faults.json and
metrics.json of the ticks run are written and the folder committed, result status
'interrupted').

The output folder is a transaction (:mod:`ehss.outputs`): rt_meta.json, every log chunk and
the summary go through the folder's journal as they are written, so a target killed outright
(SIGKILL, a power cut) leaves a folder whose journal lists them: ``--overwrite`` removes it,
``--resume`` finishes it from its log. ``ehss bench serve``: 0 when it ends, 2 for a bad
option, ``--inject`` spec or a port that cannot be bound.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ehss.cli.common import DeprecatedAlias, add_verbosity, port_number, positive_seconds

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def register(sub) -> None:
    """Add ``rt`` and ``bench`` to the ``ehss`` command's subparsers."""
    rt = sub.add_parser("rt", help="the real-time target: run a sampled controller at T_s "
                        "against a bench, or measure this machine's timing",
                        description="The scenario's sampled controller in a 1 kHz loop with "
                        "a safety layer (see README, 'Bench runtime').")
    rsub = rt.add_subparsers(dest="rt_command", metavar="RT_COMMAND")
    for name, helptext in (("run", "run the scenario's controller against a bench"),
                           ("check", "commissioning: measure tick lateness, compute time, "
                                     "overruns and the bench round trip")):
        r = rsub.add_parser(name, help=helptext, description=helptext)
        r.add_argument("config", type=Path, metavar="CONFIG.toml", help="scenario file")
        r.add_argument("--backend", choices=("mock", "udp", "comedi"), default=None,
                       help="I/O: mock (the bench in this process), udp (ehss bench serve), "
                            "comedi (the PCI-1716/ACL-6126 boards) (default: [rt] backend, "
                            "else mock)")
        r.add_argument("--host", default=None, help="bench address for udp (default "
                       "127.0.0.1)")
        r.add_argument("--port", type=port_number, default=None, help="bench UDP port (default "
                       "[rt] port, else 47010)")
        r.add_argument("--unpaced", action="store_true",
                       help="do not wait for the clock (rehearsals, tests)")
        r.add_argument("--priority", type=int, default=None, metavar="P",
                       help="request SCHED_FIFO at priority P (reported when refused)")
        r.add_argument("--cpu", type=int, default=None, metavar="N",
                       help="request affinity to CPU N (reported when refused)")
        add_verbosity(r)
        r.add_argument("--seed", type=_seed, default=None, metavar="N",
                       help="override the scenario's seed (the bench's sensor noise), "
                            "recorded in the output's configuration")
        if name == "run":
            r.add_argument("--duration", type=positive_seconds, default=None, metavar="S",
                           help="run time [s] (default: sim.duration)")
            r.add_argument("--out", type=Path, default=None, metavar="DIR",
                           help="output folder (default: out/rt_<config name>)")
            r.add_argument("--json", action="store_true",
                           help="print the metrics as JSON on stdout (the content of "
                                "metrics.json); the summary goes to stderr")
            r.add_argument("--overwrite", action="store_true",
                           help="replace the previous ehss run in --out (also one a killed "
                                "target left unfinished)")
            r.add_argument("--resume", action="store_true",
                           help="finish the run a killed target left unfinished in --out "
                                "from its log (result, summary, metrics, manifest; a "
                                "real-time run cannot be continued: nothing is run again); "
                                "nothing to do for a complete one")
            r.add_argument("--host-link", type=port_number, default=None, metavar="PORT",
                           help="open the TCP control port (0: any free port); the target "
                                "then waits in ARMED for the host's start")
            r.add_argument("--link-address", default="127.0.0.1",
                           help="address of the control port (default: the loopback; any "
                                "other needs --token)")
            r.add_argument("--token", default=None, help="shared token of the control port")
            r.add_argument("--inject", action="append", default=[], metavar="KIND@TICK[:CH]",
                           help="--backend mock: the in-process bench injects a fault "
                                "(wire_break, over_range, nan or stall, as ehss bench serve "
                                "--inject); repeatable")
            r.add_argument("--allow-inject", action="store_true",
                           help="--backend mock: accept the host link's inject request (a "
                                "fault from the bench's next tick; rehearsals and tests)")
            r.set_defaults(func=cmd_rt_run)
        else:
            r.add_argument("--duration", type=positive_seconds, default=10.0, metavar="S",
                           help="how long to measure [s] (default: 10)")
            r.add_argument("--seconds", type=positive_seconds, action=DeprecatedAlias,
                           dest="duration", new="--duration", metavar="S",
                           help="deprecated spelling of --duration (warns)")
            r.add_argument("--out", type=Path, default=None, metavar="DIR",
                           help="also write the figures into DIR/rt_check.json (default: "
                                "nothing is written)")
            r.add_argument("--overwrite", action="store_true",
                           help="replace the previous ehss run in --out (only its files are "
                                "removed)")
            r.add_argument("--json", action="store_true", help="print the figures as JSON")
            r.set_defaults(func=cmd_rt_check)
    m = rsub.add_parser("monitor", help="watch a target's state, tracking error, command, "
                        "faults and timing live over its control port",
                        description="Poll the target's host link and print one line per poll")
    m.add_argument("--port", type=port_number, default=47011, help="control port (default 47011)")
    m.add_argument("--address", default="127.0.0.1", help="target address (default loopback)")
    m.add_argument("--token", default=None, help="shared token")
    m.add_argument("--rate", type=positive_seconds, default=5.0, metavar="HZ",
                   help="polls per second (default 5)")
    m.add_argument("--count", type=int, default=0, metavar="N",
                   help="stop after N lines (default: until the target goes away)")
    m.set_defaults(func=cmd_rt_monitor)
    rt.set_defaults(func=lambda args: _usage(rt))

    b = sub.add_parser("bench", help="the simulated bench: a scenario's plant over UDP",
                       description="Serve the scenario's plant, sensor chain and D/A as a "
                       "separate process answering the target's datagrams over UDP.")
    bsub = b.add_subparsers(dest="bench_command", metavar="BENCH_COMMAND")
    s = bsub.add_parser("serve", help="answer the target's datagrams over UDP",
                        description="Answer one datagram per tick (see ehss.realtime.protocol)")
    s.add_argument("config", type=Path, metavar="CONFIG.toml", help="scenario file")
    s.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default: 127.0.0.1, the loopback)")
    s.add_argument("--allow-remote", action="store_true",
                   help="required to bind an address other than the loopback")
    s.add_argument("--port", type=port_number, default=None,
                   help="UDP port (default: [rt] port, else 47010; 0: any free port)")
    s.add_argument("--idle-timeout", type=positive_seconds, default=None, metavar="S",
                   help="exit after S seconds without a request (default: never)")
    s.add_argument("--spin", action="store_true",
                   help="poll the socket without sleeping (keeps a core busy; the target's "
                        "send then wakes no process: use with --cpu on a core of its own)")
    s.add_argument("--cpu", type=int, default=None, metavar="N",
                   help="run the bench on CPU N (affinity; refused CPUs are reported)")
    s.add_argument("--inject", action="append", default=[], metavar="KIND@TICK[:CH]",
                   help="inject a fault from tick TICK: wire_break or over_range of channel CH "
                        "(0 displacement, 1 pressure_1 = p1, 2 pressure_2 = p2; default 0), "
                        "nan (the reply's float fields) or stall (no more replies); "
                        "checked before the bench starts; repeatable")
    s.set_defaults(func=cmd_bench_serve)
    b.set_defaults(func=lambda args: _usage(b))


def _seed(text: str) -> int:
    from ehss.cli.tools import _seed as parse

    return parse(text)


def _usage(parser) -> int:
    parser.print_help()
    return 2


def _load(args):
    from ehss.cli.config import load_scenario, load_toml
    from ehss.realtime.runtime import RtSettings

    cfg = load_scenario(args.config, {"duration": getattr(args, "duration", None),
                                      "seed": getattr(args, "seed", None)})
    table = load_toml(args.config).get("rt")
    over = {"backend": getattr(args, "backend", None), "host": getattr(args, "host", None),
            "port": getattr(args, "port", None), "priority": getattr(args, "priority", None),
            "cpu": getattr(args, "cpu", None)}
    if getattr(args, "unpaced", False):
        over["paced"] = False
    settings = RtSettings.from_table(table if isinstance(table, dict) else None, cfg.scenario,
                                     **over)
    return cfg, settings


def make_backend(scenario, settings, injections=()):
    from ehss.errors import ConfigError
    from ehss.realtime.bench import BenchCore
    from ehss.realtime.links import MockBackend, UdpBackend

    if settings.backend == "mock":
        return MockBackend(BenchCore(scenario, tuple(injections)))
    if settings.backend == "udp":
        try:
            return UdpBackend(settings.host, settings.port)
        except OSError as exc:  # an address that does not resolve or cannot be reached
            raise ConfigError(f"--host {settings.host} --port {settings.port}: cannot open "
                              f"the bench link ({exc.strerror or exc})", path="host") from None
    try:
        from ehss.realtime.comedi import ComediBackend
    except ImportError as exc:  # pragma: no cover
        raise ConfigError(f"the comedi backend is not available: {exc}",
                          path="rt.backend") from None
    return ComediBackend.from_settings(scenario, settings)


def _say(args, text: str) -> None:
    if not getattr(args, "quiet", False):
        print(text, file=sys.stderr, flush=True)


def _report(target, res) -> list[str]:
    s = target.stats
    sf = target.safety.summary()

    def us(v):
        return "n/a" if v is None else f"{v * 1e6:.1f} us"

    lines = [f"state {sf['state']}; {s['ticks']} ticks at T_s = {target.Ts * 1e3:g} ms"
             f" ({'paced' if s['paced'] else 'unpaced'})"]
    for f in sf["faults"]:
        lines.append(f"FAULT {f['cause']} at tick {f['tick']} (t = {f['time_s']:.4f} s): "
                     f"{json.dumps(f['values'])}")
    lines.append(f"compute p50 {us(s['compute_p50_s'])}, p99 {us(s['compute_p99_s'])}, "
                 f"max {us(s['compute_max_s'])}; overruns {s['overruns']}")
    lines.append(f"  of which backend poll + send p50 {us(s.get('io_p50_s'))}, p99 "
                 f"{us(s.get('io_p99_s'))}; the rest p50 {us(s.get('work_p50_s'))}, p99 "
                 f"{us(s.get('work_p99_s'))}")
    if s["paced"]:
        lines.append(f"lateness p50 {us(s['lateness_p50_s'])}, p99 {us(s['lateness_p99_s'])}, "
                     f"p99.9 {us(s['lateness_p999_s'])}, max {us(s['lateness_max_s'])}")
    lines.append(f"bench round trip p50 {us(s['round_trip_p50_s'])}, p99 "
                 f"{us(s['round_trip_p99_s'])}; missed replies {sf['missed_replies']}, "
                 f"link errors {sf['link_errors']}")
    for k, v in s["realtime"].items():
        lines.append(f"{k}: {v}")
    return lines


def _injections(specs) -> tuple:
    """The ``--inject`` specs, each validated before anything runs (ConfigError, exit 2)."""
    from ehss.errors import ConfigError
    from ehss.realtime.bench import Injection

    try:
        return tuple(Injection.parse(t) for t in specs)
    except ValueError as exc:
        raise ConfigError(str(exc), path="inject") from None


def bind_error(option: str, what: str, host: str, port: int, exc: OSError):
    """The ConfigError (exit 2, one line) for a port that cannot be bound: it names the option,
    the address and port, the system's reason and what to do (``ehss bench serve --port``,
    ``ehss rt run --host-link``, ``ehss host --port``)."""
    import errno

    from ehss.errors import ConfigError

    why = exc.strerror or str(exc)
    if exc.errno == errno.EADDRINUSE:
        fix = ("another process holds it (an earlier ehss bench serve or rt run still "
               f"running?): stop it or choose another {option}")
    elif exc.errno == errno.EACCES:
        fix = f"ports below 1024 need privileges: choose another {option}"
    elif exc.errno == errno.EADDRNOTAVAIL:
        fix = f"{host} is not an address of this machine"
    else:
        fix = f"choose another {option}"
    return ConfigError(f"{option} {port}: cannot bind {what} port {host}:{port} ({why}); {fix}",
                       path=option.lstrip("-"))


def _open_host_link(target, args):
    from ehss.realtime.host import HostLink

    try:
        return HostLink(target, args.link_address, args.host_link, args.token).start()
    except OSError as exc:
        raise bind_error("--host-link", "the TCP control", args.link_address, args.host_link,
                          exc) from None


def _holds_a_run(out: Path) -> bool:
    from ehss.outputs import JOURNAL, MANIFEST

    return (out / JOURNAL).exists() or (out / MANIFEST).exists()


def _score(res, window, faults) -> dict:
    """metrics.json: the tracking metrics of the ticks the law drove the valve (state RUN)
    before the first FAULT (after it the valve is at 0 V and the log may hold the reading that
    tripped it, a NaN), with what was scored; ``not_scored`` says why when nothing could be."""
    import numpy as np

    from ehss.realtime.safety import RUN

    if len(res) < 3:
        return {"not_scored": f"{len(res)} logged tick(s): scoring needs at least 3"}
    state = np.asarray(res["state"])
    stop = faults[0]["tick"] if faults else len(res)
    ticks = np.asarray(res["tick"])
    idx = np.flatnonzero((state == RUN) & (ticks < stop))
    if idx.size < 3:
        return {"not_scored": f"{idx.size} tick(s) in RUN before the first FAULT: scoring "
                              "needs at least 3"}
    from ehss.constraint import bound_of
    from ehss.metrics import compute_metrics

    a, b = int(idx[0]), int(idx[-1]) + 1  # (slices: no copy of the whole log)
    try:
        metrics = compute_metrics(res["t"][a:b], res["y"][a:b], res["y_d"][a:b],
                                  kb=bound_of(res.config), window=window or None)
    except ValueError as exc:  # (a ParameterError or ConfigError too)
        return {"not_scored": " ".join(str(exc).split())}
    metrics = dict(metrics)
    metrics["scored_ticks"] = [int(ticks[idx[0]]), int(ticks[idx[-1]])]
    if faults:
        metrics["scored_note"] = (f"the ticks in RUN before the FAULT {faults[0]['cause']} at "
                                  f"tick {faults[0]['tick']}")
    return metrics


def _save_fast(res, path: Path) -> None:
    """``res`` as the npz of :meth:`Result.save` (the same entries and metadata, read by
    :func:`ehss.simulation.result.load_result`), stored without compression: after Ctrl-C the
    result must be out at once (compressing 20 000 ticks took 0.5 s of the 0.5 s budget on the
    2-core VM, uncompressed 0.01-0.03 s; the log chunks are uncompressed too)."""
    import numpy as np

    from ehss.outputs import atomic_file
    from ehss.simulation.result_io import META_KEY, meta_json

    with atomic_file(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **res.signals, **{META_KEY: np.array(meta_json(res))})


_OUTPUTS = ("result.npz", "faults.json", "metrics.json")  # written by _write_outputs


def _write_outputs(out: Path, res, faults, window, fast: bool = False) -> None:
    """result.npz (uncompressed when ``fast``: an interrupted run), faults.json and
    metrics.json, each atomically and through the journal."""
    from ehss.outputs import write_text_atomic

    if fast:
        _save_fast(res, out / "result.npz")
    else:
        res.save(out / "result.npz")
    write_text_atomic(out / "faults.json", json.dumps(faults, indent=1, default=str))
    write_text_atomic(out / "metrics.json", json.dumps(_score(res, window, faults), indent=1,
                                                       default=str))


def _finish_from_log(args, cfg, out: Path, txn) -> int:
    """``rt run --resume`` on a folder a killed target left unfinished: a real-time run cannot
    be continued (the bench has moved on, the law's state is gone), so what the folder's
    journal verifies (rt_meta.json, the log chunks) is kept and the run is finished from its
    log: result.npz (status 'interrupted'), rt_summary.json, faults.json (the faults the log's
    state and cause columns show) and metrics.json, then the manifest. Exit 1."""
    import numpy as np

    from ehss.core import layout as L
    from ehss.errors import EhssError
    from ehss.outputs import write_text_atomic
    from ehss.realtime.runtime import read_chunks, rows_to_result
    from ehss.realtime.safety import CAUSES, FAULT
    from ehss.realtime.tick import E_CAUSE, E_STATE, E_TICK

    try:
        meta = json.loads((out / "rt_meta.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise EhssError(f"--resume {out}: the unfinished run has no readable rt_meta.json: "
                        "nothing to finish; --overwrite replaces it") from None
    chunks = sorted((out / "log").glob("chunk_*.npy"))
    names = [f"chunk_{i:06d}.npy" for i in range(len(chunks))]
    if [c.name for c in chunks] != names:
        gap = next(n for n, c in zip(names, chunks, strict=False) if c.name != n)
        raise EhssError(f"--resume {out}: log/{gap} is missing or did not verify: the log has "
                        "a gap; --overwrite replaces the run")
    rows = read_chunks(out / "log")
    x = L.NL
    faults = []
    hit = np.flatnonzero(rows[:, x + E_STATE] == FAULT)
    if hit.size:
        r = rows[hit[0]]
        faults.append({"tick": int(r[x + E_TICK]), "cause": CAUSES[int(r[x + E_CAUSE])],
                       "time_s": float(r[x + E_TICK]) * float(meta["Ts"]),
                       "values": {"note": "from the log: the killed target's record was lost"}})
    n = len(rows)
    said = f"the target stopped at tick {n} without finishing (killed); finished from its log"
    summary = {"state": f"unknown ({said})", "faults": faults, "ticks": n,
               "finished_from_log": True}
    write_text_atomic(out / "rt_summary.json", json.dumps(summary, indent=1))
    res = rows_to_result(rows, meta["scenario"], status="interrupted", message=said,
                         stats={"target": {k: v for k, v in summary.items() if k != "faults"},
                                "faults": faults})
    _write_outputs(out, res, faults, cfg.window)
    txn.commit()
    print(f"finished the killed run in {out} from its log ({n} ticks): result.npz, "
          "rt_summary.json, metrics.json, manifest")
    return 1


def cmd_rt_run(args) -> int:
    from ehss.cli.common import chatter, open_run, warn
    from ehss.errors import ConfigError, RunInterrupted
    from ehss.realtime.runtime import Target
    from ehss.realtime.safety import STOPPED

    cfg, settings = _load(args)
    sc = cfg.scenario
    out = args.out or Path("out") / f"rt_{args.config.stem}"
    if (args.inject or args.allow_inject) and settings.backend != "mock":
        raise ConfigError("--inject and --allow-inject are for --backend mock (ehss bench "
                          "serve --inject for the udp bench)", path="inject")
    injections = _injections(args.inject)
    config = {"scenario": sc.to_dict(), "rt": str(settings)}
    if getattr(args, "resume", False) and _holds_a_run(out):
        txn = open_run(args, out, config)
        if txn.complete:
            print(f"nothing to resume: {out} holds the complete run of these options "
                  "(manifest verified)")
            return 0
        return _finish_from_log(args, cfg, out, txn)
    # everything that can be refused is, before the folder is touched: the scenario, the
    # bench's address, the control port
    backend = make_backend(sc, settings, injections)
    link = None
    try:
        target = Target(sc, settings, backend)  # refuses a continuous or true-state scenario
        target.allow_inject = bool(args.allow_inject)
        if args.host_link is not None:
            link = _open_host_link(target, args)
        txn = open_run(args, out, config)
    except BaseException:
        backend.close()
        if link is not None:
            link.close()
        raise
    target.folder = out
    # the files written after the loop, named in the journal now (one journal write), and
    # recorded by the commit's manifest rather than each in a journal write (an fsync) of its
    # own: after Ctrl-C the operator waits for them (ehss.outputs.OutputRun.hold)
    txn.reserve(*(out / n for n in ("rt_summary.json", *_OUTPUTS)))
    target.after_loop = txn.hold
    if link is not None:
        line = f"host link on {args.link_address}:{link.port}"
        if args.json:  # stdout holds the document alone
            print(line, file=sys.stderr, flush=True)
        else:  # what a caller reads to connect: on stdout even with -q
            from ehss.cli.common import answer

            answer(line)
    interrupted = None
    try:
        res = target.run(start=link is None, stop_on_fault=link is None)
    except RunInterrupted as exc:  # Ctrl-C or SIGTERM: the ticks run are written all the same
        res, interrupted = exc.result, exc
    finally:
        backend.close()
        if link is not None:
            link.close()
    _write_outputs(out, res, target.safety.faults, cfg.window, fast=interrupted is not None)
    txn.commit()
    for line in _report(target, res):
        _say(args, line)
    with chatter(args):
        print(f"wrote the log and result.npz into {out}")
    if args.json:
        sys.stdout.write((out / "metrics.json").read_text(encoding="utf-8").rstrip("\n") + "\n")
    if interrupted is not None:
        warn(f"{res.message}: {out} holds the ticks run (result status 'interrupted')")
        # the process ends now: with the heap frozen, the interpreter's exit does not scan it
        # for cycles (that took 0.2-0.6 s after an rt run on the 2-core VM, 0.04-0.09 s so)
        import gc

        gc.freeze()
        return 143 if interrupted.signal_number == 15 else 130
    return 0 if target.safety.state == STOPPED else 1


def cmd_rt_check(args) -> int:
    import dataclasses

    import numpy as np

    from ehss.realtime.runtime import Target, measure_round_trip

    cfg, settings = _load(args)
    sc = cfg.scenario
    # a measurement, not a run: overruns and link errors are counted, never halt the law
    settings = dataclasses.replace(settings, limits=dataclasses.replace(
        settings.limits, overrun_limit=1e12, link_error_limit=1e12, max_missed=2**62,
        on_barrier="record"))
    backend = make_backend(sc, settings)
    target = Target(sc, settings, backend)
    try:
        rtt = None if settings.backend == "comedi" else measure_round_trip(backend, 2000)
        target.run(args.duration, stop_on_fault=False)
    finally:
        backend.close()
    if rtt is not None:
        ok = rtt[np.isfinite(rtt)]
        target.stats["round_trip_p50_s"] = float(np.percentile(ok, 50)) if ok.size else None
        target.stats["round_trip_p99_s"] = float(np.percentile(ok, 99)) if ok.size else None
        target.stats["round_trip_lost"] = int(rtt.size - ok.size)
    doc = {**target.stats, **{k: v for k, v in target.safety.summary().items()
                              if k != "faults"}, "duration_s": args.duration, "seed": sc.seed}
    if args.out is not None:
        from ehss.cli.common import open_run
        from ehss.outputs import write_text_atomic

        txn = open_run(args, args.out, {"scenario": sc.to_dict(), "rt": str(settings),
                                        "duration": args.duration})
        write_text_atomic(args.out / "rt_check.json", json.dumps(doc, indent=1, default=str))
        txn.commit()
    if args.json:
        print(json.dumps(doc, indent=1, default=str))
    else:
        import os
        import platform

        print(f"machine: {platform.node()}, {os.cpu_count()} CPUs, Python "
              f"{platform.python_version()}, backend {settings.backend}")
        for line in _report(target, None):
            print(line)
    return 0


def cmd_bench_serve(args) -> int:
    from ehss.cli.config import load_scenario, load_toml
    from ehss.errors import ConfigError
    from ehss.realtime.bench import DEFAULT_PORT, BenchCore, BenchServer

    if args.host not in LOOPBACK and not args.allow_remote:
        raise ConfigError(f"--host {args.host}: the bench binds the loopback unless "
                          "--allow-remote is given", path="host")
    injections = _injections(args.inject)
    cfg = load_scenario(args.config)
    table = load_toml(args.config).get("rt") or {}
    port = args.port
    if port is None:
        port = table.get("port", DEFAULT_PORT)
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ConfigError(f"scenario.rt.port must be an integer port 0..65535, got "
                              f"{port!r}", path="rt.port")
    core = BenchCore(cfg.scenario, injections)
    try:
        server = BenchServer(core, args.host, port, idle_timeout=args.idle_timeout,
                             spin=args.spin)
    except OSError as exc:
        raise bind_error("--port", "the bench's UDP", args.host, port, exc) from None
    if args.cpu is not None:
        from ehss.realtime.runtime import request_realtime

        for what, said in request_realtime(None, args.cpu).items():
            print(f"bench {what}: {said}", file=sys.stderr)
    print(f"bench listening on {args.host}:{server.port}", flush=True)
    try:
        server.serve()
    except KeyboardInterrupt:
        pass
    print(f"bench served {server.requests} requests; {core.ignored} ignored, "
          f"{core.resyncs} ticks held over lost requests", file=sys.stderr)
    return 0


def cmd_rt_monitor(args) -> int:
    import time

    from ehss.realtime.host import request

    n = 0
    print(f"{'tick':>8} {'state':8} {'t [s]':>9} {'z1 [um]':>9} {'u [V]':>8} "
          f"{'late [us]':>9} {'comp [us]':>9} faults")
    while args.count <= 0 or n < args.count:
        try:
            r = request(args.port, "telemetry", args.address, args.token)
        except OSError as exc:
            print(f"target gone: {exc}")
            return 0 if n else 1
        if not r.get("ok"):
            print(f"refused: {r.get('error')}")
            return 1
        if "tick" in r:
            print(f"{r['tick']:8d} {r['state']:8} {r['t']:9.3f} {r['z1'] * 1e6:9.2f} "
                  f"{r['u']:8.3f} {r['lateness_s'] * 1e6:9.1f} {r['compute_s'] * 1e6:9.1f} "
                  f"{','.join(r['faults']) or '-'}", flush=True)
        else:
            print(f"{'-':>8} {r['state']:8}", flush=True)
        n += 1
        time.sleep(1.0 / args.rate)
    return 0
