"""The generated configuration reference (docs/reference/generate.py, the page
``reference/generated/config.rst``) lists exactly the fields the loaders accept.

The accepted fields are asked of the loaders themselves: each refuses an unknown field with a
message that lists the valid ones (``valid fields: a, b, c``), and that list is compared with
the documented one, table by table; signal terms, which refuse without a list, are compared
with the signature the loader calls. Nothing here reads the configuration classes the way the
generator does, so a field the generator misses (or invents) fails the test. Needs no docs
build."""

from __future__ import annotations

import inspect
import re
import sys
from pathlib import Path

import pytest

from ehss.errors import ConfigError, ParameterError

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "reference"))
import generate  # noqa: E402

PROBE = "zz_not_a_field"
BASE = {"sim": {"duration": 0.01, "dt": 1e-5}, "controller": {"type": "BC"}}


@pytest.fixture(scope="module")
def documented():
    out: dict[tuple[str, str], set[str]] = {}
    for r in generate.config_fields():
        out.setdefault((r.file, r.table), set()).add(r.name)
    return out


def _valid_fields(message: str) -> set[str]:
    m = re.search(r"valid fields: (.+)$", message)
    assert m, message
    return {f.strip() for f in m.group(1).split(",")}


def _nest(path: str, leaf: dict) -> dict:
    d = leaf
    for part in reversed(path.split(".")):
        d = {part: d}
    return d


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _refused(tmp_path, data: dict, loader=None) -> str:
    import tomli_w

    from ehss.cli.config import load_scenario

    f = tmp_path / "probe.toml"
    f.write_text(tomli_w.dumps(data))
    with pytest.raises(ConfigError) as exc:
        (loader or load_scenario)(f)
    return str(exc.value)


def _scenario_tables(documented) -> list[str]:
    return sorted(t for (file, t) in documented if file == "scenario" and ":" not in t
                  and t not in ("rt", "metrics"))


def test_every_scenario_table_lists_what_the_loader_accepts(documented, tmp_path):
    """Each table of a scenario file, the top level included: the documented fields are the
    loader's valid fields."""
    tables = _scenario_tables(documented)
    assert {"", "sim", "plant", "plant.params", "initial", "uncertainty"} <= set(tables)
    for table in tables:
        data = {PROBE: 1} if not table else _merge(BASE, _nest(table, {PROBE: 1}))
        if table.startswith("bench"):
            data = _merge(data, {"sim": {"mode": "sampled", "Ts": 1e-3}})
        accepted = _valid_fields(_refused(tmp_path, _merge(BASE, data)))
        assert documented[("scenario", table)] == accepted, table


def test_every_table_field_has_its_table(documented):
    """A field that holds a table is documented with its own table (or per type)."""
    for (file, table), names in documented.items():
        if file != "scenario" or ":" in table:
            continue
        for r in generate.config_fields():
            if (r.file, r.table) == (file, table) and r.type == "table" and r.name in names:
                sub = f"{table}.{r.name}" if table else r.name
                if sub in ("controller", "observer"):
                    assert any(t.startswith(sub + ":") for _, t in documented), sub
                else:
                    assert ("scenario", sub) in documented or sub == "rt.comedi", sub


@pytest.mark.parametrize("kind", ["controller", "observer"])
def test_every_registered_type_and_its_fields(documented, tmp_path, kind):
    """Every type the loader offers is documented, each with exactly the fields it accepts."""
    msg = _refused(tmp_path, _merge(BASE, {kind: {"type": PROBE}}))
    types = {t.strip() for t in re.search(r"choose one of (.+)$", msg).group(1).split(",")}
    assert types == {t.split(":")[1] for (f, t) in documented if t.startswith(kind + ":")}
    for name in types:
        extra = {"observer": {"type": "ESMO"}} if kind == "controller" else {}
        data = _merge(BASE, {**extra, kind: {"type": name, PROBE: 1}})
        accepted = _valid_fields(_refused(tmp_path, data))
        assert documented[("scenario", f"{kind}:{name}")] == accepted, name


def test_signal_terms(documented):
    from ehss.signals import as_signal

    with pytest.raises(ParameterError) as exc:
        as_signal([{"type": PROBE}])
    types = set(re.findall(r"'(\w+)'", str(exc.value).split("use one of")[1]))
    assert types == {t[5:] for (_, t) in documented if t.startswith("term:")}
    import ehss.signals as s

    for name in types:
        params = set(inspect.signature(getattr(s, name)).parameters)
        assert documented[("scenario", f"term:{name}")] == params, name
        with pytest.raises(ParameterError):
            as_signal([{"type": name, PROBE: 1}])


def test_metrics_and_rt_tables(documented, tmp_path):
    msg = _refused(tmp_path, _merge(BASE, {"metrics": {PROBE: 1}}))
    assert documented[("scenario", "metrics")] == _valid_fields(msg)
    from ehss.realtime.runtime import RtSettings
    from ehss.simulation import Scenario

    with pytest.raises(ConfigError) as exc:
        RtSettings.from_table({PROBE: 1}, Scenario())
    assert documented[("scenario", "rt")] == _valid_fields(str(exc.value))


def test_comparison_entries(documented, tmp_path):
    from ehss.cli.config import load_compare

    data = {"sim": BASE["sim"], "controllers": [{"controller": {"type": "BC"}, PROBE: 1}]}
    msg = _refused(tmp_path, data, load_compare)
    assert documented[("compare", "controllers[]")] == _valid_fields(msg)


def test_study_files(documented, tmp_path):
    import tomli_w

    from ehss.cli.study import load_study_config

    (tmp_path / "s.toml").write_text(tomli_w.dumps(BASE))
    for table, data in (
        ("study", {"study": {"kind": "montecarlo", "scenario": "s.toml", PROBE: 1}}),
        ("study.parameters[]", {"study": {"kind": "montecarlo", "scenario": "s.toml", "n": 2,
                                          "parameters": [{"path": "seed", PROBE: 1}]}}),
    ):
        msg = _refused(tmp_path, data, load_study_config)
        assert documented[("study", table)] == _valid_fields(msg), table


def test_every_field_is_described(documented):
    """Each documented field says what it means (its docstring or slot), and a field with a
    unit in the scenario files' unit table shows that unit."""
    from ehss.cli.config import FIELD_UNITS

    rows = generate.config_fields()
    missing = [r.path for r in rows if not r.meaning.strip()]
    assert not missing, missing
    for r in rows:
        if r.file == "scenario" and r.path in FIELD_UNITS:
            assert r.unit == FIELD_UNITS[r.path], r.path


def test_exit_codes_are_all_described():
    assert set(generate.exit_codes()) == set(generate.EXIT_MEANINGS)
    assert sorted(generate.exit_codes().values()) == [0, 1, 2, 3, 130, 143]


def test_every_cli_command_is_generated():
    """The CLI page walks every subcommand of the parser ``ehss`` runs."""
    words = {" ".join(w) for w, _, _ in generate.cli_commands()}
    assert {"ehss", "ehss simulate", "ehss compare", "ehss reproduce", "ehss study",
            "ehss rt run", "ehss bench serve"} <= words
