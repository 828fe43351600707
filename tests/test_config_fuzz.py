"""Property test of the config loader (issue 13): random TOML documents and random bytes either
build a scenario or raise one EhssError whose message is one line; nothing else escapes."""

from __future__ import annotations

import json
import math

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ehss.cli.config import load_scenario
from ehss.errors import EhssError

SECTIONS = ("sim", "controller", "observer", "plant", "uncertainty", "initial", "bench",
            "metrics", "junk")
FIELDS = ("duration", "dt", "mode", "Ts", "log_rate", "t0", "type", "law", "kb", "k1", "k2",
          "k3", "L1", "L2", "L3", "x1", "x2", "input", "model", "window", "friction", "delay",
          "amplitude", "frequency", "seed", "name", "reference", "bogus")

scalars = st.one_of(
    st.integers(-10**20, 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.sampled_from(["OCNCS", "BC", "RABC", "PID", "ESMO", "ESO", "continuous", "sampled",
                     "1 us", "5 s", "8 MPa", "2 mm", "x:Y", "no_such:Law", "", "valve"]),
    st.text(max_size=12),
)
values = st.one_of(scalars, st.lists(scalars, max_size=4))


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string accepts JSON's escapes
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


documents = st.tuples(
    st.dictionaries(st.sampled_from(FIELDS + SECTIONS), values, max_size=3),
    st.dictionaries(st.sampled_from(SECTIONS),
                    st.dictionaries(st.sampled_from(FIELDS), values, max_size=5), max_size=6),
    st.booleans(),
)


BASE = {"sim": {"duration": 0.001}, "controller": {"type": "OCNCS"}}


def _text(doc) -> str:
    top, sections, based = doc
    if based:  # a valid scenario with random fields added: some of these build
        sections = {k: {**BASE.get(k, {}), **sections.get(k, {})}
                    for k in dict.fromkeys([*BASE, *sections])}
    lines = [f"{k} = {_toml_value(v)}" for k, v in top.items()]
    for name, fields in sections.items():
        if name in top:
            continue
        lines.append(f"[{name}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in fields.items()]
    return "\n".join(lines) + "\n"


def _load(tmp_path, data: bytes):
    path = tmp_path / "fuzz.toml"
    path.write_bytes(data)
    try:
        load_scenario(path)
    except EhssError as exc:
        # every error of the file, one line each (ConfigError.errors)
        errors = getattr(exc, "errors", [exc])
        assert len(str(exc).splitlines()) == len(errors), repr(str(exc))
        for err in errors:
            msg = str(err)
            assert msg and "\n" not in msg, repr(msg)


_SETTINGS = settings(max_examples=300, deadline=None, derandomize=True,
                     suppress_health_check=[HealthCheck.function_scoped_fixture])


@_SETTINGS
@given(documents)
@example(({"reference": [False]}, {}, False))  # found by this test: a TypeError before
@example(({}, {"observer": {"type": [1.0, "ESMO"]}}, True))  # found: unhashable type
def test_random_toml_documents(tmp_path, doc):
    _load(tmp_path, _text(doc).encode())


@_SETTINGS
@given(st.binary(max_size=200))
def test_random_bytes(tmp_path, data):
    _load(tmp_path, data)


@_SETTINGS
@given(st.text(max_size=200))
def test_random_text(tmp_path, text):
    _load(tmp_path, text.encode("utf-8", "surrogatepass"))
