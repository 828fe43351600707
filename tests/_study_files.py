"""The study files the study tests share (tests/test_study.py, test_reliability_study.py,
test_reliability_loaders.py, test_cli_grammar.py): a two-controller comparison scenario, the
``[study]`` block and a varied parameter, as TOML text. Each test file picks its sizes; the
text is the same wherever the values are."""

from __future__ import annotations


def comparison(duration: float = 0.02, delta1: bool = True) -> str:
    """The comparison scenario of the study tests: OCNCS against BC on the paper's reference,
    ``duration`` [s] at dt = 20 us, logged at 1 kHz, with Delta_1 = 2 sin(2 pi t) when
    ``delta1``."""
    unc = ("[uncertainty]\n"
           'delta1 = [{ type = "Sine", amplitude = 2.0, frequency = 1.0 }]\n') if delta1 else ""
    return f"""
reference = [{{ type = "Sine", amplitude = 0.01, frequency = 1.0 }}]
[sim]
duration = {duration}
dt = 2e-5
log_rate = 1000.0
{unc}[[controllers]]
label = "OCNCS"
controller = {{ type = "OCNCS", k1 = 200.0, k2 = 2000.0, k3 = 200.0, kb = 0.001 }}
[[controllers]]
label = "BC"
controller = {{ type = "BC", k1 = 319.0, k2 = 300.0, k3 = 300.0, kb = 0.001 }}
"""


def study_head(*, kind="montecarlo", scenario="scenario.toml", n=6, seed=7, chunk_draws=2,
               worst=1) -> str:
    """The ``[study]`` table without parameters (each value as written into the file: a
    ``{placeholder}`` stays one for ``str.format``)."""
    return f"""
[study]
kind = "{kind}"
scenario = "{scenario}"
n = {n}
seed = {seed}
chunk_draws = {chunk_draws}
worst = {worst}
"""


def beta_e(low=0.8, high=1.2, *, name="beta_e", dist: str | None = "uniform") -> str:
    """A ``[[study.parameters]]`` table varying the bulk modulus mismatch
    ``plant.mismatch.beta_e`` from ``low`` to ``high`` (``dist=None``: the default
    distribution, left unwritten)."""
    d = f'dist = "{dist}"\n' if dist is not None else ""
    return f"""[[study.parameters]]
path = "plant.mismatch.beta_e"
name = "{name}"
{d}low = {low}
high = {high}
"""
