// DOM and plotting helpers shared by the pages.

export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith("on") && typeof v === "function") el.addEventListener(k.slice(2), v);
    else if (k === "class") el.className = v;
    else if (k === "dataset") Object.assign(el.dataset, v);
    else if (k === "value") el.value = v;
    else if (k === "checked") el.checked = !!v;
    else el.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat(Infinity)) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

let uid = 0;
export const newId = (prefix = "f") => `${prefix}-${++uid}`;

// A labelled form control: returns [wrapper, control].
export function field(label, control, hint) {
  if (!control.id) control.id = newId();
  const wrap = h("div", { class: "field" }, h("label", { for: control.id }, label), control);
  if (hint) wrap.append(h("span", { class: "muted" }, hint));
  return wrap;
}

export function fmt(x, digits = 4) {
  if (x === null || x === undefined || Number.isNaN(x)) return "–";
  if (typeof x !== "number") return String(x);
  if (x === 0) return "0";
  const a = Math.abs(x);
  if (a >= 1e5 || a < 1e-3) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

export function table(columns, rows, { caption, rowAttrs } = {}) {
  const t = h("table", {},
    caption ? h("caption", { class: "muted" }, caption) : null,
    h("thead", {}, h("tr", {}, columns.map((c) => h("th", { scope: "col", class: c.num ? "num" : "" }, c.label)))),
    h("tbody", {}, rows.map((r, i) => h("tr", rowAttrs ? rowAttrs(r, i) : {},
      columns.map((c) => h("td", { class: c.num ? "num" : "" }, c.render ? c.render(r, i) : fmt(r[c.key])))))));
  return t;
}

export function errorBox(err) {
  return h("div", { class: "error", role: "alert" }, err?.message || String(err));
}

export function toast(text) {
  const t = document.getElementById("toast");
  t.textContent = text;
  t.classList.add("show");
  clearTimeout(toast.timer);
  toast.timer = setTimeout(() => t.classList.remove("show"), 2500);
}

export function debounce(fn, ms) {
  let timer;
  return (...args) => { clearTimeout(timer); timer = setTimeout(() => fn(...args), ms); };
}

// A modal confirm dialog (native <dialog>: focus trapped, Escape cancels). Resolves true/false.
export function confirmDialog(title, body, okLabel = "OK") {
  return new Promise((resolve) => {
    const ok = h("button", { type: "button", id: "confirm-ok" }, okLabel);
    const cancel = h("button", { type: "button", class: "secondary", id: "confirm-cancel" }, "Cancel");
    const d = h("dialog", { "aria-labelledby": "confirm-title" },
      h("h2", { id: "confirm-title" }, title), h("div", {}, body), h("div", { class: "row" }, ok, cancel));
    const done = (v) => { d.close(); d.remove(); resolve(v); };
    ok.addEventListener("click", () => done(true));
    cancel.addEventListener("click", () => done(false));
    d.addEventListener("cancel", (e) => { e.preventDefault(); done(false); });
    document.body.append(d);
    d.showModal();
    cancel.focus();
  });
}

export function download(filename, text, type = "text/plain") {
  const url = URL.createObjectURL(new Blob([text], { type }));
  const a = h("a", { href: url, download: filename });
  document.body.append(a); a.click(); a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

export function csv(header, rows) {
  const cell = (v) => (v === null || v === undefined ? "" : typeof v === "string" && /[",\n]/.test(v) ? `"${v.replace(/"/g, '""')}"` : String(v));
  return [header.join(","), ...rows.map((r) => r.map(cell).join(","))].join("\n") + "\n";
}

export const COLORS = { plant: "#6b7280", reference: "#0b5cad", off: "#d97706", on: "#17733a", reference_sil: "#7c3aed", measured: "#b3261e" };

// Draw (or redraw) a Plotly figure; the div keeps .data/.layout for tests and hover.
export function plot(div, traces, layout = {}, config = {}) {
  const base = {
    // the legend sits at the foot of the figure, below the x axis title (never over it); plotly
    // grows the bottom margin to hold it
    margin: { l: 60, r: 20, t: 36, b: 48 }, hovermode: "closest", legend: { orientation: "h", yref: "container", y: 0, yanchor: "bottom", x: 0 },
    font: { family: "system-ui, sans-serif", size: 13 },
  };
  // every axis makes room for its tick labels (long category names are not cut off)
  const axes = {};
  for (const k of Object.keys(layout)) if (/^[xy]axis\d*$/.test(k)) axes[k] = { automargin: true, ...layout[k] };
  if (!("xaxis" in axes)) axes.xaxis = { automargin: true };
  if (!("yaxis" in axes)) axes.yaxis = { automargin: true };
  return Plotly.react(div, traces, { ...base, ...layout, ...axes }, { responsive: true, displaylogo: false, ...config });
}

export function plotDiv(id, label, tall = false) {
  return h("div", { id, class: tall ? "plot tall" : "plot", role: "img", "aria-label": label });
}

// Mark a page ready for tests and screen readers once its data is drawn.
export function markReady(el, name) { el.dataset.ready = name; }

// A job's progress for people: the stage in words, the share done, the time so far and an estimate
// of the time left (from the rate since the job started; none until there is a rate to go by).
// `words` turns the stage message into words. Returns {percent, text}.
export function progressWords(job, words = (m) => m) {
  const pct = Math.round(100 * (job.progress || 0));
  if (job.status === "queued") return { percent: 0, text: "waiting for a free worker…" };
  if (job.status !== "running") return { percent: job.status === "succeeded" ? 100 : pct, text: `${job.status}${job.message ? `: ${words(job.message)}` : ""}` };
  const started = job.started_at ? Date.parse(job.started_at) : NaN;
  const elapsed = Number.isFinite(started) ? Math.max(0, (Date.now() - started) / 1000) : null;
  let left = "";
  if (elapsed !== null && job.progress >= 0.05 && job.progress < 1) {
    const rest = elapsed * (1 - job.progress) / job.progress;
    left = `, about ${duration(rest)} left`;
  } else if (elapsed !== null && elapsed > 3) left = ", estimating the time left…";
  return { percent: pct, text: `${words(job.message) || "working"} (${pct} %${elapsed !== null ? `, ${duration(elapsed)} so far` : ""}${left})` };
}

export function duration(s) {
  if (!Number.isFinite(s)) return "?";
  if (s < 60) return `${Math.max(1, Math.round(s))} s`;
  const m = Math.floor(s / 60), r = Math.round(s % 60);
  return r ? `${m} min ${r} s` : `${m} min`;
}
