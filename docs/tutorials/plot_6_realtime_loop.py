"""
The real-time loop against the simulated bench
==============================================

The paper's controller ran on an xPC Target at 1 ms. ehss's target runs the scenario's own
compiled sampled controller (the very function the simulator calls at each sample) at T_s
against a bench backend, under a safety layer in which any fault latches and writes 0 V (valve
centred) in the same tick. This tutorial commissions the loop against the simulated bench in
this process (the ``mock`` backend: the same datagrams as the UDP link to ``ehss bench
serve``), injects faults, and drives the target through its host link. States, faults and
datagrams are described in :doc:`/explanations/realtime`.

Nothing here has driven real hardware: the Comedi backend for the PCI-1716 and ACL-6126 boards
is tested only against a fake comedilib.
"""

# %%
# Commissioning step 1: the loop computes what the simulator computes
# --------------------------------------------------------------------
# A sampled scenario on the valve-driven plant with the bench's signal chain (the BC with its
# experimental gains, fed the measurements). :class:`ehss.realtime.runtime.Target` with
# ``paced=False`` runs as fast as it can; against the simulated bench it reproduces
# :func:`ehss.simulate` of the same scenario sample for sample.
import threading
import time

import matplotlib.pyplot as plt
import numpy as np

import ehss
from ehss.realtime.bench import BenchCore, Injection
from ehss.realtime.host import HostLink, request
from ehss.realtime.links import MockBackend
from ehss.realtime.runtime import RtSettings, Target
from ehss.realtime.safety import STATE_NAMES

scenario = ehss.Scenario(
    controller=ehss.BC.paper_experiment(feed="measured"), plant=ehss.Plant(input="valve"),
    sim=ehss.SimSettings(duration=0.5, dt=1e-4, mode="sampled", Ts=1e-3), seed=3,
    bench=ehss.plant.Bench())


def target(injections=(), **rt):
    """A target for ``scenario`` against the in-process bench, ``rt`` the ``[rt]`` fields."""
    settings = RtSettings.from_table(rt, scenario)
    return Target(scenario, settings, MockBackend(BenchCore(scenario, injections)))


sim = ehss.simulate(scenario)
rt = target(paced=False).run()
n = min(len(sim), len(rt))
print(f"{len(rt)} ticks, status {rt.status}; largest |u| difference to simulate: "
      f"{np.max(np.abs(rt['u'][:n] - sim['u'][:n])):.1e} V")

# %%
# Commissioning step 2: this machine's timing
# -------------------------------------------
# Paced at 1 kHz on absolute deadlines. ``ehss rt check CONFIG.toml --duration 10`` does this
# from a file and prints the same figures; a shared machine without a real-time kernel will
# show overruns (they are counted, and persistent ones trip FAULT ``overrun``; the limits are
# raised here so that the tutorial runs anywhere).
paced = target(overrun_limit=1e9, link_error_limit=1e9)
res = paced.run(duration=0.3)
st = paced.stats
print(f"paced: {st['ticks']} ticks, compute p50 {1e6 * st['compute_p50_s']:.0f} us, "
      f"p99 {1e6 * st['compute_p99_s']:.0f} us, lateness p99 "
      f"{1e6 * st['lateness_p99_s']:.0f} us, overruns {st['overruns']}")

# %%
# Faults latch and write 0 V
# --------------------------
# The bench injects a wire break on the displacement transmitter (its loop current drops to
# 0 mA, below the 3.6 mA threshold) from tick 150. The safety layer trips FAULT in that tick,
# records the cause and values, and commands 0 V; only an explicit reset leaves FAULT.
faulty = target(injections=(Injection("wire_break", 150, 0),), paced=False)
res = faulty.run()
f = faulty.safety.faults[0]
print(f"status {res.status}: {res.message}")
print(f"fault {f['cause']!r} at tick {f['tick']}; command after it: "
      f"{np.abs(res['u_cmd'][f['tick']:]).max():.1f} V")

fig, axes = plt.subplots(2, 1, figsize=(7, 4), sharex=True)
axes[0].plot(res["tick"], res["u_cmd"])
axes[0].axvline(f["tick"], color="r", ls="--", lw=1)
axes[0].set_ylabel("u_cmd [V]")
axes[1].step(res["tick"], res["state"], where="post")
axes[1].set_yticks(range(5), STATE_NAMES)
axes[1].set_xlabel("tick")
fig.tight_layout()

# %%
# The host link
# -------------
# ``ehss rt run CONFIG.toml --host-link 47011`` opens a TCP control port on the loopback: one
# JSON object per line (``arm``, ``start``, ``stop``, ``reset``, ``quit``, ``status``,
# ``set``, ``telemetry``). A gain change is validated like a config, refused when it would
# alter the law's structure, and applied at the next tick boundary. Once a host has spoken,
# its silence trips FAULT ``heartbeat``. Here the target waits in ARMED for the host's start.
tg = target(overrun_limit=1e9, link_error_limit=1e9, heartbeat_timeout=5.0)
link = HostLink(tg, port=0).start()  # port 0: any free port
out = {}
th = threading.Thread(target=lambda: out.setdefault("res", tg.run(
    ticks=1500, start=False, stop_on_fault=False)), daemon=True)
th.start()
try:
    while tg.ring is None or tg.ring.count < 20:
        time.sleep(0.01)
    print("status:", request(link.port, "status")["state"])
    print("start:", request(link.port, "start"))
    while request(link.port, "telemetry")["state"] != "RUN":
        time.sleep(0.01)
    print("refused:", request(link.port, "set", params={"controller.feed": "true"})["error"])
    k1 = tg.scenario.controller.k1
    print("set k1:", request(link.port, "set", params={"controller.k1": 1.5 * k1})["ok"])
    while tg.epoch < 1:
        time.sleep(0.01)
    tel = request(link.port, "telemetry")
    print(f"telemetry: state {tel['state']}, tick {tel['tick']}, z1 {tel['z1']:.2e} m")
    request(link.port, "stop")
    th.join(10.0)
finally:
    link.close()
res = out["res"]
print(f"k1 changed at tick {tg.param_log[0]['tick']} (the log's param_epoch goes 0 -> 1 "
      f"there: {int(res['param_epoch'][tg.param_log[0]['tick']])}); the target ends "
      f"{STATE_NAMES[tg.safety.state]}")

# %%
# ``ehss host --link-port 47011`` serves the same control in a browser, with live scopes;
# ``ehss.realtime.runtime.load_rt_log(DIR)`` reads a run's log back as a Result with the
# simulator's signal names, scored with the paper's metrics.
