"""The ``ehss`` command's habits beyond running a study: ``ehss validate CONFIG``, ``ehss cache
info|clear``, "did you mean" on a mistyped command or option, ``--json`` machine output,
``--seed`` and ``--threads``, and a notice before the kernels compile the first time.

::

    ehss validate examples/paper_esmo_ocncs.toml     # checks only: exit 0 ok, 2 refused
    ehss cache info                                 # where compiled kernels are, how big
    ehss cache clear                                # removes ehss's compiled kernels only
    ehss simulate CONFIG --json | jq .metrics.pe     # metrics on stdout, tables on stderr
    ehss reproduce --threads 2                      # numba threads of the batch runs

:func:`register` adds all of this to the parser :func:`ehss.cli.main.build_parser` builds.
"""

from __future__ import annotations

import argparse
import difflib
import json
import logging
import re
import sys
from pathlib import Path

from ehss.cli.common import add_verbosity

__all__ = ["SuggestingParser", "register"]

#: Rough compile time of the kernels a command needs on a quiet 2-core machine, from
#: benchmarks/README.md ("Compile time: numba's inliner without its redundant copies": the
#: continuous loop about 12 s, which simulate and compare of continuous scenarios need; the
#: sampled loop with the sensor chain about 19 s in a fresh process; the whole study about
#: 15 s more cold than warm since "Cold start, third pass", its two processes compiling side
#: by side): what the first-run notice says.
_COMPILE_S = {"reproduce": 15, "experiment": 20, "simulate": 12, "compare": 12}


class SuggestingParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose usage errors name the closest valid command,
    choice or option (:mod:`difflib`): ``ehss reproduc`` -> did you mean 'reproduce'?"""

    def parse_known_args(self, args=None, namespace=None):
        self._argv = list(sys.argv[1:] if args is None else args)
        ns, extras = super().parse_known_args(args, namespace)
        # the innermost (sub)command parser that ran: the first to return sets it, and
        # argparse copies a subcommand's namespace into its parent's
        if not hasattr(ns, "_ehss_parser"):
            ns._ehss_parser = self
        return ns, extras

    def parse_args(self, args=None, namespace=None):
        """Parse as :class:`argparse.ArgumentParser` does, except that arguments no parser
        took are reported by the subcommand they were given to: its usage line and the
        closest of its options (``ehss rt check CONFIG --duraton 1`` -> the usage of
        ``ehss rt check``, did you mean '--duration'?)."""
        ns, extras = self.parse_known_args(args, namespace)
        owner = vars(ns).pop("_ehss_parser", self)
        if extras:
            owner._argv = getattr(self, "_argv", [])
            owner.error("unrecognized arguments: " + " ".join(extras))
        return ns

    def error(self, message):
        super().error(message + self._suggestion(message))

    def _suggestion(self, message: str) -> str:
        m = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if m:
            choices = re.findall(r"'([^']*)'", m.group(2)) or [
                c.strip() for c in m.group(2).split(",")]
            return _hint(m.group(1), choices)
        m = re.search(r"unrecognized arguments: (.*)", message)
        if m:
            bad = [a.split("=")[0] for a in m.group(1).split() if a.startswith("-")]
            options = self._option_strings()
            for word in bad:
                hint = _hint(word, options)
                if hint:
                    return hint
        return ""

    def _option_strings(self) -> list[str]:
        """This parser's options and those of the subcommand named on the command line."""
        out = [s for a in self._actions for s in a.option_strings]
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                for word in getattr(self, "_argv", []):
                    if word in action.choices:
                        out += [s for a in action.choices[word]._actions
                                for s in a.option_strings]
                        break
        return out


def _hint(word: str, choices) -> str:
    found = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {found[0]!r}?)" if found else ""


def _threads(text: str) -> int:
    import numba

    top = numba.config.NUMBA_NUM_THREADS
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= top:
        raise argparse.ArgumentTypeError(
            f"threads must be an integer from 1 to {top} (numba's NUMBA_NUM_THREADS), "
            f"got {text!r}")
    return n


def _seed(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be an integer, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"seed must be >= 0, got {text!r}")
    return n


# ----------------------------------------------------------------------------- register
def register(sub) -> None:
    """Add ``validate`` and ``cache`` to the subcommands ``sub`` and ``--json``, ``--seed``
    and ``--threads`` to the running commands, which also say when they compile first."""
    v = sub.add_parser(
        "validate", help="check a scenario file without running it (exit 0 ok, 2 refused)",
        description="Read CONFIG.toml as 'ehss simulate' (one [controller]) or 'ehss compare' "
                    "([[controllers]]) would, build every scenario and run the checks made "
                    "before a run starts (|z1(0)| < k_b, the log's size); nothing is simulated "
                    "or written. Exit 0 when it would run, 2 with the reason when not.")
    v.add_argument("config", type=Path, metavar="CONFIG.toml", help="scenario file")
    v.add_argument("--json", action="store_true", help="the summary as JSON on stdout")
    v.set_defaults(func=cmd_validate)

    c = sub.add_parser(
        "cache", help="the compiled-kernel cache: 'info', 'clear' or 'warm'",
        description="Numba compiles ehss's kernels once and caches them in "
                    "~/.cache/ehss/numba/<hash of the sources> (or in NUMBA_CACHE_DIR). "
                    "'info' says where, how many compiled functions and how much space; "
                    "'clear' removes ehss's compiled code only (the next run compiles again); "
                    "'warm' compiles on purpose (a bench PC before a session, a cluster "
                    "image): the loops of the scenario files given (each scenario's own "
                    "controller, observer, mode and integrator), else the loop of the paper's "
                    "ESMO-OCNCS example; --all also the shared loop of every built-in law "
                    "(what reproduce, compare and the studies run), the sampled-data loop, "
                    "the command filters' start and the stiff integrator.")
    csub = c.add_subparsers(dest="action", metavar="CACHE_COMMAND")
    for action, helptext in (
            ("info", "where the compiled kernels are, how many, how much space"),
            ("clear", "remove ehss's compiled kernels only (the next run compiles again)"),
            ("warm", "compile on purpose: the loops of the scenario files given (else the "
                     "paper's ESMO-OCNCS example), with --all every shared loop")):
        a = csub.add_parser(action, help=helptext, description=helptext + ".")
        if action == "warm":
            a.add_argument("configs", nargs="*", type=Path, metavar="CONFIG.toml",
                           help="scenario or comparison files whose loops to compile (a "
                                "run of a few steps of each; nothing is written but the "
                                "cache)")
            a.add_argument("--all", action="store_true",
                           help="also the shared loop of every built-in law, the sampled-data "
                                "loop, the command filters' start and the stiff integrator")
        a.add_argument("--json", action="store_true", help="the answer as JSON on stdout")
        add_verbosity(a)
        a.set_defaults(func=cmd_cache, all=False, configs=[])
    c.set_defaults(func=lambda args: _usage(c))

    g = sub.add_parser(
        "config", help="scenario files: 'schema' (JSON Schema) or 'validate CONFIG.toml'",
        description="'schema' prints the JSON Schema of a scenario file (every table and "
                    "field, types, defaults, SI units; quantity fields take a number in SI or "
                    "a string with a unit) for editors that complete and check TOML files "
                    "(e.g. Taplo / Even Better TOML: #:schema ehss-scenario.json); "
                    "'validate' is 'ehss validate'.")
    gsub = g.add_subparsers(dest="action", metavar="CONFIG_COMMAND")
    gs = gsub.add_parser("schema", help="print the JSON Schema of a scenario file",
                         description="Print the JSON Schema of a scenario file on stdout "
                                     "('ehss config schema > ehss-scenario.json').")
    gs.set_defaults(func=cmd_config, config=None, json=True)
    gv = gsub.add_parser("validate", help="check a scenario file without running it",
                         description="As 'ehss validate CONFIG.toml'.")
    gv.add_argument("config", type=Path, metavar="CONFIG.toml", help="the scenario file")
    gv.add_argument("--json", action="store_true", help="the summary as JSON on stdout")
    gv.set_defaults(func=cmd_config)
    g.set_defaults(func=lambda args: _usage(g))

    for name, parser in sub.choices.items():
        if name not in ("simulate", "compare", "reproduce"):
            continue
        parser.add_argument("--json", action="store_true",
                            help="print the metrics as JSON on stdout (the content of "
                                 + ("results.json" if name == "reproduce" else "metrics.json")
                                 + "); the tables and progress go to stderr")
        if name == "reproduce":
            parser.add_argument("--seed", type=_seed, default=None, metavar="N",
                                help="seed of the simulated bench's noise (--experiment; the "
                                     "simulation study has no randomness; default 0)")
            parser.add_argument("--threads", type=_threads, default=None, metavar="N",
                                help="numba threads of the batch runs (the sensitivity study; "
                                     "default: numba's, NUMBA_NUM_THREADS)")
        else:
            parser.add_argument("--seed", type=_seed, default=None, metavar="N",
                                help="override the scenario's seed (sensor noise and the other "
                                     "random parts of a bench)")
        parser.set_defaults(func=_running(parser.get_default("func"), name))


def _running(func, name: str):
    """``func`` with the first-run notice, ``--threads`` and ``--json`` around it."""

    def run(args: argparse.Namespace) -> int:
        from ehss.errors import ConfigError

        if name == "reproduce":
            if args.seed is not None and not args.experiment:
                raise ConfigError("--seed applies to --experiment (the simulated bench's "
                                  "noise); the simulation study has no randomness",
                                  path="seed")
            if args.threads is not None:
                import numba

                numba.set_num_threads(args.threads)
        elif args.out is None:  # the command's default, made explicit for --json
            args.out = Path("out") / args.config.stem
        kind = "experiment" if getattr(args, "experiment", False) else name
        if name == "reproduce":
            if not args.quiet:
                first_run_notice(kind)
        else:  # simulate, compare: the run says when it compiles, once its inputs are read
            log_to_stderr(not args.quiet, getattr(args, "verbose", False))
        if not args.json:
            return func(args)
        from ehss.cli.common import chatter

        with chatter(args):  # stdout holds the document alone; -q: nothing else at all
            code = func(args)
        out = args.out
        if name == "reproduce" and args.experiment and out == Path("results/paper"):
            out = Path("results/experiment")  # as cmd_experiment chooses
        doc = out / ("results.json" if name == "reproduce" else "metrics.json")
        if doc.is_file():
            sys.stdout.write(doc.read_text(encoding="utf-8").rstrip("\n") + "\n")
        return code

    return run


class _StderrHandler(logging.StreamHandler):
    """Log records on the current ``sys.stderr`` as ``ehss: message``; above a progress bar
    (a study's tqdm bar) the bar is cleared first and drawn again below the line."""

    def emit(self, record):
        self.stream = sys.stderr
        tqdm = sys.modules.get("tqdm")
        if tqdm is None or not hasattr(tqdm, "tqdm"):
            super().emit(record)
            return
        with tqdm.tqdm.external_write_mode(file=sys.stderr):
            super().emit(record)


_HANDLER = _StderrHandler()
_HANDLER.setFormatter(logging.Formatter("ehss: %(message)s"))


def log_to_stderr(on: bool = True, verbose: bool = False) -> None:
    """Show the INFO records of logger ``'ehss'`` (the compile notice,
    :mod:`ehss.core.notice`) on stderr (``on``), with ``verbose`` (``-v``) its DEBUG records
    too, or stop showing them (``-q``)."""
    log = logging.getLogger("ehss")
    if on:
        if _HANDLER not in log.handlers:
            log.addHandler(_HANDLER)
        if verbose:
            log.setLevel(logging.DEBUG)
        elif log.level == logging.NOTSET or log.level > logging.INFO:
            log.setLevel(logging.INFO)  # keeps DEBUG when -v set it
    else:
        if _HANDLER in log.handlers:
            log.removeHandler(_HANDLER)
        if log.level == logging.DEBUG:  # what -v set, not left for the next command
            log.setLevel(logging.INFO)


def first_run_notice(kind: str) -> bool:
    """One line on stderr before the kernels compile for the first time (an empty cache);
    returns whether it was printed."""
    from ehss.core import cache as _cache

    try:
        cold = _cache.is_cold()
    except OSError:
        return False
    if cold:
        print(f"ehss: compiling kernels, one time, about {_COMPILE_S.get(kind, 30)} s on two "
              f"cores (cached in {_cache.current_dir()}; later runs skip this)",
              file=sys.stderr, flush=True)
    return cold


# ----------------------------------------------------------------------------- commands
def _usage(parser) -> int:
    """A command named without its subcommand: its help, exit 2."""
    parser.print_help()
    return 2


def cmd_validate(args: argparse.Namespace) -> int:
    from ehss.cli.common import precheck
    from ehss.cli.config import load_compare, load_scenario, load_toml

    raw = load_toml(args.config)
    if isinstance(raw.get("controllers"), list):
        kind, cfg = "compare", load_compare(args.config)
        scenarios = cfg.scenarios
    else:
        kind, cfg = "simulate", load_scenario(args.config)
        scenarios = {cfg.scenario.name or args.config.stem: cfg.scenario}
    precheck(scenarios, cfg.window)
    runs = {}
    for label, sc in scenarios.items():
        runs[label] = {
            "controller": sc.controller.type_name,
            "observer": sc.observer.type_name if sc.observer is not None else None,
            "duration_s": sc.sim.duration, "dt_s": sc.sim.dt,
            "adjusted": {k: got for k, (_, got) in sc.sim.adjustments().items()},
        }
    summary = {"config": str(args.config), "ok": True, "command": f"ehss {kind}",
               "window_s": list(cfg.window) if cfg.window else None, "runs": runs}
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{args.config}: ok, for 'ehss {kind}' ({len(runs)} run{'s' * (len(runs) > 1)})")
    for label, r in runs.items():
        obs = f" + {r['observer']}" if r["observer"] else ""
        print(f"  {label}: {r['controller']}{obs}, {r['duration_s']:g} s at dt = "
              f"{r['dt_s']:g} s")
    return 0


def _size(n: int) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n} B"  # pragma: no cover


def cmd_config(args: argparse.Namespace) -> int:
    from ehss.errors import ConfigError

    if args.action == "schema":
        if args.config is not None:
            raise ConfigError("config schema takes no file ('ehss config schema > "
                              "ehss-scenario.json')", path="config")
        from ehss.cli.config import scenario_schema

        print(json.dumps(scenario_schema(), indent=2))
        return 0
    if args.config is None:
        raise ConfigError("config validate needs CONFIG.toml", path="config")
    return cmd_validate(args)


def _few_steps(scenario):
    """``scenario`` shortened to a few steps (a few samples in sampled mode): a run that
    compiles what the whole run compiles."""
    import dataclasses

    sim = scenario.sim
    ts = sim.Ts if sim.mode == "sampled" and sim.Ts else sim.dt
    short = min(sim.duration, max(3 * ts, 20 * sim.dt))
    return dataclasses.replace(scenario, sim=dataclasses.replace(sim, duration=short))


def _scenarios_of(path: Path) -> list:
    from ehss.cli.config import load_compare, load_scenario, load_toml

    if "controllers" in load_toml(path):
        return list(load_compare(path).scenarios.values())
    return [load_scenario(path).scenario]


def cache_warm(everything: bool = False, configs=()) -> list[tuple[str, float]]:
    """Compile (and cache) the loops runs need; returns (what, seconds) of each.

    Parameters
    ----------
    everything : bool
        Also the shared loop of every built-in law (what ``ehss reproduce``, ``ehss compare``
        of several controllers and the studies run, :func:`ehss.simulation.family.shared_loops`),
        the sampled-data loop, the command filters' start and the stiff integrator
        (:func:`ehss.paper.warmup.compile_later_kernels`).
    configs : sequence of path
        Scenario or comparison files: each scenario runs a few steps, in the loop the whole run
        would use (its controller and observer, mode and integrator; a comparison's scenarios
        together, as ``ehss compare`` runs them). Without files, the paper's ESMO-OCNCS
        example (what ``ehss.simulate(ehss.paper_setup("ESMO-OCNCS"))`` runs).
    """
    import time

    from ehss.paper.scenarios import paper_setup
    from ehss.simulation import SimSettings, simulate
    from ehss.simulation.family import loops_for, shared_loops

    done = []
    groups = [(str(p), [_few_steps(s) for s in _scenarios_of(Path(p))]) for p in configs]
    if not groups:
        groups = [("the paper's ESMO-OCNCS example",
                   [paper_setup("ESMO-OCNCS", sim=SimSettings(duration=0.002, dt=1e-5))])]
    for what, scenarios in groups:  # all files read (and checked) before anything compiles
        t0 = time.perf_counter()
        with loops_for(scenarios):
            for sc in scenarios:
                simulate(sc, raise_on_failure=False)
        done.append((f"loops of {what}", time.perf_counter() - t0))
    if everything:
        from ehss.paper.warmup import compile_later_kernels

        t0 = time.perf_counter()
        with shared_loops():
            simulate(paper_setup("ESMO-OCNCS", sim=SimSettings(duration=0.002, dt=1e-5)))
        compile_later_kernels()
        done.append(("shared loops: continuous-time, sampled-data, command filters, stiff "
                     "integrator", time.perf_counter() - t0))
    return done


def cmd_cache(args: argparse.Namespace) -> int:
    from ehss.core import cache as _cache

    if args.action == "warm":
        log_to_stderr(not args.quiet)
        done = cache_warm(args.all, args.configs)
        info = _cache.cache_info()
        if args.json:
            print(json.dumps({"warmed": [{"what": w, "seconds": round(s, 3)} for w, s in done],
                              **info.to_json()}, indent=2))
        else:
            for w, s in done:
                print(f"warm: {w} ({s:.1f} s)")
            print(f"cache: {info.location}, {info.functions} compiled functions, "
                  f"{_size(info.bytes)}")
        return 0
    if args.all:
        from ehss.errors import ConfigError

        raise ConfigError("--all applies to 'ehss cache warm'", path="all")
    if args.action == "clear":
        files, size = _cache.clear_cache()
        if args.json:
            print(json.dumps({"removed_files": files, "removed_bytes": size}))
        else:
            print(f"removed {files} files ({_size(size)}) of ehss's compiled kernels")
        return 0
    info = _cache.cache_info()
    verbose = getattr(args, "verbose", False)
    entries = _cache.cache_entries() if verbose else []
    if args.json:
        out = info.to_json()
        if verbose:
            out["entries"] = [e.to_json() for e in entries]
        print(json.dumps(out, indent=2))
        return 0
    print(f"location:  {info.location} ({info.chosen_by})")
    print(f"entries:   {info.functions} compiled functions, {info.files} files, "
          f"{_size(info.bytes)}" + (" (empty: the next run compiles)" if info.cold else ""))
    if info.stale:
        print(f"stale:     {len(info.stale)} caches of other ehss sources, "
              f"{_size(info.stale_bytes)} ('ehss cache clear' removes them)")
    if verbose:  # what is compiled: one line per function, largest first
        for e in entries:
            print(f"  {_size(e.bytes):>9}  {e.signatures} sig.  {e.name}")
    return 0
