// One trial: time series, detected windows (drag them on the plot or type rows), fits and fitted curves.
import { api } from "../api.js";
import { h, field, table, errorBox, toast, plot, plotDiv, fmt, COLORS, csv, download } from "../ui.js";

export const title = "Trial";

const SIGNALS = [["lean_rate", "lean rate (rad/s)"], ["hand_torque", "hand torque (N m)"], ["fork_angle", "fork angle (rad)"], ["y_acceleration", "lateral acceleration (m/s²)"]];

export async function render(root, query) {
  const id = Number(query.id);
  const trial = await api(`/trials/${id}`);
  const status = h("div", { "aria-live": "polite" });
  const ts = plotDiv("trial-series", "Time series of the trial with the analysis windows shaded", true);
  const winBox = h("div", { id: "trial-windows" });
  const fitBox = h("div", { id: "trial-fits" });
  const reviewBox = h("div", {});
  root.append(h("h1", {}, `Trial ${id}: ${trial.filename}`),
    h("p", {}, `${trial.kind || "?"} · controller ${({ sil: "off", mm: "on" })[trial.controller] || "?"} · ${fmt(trial.speed_mps)} m/s`,
      trial.frequency_hz ? ` · ${fmt(trial.frequency_hz)} Hz` : "", " · ", h("a", { href: `#/review?trial=${id}`, id: "open-review" }, "open the review plots"), " · ",
      h("a", { href: `/api/trials/${id}/content`, download: trial.filename }, "download the file")),
    status, h("div", { class: "panel" }, ts),
    h("div", { class: "grid2" }, h("div", { class: "panel" }, h("h2", {}, "Windows"), h("div", { class: "scroll" }, winBox)), h("div", { class: "panel" }, h("h2", {}, "Fits"), fitBox)),
    h("div", { class: "panel" }, h("h2", {}, "Review"), reviewBox));

  let data = null;
  let windows = null; // [[start, stop], ...] rows, null = automatic

  async function load() {
    status.replaceChildren(h("span", { class: "muted" }, "analysing…"));
    const qs = windows ? `?windows=${windows.map(([a, b]) => `${a}:${b}`).join(",")}` : "";
    try {
      data = await api(`/plots/trials/${id}/series${qs}`);
    } catch (err) { status.replaceChildren(errorBox(err)); return; }
    status.replaceChildren();
    await draw();
    root.dataset.ready = "trial";
    root.dataset.windows = JSON.stringify(data.windows.map((w) => [w.start, w.stop]));
  }

  async function draw() {
    const sig = SIGNALS.filter(([n]) => n in data.series);
    const traces = sig.map(([n, label], i) => ({ x: data.t, y: data.series[n], name: label, yaxis: i ? `y${i + 1}` : "y", mode: "lines",
      line: { width: 1, color: ["#1f4e79", "#8a5a00", "#17733a", "#6b7280"][i] }, meta: { signal: n }, hovertemplate: `${label}<br>t %{x:.2f} s<br>%{y:.4f}<extra></extra>` }));
    for (const c of data.fitted) {
      const i = sig.findIndex(([n]) => n === c.signal);
      if (i < 0) continue;
      traces.push({ x: c.t, y: c.y, name: "fitted", yaxis: i ? `y${i + 1}` : "y", mode: "lines", line: { color: COLORS.measured, width: 2.5 },
        showlegend: false, meta: { fitted: c.signal, window: c.window }, hovertemplate: `fit ${c.signal}<br>t %{x:.2f} s<br>%{y:.4f}<extra></extra>` });
    }
    const dt = 1 / data.sample_rate_hz;
    const shapes = data.windows.map((w) => ({ type: "rect", editable: true, xref: "x", yref: "paper", x0: w.start * dt, x1: w.stop * dt, y0: 0, y1: 1,
      fillcolor: w.source === "manual" ? "rgba(179,38,30,0.12)" : "rgba(11,92,173,0.12)", line: { width: 1, color: w.source === "manual" ? "#b3261e" : "#0b5cad" } }));
    const n = sig.length, gap = 0.03, hgt = (1 - gap * (n - 1)) / n;
    const layout = { height: 160 * n + 80, shapes, showlegend: false, margin: { l: 70, r: 20, t: 20, b: 44 },
      xaxis: { title: { text: "time (s)" }, anchor: `y${n > 1 ? n : ""}` } };
    sig.forEach(([, label], i) => { layout[i ? `yaxis${i + 1}` : "yaxis"] = { title: { text: label.replace(/ \(/, "<br>("), font: { size: 11 } }, domain: [1 - (i + 1) * hgt - i * gap, 1 - i * gap - i * hgt], fixedrange: true }; });
    for (let i = 1; i < n; i++) layout[`yaxis${i + 1}`].anchor = "x";
    await plot(ts, traces, layout, { edits: { shapePosition: true } });
    drawWindows();
    drawFits();
  }

  function hookDrag() {
    ts.on?.("plotly_relayout", (ev) => {
      const moved = Object.keys(ev).filter((k) => /^shapes\[\d+\]\.x[01]$/.test(k));
      if (!moved.length) return;
      const dt = 1 / data.sample_rate_hz;
      const next = ts.layout.shapes.map((s) => [Math.max(0, Math.round(Math.min(s.x0, s.x1) / dt)), Math.min(data.t.length, Math.round(Math.max(s.x0, s.x1) / dt))]);
      // a click without movement also reports the shapes: refit only when a window really moved
      if (next.every(([a, b], i) => data.windows[i] && data.windows[i].start === a && data.windows[i].stop === b)) return;
      windows = next;
      toast("window moved: refitting");
      load();
    });
  }

  function drawWindows() {
    const rows = data.windows.map((w, i) => ({ ...w, i }));
    const inputs = [];
    winBox.replaceChildren(
      h("p", { class: "muted" }, "Drag a shaded window on the plot (or its edges), or type its rows here; blue: detected, red: adjusted by hand."),
      table([
        { label: "#", render: (w) => w.i + 1, num: true },
        { label: "Start row", render: (w) => { const el = h("input", { type: "number", class: "num", id: `win-${w.i}-start`, value: w.start, min: 0, "aria-label": `window ${w.i + 1} start row` }); inputs.push([el, null]); return el; } },
        { label: "Stop row", render: (w) => { const el = h("input", { type: "number", class: "num", id: `win-${w.i}-stop`, value: w.stop, min: 1, "aria-label": `window ${w.i + 1} stop row` }); inputs[inputs.length - 1][1] = el; return el; } },
        { label: "Source", key: "source" }, { label: "Quality", key: "quality", num: true },
        { label: "Why", render: (w) => h("span", { class: "muted" }, w.note || "") },
      ], rows),
      h("div", { class: "row" },
        h("button", { type: "button", id: "apply-windows", onclick: () => { windows = inputs.map(([a, b]) => [Number(a.value), Number(b.value)]); load(); } }, "Refit with these windows"),
        h("button", { type: "button", class: "secondary", onclick: () => { windows = null; load(); } }, "Back to detected windows")));
  }

  function drawFits() {
    const a = data.analysis;
    if (data.kind === "impulse") {
      fitBox.replaceChildren(table([
        { label: "Window", render: (e) => `${e.window[0]}–${e.window[1]}` },
        { label: "σ (1/s)", num: true, render: (e) => fmt(e.sigma) }, { label: "ω (rad/s)", num: true, render: (e) => fmt(e.omega) },
        { label: "95 % CI ω", render: (e) => e.ci95 ? `${fmt(e.ci95.omega[0])} … ${fmt(e.ci95.omega[1])}` : "" },
        { label: "R²", num: true, render: (e) => fmt(e.quality?.r_squared) },
        { label: "Accepted", render: (e) => (e.accepted ? h("span", { class: "ok" }, "yes") : h("span", { class: "bad" }, `no: ${(e.reasons || []).join("; ")}`)) },
      ], a.weave || []), downloadButton(a.weave || [], ["window", "sigma", "omega", "accepted"]));
    } else {
      fitBox.replaceChildren(table([
        { label: "Window", render: (e) => `${e.window[0]}–${e.window[1]}` }, { label: "f (Hz)", num: true, render: (e) => fmt(e.frequency_hz) },
        { label: "lean rate (dB)", num: true, render: (e) => fmt(e.lean_rate_db) }, { label: "fork angle (dB)", num: true, render: (e) => fmt(e.fork_angle_db) },
        { label: "coherence", num: true, render: (e) => fmt(e.coherence?.lean_rate) },
      ], a.bode || []), downloadButton(a.bode || [], ["window", "frequency_hz", "lean_rate_db", "fork_angle_db"]));
    }
  }
  function downloadButton(entries, keys) {
    return h("button", { type: "button", class: "secondary", onclick: () => download(`trial-${id}-fits.csv`, csv(keys, entries.map((e) => keys.map((k) => (Array.isArray(e[k]) ? e[k].join("-") : e[k])))), "text/csv") }, "Download fits (CSV)");
  }

  async function drawReviews() {
    const reviews = await api(`/trials/${id}/reviews`);
    const comment = h("input", { id: "review-comment", size: 40, placeholder: "why" });
    const send = async (st) => { try { await api(`/trials/${id}/reviews`, { method: "POST", body: { status: st, comment: comment.value } }); toast(`marked ${st}`); drawReviews(); } catch (err) { reviewBox.append(errorBox(err)); } };
    reviewBox.replaceChildren(
      reviews.length ? table([{ label: "When", render: (r) => new Date(r.created_at).toLocaleString() }, { label: "Status", key: "status" }, { label: "Comment", key: "comment" }], reviews) : h("p", { class: "muted" }, "Not reviewed yet."),
      h("div", { class: "row" }, field("Comment", comment), h("button", { type: "button", onclick: () => send("accepted") }, "Accept"),
        h("button", { type: "button", class: "secondary", onclick: () => send("needs_work") }, "Needs work"), h("button", { type: "button", class: "danger", onclick: () => send("rejected") }, "Reject")));
  }

  await load();
  hookDrag();
  await drawReviews();
}
