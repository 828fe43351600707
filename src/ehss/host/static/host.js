// The page of `ehss host` (ehss.host.app): scopes (uPlot), the target's controls, its
// parameters and fault log over one WebSocket. Nothing is commanded without a click.
"use strict";

(function () {
  const qs = new URLSearchParams(location.search);
  const token = qs.get("token");
  const $ = (id) => document.getElementById(id);

  // what the page knows; also read by the end-to-end test (window.ehssHost)
  const H = window.ehssHost = {
    role: null, state: "INIT", cause: "none", tick: null, t: null, bins: 0, epoch: 0,
    paramLog: [], faults: [], limits: { kb: 0, u_min: -10, u_max: 10 }, link: true,
    replies: [], params: null, paused: false, window: 5, lastBinTick: null, summary: null,
  };

  // ---------------------------------------------------------------- the data (min/max bins)
  const SIG = ["y_d", "x1", "y_measured", "z1", "u", "p_L", "p_L_measured", "Delta_hat1",
               "Delta_hat2", "lateness", "compute_time", "state"];
  const store = { t: [], min: {}, max: {} };
  for (const s of SIG) { store.min[s] = []; store.max[s] = []; }
  let keepSeconds = 30;

  function append(chunk) {
    const tt = chunk.bins.t;
    if (!tt.length) return;
    for (let i = 0; i < tt.length; i++) store.t.push(tt[i]);
    for (const s of SIG) {
      const a = chunk.min[s] || [], b = chunk.max[s] || [];
      for (let i = 0; i < tt.length; i++) { store.min[s].push(a[i] ?? null);
                                            store.max[s].push(b[i] ?? null); }
    }
    H.lastBinTick = chunk.bins.tick[chunk.bins.tick.length - 1];
    const tEnd = store.t[store.t.length - 1];
    let cut = 0;
    while (cut < store.t.length && store.t[cut] < tEnd - keepSeconds) cut++;
    if (cut > 0) {
      store.t.splice(0, cut);
      for (const s of SIG) { store.min[s].splice(0, cut); store.max[s].splice(0, cut); }
    }
    H.bins += tt.length;
    dirty = true;
  }

  // ---------------------------------------------------------------- the scopes
  const C = { yd: "#888", x1: "#1f77b4", ym: "#17becf", z1: "#d62728", band: "#ff7f0e",
              u: "#2ca02c", p: "#9467bd", d1: "#8c564b", d2: "#e377c2", late: "#7f7f7f",
              comp: "#bcbd22" };
  // each scope: title, series [label, signal | const fn, scale factor, color, min/max pair]
  const SCOPES = [
    { id: "pos", title: "position: y_d and x1", unit: "mm", y: [
      ["y_d", "y_d", 1e3, C.yd, true], ["x1", "x1", 1e3, C.x1, true]] },
    { id: "z1", title: "z1 = y - y_d against +-k_b", unit: "um", y: [
      ["z1", "z1", 1e6, C.z1, true],
      ["+k_b", () => H.limits.kb, 1e6, C.band, false],
      ["-k_b", () => -H.limits.kb, 1e6, C.band, false]] },
    { id: "u", title: "valve command u against the output limit", unit: "V", y: [
      ["u", "u", 1, C.u, true],
      ["u_max", () => H.limits.u_max, 1, C.band, false],
      ["u_min", () => H.limits.u_min, 1, C.band, false]] },
    { id: "p", title: "load pressure p_L", unit: "MPa", y: [
      ["p_L", "p_L", 1e-6, C.p, true], ["p_L measured", "p_L_measured", 1e-6, C.ym, true]] },
    { id: "d", title: "ESMO estimates: Delta_hat_1 (left), Delta_hat_2 (right)", unit: "m/s^2",
      unit2: "GPa/s", y: [
      ["Delta_hat1", "Delta_hat1", 1, C.d1, true],
      ["Delta_hat2", "Delta_hat2", 1e-9, C.d2, true, "r"]] },
    { id: "tm", title: "tick lateness and compute time", unit: "us", y: [
      ["lateness", "lateness", 1e6, C.late, true],
      ["compute", "compute_time", 1e6, C.comp, true]] },
  ];
  const plots = [];

  function makePlot(sc) {
    const div = document.createElement("div");
    div.className = "scope";
    div.id = "scope-" + sc.id;
    $("scopes").appendChild(div);
    const series = [{ label: "t [s]", value: (u, v) => v == null ? "-" : v.toFixed(3) }];
    const bands = [];
    const cols = [];
    const scales = { x: { time: false } };
    const axes = [{ size: 30 }, { scale: "l", label: sc.unit, size: 60 }];
    for (const [label, src, f, color, pair, side] of sc.y) {
      const scale = side === "r" ? "r" : "l";
      if (side === "r" && !scales.r) {
        scales.r = { auto: true };
        axes.push({ scale: "r", side: 1, label: sc.unit2, size: 60, grid: { show: false } });
      }
      if (pair) {
        series.push({ label: label + " max", stroke: color, width: 1, scale,
                      value: (u, v) => v == null ? "-" : v.toPrecision(4) });
        series.push({ label: label + " min", stroke: color, width: 1, scale,
                      value: (u, v) => v == null ? "-" : v.toPrecision(4) });
        bands.push({ series: [series.length - 2, series.length - 1], fill: color + "40" });
        cols.push([src, f, "max"], [src, f, "min"]);
      } else {
        series.push({ label, stroke: color, width: 1, dash: [6, 4], scale,
                      value: (u, v) => v == null ? "-" : v.toPrecision(4) });
        cols.push([src, f, "const"]);
      }
    }
    scales.l = { auto: true };
    const width = Math.max(400, $("scopes").clientWidth - 10);
    const opts = { title: sc.title, width, height: 150, series, bands, scales, axes,
                   cursor: { drag: { x: true, y: false }, sync: { key: "ehss" } },
                   legend: { live: true } };
    const data = [[]].concat(cols.map(() => []));
    const u = new uPlot(opts, data, div);
    plots.push({ sc, u, cols });
  }

  let dirty = false;
  function redraw() {
    if (H.paused || !dirty || !store.t.length) return;
    dirty = false;
    const tEnd = store.t[store.t.length - 1];
    let i0 = 0;
    while (i0 < store.t.length && store.t[i0] < tEnd - H.window) i0++;
    const xs = store.t.slice(i0);
    for (const p of plots) {
      const data = [xs];
      for (const [src, f, kind] of p.cols) {
        if (kind === "const") {
          const v = src() * f;
          data.push(xs.map(() => v));
        } else {
          const a = store[kind][src];
          const out = new Array(xs.length);
          for (let i = 0; i < xs.length; i++) {
            const v = a[i0 + i];
            out[i] = v == null ? null : v * f;
          }
          data.push(out);
        }
      }
      p.u.setData(data);
    }
  }
  setInterval(redraw, 40); // <= 25 frames/s, only when new bins came

  // ---------------------------------------------------------------- the link to the server
  let ws = null, nextId = 1;
  const pending = {};

  function connect() {
    const url = (location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws" +
      (token ? "?token=" + encodeURIComponent(token) : "");
    ws = new WebSocket(url);
    ws.onmessage = (ev) => onMessage(JSON.parse(ev.data));
    ws.onclose = (ev) => {
      H.link = false;
      setLink(false, "connection to the host application closed" +
              (ev.reason ? ": " + ev.reason : "") + " (reload the page to reconnect)");
      setButtons();
    };
  }

  function send(cmd, extra) {
    const msg = Object.assign({ id: nextId++, cmd }, extra || {});
    if (token) msg.token = token;
    pending[msg.id] = msg;
    ws.send(JSON.stringify(msg));
    return msg.id;
  }

  function onMessage(m) {
    if (m.type === "hello") {
      H.role = m.role;
      keepSeconds = m.history_s || 30;
      $("role").textContent = m.role === "control" ? "this page has control"
        : "read-only: another page has control";
      $("role").className = "role " + m.role;
      $("bininfo").textContent = "bins of " + m.bin + " ticks (min/max), " + m.rate +
        " polls/s";
      if (m.params) showParams(m.params);
      for (const c of m.history || []) append(c);
      if (m.last) showStatus(m.last);
      setButtons();
    } else if (m.type === "scope") {
      append(m);
      showStatus(m);
    } else if (m.type === "reply") {
      H.replies.push(m);
      if (H.replies.length > 50) H.replies.shift();
      delete pending[m.id];
      if (m.params && m.params.params) showParams(m.params);
      if (m.cmd === "summary" && m.ok) showSummary(m);
      say(m.ok ? (m.cmd + ": " + (m.queued !== undefined ? "queued " +
                  JSON.stringify(m.queued) : "ok")) : (m.cmd || "message") + " refused: " +
                  m.error, !m.ok);
    } else if (m.type === "link") {
      H.link = m.ok;
      setLink(m.ok, m.ok ? "" : m.error);
    }
  }

  function say(text, bad) {
    const el = $("message");
    el.textContent = text;
    el.className = "message" + (bad ? " bad" : "");
  }

  function setLink(ok, text) {
    $("link").textContent = ok ? "" : "target link: " + text;
    $("link").className = "link" + (ok ? "" : " bad");
  }

  // ---------------------------------------------------------------- state, faults, params
  // write to the DOM only what changed (each write is a repaint in a software renderer)
  function setText(id, text) {
    const el = $(id);
    if (el.textContent !== String(text)) el.textContent = text;
  }
  function setClass(id, cls) {
    const el = $(id);
    if (el.className !== cls) el.className = cls;
  }
  function setDisabled(id, off) {
    const el = $(id);
    if (el.disabled !== off) el.disabled = off;
  }

  function showStatus(m) {
    H.state = m.state; H.cause = m.cause; H.limits = m.limits || H.limits;
    if (m.tick != null) H.tick = m.tick;
    if (m.t != null) H.t = m.t;
    setText("state", m.state);
    setClass("state", "state s-" + m.state);
    setText("cause", m.state === "FAULT" ? "latched: " + m.cause + " at tick " +
            m.fault_tick : "");
    setText("tick", H.tick == null ? "-" : H.tick);
    setText("time", H.t == null ? "-" : H.t.toFixed(3));
    if ((m.faults || []).length !== H.faults.length) showFaults(m.faults || []);
    if (m.epoch !== H.epoch || (m.param_log || []).length !== H.paramLog.length) {
      H.epoch = m.epoch;
      H.paramLog = m.param_log || [];
      showChanges();
      if (H.params && H.params.epoch !== m.epoch) send("params");
    }
    setButtons();
  }

  function showFaults(faults) {
    H.faults = faults;
    const tb = $("faults").querySelector("tbody");
    tb.textContent = "";
    for (const f of faults) {
      const tr = document.createElement("tr");
      for (const v of [f.tick, f.time_s.toFixed(3), f.cause, JSON.stringify(f.values)]) {
        const td = document.createElement("td");
        td.textContent = v;
        tr.appendChild(td);
      }
      tb.appendChild(tr);
    }
  }

  function showChanges() {
    $("epoch").textContent = "epoch " + H.epoch;
    const el = $("changes");
    el.textContent = "";
    for (const c of H.paramLog.slice(-5).reverse()) {
      const d = document.createElement("div");
      d.className = "change";
      d.textContent = "epoch " + c.epoch + " from tick " + c.tick + ": " +
        Object.entries(c.changes).map(([k, v]) => k + " = " + v).join(", ");
      el.appendChild(d);
    }
  }

  function showParams(p) {
    H.params = p;
    const tb = $("params").querySelector("tbody");
    tb.textContent = "";
    for (const r of p.params) {
      const tr = document.createElement("tr");
      tr.id = "param-" + r.name.replace(".", "-");
      const cells = [r.name, String(r.value), r.unit, r.tunable ? r.range : "read-only"];
      for (const v of cells) {
        const td = document.createElement("td");
        td.textContent = v;
        tr.appendChild(td);
      }
      tr.children[0].title = r.doc || "";
      const td = document.createElement("td");
      if (r.tunable) {
        const inp = document.createElement("input");
        inp.type = "number"; inp.step = "any"; inp.id = "in-" + r.name.replace(".", "-");
        inp.value = r.value;
        const b = document.createElement("button");
        b.textContent = "Set"; b.id = "set-" + r.name.replace(".", "-");
        b.className = "set";
        b.onclick = () => {
          const v = Number(inp.value);
          if (inp.value.trim() === "" || !Number.isFinite(v)) {
            say(r.name + ": a finite number", true); return;
          }
          send("set", { params: { [r.name]: v } });
        };
        td.appendChild(inp); td.appendChild(b);
      } else {
        td.textContent = r.reason;
        td.className = "muted";
      }
      tr.appendChild(td);
      tb.appendChild(tr);
    }
    setButtons();
  }

  function showSummary(m) {
    H.summary = m;
    const el = $("summary");
    el.textContent = "";
    const head = document.createElement("div");
    head.textContent = "log folder: " + m.folder + " (" + m.rows + " ticks, " + m.status + ")";
    el.appendChild(head);
    const tbl = document.createElement("table");
    for (const [k, v] of Object.entries(m.metrics)) {
      const tr = document.createElement("tr");
      const a = document.createElement("td"), b = document.createElement("td");
      a.textContent = k;
      b.textContent = typeof v === "number" ? v.toPrecision(5) : String(v);
      tr.appendChild(a); tr.appendChild(b); tbl.appendChild(tr);
    }
    el.appendChild(tbl);
  }

  function setButtons() {
    const ctl = H.role === "control" && H.link && ws && ws.readyState === 1;
    const s = H.state;
    setDisabled("btn-arm", !(ctl && s === "INIT"));  // (a stop ends the target's run)
    setDisabled("btn-start", !(ctl && s === "ARMED"));
    setDisabled("btn-stop", !(ctl && (s === "RUN" || s === "ARMED" || s === "INIT")));
    setDisabled("btn-reset", !(ctl && s === "FAULT"));
    for (const b of document.querySelectorAll("button.set")) {
      if (b.disabled !== !ctl) b.disabled = !ctl;
    }
  }

  // ---------------------------------------------------------------- the buttons
  $("btn-arm").onclick = () => send("arm");
  $("btn-start").onclick = () => send("start");
  $("btn-stop").onclick = () => send("stop");
  $("btn-reset").onclick = () => {
    if (H.state === "FAULT") {
      $("confirm-text").textContent = "The loop latched FAULT (" + H.cause + "). Reset " +
        "re-arms it (ARMED, 0 V) with the law restarted from its initial values; find the " +
        "cause first.";
      $("confirm").hidden = false;
    } else {
      send("reset");
    }
  };
  $("btn-confirm-reset").onclick = () => { $("confirm").hidden = true;
                                           send("reset", { confirm: true }); };
  $("btn-cancel-reset").onclick = () => { $("confirm").hidden = true; };
  $("btn-pause").onclick = () => {
    H.paused = !H.paused;
    $("btn-pause").textContent = H.paused ? "Resume" : "Pause";
    dirty = true;
  };
  $("btn-summary").onclick = () => send("summary");
  for (const b of document.querySelectorAll("button.win")) {
    b.onclick = () => {
      H.window = Number(b.dataset.win);
      for (const o of document.querySelectorAll("button.win")) o.classList.remove("active");
      b.classList.add("active");
      dirty = true;
      redraw();
    };
  }
  window.addEventListener("resize", () => {
    const w = Math.max(400, $("scopes").clientWidth - 10);
    for (const p of plots) p.u.setSize({ width: w, height: 150 });
  });

  for (const sc of SCOPES) makePlot(sc);
  setButtons();
  connect();
})();
