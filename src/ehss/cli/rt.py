"""``ehss rt run|check`` (the real-time target) and ``ehss bench serve`` (the simulated bench).

::

    ehss bench serve examples/bench.toml --port 47010            # terminal 1: the bench
    ehss rt run examples/bench.toml --backend udp --port 47010 --out out/rt   # terminal 2
    ehss rt check examples/bench.toml --seconds 10               # timing of this machine
    ehss rt run examples/bench.toml --host-link 47011 ...         # wait for a host's start
    ehss rt monitor --port 47011                                  # watch it live

The scenario file is the one ``ehss simulate`` reads; its optional ``[rt]`` table holds the
target's settings (:class:`ehss.realtime.runtime.RtSettings`) and safety limits
(:class:`ehss.realtime.safety.SafetyLimits`); ``ehss simulate`` ignores that table.

Exit codes of ``rt run``: 0 the run ended in STOPPED; 1 it ended in FAULT (the log, the
faults and the result are still written); 2 a bad command line or configuration.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ehss.cli.common import port_number, positive_seconds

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
        r.add_argument("-q", "--quiet", action="store_true", help="no summary on stderr")
        if name == "run":
            r.add_argument("--duration", type=positive_seconds, default=None, metavar="S",
                           help="run time [s] (default: sim.duration)")
            r.add_argument("--out", type=Path, default=None, metavar="DIR",
                           help="output folder (default: out/rt_<config name>)")
            r.add_argument("--overwrite", action="store_true",
                           help="replace the previous ehss run in --out")
            r.add_argument("--host-link", type=port_number, default=None, metavar="PORT",
                           help="open the TCP control port (0: any free port); the target "
                                "then waits in ARMED for the host's start")
            r.add_argument("--link-address", default="127.0.0.1",
                           help="address of the control port (default: the loopback; any "
                                "other needs --token)")
            r.add_argument("--token", default=None, help="shared token of the control port")
            r.add_argument("--inject", action="append", default=[], metavar="KIND@TICK[:CH]",
                           help="--backend mock: the in-process bench injects a fault "
                                "(wire_break, nan or stall, as ehss bench serve --inject); "
                                "repeatable")
            r.add_argument("--allow-inject", action="store_true",
                           help="--backend mock: accept the host link's inject request (a "
                                "fault from the bench's next tick; rehearsals and tests)")
            r.set_defaults(func=cmd_rt_run)
        else:
            r.add_argument("--seconds", type=positive_seconds, default=10.0, metavar="S",
                           help="how long to measure [s] (default: 10)")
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
                   help="inject a fault: wire_break, nan or stall from tick TICK (channel CH "
                        "0 displacement, 1 p1, 2 p2); repeatable")
    s.set_defaults(func=cmd_bench_serve)
    b.set_defaults(func=lambda args: _usage(b))


def _usage(parser) -> int:
    parser.print_help()
    return 2


def _load(args):
    from ehss.cli.config import load_scenario, load_toml
    from ehss.realtime.runtime import RtSettings

    cfg = load_scenario(args.config, {"duration": getattr(args, "duration", None)})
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
        return UdpBackend(settings.host, settings.port)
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


def cmd_rt_run(args) -> int:
    from ehss.cli.common import open_run
    from ehss.errors import ConfigError
    from ehss.realtime.bench import Injection
    from ehss.realtime.runtime import Target

    cfg, settings = _load(args)
    sc = cfg.scenario
    out = args.out or Path("out") / f"rt_{args.config.stem}"
    if (args.inject or args.allow_inject) and settings.backend != "mock":
        raise ConfigError("--inject and --allow-inject are for --backend mock (ehss bench "
                          "serve --inject for the udp bench)", path="inject")
    try:
        injections = tuple(Injection.parse(t) for t in args.inject)
    except ValueError as exc:
        raise ConfigError(str(exc), path="inject") from None
    backend = make_backend(sc, settings, injections)
    target = Target(sc, settings, backend)  # refuses a continuous or true-state scenario
    target.allow_inject = bool(args.allow_inject)
    txn = open_run(args, out, {"scenario": sc.to_dict(), "rt": str(settings)})
    target.folder = out
    link = None
    if args.host_link is not None:
        from ehss.realtime.host import HostLink

        link = HostLink(target, args.link_address, args.host_link, args.token).start()
        print(f"host link on {args.link_address}:{link.port}", flush=True)
    try:
        res = target.run(start=link is None, stop_on_fault=link is None)
    finally:
        backend.close()
        if link is not None:
            link.close()
    res.save(out / "result.npz")
    (out / "faults.json").write_text(json.dumps(target.safety.faults, indent=1))
    metrics = {}
    if len(res) > 2:
        metrics = res.metrics(window=cfg.window) if cfg.window else res.metrics()
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1, default=str))
    txn.commit()
    for line in _report(target, res):
        _say(args, line)
    print(f"wrote the log and result.npz into {out}")
    return 0 if target.safety.state == 4 else 1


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
        target.run(args.seconds, stop_on_fault=False)
    finally:
        backend.close()
    if rtt is not None:
        ok = rtt[np.isfinite(rtt)]
        target.stats["round_trip_p50_s"] = float(np.percentile(ok, 50)) if ok.size else None
        target.stats["round_trip_p99_s"] = float(np.percentile(ok, 99)) if ok.size else None
        target.stats["round_trip_lost"] = int(rtt.size - ok.size)
    if args.json:
        print(json.dumps({**target.stats, **{k: v for k, v in target.safety.summary().items()
                                             if k != "faults"}}, indent=1, default=str))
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
    from ehss.realtime.bench import DEFAULT_PORT, BenchCore, BenchServer, Injection

    if args.host not in LOOPBACK and not args.allow_remote:
        raise ConfigError(f"--host {args.host}: the bench binds the loopback unless "
                          "--allow-remote is given", path="host")
    try:
        injections = tuple(Injection.parse(t) for t in args.inject)
    except ValueError as exc:
        raise ConfigError(str(exc), path="inject") from None
    cfg = load_scenario(args.config)
    table = load_toml(args.config).get("rt") or {}
    port = args.port if args.port is not None else int(table.get("port", DEFAULT_PORT))
    core = BenchCore(cfg.scenario, injections)
    server = BenchServer(core, args.host, port, idle_timeout=args.idle_timeout,
                         spin=args.spin)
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
