"""Studies under bad input (issue 27): a field varied twice, a design too large to run or
hold, every ``[study]`` field checked, the design streamed chunk by chunk; and a hypothesis
fuzz of the study file that must never end in a traceback (validation only, nothing runs)."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

pytest.importorskip("SALib")
pytest.importorskip("tqdm")
pytest.importorskip("pandas")

from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from _study_files import beta_e, comparison, study_head  # noqa: E402
from ehss.cli.main import main  # noqa: E402
from ehss.cli.study import load_study_config  # noqa: E402
from ehss.errors import EhssError  # noqa: E402

SCENARIO = comparison()
HEAD = study_head()


def _study(tmp_path, body: str, head: str = HEAD):
    (tmp_path / "scenario.toml").write_text(SCENARIO)
    f = tmp_path / "study.toml"
    f.write_text(head + body)
    return f


def _refused(tmp_path, capsys, f, *extra, fragment: str):
    out = tmp_path / "out"
    code = main(["study", str(f), "--out", str(out), "-q", *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert fragment in err, err
    assert not out.exists()
    return err


# ----------------------------------------------------------------------------- one field twice
def test_a_path_varied_twice_is_refused_in_one_line(tmp_path, capsys):
    f = _study(tmp_path, beta_e(0.9, 1.1)
               + beta_e(0.5, 0.6, name="beta_e_low"))
    err = _refused(tmp_path, capsys, f, fragment="plant.mismatch.beta_e")
    assert "twice" in err and "beta_e_low" in err


def test_the_same_field_written_two_ways_is_the_same_path(tmp_path, capsys):
    body = """
[[study.parameters]]
path = "uncertainty.delta1[0].amplitude"
name = "a"
low = 1.0
high = 2.0
[[study.parameters]]
path = "uncertainty.delta1[00].amplitude"
name = "b"
low = 1.0
high = 2.0
"""
    _refused(tmp_path, capsys, _study(tmp_path, body), fragment="twice")


# ----------------------------------------------------------------------------- [study] fields
@pytest.mark.parametrize("head_edit, fragment", [
    (("worst = 1", "worst = -1"), "study.worst"),
    (("worst = 1", "worst = 1.5"), "study.worst"),
    (("seed = 7", "seed = -1"), "study.seed"),
    (("seed = 7", 'seed = "7"'), "study.seed"),
    (("chunk_draws = 2", "chunk_draws = 0"), "study.chunk_draws"),
    (("n = 6", "n = 6\nheatmap = 3"), "study.heatmap"),
    (("n = 6", 'n = 6\nheatmap = ["beta_e", 3]'), "study.heatmap"),
    (("n = 6", 'n = 6\nworst_metric = 3'), "study.worst_metric"),
    (("n = 6", 'n = 6\nname = ""'), "study.name"),
    (("n = 6", 'n = 6\ntune = { trials = "x" }'), "study.tune"),
])
def test_every_study_field_is_checked(tmp_path, capsys, head_edit, fragment):
    head = HEAD.replace(*head_edit)
    f = _study(tmp_path, beta_e(0.9, 1.1), head)
    _refused(tmp_path, capsys, f, fragment=fragment)


def test_relative_on_a_zero_nominal_is_refused(tmp_path, capsys):
    body = """
[[study.parameters]]
path = "reference[0].phase"
name = "phase"
low = 0.5
high = 1.5
relative = true
"""
    err = _refused(tmp_path, capsys, _study(tmp_path, body), fragment="reference[0].phase")
    assert "nominal" in err and "0" in err


@pytest.mark.parametrize("body, fragment", [
    ('[[study.parameters]]\npath = "plant.mismatch.beta_e"\ndist = "choice"\n'
     'values = [1.0, 1.1]\nweights = ["a", "b"]', "weights"),
    ('[[study.parameters]]\npath = "plant.mismatch.beta_e"\ndist = "choice"\n'
     'values = ["x", "y"]\nrelative = true', "values"),
    ('[[study.parameters]]\npath = "plant.mismatch.beta_e"\ndist = "choice"\n'
     'values = [[1.0], [2.0]]', "values"),
    ('[[study.parameters]]\npath = "plant.mismatch.beta_e"\nlevels = 2.5\nlow = 1\nhigh = 2',
     "levels"),
])
def test_parameter_field_types_are_one_line_errors(tmp_path, capsys, body, fragment):
    _refused(tmp_path, capsys, _study(tmp_path, body), fragment=fragment)


# ----------------------------------------------------------------------------- size up front
def test_a_billion_draws_is_refused_before_the_design_is_built(tmp_path, capsys):
    f = _study(tmp_path, beta_e(0.9, 1.1))
    tracemalloc.start()
    try:
        err = _refused(tmp_path, capsys, f, "-n", "1000000000", "--duration", "0.05",
                       fragment="EHSS_MAX_RUN_SECONDS")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20, peak  # refused from the numbers, not by building anything
    assert "1000000000" in err or "1e+09" in err


def test_the_memory_limit_is_the_one_simulate_uses(tmp_path, capsys, monkeypatch):
    """A design whose table (or, for an LHS, its points) would not fit EHSS_MAX_LOG_BYTES is
    refused with the numbers; the same variable raises the limit."""
    monkeypatch.setenv("EHSS_MAX_RUN_SECONDS", "1e12")
    monkeypatch.setenv("EHSS_MAX_LOG_BYTES", "1e6")
    head = HEAD.replace('"montecarlo"', '"lhs"')
    f = _study(tmp_path, beta_e(0.9, 1.1), head)
    _refused(tmp_path, capsys, f, "-n", "100000", fragment="EHSS_MAX_LOG_BYTES")
    monkeypatch.setenv("EHSS_MAX_LOG_BYTES", "lots")
    _refused(tmp_path, capsys, f, fragment="EHSS_MAX_LOG_BYTES")


def test_a_run_too_long_for_simulate_is_too_long_for_a_study(tmp_path, capsys):
    f = _study(tmp_path, beta_e(0.9, 1.1))
    _refused(tmp_path, capsys, f, "--duration", "1e9", fragment="sim.duration")


def test_the_design_streams_chunk_by_chunk_equal_to_the_whole(tmp_path, monkeypatch):
    f = _study(tmp_path, beta_e(0.9, 1.1) + """
[[study.parameters]]
path = "plant.mismatch.B_p"
name = "B_p"
dist = "normal"
mean = 1.0
sd = 0.1
""")
    spec = load_study_config(f, n=37)
    whole_cols, whole_seeds = spec.design()
    # the montecarlo design as it was drawn before it streamed: one call for all n
    u = np.random.default_rng(spec.seed).random((37, 2))
    assert np.array_equal(whole_cols["beta_e"], spec.parameters[0].value(u[:, 0], 1.0))
    assert np.array_equal(whole_seeds, np.random.default_rng([spec.seed, 1]).integers(
        0, 2**31 - 1, size=37))
    for chunk in (1, 5, 16, 37, 64):
        parts = list(spec.design_chunks(chunk))
        assert [b - a for a, _, _ in parts[:1] for b in [a + len(parts[0][2])]] == \
            [min(chunk, 37)]
        seeds = np.concatenate([s for _, _, s in parts])
        assert np.array_equal(seeds, whole_seeds)
        for name in whole_cols:
            got = [v for _, cols, _ in parts for v in cols[name]]
            assert got == list(whole_cols[name])
    # memory does not grow with n: the first chunk of a billion draws costs what a small one
    monkeypatch.setenv("EHSS_MAX_RUN_SECONDS", "1e15")
    monkeypatch.setenv("EHSS_MAX_LOG_BYTES", "inf")
    big = load_study_config(f, n=10**9)
    tracemalloc.start()
    try:
        it = big.design_chunks(16)
        for _ in range(3):
            next(it)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 * 2**20, peak


# ----------------------------------------------------------------------------- the fuzz
_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-2**63, 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
    st.lists(st.one_of(st.integers(-5, 5), st.floats(-3, 3), st.text(max_size=3)), max_size=3),
    st.dictionaries(st.sampled_from(["a", "window", "trials"]), st.integers(-2, 2), max_size=2),
)
_STUDY_FIELDS = ["kind", "n", "seed", "chunk_draws", "worst", "worst_metric", "heatmap",
                 "morris_levels", "name", "controllers", "sim", "metrics", "tune", "bogus"]
_PARAM_FIELDS = ["path", "name", "dist", "mean", "sd", "low", "high", "values", "weights",
                 "levels", "log", "relative", "bogus"]


def _toml_value(v) -> str:
    import json
    import math

    if v is None:
        return '"none"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) \
            else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"


_GOOD_STUDY = {"kind": '"montecarlo"', "n": "4", "seed": "1", "chunk_draws": "2", "worst": "1"}
_GOOD_PARAM = {"path": '"plant.mismatch.beta_e"', "name": '"beta_e"', "dist": '"uniform"',
               "low": "0.9", "high": "1.1"}


@settings(max_examples=500, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(
    study_edits=st.dictionaries(st.sampled_from(_STUDY_FIELDS), _VALUES, max_size=2),
    kind=st.sampled_from(["montecarlo", "lhs", "sobol", "morris", "sweep", "tune", None]),
    param_edits=st.lists(st.dictionaries(st.sampled_from(_PARAM_FIELDS),
                                         st.one_of(_VALUES, st.sampled_from(
                                             ['"plant.mismatch.beta_e"', '"reference[0].phase"',
                                              '"uncertainty.delta1[0].amplitude"', '"choice"',
                                              '"normal"', '"loguniform"', '"truncnormal"'])),
                                         max_size=2), max_size=2),
)
# the tracebacks the suite met, always tried first
@example(study_edits={"heatmap": 3}, kind=None, param_edits=[])
@example(study_edits={}, kind=None, param_edits=[{"dist": '"choice"', "values": [1.0, 1.1],
                                                   "weights": ["a", "b"]}])
@example(study_edits={}, kind=None, param_edits=[{"dist": '"choice"', "values": ["x", "y"],
                                                   "relative": True}])
@example(study_edits={}, kind="sweep", param_edits=[{"levels": 2.5}])
@example(study_edits={"n": 2**62}, kind=None, param_edits=[])
def test_fuzz_study_file_never_ends_in_a_traceback(tmp_path_factory, study_edits, kind,
                                                   param_edits):
    d = tmp_path_factory.mktemp("fuzz")
    (d / "scenario.toml").write_text(SCENARIO)
    fields = dict(_GOOD_STUDY)
    if kind is not None:
        fields["kind"] = f'"{kind}"'
    for k, v in study_edits.items():
        fields[k] = v if isinstance(v, str) and v.startswith('"plant') else _toml_value(v)
    lines = ["[study]", 'scenario = "scenario.toml"'] + [f"{k} = {v}" for k, v in fields.items()]
    for edit in param_edits or [{}]:
        p = dict(_GOOD_PARAM)
        for k, v in edit.items():
            p[k] = v if isinstance(v, str) and v.startswith('"') else _toml_value(v)
        lines += ["[[study.parameters]]"] + [f"{k} = {v}" for k, v in p.items()]
    f = d / "study.toml"
    f.write_text("\n".join(lines) + "\n")
    try:
        load_study_config(f)
    except EhssError as exc:
        # one line per error (a ConfigError may stand for several: ConfigError.errors)
        lines = str(exc).strip().split("\n")
        assert all(line.strip() for line in lines), str(exc)
        assert len(lines) == len(getattr(exc, "errors", None) or [exc]), str(exc)
