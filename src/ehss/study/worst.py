"""The worst runs of a study as ready-to-run scenario files (and, on request, their full
signals), and scenario mappings written as TOML."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

from ehss.errors import EhssError
from ehss.simulation import Scenario

__all__ = ["scenario_toml", "worst_runs", "write_worst"]


def _drop_none(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _drop_none(v) for k, v in d.items() if v is not None}
    if isinstance(d, list | tuple):
        return [_drop_none(v) for v in d]
    return d


def _scalars_first(d: dict) -> dict:
    """TOML writes a table's plain keys before its sub-tables; keep that order explicit."""
    plain = {k: v for k, v in d.items() if not isinstance(v, dict)}
    tables = {k: _scalars_first(v) for k, v in d.items() if isinstance(v, dict)}
    return {**plain, **tables}


def scenario_toml(data: dict, *, header: str = "", window=None) -> str:
    """A scenario mapping (``Scenario.to_dict()``, SI) as the text of a scenario file that
    ``ehss simulate`` reads (fields left at None are omitted: they are the defaults) and
    ``Scenario.from_dict(tomllib.loads(text))`` rebuilds; checked by reading it back."""
    import tomli_w

    body = _scalars_first(_drop_none(data))
    if window is not None:
        body["metrics"] = {"window": [float(window[0]), float(window[1])]}
    text = tomli_w.dumps(body)
    back = {k: v for k, v in tomllib.loads(text).items() if k != "metrics"}
    if Scenario.from_dict(back).to_dict() != Scenario.from_dict(data).to_dict():
        raise EhssError("a scenario did not survive its TOML round trip (a field set to None "
                        "away from its default cannot be written in TOML)")
    lines = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    return lines + text


def worst_runs(df, metric: str = "pe", k: int = 3):
    """Per controller, the ``k`` worst rows: runs that broke |z1| < k_b (or did not finish)
    first, then by ``metric`` descending (NaN last)."""
    import pandas as pd

    parts = []
    for _label, g in df.groupby("controller", sort=False):
        g = g.assign(_held=g["kb_held"].astype(bool),
                     _m=g[metric].fillna(-math.inf) if metric in g else 0.0)
        g = g.sort_values(["_held", "_m", "run"], ascending=[True, False, True],
                          kind="stable")
        parts.append(g.head(k).drop(columns=["_held", "_m"]))
    return pd.concat(parts) if parts else df.head(0)


def _safe(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", label)


def write_worst(spec, df, folder: Path, *, signals: bool = False) -> list[Path]:
    """Write the :func:`worst_runs` of every controller as
    ``folder/<controller>/rank<r>-draw<d>.toml`` (and ``.parquet`` results with
    ``signals``); returns the files."""
    if spec.worst <= 0 or df.empty:
        return []
    rows = worst_runs(df, spec.worst_metric, spec.worst)
    names = [p.name for p in spec.parameters]
    out: list[Path] = []
    todo = []
    for label, g in rows.groupby("controller", sort=False):
        for r, (_, row) in enumerate(g.iterrows(), start=1):
            vals = {n: _item(row[n]) for n in names}
            d = spec.scenario_dict(label, vals, int(row["seed"]))
            d["name"] = f"{label} (study draw {int(row['draw'])})"
            metric = row.get(spec.worst_metric)
            header = (f"Worst run {r} of {label} in study '{spec.name}': draw "
                      f"{int(row['draw'])}, status {row['status']}, kb_held "
                      f"{bool(row['kb_held'])}, {spec.worst_metric} = {metric!r}\n"
                      + "".join(f"{n} = {vals[n]!r}\n" for n in names)
                      + "Run it: ehss simulate THIS_FILE --out DIR")
            path = folder / _safe(label) / f"rank{r}-draw{int(row['draw'])}.toml"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(scenario_toml(d, header=header, window=spec.window))
            out.append(path)
            todo.append((path, Scenario.from_dict(d)))
    if signals and todo:
        from ehss.simulation import simulate_batch

        results = simulate_batch([sc for _, sc in todo])
        for (path, _), res in zip(todo, results, strict=True):
            out.append(res.save(path.with_suffix(".parquet")))
    return out


def _item(v):
    return v.item() if hasattr(v, "item") else v
