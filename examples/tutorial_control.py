"""
The paper's loops in python-control
===================================

Tutorial: the paper's loops in python-control (ehss.interop.control, issue 29).

Run ``python examples/tutorial_control.py [OUT_DIR]`` (headless; figures go to OUT_DIR, or a
temporary folder). It walks through:

1. the ESMO and a controller as ``control.NonlinearIOSystem`` s over the compiled laws the
   simulator runs, and what one call costs;
2. ``closed_loop(scenario)``: plant, observer and controller wired by ``control.interconnect``,
   simulated by ``control.input_output_response`` next to ``ehss.simulate``;
3. ``linearize_loop``: poles and damping of the four paper loops (BC, OCNCS, ESMO-OCNCS,
   ESMO-RABC) at the paper's operating point, the loop transfer at the plant input and its
   gain, phase and delay margins (the table a reviewer asks for);
4. the ESMO's error dynamics against the linear part of (29);
5. the OCNCS against the BC, and how the OCNCS's loop changes with k_b (the barrier's slope
   1/k_b^2 sets its poles);
6. a small reference step: the linearised loop against the nonlinear one.

The paper's operating point: Table 1's parameters, the simulation gains of Sect. 4 i-iv,
k_b = 1 mm, the plant at rest at the centre of the reference (y_d = 0, the start of
0.01 sin(2 pi t)), no disturbance, the observer's estimates exact (an equilibrium); and the
frozen point of the paper's trajectory at t = 0.25 s (the crest of y_d, where Delta_1 = 2 m/s^2
and Delta_2 = 2e9 Pa/s peak).
"""

from __future__ import annotations

import math
import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np

import ehss
from ehss.interop import control as ic

try:
    import control as ct
except ImportError:  # pragma: no cover
    sys.exit("this tutorial needs python-control: pip install ehss[control]")

NAMES = ("BC", "OCNCS", "ESMO-OCNCS", "ESMO-RABC")


def _fmt_pole(p) -> str:
    if abs(p.p.imag) > 0:
        return f"{p.p.real:.4g}±{p.p.imag:.4g}j (ζ={p.zeta:.3g})"
    return f"{p.p.real:.4g}"


def margins_table(point_t=None) -> list[dict]:
    """Poles and loop margins of the four paper loops (t=None: the equilibrium)."""
    rows = []
    for name in NAMES:
        sc = ehss.paper_setup(name)
        pt = ic.loop_operating_point(sc, point_t)
        lin = ic.linearize_loop(sc, point=pt)
        m = ic.loop_margins(ic.loop_transfer(sc, point=pt))
        rows.append({"name": name, "poles": ic.poles_and_damping(lin), "margins": m,
                     "bw": ic.bandwidth(lin)})
    return rows


def print_table(rows, title) -> None:
    print(f"\n{title}")
    print(f"{'loop':<11} {'GM [-]':>10} {'w_pc [rad/s]':>13} {'PM [deg]':>9} "
          f"{'w_gc [rad/s]':>13} {'DM [s]':>10} {'SM [-]':>8} {'BW [rad/s]':>10}  "
          "poles [1/s] (slowest first)")
    for r in rows:
        m = r["margins"]
        gm = "inf" if math.isinf(m.gm) else f"{m.gm:.4g}"
        wpc = "-" if math.isinf(m.w_pc) else f"{m.w_pc:.4g}"
        poles = ", ".join(_fmt_pole(p) for p in r["poles"])
        print(f"{r['name']:<11} {gm:>10} {wpc:>13} {m.pm:>9.3f} {m.w_gc:>13.5g} "
              f"{m.dm:>10.3g} {m.sm:>8.3g} {r['bw']:>10.4g}  {poles}")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path(tempfile.mkdtemp(prefix="ehss_tutorial_control_"))
    out.mkdir(parents=True, exist_ok=True)

    # 1. the observer and the controller as I/O systems ------------------------------------
    sc = ehss.paper_setup("ESMO-OCNCS")
    esmo = ic.observer_iosystem(sc)
    ocncs = ic.controller_iosystem(sc)
    print("observer:", esmo.name, "inputs", esmo.input_labels, "states", esmo.state_labels)
    print("          params", esmo.params)
    print("controller:", ocncs.name, "inputs", ocncs.input_labels)
    print("          outputs", ocncs.output_labels, "params", ocncs.params)
    u = np.array([0.0102, 0.05, 1e6, 0.1, 1e8, 3.0, 0.01, 0.06, 0.0, 0.0])
    n = 2000
    per_call = timeit.timeit(lambda: ocncs.output(0.0, [], u), number=n) / n
    print(f"one controller output call (python-control's output(), the compiled (31) "
          f"inside): {per_call * 1e6:.1f} us")

    # 2. the closed loop, against ehss.simulate -------------------------------------------
    short = ehss.SimSettings(duration=0.005, dt=1e-5, log_rate=2e4, method="radau", rtol=1e-9)
    run = ehss.simulate(ehss.paper_setup("ESMO-OCNCS", sim=short))
    loop = ic.closed_loop(ehss.paper_setup("ESMO-OCNCS", sim=short), outputs=["x1", "Q_L"])
    print("\nclosed loop:", loop.name, "inputs", loop.input_labels)
    print("             states", loop.state_labels)
    T = np.asarray(run["t"])
    U = ic.exogenous_inputs(sc, T, loop)
    scale = np.array([1e-2, 1e-1, 1e6, 1e-2, 1e-1, 1e6, 1.0, 1e9])
    resp = ct.input_output_response(loop, T, U, ic.loop_state(sc), solve_ivp_method="Radau",
                                    solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-9 * scale})
    x1 = np.asarray(run["x1"])
    err = np.max(np.abs(resp.outputs[0] - x1)) / np.max(np.abs(x1 - x1[0]))
    print(f"input_output_response vs ehss.simulate (Radau, 5 ms): max |dx1| = {err:.2e} of "
          "the peak motion")

    # 3. poles and margins of the four paper loops ------------------------------------------
    eq = margins_table(None)
    print_table(eq, "The four paper loops at the equilibrium (y_d = 0, at rest, no "
                    "disturbance); margins of the loop broken at the plant input Q_L (GM < 1: "
                    "a gain-reduction margin); BW: -3 dB of y_d -> x1")
    tr = margins_table(0.25)
    print_table(tr, "... at the frozen point of the paper's trajectory, t = 0.25 s")

    # 4. the ESMO's error dynamics against (29) ---------------------------------------------
    from ehss.plant.parameters import HydraulicParameters

    for preset in ("paper_simulation", "paper_rabc"):
        obs = getattr(ehss.ESMO, preset)()
        s2 = ehss.paper_setup("ESMO-OCNCS").replace(observer=obs)
        got = np.sort_complex(ic.observer_error_dynamics(s2).poles())
        ref = np.sort_complex(np.roots(ic.esmo_characteristic_polynomial(
            obs, HydraulicParameters.table1())))
        rel = np.max(np.abs(got - ref) / np.abs(ref))
        print(f"\nESMO.{preset}(): error-dynamics eigenvalues {np.array2string(got, precision=4)}"
              f"\n  against the linear part of (29): max relative difference {rel:.1e}")

    # 5. OCNCS against BC, and k_b ---------------------------------------------------------
    L_bc = ic.loop_transfer(ehss.paper_setup("BC"))
    L_oc = ic.loop_transfer(ehss.paper_setup("OCNCS"))
    ic.bode(L_bc, out / "bode_bc.png", omega=np.logspace(0, 6, 400), display_margins=True,
            title="BC: loop transfer at the plant input")
    ic.bode(L_oc, out / "bode_ocncs.png", omega=np.logspace(0, 6, 400), display_margins=True,
            title="OCNCS: loop transfer at the plant input")
    print("\nOCNCS against k_b (the linearised barrier: alpha_2 gets -z1/(theta_1 k_b^2), "
          "alpha_1 -k1 k_b^2 z1; poles near the roots of s^2 + k2 s + 1/k_b^2 and -k3)")
    print(f"{'k_b [mm]':>8} {'poles [1/s]':<52} {'PM [deg]':>9} {'w_gc [rad/s]':>13} "
          f"{'DM [ms]':>8}")
    for kb in (0.5e-3, 1e-3, 2e-3, 5e-3):
        s3 = ehss.paper_setup("OCNCS", kb=kb)
        lin = ic.linearize_loop(s3)
        m = ic.loop_margins(ic.loop_transfer(s3))
        poles = ", ".join(_fmt_pole(p) for p in ic.poles_and_damping(lin))
        print(f"{kb * 1e3:>8.1f} {poles:<52} {m.pm:>9.3f} {m.w_gc:>13.5g} {m.dm * 1e3:>8.3f}")

    # 6. a small step: linear against nonlinear ----------------------------------------------
    s4 = ehss.paper_setup("OCNCS")
    pt = ic.loop_operating_point(s4)
    lin = ic.linearize_loop(s4, outputs=["x1"], point=pt)
    nl = ic.closed_loop(s4, outputs=["x1"])
    T = np.linspace(0.0, 0.04, 801)
    a = 0.1 * s4.controller.kb
    Un = np.tile(pt.u[:, None], (1, T.size))
    Un[0] += a
    rn = ct.input_output_response(nl, T, Un, pt.x,
                                  solve_ivp_kwargs={"rtol": 1e-11,
                                                    "atol": [1e-15, 1e-13, 1e-5]})
    dU = np.zeros((lin.ninputs, T.size))
    dU[0] = a
    rl = ct.forced_response(lin, T, dU)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.plot(T * 1e3, (rn.outputs[0] - pt.x[0]) * 1e6, label="nonlinear loop")
    ax.plot(T * 1e3, rl.outputs[0] * 1e6, "--", label="linearised loop")
    ax.set_xlabel("t [ms]")
    ax.set_ylabel("x1 - x1(0) [um]")
    ax.set_title(f"OCNCS: step of y_d by {a * 1e6:.0f} um = k_b/10")
    ax.legend()
    fig.savefig(out / "step_ocncs.png", dpi=120)
    dev = np.max(np.abs(rn.outputs[0] - pt.x[0] - rl.outputs[0])) / a
    print(f"\nstep of k_b/10: linear vs nonlinear x1 differ by {dev:.2e} of the step")
    print(f"\nfigures in {out}")
    return 0


if __name__ == "__main__":
    code = main()
    if code:  # a clean end returns (the docs gallery runs this file as __main__)
        raise SystemExit(code)
