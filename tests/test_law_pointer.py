"""The development mode of plug-in laws (ehss.simulation.law_pointer): the loop calls the law
through its compiled address. It gives the inlined mode's bits (controllers: law and
projection; observers: injections, derivative, discrete step; continuous and sampled loops),
an edited law takes effect on the next run and compiles alone, a bad law is still refused at
registration, and the default mode is unchanged."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

import ehss
from ehss import SimSettings, simulate
from ehss.core import layout as L
from ehss.errors import ParameterError
from ehss.simulation import law_pointer

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "examples"))
sys.path.insert(0, str(Path(__file__).parent / "plugins"))
from custom_controller import SlidingMode  # noqa: E402
from eso_plugin import ESOPlugin, ESOPluginStep  # noqa: E402
from pid_plugin import PIDPlugin  # noqa: E402

CONT = SimSettings(duration=0.02, dt=1e-5, log_rate=1000.0)
SAMP = SimSettings(duration=0.02, dt=1e-5, log_rate=1000.0, mode="sampled", Ts=1e-3)
# (the ESO's forward-Euler step at omega T_s = 1 would diverge: a tenth of that)
SAMP_OBS = dataclasses.replace(SAMP, Ts=1e-4)


def _paper(name="OCNCS", sim=CONT, **kw):
    return dataclasses.replace(ehss.paper_setup(name, sim=sim), **kw)


def _same_bits(sc):
    a = simulate(sc, link="inline")
    b = simulate(sc, link="pointer")
    assert a.names == b.names
    for name in a.names:
        assert np.array_equal(a[name], b[name]), name
    assert a.status == b.status == "ok"
    return a


@pytest.mark.parametrize("sim", [CONT, SAMP], ids=["continuous", "sampled"])
@pytest.mark.parametrize("ctrl", [PIDPlugin(), SlidingMode()], ids=["pid", "sliding"])
def test_a_linked_controller_gives_the_inlined_bits(ctrl, sim):
    r = _same_bits(_paper(sim=sim, controller=ctrl))
    assert np.any(r["Q_L"] != 0.0)


@pytest.mark.slow
def test_the_stiff_integrator_runs_a_linked_law_to_the_inlined_bits():
    sim = SimSettings(duration=0.01, dt=1e-5, log_rate=1000.0, method="radau")
    _same_bits(_paper(sim=sim, controller=PIDPlugin()))


def test_a_linked_observer_gives_the_inlined_bits():
    r = _same_bits(_paper("ESMO-OCNCS", observer=ESOPlugin()))
    assert np.any(r["x_hat1"] != 0.0) and np.all(np.isfinite(r["Delta_hat1"]))


def test_a_linked_observer_with_its_own_derivative_and_step_gives_the_inlined_bits():
    for sim in (CONT, SAMP_OBS):
        sc = _paper("ESMO-OCNCS", sim=sim, observer=ESOPluginStep())
        r = _same_bits(sc)
        assert np.any(r["Delta_hat1"] != 0.0)
    # the discrete step runs (it differs from forward Euler of the same injections)
    plain = simulate(_paper("ESMO-OCNCS", sim=SAMP_OBS, observer=ESOPlugin()), link="pointer")
    assert not np.array_equal(plain["x_hat2"], r["x_hat2"])


def test_a_plugin_controller_and_observer_together_give_the_inlined_bits():
    _same_bits(_paper("ESMO-OCNCS", controller=SlidingMode(), observer=ESOPlugin()))


def test_a_linked_projection_runs():
    import ehss.plugins as pl

    block = pl.controller_params("Clamped", [pl.Slot("k", "m^2/s", "gain", default=0.02,
                                                     check="positive")])
    own = pl.controller_states("Clamped", [pl.Slot("w", "m s", "clamped integral")])
    G, S = block.at, own.at

    @pl.law
    def clamped_law(c):
        e = c.ref[pl.REF.yd] - c.x.x1
        c.dX[S.w] = 1e3 * e
        c.aux[pl.TERMS.z1] = -e
        return c.P[G.k] * e + 1e-3 * c.X[S.w]

    @pl.law
    def clamp(X, P, I):
        X[S.w] = min(1e-6, max(-1e-6, X[S.w]))

    @pl.register_controller
    @dataclass(frozen=True)
    class Clamped(pl.Controller):
        k: float = block.field("k")
        type_name: ClassVar[str] = "Clamped"
        params: ClassVar = block
        states: ClassVar = own
        law: ClassVar = clamped_law
        project: ClassVar = clamp

    for sim in (CONT, SAMP):
        _same_bits(_paper(sim=sim, controller=Clamped()))


def test_the_default_mode_is_inline_and_the_environment_or_a_scope_selects_pointer(
        monkeypatch):
    monkeypatch.delenv("EHSS_DEV_LAWS", raising=False)
    assert law_pointer.resolve(None) == "inline"
    with ehss.dev_laws():
        assert law_pointer.resolve(None) == "pointer"
        assert law_pointer.resolve("inline") == "inline"
    monkeypatch.setenv("EHSS_DEV_LAWS", "1")
    assert law_pointer.resolve(None) == "pointer"
    monkeypatch.setenv("EHSS_DEV_LAWS", "0")
    assert law_pointer.resolve(None) == "inline"
    with pytest.raises(ParameterError, match="link must be one of 'inline', 'pointer'"):
        simulate(_paper(controller=PIDPlugin()), link="address")


@pytest.mark.parametrize("hide", ["populate_array", "make_array", "excinfo_t", "CPUCallConv",
                                  "cgutils", "_get_arg_packer"])
def test_without_numbas_internals_the_development_mode_falls_back_to_inline(monkeypatch, hide):
    """Each private numba name the mode stands on, hidden: ``link='pointer'`` warns and runs
    the inlined mode (the same bits as asked for inline), instead of failing."""
    monkeypatch.delenv("EHSS_DEV_LAWS", raising=False)
    if hide == "_get_arg_packer":
        class Bare:  # a calling convention without the packer
            _get_return_status = None

        monkeypatch.setattr(law_pointer, "CPUCallConv", Bare)
    else:
        monkeypatch.setattr(law_pointer, hide, None)
    assert not law_pointer.available()
    with pytest.warns(RuntimeWarning, match="compiled into the loop instead"):
        assert law_pointer.resolve("pointer") == "inline"
    sc = _paper(controller=PIDPlugin(), sim=dataclasses.replace(CONT, duration=0.002))
    with pytest.warns(RuntimeWarning, match="compiled into the loop instead"):
        linked = simulate(sc, link="pointer")
    inline = simulate(sc, link="inline")
    assert linked.names == inline.names and linked.status == inline.status == "ok"
    for name in inline.names:
        assert np.array_equal(linked[name], inline[name]), name


def test_the_linked_family_is_one_loop_for_any_law_of_a_shape():
    a = law_pointer.linked_family(_paper(controller=PIDPlugin()))
    b = law_pointer.linked_family(_paper(controller=SlidingMode()))
    assert a is b and a.tag != "builtin"
    assert "law_pointer import" in a.dispatch.source and "pid_plugin" not in a.dispatch.source
    # the built-in laws run the built-in loop in either mode
    assert law_pointer.linked_family(_paper()).tag == "builtin"
    # the addresses are written for the run only: a packed scenario holds none
    _, I, _, _ = _paper(controller=PIDPlugin()).pack()
    assert I[L.I_LINK_CONTROLLER] == 0 and I[L.I_LINK_OBSERVER] == 0


def test_a_linked_loop_without_an_address_diverges_instead_of_jumping():
    sc = _paper(controller=PIDPlugin())
    fam = law_pointer.linked_family(sc)
    P, I, S, X = sc.pack()
    from ehss.simulation.kernel import workspace

    log = np.zeros((30, L.NL))
    stats = np.zeros(L.NS)
    fam.simulate_into(sc.sim.t0, X, S, P, I, log, stats, workspace())
    assert stats[L.S_STATUS] == L.ST_NONFINITE


def test_a_bad_law_is_still_refused_at_registration_in_the_development_mode(monkeypatch):
    import ehss.plugins as pl

    monkeypatch.setenv("EHSS_DEV_LAWS", "1")

    def plain(c):
        return 0.0

    with pytest.raises(ParameterError, match=r"DevNoAtLaw\.law = plain, a plain Python "
                                             r"function: decorate it with @pl\.law"):
        @pl.register_controller
        @dataclass(frozen=True)
        class DevNoAtLaw(pl.Controller):
            type_name: ClassVar[str] = "DevNoAtLaw"
            law: ClassVar = plain


def test_a_law_numba_cannot_compile_is_one_line_naming_its_file(tmp_path):
    import ehss.plugins as pl
    from ehss.errors import ConfigError

    @pl.law
    def untyped(c):
        return c.P[0] + "a string"

    @pl.register_controller
    @dataclass(frozen=True)
    class DevUntyped(pl.Controller):
        type_name: ClassVar[str] = "DevUntyped"
        law: ClassVar = untyped

    with pytest.raises(ConfigError, match=r"numba cannot compile the law at .*"
                                          r"test_law_pointer\.py:\d+"):
        simulate(_paper(controller=DevUntyped()), link="pointer")


LAW = '''
from dataclasses import dataclass
from typing import ClassVar
import ehss.plugins as pl

@pl.law
def edit_law(c):
    e = c.ref[pl.REF.yd] - c.x.x1
    c.aux[pl.TERMS.z1] = -e
    return {gain!r} * e

@pl.register_controller
@dataclass(frozen=True)
class EditLaw(pl.Controller):
    type_name: ClassVar[str] = "EditLaw"
    law: ClassVar = edit_law
'''

CONFIG = '''
reference = [{ type = "Sine", amplitude = 0.01, frequency = 1.0 }]
[controller]
law = "edit_law:EditLaw"
kb = 0.01
[sim]
duration = 0.01
dt = 1e-5
log_rate = 1000.0
'''


def test_an_edited_law_takes_effect_on_rerun_and_compiles_alone(tmp_path):
    (tmp_path / "edit.toml").write_text(CONFIG)
    env = {k: v for k, v in os.environ.items() if k != "EHSS_DEV_LAWS"}

    def run(gain):
        (tmp_path / "edit_law.py").write_text(LAW.format(gain=gain))
        for pyc in (tmp_path / "__pycache__").glob("edit_law*.pyc"):
            pyc.unlink()
        p = subprocess.run([sys.executable, "-m", "ehss", "simulate", "edit.toml", "--out",
                            "out", "--overwrite", "--no-figures", "--dev", "-v"],
                           cwd=tmp_path, env=env, capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
        return ehss.load_result(tmp_path / "out" / "result.npz"), p.stderr

    import time

    gain = 0.01 * (1.0 + (time.time_ns() % 10**6) * 1e-9)  # a law not compiled before
    first, _ = run(gain)
    second, log = run(2.0 * gain)  # one constant edited
    assert "EditLaw's laws alone" in log  # the law compiled ...
    assert "compiling the continuous-time loop" not in log  # ... and not the loop
    assert np.allclose(second["Q_L"][1:], 2.0 * first["Q_L"][1:], rtol=0.2)
    assert not np.array_equal(second["Q_L"], first["Q_L"])


def test_a_raise_inside_a_linked_law_stops_the_run_like_a_divergence():
    import ehss.plugins as pl
    from ehss.errors import DivergenceError

    @pl.law
    def raising(c):
        e = c.ref[pl.REF.yd] - c.x.x1
        if c.x.x1 > 0.005:
            raise ValueError("the position went too far")
        return 0.02 * e

    @pl.register_controller
    @dataclass(frozen=True)
    class DevRaising(pl.Controller):
        type_name: ClassVar[str] = "DevRaising"
        law: ClassVar = raising

    sc = _paper(sim=SimSettings(duration=0.2, dt=1e-5, log_rate=1000.0),
                controller=DevRaising())
    with pytest.raises(DivergenceError) as inline:
        simulate(sc, link="inline")
    site = r"too far \(at .*test_law_pointer\.py:\d+\)"
    with pytest.raises(DivergenceError, match=r"the law raised ValueError: the position went "
                                              + site) as linked:
        simulate(sc, link="pointer")
    assert str(linked.value) == str(inline.value)  # the same message, time and site
    a, b = inline.value.result, linked.value.result
    assert b.status == "diverged" and len(b) == len(a) > 10
    for name in a.names:  # the samples before the raise are the same bits
        assert np.array_equal(a[name], b[name]), name
