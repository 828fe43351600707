"""A plug-in controller far past the component caps of issue 9 (12 parameters, 8 states,
7 terms): 30 gains, 11 states and 10 terms, the size of a fourth-order adaptive backstepping
law. A PI law with a feed-forward, plus ten first-order filters of the error, each weighted
into the command and logged as a term (tests/test_plugin_capacity.py)."""

import dataclasses

import ehss.plugins as pl

NF, NW = 8, 10  # feed-forward shares, error filters
GAINS = pl.controller_params("BigPlugin", [
    pl.Slot("kp", "m^2/s", "proportional gain", default=0.0188, check="nonnegative"),
    pl.Slot("ki", "m^2/s^2", "integral gain", default=1.0, check="nonnegative"),
    *[pl.Slot(f"f{j}", "-", f"share {j} of the velocity feed-forward", default=1.0 / NF)
      for j in range(NF)],
    *[pl.Slot(f"w{j}", "1/s", f"bandwidth of error filter {j}", default=500.0 + 100.0 * j,
              check="positive") for j in range(NW)],
    *[pl.Slot(f"c{j}", "m^2/s", f"weight of error filter {j}", default=2e-4 * (j % 3 - 1))
      for j in range(NW)],
])
STATES = pl.controller_states("BigPlugin", [
    pl.Slot("integral", "m s", "integral of e"),
    *[pl.Slot(f"e{j}", "m", f"error filtered at w{j}") for j in range(NW)],
])
TERMS = pl.controller_terms("BigPlugin", [
    pl.Slot(f"t{j}", "m", f"filtered error {j} less the error") for j in range(NW)])

G, S, A, D, R, T = GAINS.at, STATES.at, TERMS.at, pl.DESIGN, pl.REF, pl.TERMS
F0, W0, C0, E0, T0 = G.f0, G.w0, G.c0, S.e0, A.t0  # first offsets (the blocks are consecutive)


@pl.law
def big_law(c):
    P, sv, aux, X, dX = c.P, c.ref, c.aux, c.X, c.dX
    e = sv[R.yd] - c.x.x1
    dX[S.integral] = e
    q = P[G.kp] * e + P[G.ki] * X[S.integral]
    for j in range(NW):
        ej = X[E0 + j]
        dX[E0 + j] = P[W0 + j] * (e - ej)
        q += P[C0 + j] * (ej - e)
    ff = 0.0
    for j in range(NF):
        ff += P[F0 + j]
    q += ff * P[D.m_th3] / P[D.m_th5] * sv[R.dyd]
    for j in range(NW):
        aux[T0 + j] = X[E0 + j] - e
    aux[T.z1] = -e
    aux[T.z2] = c.x.x2 - sv[R.dyd]
    for k in (T.z3, T.alpha1, T.alpha2, T.dalpha1, T.dalpha2, T.barrier):
        aux[k] = 0.0
    aux[T.Q_cmd] = q
    return q


BigPlugin = pl.register_controller(dataclasses.make_dataclass(
    "BigPlugin", [(n, float, GAINS.field(n)) for n in GAINS.names], bases=(pl.Controller,),
    frozen=True,
    namespace={"__module__": __name__, "type_name": "BigPlugin", "params": GAINS,
               "states": STATES, "terms": TERMS, "law": big_law}))
