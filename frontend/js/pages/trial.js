// One trial: time series, detected windows (drag them on the plot or type rows), fits and fitted curves.
import { api } from "../api.js";
import { h, field, table, errorBox, toast, plot, plotDiv, fmt, COLORS, csv, download, confirmDialog } from "../ui.js";
import { provenance } from "../trials-common.js";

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
  const metaBox = h("div", { class: "panel", id: "trial-meta" });
  root.append(h("h1", {}, `Trial ${id}: ${trial.filename} `, trial.archived ? h("span", { class: "badge warn" }, "archived") : null),
    h("p", {}, `${trial.kind || "kind unknown"} · matching ${({ sil: "off", mm: "on" })[trial.controller] || "?"} · ${fmt(trial.speed_mps)} m/s`,
      trial.frequency_hz ? ` · ${fmt(trial.frequency_hz)} Hz` : "", " · ", provenance(trial), " · ", h("a", { href: `#/review?trial=${id}`, id: "open-review" }, "open the review plots"), " · ",
      h("a", { href: `/api/trials/${id}/content`, download: trial.filename }, "download the file")),
    metaBox, status, h("div", { class: "panel" }, ts),
    h("div", { class: "panel" }, h("h2", {}, "Windows"), winBox),
    h("div", { class: "panel" }, h("h2", {}, "Fits"), fitBox),
    h("div", { class: "panel" }, h("h2", {}, "Review"), reviewBox));

  let data = null;
  let windows = null; // [[start, stop], ...] rows shown but not kept (a role that may not store them); null = kept or detected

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
    root.dataset.windowsFrom = data.windows_from || "";
  }

  // Keep a person's windows (a new stored row; null: back to detected), then refit from what is stored.
  async function keep(next, why) {
    try {
      await api(`/trials/${id}/windows`, { method: "PUT", body: { windows: next, comment: why || "" } });
      windows = null;
      toast(next ? "windows kept: refitting" : "back to the detected windows");
    } catch (err) {
      if (err.status !== 403 || !next) { status.replaceChildren(errorBox(err)); await draw(); return; }
      windows = next; // may not store them: refit for this view only
      toast("refitting (not kept: your role may not store windows)");
    }
    await load();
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
    const shapes = data.windows.map((w) => ({ type: "rect", xref: "x", yref: "paper", x0: w.start * dt, x1: w.stop * dt, y0: 0, y1: 1,
      fillcolor: w.source === "manual" ? "rgba(179,38,30,0.12)" : "rgba(11,92,173,0.12)", line: { width: 1, color: w.source === "manual" ? "#b3261e" : "#0b5cad" } }));
    const n = sig.length, gap = 0.03, hgt = (1 - gap * (n - 1)) / n;
    const layout = { height: 160 * n + 80, shapes, showlegend: false, margin: { l: 70, r: 20, t: 20, b: 44 },
      xaxis: { title: { text: "time (s)" }, anchor: `y${n > 1 ? n : ""}` } };
    sig.forEach(([, label], i) => { layout[i ? `yaxis${i + 1}` : "yaxis"] = { title: { text: label.replace(/ \(/, "<br>("), font: { size: 11 } }, domain: [1 - (i + 1) * hgt - i * gap, 1 - i * gap - i * hgt], fixedrange: true }; });
    for (let i = 1; i < n; i++) layout[`yaxis${i + 1}`].anchor = "x";
    await plot(ts, traces, layout);
    drawWindows();
    drawFits();
  }

  // Drag a window's edge (resize) or body (move) on the plot: pixels -> time through the plot's x axis,
  // the shape follows the mouse, and on release the windows are kept and refitted.
  function hookDrag() {
    const EDGE = 6; // px either side of an edge that grabs it
    let drag = null, frame = 0;
    const geom = (ev) => {
      const fl = ts._fullLayout, svg = ts.querySelector(".main-svg");
      if (!fl || !fl.xaxis || !svg || !data) return null;
      const r = svg.getBoundingClientRect(), xa = fl.xaxis, sz = fl._size;
      return { xa, px: ev.clientX - r.left - xa._offset, py: ev.clientY - r.top, inside: ev.clientY - r.top >= sz.t && ev.clientY - r.top <= sz.t + sz.h
        && ev.clientX - r.left >= xa._offset - EDGE && ev.clientX - r.left <= xa._offset + xa._length + EDGE };
    };
    const hit = (g) => {
      if (!g || !g.inside) return null;
      const shapes = ts.layout.shapes || [];
      let best = null;
      shapes.forEach((s, i) => {
        for (const k of ["x0", "x1"]) {
          const d = Math.abs(g.xa.l2p(s[k]) - g.px);
          if (d <= EDGE && (!best || d < best.d)) best = { i, part: k, d };
        }
      });
      if (best) return best;
      const i = shapes.findIndex((s) => g.px > g.xa.l2p(Math.min(s.x0, s.x1)) && g.px < g.xa.l2p(Math.max(s.x0, s.x1)));
      return i >= 0 ? { i, part: "body" } : null;
    };
    const cursor = (c) => { const el = ts.querySelector(".nsewdrag"); if (el) el.style.cursor = c; };
    const span = () => { const dt = 1 / data.sample_rate_hz; return { dt, tmax: data.t.length * dt, min: 10 * dt }; };
    function place(g) {
      const { tmax, min } = span();
      const d = g.xa.p2l(g.px) - g.xa.p2l(drag.startPx);
      let x0 = drag.x0, x1 = drag.x1;
      if (drag.part === "body") { const w = x1 - x0; x0 = Math.min(Math.max(0, x0 + d), tmax - w); x1 = x0 + w; }
      else if (drag.part === "x0") x0 = Math.min(Math.max(0, x0 + d), x1 - min);
      else x1 = Math.max(Math.min(tmax, x1 + d), x0 + min);
      drag.now = [x0, x1];
      if (!frame) frame = requestAnimationFrame(() => { frame = 0; if (drag) Plotly.relayout(ts, { [`shapes[${drag.i}].x0`]: drag.now[0], [`shapes[${drag.i}].x1`]: drag.now[1] }); });
    }
    function move(ev) { if (drag) { ev.preventDefault(); place(geom(ev)); } }
    async function up(ev) {
      window.removeEventListener("mousemove", move, true);
      window.removeEventListener("mouseup", up, true);
      if (!drag) return;
      place(geom(ev));
      const d = drag; drag = null;
      if (frame) { cancelAnimationFrame(frame); frame = 0; }
      await Plotly.relayout(ts, { [`shapes[${d.i}].x0`]: d.now[0], [`shapes[${d.i}].x1`]: d.now[1] });
      const { dt } = span();
      const next = data.windows.map((w, i) => (i === d.i ? [Math.max(0, Math.round(d.now[0] / dt)), Math.min(data.t.length, Math.round(d.now[1] / dt))] : [w.start, w.stop]));
      // a click without movement: nothing to refit
      if (next.every(([a, b], i) => data.windows[i].start === a && data.windows[i].stop === b)) return;
      await keep(next, `window ${d.i + 1} dragged on the plot`);
    }
    ts.addEventListener("mousedown", (ev) => {
      if (ev.button !== 0 || drag) return;
      const g = geom(ev), on = hit(g);
      if (!on) return;
      ev.preventDefault();
      ev.stopPropagation(); // not a zoom box: plotly never sees this press
      const s = ts.layout.shapes[on.i];
      drag = { ...on, startPx: g.px, x0: Math.min(s.x0, s.x1), x1: Math.max(s.x0, s.x1), now: [Math.min(s.x0, s.x1), Math.max(s.x0, s.x1)] };
      window.addEventListener("mousemove", move, true);
      window.addEventListener("mouseup", up, true);
    }, true);
    ts.addEventListener("mousemove", (ev) => {
      if (drag) return;
      const on = hit(geom(ev));
      cursor(on ? (on.part === "body" ? "grab" : "ew-resize") : "");
    });
  }

  // Zoom the plot to one window (with half its length either side), or back to the whole trial.
  function zoom(i) {
    const dt = 1 / data.sample_rate_hz;
    if (i === null) { Plotly.relayout(ts, { "xaxis.autorange": true }); root.dataset.zoom = ""; return; }
    const w = current[i], len = (w[1] - w[0]) * dt;
    Plotly.relayout(ts, { "xaxis.range": [Math.max(0, w[0] * dt - len / 2), w[1] * dt + len / 2] });
    root.dataset.zoom = String(i);
  }
  // Move one window by `rows` (both edges), clamped to the recording; the plot's shape follows.
  function nudge(i, rows) {
    const n = data.t.length, w = current[i], len = w[1] - w[0];
    const a = Math.min(Math.max(0, w[0] + rows), n - len);
    current[i] = [a, a + len];
    const [start, stop] = inputs[i];
    start.value = String(a); stop.value = String(a + len);
    const dt = 1 / data.sample_rate_hz;
    Plotly.relayout(ts, { [`shapes[${i}].x0`]: a * dt, [`shapes[${i}].x1`]: (a + len) * dt });
    pending.hidden = false;
  }
  let current = [], inputs = [];
  const pending = h("p", { class: "warn", id: "windows-pending", hidden: true }, "Moved: press “Refit with these windows” to keep it.");

  function drawWindows() {
    const rows = data.windows.map((w, i) => ({ ...w, i }));
    current = data.windows.map((w) => [w.start, w.stop]);
    inputs = [];
    pending.hidden = true;
    const rowKeys = (i) => (ev) => {
      if (ev.target.tagName === "INPUT") return;
      const step = ev.shiftKey ? 100 : 10;
      if (ev.key === "ArrowLeft") { ev.preventDefault(); nudge(i, -step); }
      else if (ev.key === "ArrowRight") { ev.preventDefault(); nudge(i, step); }
      else if (ev.key === "z" || ev.key === "Enter") { ev.preventDefault(); zoom(i); }
    };
    const dt = 1 / data.sample_rate_hz;
    winBox.replaceChildren(
      h("p", { class: "muted" }, "Drag a shaded window on the plot (or its edges), or type its rows here; blue: detected, red: adjusted by hand. Adjusted windows are kept for everyone. ",
        "Zoom in to grab a narrow window; with a row focused, ← and → move it by 10 rows (Shift: 100) and Z zooms to it."),
      kept(), pending,
      table([
        { label: "#", render: (w) => w.i + 1, num: true },
        { label: "Start row", render: (w) => { const el = h("input", { type: "number", class: "num", id: `win-${w.i}-start`, value: w.start, min: 0, step: 1, "aria-label": `window ${w.i + 1} start row` }); inputs.push([el, null]); return el; } },
        { label: "Stop row", render: (w) => { const el = h("input", { type: "number", class: "num", id: `win-${w.i}-stop`, value: w.stop, min: 1, step: 1, "aria-label": `window ${w.i + 1} stop row` }); inputs[inputs.length - 1][1] = el; return el; } },
        { label: "Time (s)", num: true, render: (w) => `${fmt(w.start * dt, 4)}–${fmt(w.stop * dt, 4)}` },
        { label: "Source", render: (w) => (w.source === "manual" ? "manual (set by hand)" : w.source) }, { label: "Quality", key: "quality", num: true },
        { label: "Why", render: (w) => h("span", { class: "muted" }, w.note || "") },
        { label: "", render: (w) => h("span", { class: "nowrap" },
          h("button", { type: "button", class: "secondary", id: `win-${w.i}-left`, "aria-label": `move window ${w.i + 1} earlier by 10 rows`, onclick: (e) => nudge(w.i, e.shiftKey ? -100 : -10) }, "◀"), " ",
          h("button", { type: "button", class: "secondary", id: `win-${w.i}-right`, "aria-label": `move window ${w.i + 1} later by 10 rows`, onclick: (e) => nudge(w.i, e.shiftKey ? 100 : 10) }, "▶"), " ",
          h("button", { type: "button", class: "secondary", id: `win-${w.i}-zoom`, onclick: () => zoom(w.i) }, "Zoom")) },
      ], rows, { rowAttrs: (w) => ({ tabindex: "0", id: `win-row-${w.i}`, "aria-label": `window ${w.i + 1}, rows ${w.start} to ${w.stop}`, onkeydown: rowKeys(w.i) }) }),
      h("div", { class: "row" },
        h("button", { type: "button", id: "apply-windows", onclick: () => keep(inputs.map(([a, b]) => [Number(a.value), Number(b.value)]), "rows typed") }, "Refit with these windows"),
        h("button", { type: "button", class: "secondary", id: "zoom-all", onclick: () => zoom(null) }, "Show the whole trial"),
        h("button", { type: "button", class: "secondary", id: "detected-windows", onclick: () => keep(null, "back to detected") }, "Back to detected windows")));
    for (const [i, [a, b]] of inputs.entries()) for (const el of [a, b]) el.addEventListener("input", () => { current[i] = [Number(a.value), Number(b.value)]; pending.hidden = false; });
  }

  function kept() {
    const s = data.stored_windows;
    if (windows) return h("p", { class: "muted", id: "windows-kept" }, "These windows are shown only to you (not kept).");
    if (!s) return h("p", { class: "muted", id: "windows-kept" }, "Detected windows (nobody has adjusted them).");
    const who = s.created_by_name || "someone", when = new Date(s.created_at).toLocaleString();
    return h("p", { id: "windows-kept" }, s.windows ? `Windows kept by ${who} on ${when}` : `Set back to the detected windows by ${who} on ${when}`,
      s.comment ? ` (${s.comment})` : "", ".");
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

  await drawMeta(metaBox, trial);
  hookDrag();
  if (!trial.kind) { status.replaceChildren(h("p", { class: "warn" }, "Set the trial's kind, matching and speed above to analyse it.")); root.dataset.ready = "trial"; return; }
  await load();
  await drawReviews();
}

// What the trial is (kind, matching, speed, frequency, notes): correctable, the old values kept in the
// history; archive hides it from pickers (never deletes it), restore brings it back.
async function drawMeta(box, trial) {
  const id = trial.id;
  const kind = h("select", { id: "meta-kind" }, h("option", { value: "" }, "unknown"), h("option", { value: "impulse" }, "impulse"), h("option", { value: "sine" }, "sine"));
  const ctl = h("select", { id: "meta-controller" }, h("option", { value: "" }, "unknown"), h("option", { value: "sil" }, "off (SIL only)"), h("option", { value: "mm" }, "on (model matching)"));
  const speed = h("input", { type: "number", id: "meta-speed", step: "any", min: "0", class: "num", value: trial.speed_mps ?? "" });
  const freq = h("input", { type: "number", id: "meta-frequency", step: "any", min: "0", class: "num", value: trial.frequency_hz ?? "", placeholder: "sine trials" });
  const notes = h("input", { id: "meta-notes", size: 40, value: trial.notes || "" });
  kind.value = trial.kind || ""; ctl.value = trial.controller || "";
  const msg = h("div", { id: "meta-message", "aria-live": "polite" });
  const history = h("div", { id: "meta-history" });
  const save = h("button", { type: "submit", id: "meta-save" }, "Save the description");
  const arch = h("button", { type: "button", class: "secondary", id: trial.archived ? "meta-restore" : "meta-archive" }, trial.archived ? "Restore" : "Archive…");
  const form = h("form", { "aria-labelledby": "meta-title" }, h("h2", { id: "meta-title" }, "What this trial is"),
    !trial.kind ? h("p", { class: "warn", id: "meta-unknown" }, "Nothing could be read from the file name: say what the trial is so it can be analysed and diagnosed.") : null,
    h("div", { class: "row" }, field("Kind", kind), field("Matching", ctl), field("Speed (m/s)", speed), field("Frequency (Hz)", freq), field("Notes", notes)),
    h("div", { class: "row" }, save, arch), msg, history);
  box.replaceChildren(form);
  const num = (el) => (el.value.trim() === "" ? null : Number(el.value));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    msg.replaceChildren();
    const body = {};
    const next = { kind: kind.value || null, controller: ctl.value || null, speed_mps: num(speed), frequency_hz: num(freq), notes: notes.value };
    for (const [k, v] of Object.entries(next)) if (v !== (k === "notes" ? trial.notes || "" : trial[k])) body[k] = v;
    if (!Object.keys(body).length) { msg.append(h("p", { class: "muted" }, "Nothing changed.")); return; }
    try {
      await api(`/trials/${id}`, { method: "PATCH", body });
      toast("description saved"); location.reload();
    } catch (err) { msg.append(errorBox(err)); }
  });
  arch.addEventListener("click", async () => {
    try {
      if (trial.archived) await api(`/trials/${id}/restore`, { method: "POST", body: {} });
      else {
        const reason = h("input", { id: "archive-reason", size: 40 });
        if (!(await confirmDialog("Archive this trial?", h("div", {}, h("p", {}, "It disappears from the pickers and the review plots; nothing is deleted and it can be restored here."),
          field("Why (optional)", reason)), "Archive"))) return;
        await api(`/trials/${id}/archive`, { method: "POST", body: { reason: reason.value } });
      }
      location.reload();
    } catch (err) { msg.append(errorBox(err)); }
  });
  const events = await api(`/trials/${id}/history`);
  const WORDS = { kind: "kind", controller: "matching", speed_mps: "speed (m/s)", frequency_hz: "frequency (Hz)", notes: "notes" };
  const show = (v) => (v === null || v === undefined || v === "" ? "—" : String(v));
  history.replaceChildren(events.length ? h("details", {}, h("summary", {}, `History (${events.length})`), h("ul", { class: "plain" }, events.map((ev) => h("li", {},
    `${new Date(ev.at).toLocaleString()}: `, ev.action === "trial_changed"
      ? Object.keys(ev.detail.old || {}).map((k) => h("span", {}, `${WORDS[k] || k} `, h("span", { class: "diff-from" }, show(ev.detail.old[k])), " → ", h("span", { class: "diff-to" }, show(ev.detail.new?.[k])), "; "))
      : `${ev.action === "trial_archived" ? "archived" : "restored"}${ev.detail.reason ? ` (${ev.detail.reason})` : ""}`)))) : "");
}
