"""``ehss study``: study files (TOML) and the command that runs them.

::

    ehss study run examples/studies/montecarlo.toml --out out/mc      # run (local cores)
    ehss study run examples/studies/montecarlo.toml --out out/mc --resume  # continue
    ehss study run STUDY.toml --out out/mc --dask tcp://10.0.0.5:8786   # on a dask cluster
    ehss study run STUDY.toml --out out/s1 --shard 1/4                  # one of 4 batch jobs
    ehss study merge out/s1 out/s2 out/s3 out/s4 --out out/mc       # join the shards
    ehss study report out/mc --out out/mc_report                    # its report again

``ehss study FILE ...`` (the older spelling) is short for ``ehss study run FILE ...``.

A study file has a ``[study]`` table next to the scenario it varies::

    [study]
    kind = "montecarlo"            # montecarlo | lhs | sobol | morris | sweep | tune
    scenario = "paper_comparison.toml"   # a compare file ([[controllers]]) or a simulate file
    controllers = ["BC", "OCNCS"]  # labels of that file (default: all of them)
    n = 1000                       # draws (sobol: a power of two, n (d + 2) draws; morris:
                                   # trajectories of d + 1 draws; sweep: the grid)
    morris_levels = 4              # morris: the grid's levels (even)
    seed = 2026
    chunk_draws = 25               # draws per chunk (x every controller)
    worst = 3                      # worst runs per controller written as scenario files
    worst_metric = "pe"
    heatmap = ["beta_e", "B_p"]    # the robustness map's two parameters (names)

    [study.sim]                    # overrides of the scenario's [sim] (e.g. duration = "1 s")
    [study.metrics]                # window = [t0, t1] [s] (default: the scenario's)

    [[study.parameters]]
    path = "plant.mismatch.beta_e" # any scenario field by its dotted path
    name = "beta_e"                # its column (default: the path)
    dist = "truncnormal"           # normal | truncnormal | uniform | loguniform | choice
    mean = 1.0
    sd = 0.1
    low = 0.6
    high = 1.4
    relative = false               # true: every number is a factor on the nominal value

Numbers are SI; absolute values may be quantities with units (``low = "6 MPa"``) where the
field has a unit, as in scenario files. Paths into signals index their terms:
``uncertainty.delta1[0].amplitude``. A ``sweep`` parameter gives ``values = [...]`` or
``low``, ``high``, ``levels`` (and ``log = true``). Every error is one line naming the field,
before anything runs or is written (exit 2), among them:

* a field varied by two ``[[study.parameters]]`` (the same ``path``, however written):
  refused, since only one value can be applied to it and the table would show both; merge
  them into one distribution;
* ``relative = true`` on a field whose nominal value is 0 (every draw would be 0);
* a field of the wrong type, even one the distribution does not use (``levels = 2.5``);
* a study larger than ``simulate`` allows (:meth:`~ehss.study.spec.StudySpec.check_size`):
  each run as ``simulate`` checks it, the whole study's estimated time on the local threads
  (this shard's share) against ``EHSS_MAX_RUN_SECONDS`` (default 24 h) and its memory (the
  table the report reads, an LHS/Sobol/Morris design's points) against
  ``EHSS_MAX_LOG_BYTES`` (default 4 GiB); the variables raise the limits. The design itself is
  drawn chunk by chunk, so memory does not grow with ``n``.

Ctrl-C (or SIGTERM) stops at once: the chunk in flight is dropped, the finished chunks stay
(exit 130/143) and ``--resume`` continues. An internal error exits 3 with a saved report
(:mod:`ehss.cli.main`).
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
from pathlib import Path

from ehss.errors import ConfigError

__all__ = ["load_study_config", "register"]

_STUDY_KEYS = {"kind", "scenario", "controllers", "n", "seed", "chunk_draws", "worst",
               "worst_metric", "heatmap", "morris_levels", "sim", "metrics", "parameters",
               "tune", "name"}
_PARAM_KEYS = {"path", "name", "dist", "mean", "sd", "low", "high", "values", "weights",
               "levels", "log", "relative"}


def _unit_of(path: str) -> str | None:
    from ehss.cli.config import FIELD_UNITS, signal_unit

    m = re.match(r"^(reference|uncertainty\.\w+)\[\d+\]\.(\w+)$", path)
    if m:
        return signal_unit(m.group(1), m.group(2))
    return FIELD_UNITS.get(path)


def _parameter(entry, i: int, kind: str):
    from ehss.cli.config import to_si
    from ehss.study.spec import Parameter

    where = f"study.parameters[{i}]"
    if not isinstance(entry, dict):
        raise ConfigError(f"{where}: expected a table", path=where)
    unknown = sorted(set(entry) - _PARAM_KEYS)
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}: unknown field; valid fields: "
                          f"{', '.join(sorted(_PARAM_KEYS))}", path=f"{where}.{unknown[0]}")
    if "path" not in entry:
        raise ConfigError(f"{where}.path: missing (the scenario field, e.g. "
                          "'plant.mismatch.beta_e')", path=f"{where}.path")
    path = entry["path"]
    if not isinstance(path, str):
        raise ConfigError(f"{where}.path: expected a dotted field name, got {path!r}",
                          path=f"{where}.path")
    d = dict(entry)
    if kind == "sweep":
        d.setdefault("dist", "choice")
    unit = _unit_of(path)
    for key in ("mean", "sd", "low", "high"):
        v = d.get(key)
        if isinstance(v, str):
            if d.get("relative") or unit is None:
                why = ("relative values are plain factors" if d.get("relative")
                       else f"{path} takes plain numbers")
                raise ConfigError(f"{where}.{key}: {v!r}: {why}", path=f"{where}.{key}")
            d[key] = to_si(v, unit, f"{where}.{key}")
    for key in ("values", "weights"):
        if key in d:
            if not isinstance(d[key], list):
                raise ConfigError(f"{where}.{key}: expected a list, got {d[key]!r}",
                                  path=f"{where}.{key}")
            if key == "values" and unit and not d.get("relative"):
                d[key] = [to_si(v, unit, f"{where}.values[{k}]") for k, v in enumerate(d[key])]
    for key in ("log", "relative"):
        if key in d and not isinstance(d[key], bool):
            raise ConfigError(f"{where}.{key}: expected true or false, got {d[key]!r}",
                              path=f"{where}.{key}")
    if "name" in d and (not isinstance(d["name"], str) or not d["name"]):
        raise ConfigError(f"{where}.name: expected a non-empty string", path=f"{where}.name")
    try:
        return Parameter(**d)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}", path=where) from None


def load_study_config(path: str | Path, *, n: int | None = None, duration: float | None = None,
                      threads: int | None = None, shard: tuple[int, int] | None = None,
                      seed: int | None = None):
    """Read a study file (module docstring) into a checked
    :class:`~ehss.study.spec.StudySpec`; ``n`` and ``duration`` override ``study.n`` and the
    simulated time, ``seed`` ``study.seed``. Raises a one-line ConfigError (or
    ParameterError) for any fault, before
    anything runs or is written: every field, and the study's size
    (:meth:`~ehss.study.spec.StudySpec.check_size`, with ``threads`` and ``shard`` as the run
    will have them)."""
    from ehss.cli.config import convert_units, load_compare, load_scenario, load_toml
    from ehss.study.spec import KINDS, StudySpec

    path = Path(path)
    raw = load_toml(path)
    st = raw.get("study")
    if not isinstance(st, dict):
        raise ConfigError("study: missing; a study file has a [study] table (kind, scenario, "
                          "parameters, n, seed)", path="study")
    extra = sorted(set(raw) - {"study"})
    if extra:
        raise ConfigError(f"{extra[0]}: a study file holds only the [study] table; the "
                          "scenario goes in its own file (study.scenario = 'FILE.toml')",
                          path=extra[0])
    unknown = sorted(set(st) - _STUDY_KEYS)
    if unknown:
        raise ConfigError(f"study.{unknown[0]}: unknown field; valid fields: "
                          f"{', '.join(sorted(_STUDY_KEYS))}", path=f"study.{unknown[0]}")
    kind = st.get("kind")
    if kind not in KINDS:
        raise ConfigError(f"study.kind: {'missing' if kind is None else f'unknown {kind!r}'}; "
                          f"choose one of {', '.join(KINDS)}", path="study.kind")
    scen = st.get("scenario")
    if not isinstance(scen, str) or not scen:
        raise ConfigError("study.scenario: missing; name the scenario file the study varies "
                          "(a compare file with [[controllers]], or a simulate file), relative "
                          "to this file", path="study.scenario")
    sfile = (path.parent / scen) if not Path(scen).is_absolute() else Path(scen)
    sim = st.get("sim") or {}
    if not isinstance(sim, dict):
        raise ConfigError("study.sim: expected a table of [sim] overrides", path="study.sim")
    overrides = convert_units({"sim": sim}, shown="study")["sim"]
    if duration is not None:
        overrides["duration"] = duration
    sraw = load_toml(sfile)
    if "controllers" in sraw:
        cfg = load_compare(sfile, overrides)
        scenarios, window = cfg.scenarios, cfg.window
    else:
        cfg = load_scenario(sfile, overrides)
        label = cfg.scenario.name or cfg.scenario.controller.type_name
        scenarios, window = {label: cfg.scenario}, cfg.window
    met = st.get("metrics")
    if met is not None:
        if not isinstance(met, dict) or set(met) - {"window"}:
            raise ConfigError("study.metrics: expected a table with window = [t0, t1] [s]",
                              path="study.metrics")
        w = met.get("window")
        if (not isinstance(w, list) or len(w) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in w)
                or not w[0] < w[1]):
            raise ConfigError(f"study.metrics.window: expected [t0, t1] with t0 < t1 [s], got "
                              f"{w!r}", path="study.metrics.window")
        window = (float(w[0]), float(w[1]))
    if duration is not None and window is not None:  # the same fraction of the shorter run
        full = float(sraw.get("sim", {}).get("duration", 0) or 0) if isinstance(
            sraw.get("sim"), dict) else 0.0
        full = float(convert_units({"sim": {"duration": full}})["sim"]["duration"]) if full \
            else 0.0
        if full > 0 and window[1] > duration:
            window = (window[0] * duration / full, window[1] * duration / full)
    chosen = st.get("controllers")
    if chosen is not None:
        if not isinstance(chosen, list) or not chosen or not all(isinstance(c, str)
                                                                 for c in chosen):
            raise ConfigError("study.controllers: expected a non-empty list of labels",
                              path="study.controllers")
        for c in chosen:
            if c not in scenarios:
                raise ConfigError(f"study.controllers: unknown controller {c!r}; {sfile.name} "
                                  f"has {', '.join(scenarios)}", path="study.controllers")
        if len(set(chosen)) != len(chosen):
            raise ConfigError("study.controllers: a controller is listed twice",
                              path="study.controllers")
        scenarios = {c: scenarios[c] for c in chosen}
    params = st.get("parameters", [])
    if not isinstance(params, list):
        raise ConfigError("study.parameters: expected [[study.parameters]] tables",
                          path="study.parameters")
    parameters = tuple(_parameter(e, i, kind) for i, e in enumerate(params))
    heat = st.get("heatmap")
    opts = {}
    for key, typ in (("n", int), ("seed", int), ("chunk_draws", int), ("worst", int),
                     ("worst_metric", str), ("name", str), ("morris_levels", int)):
        if key in st:
            v = st[key]
            if not isinstance(v, typ) or isinstance(v, bool):
                raise ConfigError(f"study.{key}: expected {typ.__name__}, got {v!r}",
                                  path=f"study.{key}")
            opts[key] = v
    if n is not None:
        opts["n"] = n
    if seed is not None:
        opts["seed"] = seed
    if "n" not in opts and kind not in ("sweep", "tune"):
        raise ConfigError("study.n: missing; the number of draws", path="study.n")
    opts.setdefault("name", path.stem)
    if kind == "tune":
        opts.setdefault("n", 1)  # the scenario set: n draws of the parameters
    tune = st.get("tune", {})
    if not isinstance(tune, dict):
        raise ConfigError("study.tune: expected a table", path="study.tune")
    spec = StudySpec(kind=kind, scenarios={k: v.to_dict() for k, v in scenarios.items()},
                     parameters=parameters, window=window,
                     heatmap=tuple(heat) if isinstance(heat, list) else heat, tune=tune,
                     **opts)
    spec.check()
    if spec.kind == "tune":
        from ehss.study.tune import tune_problem

        tune_problem(spec)  # the [study.tune] table, before anything runs
    spec.check_size(threads=threads, shard=shard)
    return spec


def _shard(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", text)
    if not m or not 1 <= int(m.group(1)) <= int(m.group(2)):
        raise argparse.ArgumentTypeError(f"--shard must be K/N with 1 <= K <= N, got {text!r}")
    return int(m.group(1)), int(m.group(2))


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


#: The subcommands of ``ehss study``; any other first word is a study file (``ehss study
#: FILE`` is kept as short for ``ehss study run FILE``: :func:`study_argv`).
SUBCOMMANDS = ("run", "merge", "report")


def study_argv(argv: list[str]) -> list[str]:
    """``argv`` with the older spelling ``ehss study FILE ...`` (and ``ehss study --out DIR
    FILE``) rewritten as ``ehss study run FILE ...``; any other command line unchanged."""
    if len(argv) >= 2 and argv[0] == "study" and argv[1] not in (*SUBCOMMANDS, "-h",
                                                                 "--help"):
        return [argv[0], "run", *argv[1:]]
    return argv


def register(sub) -> None:
    """Add ``ehss study run|merge|report`` to the subcommands ``sub``."""
    from ehss.cli.common import add_verbosity
    from ehss.cli.tools import _seed

    s = sub.add_parser(
        "study", help="Monte Carlo, LHS, Sobol, sweep or tuning study from a TOML file",
        description="Studies (see ehss.cli.study): 'run' every draw for every controller "
                    "through simulate_batch, chunk by chunk, into one Parquet table "
                    "(ehss.load_study), worst cases as scenario files and a report; 'merge' "
                    "the folders of --shard runs into one; 'report' a finished study's "
                    "report again. 'ehss study FILE ...' is short for 'ehss study run FILE "
                    "...'.")
    ssub = s.add_subparsers(dest="study_command", metavar="STUDY_COMMAND")
    r = ssub.add_parser(
        "run", help="run a study file into --out",
        description="Run a study file: every draw for every controller through "
                    "simulate_batch, chunk by chunk, into one Parquet table (ehss.load_study), "
                    "worst cases as scenario files and a report. ('ehss study FILE' is short "
                    "for 'ehss study run FILE'.)")
    r.add_argument("config", type=Path, metavar="CONFIG.toml", help="study file")
    r.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: out/<study file name>)")
    r.add_argument("--resume", action="store_true",
                   help="continue the interrupted study in --out (nothing lost or repeated)")
    r.add_argument("--overwrite", action="store_true",
                   help="replace the previous ehss run in --out (only its files are removed)")
    r.add_argument("--dask", metavar="tcp://HOST:PORT", default=None,
                   help="run the chunks on this dask.distributed scheduler's workers")
    r.add_argument("--shard", type=_shard, default=None, metavar="K/N",
                   help="run only the K-th of N interleaved parts of the chunks")
    r.add_argument("--threads", type=_positive_int, default=None, metavar="N",
                   help="threads per local simulate_batch call (default: numba's)")
    r.add_argument("-n", "--draws", type=_positive_int, default=None, metavar="N",
                   help="override study.n")
    r.add_argument("--seed", type=_seed, default=None, metavar="N",
                   help="override study.seed (the draws and the runs' noise seeds), recorded "
                        "in study.json")
    r.add_argument("--duration", type=_positive_float, default=None, metavar="S",
                   help="override the simulated time [s] of every run (a metrics window "
                        "past it is scaled to the same fraction of the shorter run)")
    r.add_argument("--json", action="store_true",
                   help="print study.json (the spec, its hash, the chunks) on stdout; "
                        "progress goes to stderr")
    r.add_argument("--signals", action="store_true",
                   help="also write the full results (signals) of the worst runs")
    r.add_argument("--no-report", action="store_true", help="skip the report")
    add_verbosity(r, quiet="no progress bar: nothing on stdout or stderr but errors")
    r.set_defaults(func=cmd_study)

    m = ssub.add_parser(
        "merge", help="join the folders of --shard runs into one study",
        description="Join the folders of the shards of one study (--shard K/N, each "
                    "complete) into --out, as if the study had run in one piece: its table "
                    "(identical, row for row), worst cases and report.")
    m.add_argument("shards", nargs="+", type=Path, metavar="SHARD_DIR",
                   help="the shards' folders")
    m.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    m.add_argument("--overwrite", action="store_true",
                   help="replace the previous ehss run in --out (only its files are removed)")
    m.add_argument("--signals", action="store_true",
                   help="also write the full results (signals) of the worst runs")
    m.add_argument("--no-report", action="store_true", help="skip the report")
    m.add_argument("--json", action="store_true",
                   help="print the merged study.json on stdout; progress goes to stderr")
    add_verbosity(m)
    m.set_defaults(func=cmd_study_merge)

    p = ssub.add_parser(
        "report", help="write a finished study's report (HTML, Markdown, figures) again",
        description="Read a finished study folder (verified against its manifest) and write "
                    "its report (report.html, report.md, the figures) into --out; the study "
                    "folder itself is not changed.")
    p.add_argument("study", type=Path, metavar="STUDY_DIR", help="a finished study's folder")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: out/<study folder name>_report)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the previous ehss run in --out (only its files are removed)")
    p.add_argument("--json", action="store_true",
                   help="print the files written as JSON on stdout")
    add_verbosity(p)
    p.set_defaults(func=cmd_study_report)
    s.set_defaults(func=lambda args: _usage(s))


def _usage(parser) -> int:
    parser.print_help()
    return 2


def _positive_float(text: str) -> float:
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected seconds > 0, got {text!r}")
    return v


def _say(args, text: str) -> None:
    if not getattr(args, "quiet", False):
        print(f"ehss: {text}", file=sys.stderr, flush=True)


def _print_json(path: Path) -> None:
    sys.stdout.write(path.read_text(encoding="utf-8").rstrip("\n") + "\n")


def _exit_now_if_abandoned(code: int) -> None:
    """After a Ctrl-C that dropped the chunk in flight, its runs still occupy the batch's
    threads, which the interpreter would wait for at exit (seconds, a chunk's work): exit at
    once instead. The folder is consistent already (a chunk is recorded only whole, the
    journal written atomically: what a kill at any instant leaves, which ``--resume``
    handles)."""
    import os

    from ehss.study import run

    if getattr(run._unless_stopped, "abandoned", False):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def cmd_study(args: argparse.Namespace) -> int:
    """``ehss study run``."""
    from ehss.cli.common import chatter
    from ehss.cli.tools import log_to_stderr
    from ehss.study import StudyInterrupted, run_study

    # the compile notice (ehss.core.notice) on stderr once the config is read; -q: nothing
    log_to_stderr(not args.quiet, getattr(args, "verbose", False))
    spec = load_study_config(args.config, n=args.draws, duration=args.duration,
                             threads=args.threads, shard=args.shard, seed=args.seed)
    out = args.out if args.out is not None else Path("out") / args.config.stem
    cmd = "ehss " + " ".join(getattr(args, "argv", None) or ["study", "run", str(args.config)])
    quiet = args.quiet
    if spec.kind == "tune":
        from ehss.study.tune import run_tune

        with chatter(args):
            best = run_tune(spec, out, overwrite=args.overwrite, quiet=quiet, command=cmd)
            print(f"best gains written to {best}")
        if args.json:
            import json

            print(json.dumps({"out": str(out), "best": str(best)}))
        return 0
    try:
        with chatter(args):
            run_study(spec, out, resume=args.resume, overwrite=args.overwrite,
                      shard=args.shard, dask=args.dask, threads=args.threads,
                      signals=args.signals, report=not args.no_report, quiet=args.quiet,
                      command=cmd.strip())
    except StudyInterrupted as exc:
        print(f"ehss: interrupted: {exc}", file=sys.stderr)
        code = 143 if exc.signal_number == signal.SIGTERM else 130
        _exit_now_if_abandoned(code)
        return code
    where = f"shard {args.shard[0]}/{args.shard[1]} " if args.shard else ""
    with chatter(args):
        print(f"study {where}written into {out}", file=sys.stdout)
    if args.json:
        from ehss.study.run import STUDY_FILE

        _print_json(out / STUDY_FILE)
    return 0


def cmd_study_merge(args: argparse.Namespace) -> int:
    """``ehss study merge``: progress on stderr (the merge, then the worst cases and report,
    take seconds to minutes for a large study)."""
    import time

    from ehss.cli.common import chatter
    from ehss.study import merge_studies
    from ehss.study.run import STUDY_FILE

    t0 = time.perf_counter()
    cmd = "ehss " + " ".join(getattr(args, "argv", None) or ["study", "merge"])
    merge_studies(args.shards, args.out, overwrite=args.overwrite, signals=args.signals,
                  report=not args.no_report, command=cmd,
                  progress=lambda message: _say(args, message))
    with chatter(args):
        print(f"merged {len(args.shards)} shards into {args.out} "
              f"({time.perf_counter() - t0:.1f} s)")
    if args.json:
        _print_json(args.out / STUDY_FILE)
    return 0


def cmd_study_report(args: argparse.Namespace) -> int:
    """``ehss study report``: the report of a finished study, written into ``--out``."""
    import json
    import time

    from ehss.cli.common import chatter, open_run
    from ehss.study import load_study
    from ehss.study.report import write_report
    from ehss.study.run import _study_doc
    from ehss.study.spec import StudySpec

    t0 = time.perf_counter()
    out = args.out if args.out is not None else Path("out") / f"{args.study.name}_report"
    df = load_study(args.study)  # verified against the study's manifest
    spec = StudySpec.from_dict(_study_doc(args.study)["spec"])
    txn = open_run(args, out, {"study": str(args.study), "spec": spec.to_dict()})
    _say(args, f"writing the report of {args.study} ({len(df)} runs) into {out} ...")
    files = write_report(spec, df, out)
    txn.commit()
    with chatter(args):
        print(f"wrote {len(files)} files into {out} in {time.perf_counter() - t0:.1f} s "
              f"(report: {out / 'report.html'})")
    if args.json:
        print(json.dumps({"study": str(args.study), "out": str(out),
                          "files": [Path(f).relative_to(out).as_posix() for f in files]},
                         indent=2))
    return 0
