"""Faults in a user's plug-in file (issue 27): an import error, a syntax error, code numba
cannot compile and a raise inside the law are each one line on stderr naming the user's file
and line; the first three before anything is written (exit 2), the raise during the run stops
it like a divergence, with the partial result saved (exit 1), never a traceback."""

from __future__ import annotations

import uuid

import numpy as np
import pytest

from ehss.cli.main import main

HEAD = '''
from dataclasses import dataclass
from typing import ClassVar

import ehss.plugins as pl

GAINS = pl.controller_params("{cls}", [pl.Slot("k", "m^2/s", "gain", default=0.02,
                                                check="positive")])
G = GAINS.at
'''

LAW = '''

@pl.law
def {fn}(c):
    e = c.ref[pl.REF.yd] - c.x.x1
{body}
    return c.P[G.k] * e
'''

TAIL = '''

@pl.register_controller
@dataclass(frozen=True)
class {cls}(pl.Controller):
    k: float = GAINS.field("k")
    type_name: ClassVar[str] = "{cls}"
    params: ClassVar = GAINS
    law: ClassVar = {fn}
'''

SCENARIO = '''
reference = [{{ type = "Sine", amplitude = 0.01, frequency = 1.0 }}]
[sim]
duration = 0.2
dt = 1e-4
log_rate = 1000.0
[controller]
law = "{mod}:{cls}"
'''


def _plugin(tmp_path, body="", *, head_extra="", source=None):
    tag = uuid.uuid4().hex[:8]
    mod, cls, fn = f"user_law_{tag}", f"UserLaw{tag}", f"user_law_{tag}"
    text = source if source is not None else (
        HEAD.format(cls=cls) + head_extra + LAW.format(fn=fn, body=body or "    pass")
        + TAIL.format(cls=cls, fn=fn))
    f = tmp_path / f"{mod}.py"
    f.write_text(text)
    cfg = tmp_path / "scenario.toml"
    cfg.write_text(SCENARIO.format(mod=mod, cls=cls))
    return f, cfg


def _run(tmp_path, capsys, cfg):
    out = tmp_path / "out"
    code = main(["simulate", str(cfg), "--out", str(out), "--no-figures", "-q"])
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err, err
    return code, err, out


def _line_of(f, needle: str) -> int:
    return next(i for i, line in enumerate(f.read_text().splitlines(), 1) if needle in line)


def test_a_syntax_error_names_the_file_and_line(tmp_path, capsys):
    f, cfg = _plugin(tmp_path, "    x = (1 +\n")
    code, err, out = _run(tmp_path, capsys, cfg)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert f"{f}:" in err and "syntax" in err.lower(), err
    assert not out.exists()


def test_an_import_error_inside_the_file_names_the_file_and_line(tmp_path, capsys):
    f, cfg = _plugin(tmp_path, head_extra="\nimport no_such_package_xyz\n")
    code, err, out = _run(tmp_path, capsys, cfg)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert f"{f}:{_line_of(f, 'no_such_package_xyz')}" in err, err
    assert "no_such_package_xyz" in err
    assert not out.exists()


def test_an_error_at_import_names_the_file_and_line(tmp_path, capsys):
    f, cfg = _plugin(tmp_path, head_extra="\nSCALE = 1 / 0\n")
    code, err, out = _run(tmp_path, capsys, cfg)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert f"{f}:{_line_of(f, '1 / 0')}" in err and "ZeroDivisionError" in err, err
    assert not out.exists()


def test_code_numba_cannot_compile_is_refused_before_anything_is_written(tmp_path, capsys):
    f, cfg = _plugin(tmp_path, '    e = e + "a string"\n')
    code, err, out = _run(tmp_path, capsys, cfg)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert str(f) in err and "compile" in err, err
    assert f":{_line_of(f, 'a string')}" in err, err
    assert not out.exists()


def test_a_raise_inside_the_law_stops_the_run_like_a_divergence(tmp_path, capsys):
    from ehss.outputs import JOURNAL
    from ehss.simulation.result import load_result

    f, cfg = _plugin(tmp_path, "    if c.x.x1 > 0.005:\n"
                               "        raise ValueError('the position went too far')\n")
    code, err, out = _run(tmp_path, capsys, cfg)
    assert code == 1, err
    assert "the position went too far" in err and str(f) in err, err
    assert f"{f}:{_line_of(f, 'raise ValueError')}" in err, err
    res = load_result(out / "result.npz")
    assert res.status == "diverged" and "ValueError" in res.message
    assert 10 < len(res) < 200  # the samples up to the raise, not none and not all
    assert (out / "metrics.json").is_file()
    assert (out / "manifest.json").is_file() and not (out / JOURNAL).exists()


def test_the_python_api_raises_a_divergence_with_the_partial_result(tmp_path):
    import importlib
    import sys

    from ehss.cli.config import load_scenario
    from ehss.errors import DivergenceError
    from ehss.simulation import simulate

    f, cfg = _plugin(tmp_path, "    if c.x.x1 > 0.005:\n        raise ValueError('too far')\n")
    sys.path.insert(0, str(tmp_path))
    try:
        importlib.invalidate_caches()
        sc = load_scenario(cfg).scenario
        with pytest.raises(DivergenceError) as info:
            simulate(sc)
        # a batch (what a study runs) stops each such run the same way, and runs the rest
        import dataclasses

        from ehss.simulation import simulate_batch

        calm = dataclasses.replace(sc, reference=load_scenario(cfg).scenario.reference,
                                   seed=1)
        calm = dataclasses.replace(calm, controller=dataclasses.replace(calm.controller,
                                                                        k=1e-9))
        results = simulate_batch([sc, calm], lanes=False)
    finally:
        sys.path.remove(str(tmp_path))
    assert info.value.result is not None and len(info.value.result) > 10
    assert info.value.time > 0
    assert results[0].status == "diverged" and "too far" in results[0].message
    assert str(f) in results[0].message
    assert np.array_equal(results[0]["y"], info.value.result["y"])
    assert results[1].status == "ok"  # a tiny gain: x1 never reaches 5 mm, no raise
