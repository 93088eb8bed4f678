// One bicycle: the parameter table editor (units, uncertainty, lam in degrees), history with diffs, export.
import { api, ApiError } from "../api.js";
import { h, field, table, errorBox, toast, plot, plotDiv, fmt, download, confirmDialog, csv, debounce } from "../ui.js";
import { MODE_COLORS, MODE_WORDS, criticalMarks, rangeOf } from "../eigen.js";
import { PARAMS, shownUnit, toShown, fromShown, showNumber, showUncertainty, parseUncertainty } from "../params.js";

export const title = "Bicycle";

export async function render(root, query) {
  const id = Number(query.id);
  let bike = await api(`/bicycles/${id}`);
  const heading = h("h1", {});
  const editor = h("form", { class: "panel", "aria-labelledby": "editor-title", novalidate: true });
  const history = h("div", { class: "panel" });
  const eig = plotDiv("bicycle-eig", "Open-loop eigenvalues of this bicycle against speed, by mode (weave, capsize, castor)");
  const eigDl = h("div", { class: "row" });
  root.append(heading, h("div", { class: "grid2 wide-left" }, h("div", {}, editor), h("div", {}, h("div", { class: "panel" }, h("h2", {}, "Eigenvalues (open loop)"), eig, eigDl), history)));

  // savedWarnings: the last save's warnings ({field, message}: unusual values it kept), shown beside their fields
  function drawEditor(savedWarnings = []) {
    const doc = bike.current.document;
    heading.replaceChildren(`${bike.name} `, h("span", { class: "badge" }, `version ${bike.head_version}`));
    const unc = doc.uncertainty || {};
    const rows = [];
    const inputs = {};
    for (const p of PARAMS) {
      const has = p.name in doc.parameters;
      const v = h("input", { class: "num", id: `param-${p.name}`, name: p.name, inputmode: "decimal",
        value: has ? showNumber(toShown(p.name, doc.parameters[p.name])) : "", "aria-describedby": `unit-${p.name}` });
      const u = h("input", { class: "num", id: `unc-${p.name}`, name: `unc-${p.name}`, value: showUncertainty(p.name, unc[p.name]),
        "aria-label": `uncertainty of ${p.name} (${shownUnit(p.name)}, "minus, plus" or %)` });
      v.dataset.initial = v.value; u.dataset.initial = u.value;
      for (const el of [v, u]) el.addEventListener("input", () => { el.classList.toggle("changed", el.value !== el.dataset.initial); recheck(); });
      const note = h("div", { class: "field-check", id: `check-${p.name}`, "aria-live": "polite" });
      v.setAttribute("aria-describedby", `unit-${p.name} check-${p.name}`);
      inputs[p.name] = { v, u, note };
      rows.push(h("tr", {},
        h("th", { scope: "row" }, h("label", { for: v.id }, p.name)), h("td", { class: "muted" }, p.label),
        h("td", { class: "num" }, v, note), h("td", { id: `unit-${p.name}` }, shownUnit(p.name)), h("td", {}, u)));
    }
    const nameIn = h("input", { id: "bike-name", value: doc.name || bike.name, size: 50 });
    const message = h("input", { id: "save-message", placeholder: "what changed and why", size: 50 });
    const msg = h("div", { "aria-live": "polite" });
    editor.replaceChildren(
      h("h2", { id: "editor-title" }, "Parameters"),
      h("p", { class: "muted" }, "SI units; the steer axis tilt λ is shown in degrees and stored in radians. Only fields you edit are rewritten."),
      field("Name", nameIn),
      h("table", { id: "param-table" },
        h("thead", {}, h("tr", {}, ["Symbol", "Quantity", "Value", "Unit", "Uncertainty (± or −, +)"].map((t) => h("th", { scope: "col" }, t)))),
        h("tbody", {}, rows)),
      h("div", { class: "row" }, field("Message", message), h("button", { type: "submit", id: "save-bicycle" }, "Save as new revision"),
        h("button", { type: "button", class: "secondary", id: "export-json", onclick: () => download(`${bike.name}.json`, JSON.stringify(doc, null, 1), "application/json") }, "Export JSON"),
        h("a", { class: "button secondary", id: "export-txt", href: `/api/bicycles/${id}/revisions/${bike.head_version}/benchmark.txt`, download: `${bike.name}Benchmark.txt` }, "Export Benchmark.txt")),
      msg);
    // the server checks the set as it is typed: refused values and broken physical constraints beside their fields
    let checkSeq = 0;
    const recheck = debounce(async () => {
      const seq = ++checkSeq;
      let next;
      try { next = collect(doc, inputs, nameIn.value); } catch (err) { showChecks([], err); return; }
      try {
        const out = await api("/bicycles/check", { method: "POST", body: { document: next } });
        if (seq === checkSeq) showChecks(out.warnings, null);
      } catch (err) { if (seq === checkSeq) showChecks([], err); }
    }, 300);
    function showChecks(warnings, err) {
      for (const { v, note } of Object.values(inputs)) { note.replaceChildren(); v.classList.remove("invalid", "warned"); }
      const at = (name) => inputs[name] || inputs[String(err?.problem?.field || "").replace(/^(document\.)?(parameters|uncertainty)\./, "")];
      if (err) {
        const target = err.input ? Object.values(inputs).find((i) => i.v === err.input || i.u === err.input) : at(null);
        if (target) { target.note.append(h("span", { class: "bad" }, err.message)); target.v.classList.add("invalid"); }
      }
      for (const w of warnings) {
        const saved = !w.parameters;  // a save's warning names one field, a live check's its parameters
        for (const name of saved ? [String(w.field || "").replace(/^(parameters|uncertainty)\./, "")] : w.parameters) {
          const i = inputs[name];
          if (!i) continue;
          i.v.classList.add(w.impossible ? "invalid" : "warned");
          i.note.append(h("span", { class: w.impossible ? "bad" : "warn", dataset: saved ? { saved: w.field } : { constraint: w.constraint } },
            `${w.impossible ? "impossible" : saved ? "saved, but check" : "check"}: ${w.message}`));
        }
      }
      editor.dataset.impossible = String(warnings.filter((w) => w.impossible).length);
    }
    editor.dataset.impossible = "0";
    if (savedWarnings.length) showChecks(savedWarnings, null);
    editor.onsubmit = async (e) => {
      e.preventDefault();
      msg.replaceChildren();
      if (editor.dataset.impossible !== "0") {
        const first = Object.values(inputs).find((i) => i.v.classList.contains("invalid"));
        msg.append(errorBox("Some values are physically impossible (marked beside their fields): correct them before saving."));
        first?.v.focus();
        return;
      }
      for (const { v, u } of Object.values(inputs)) { v.classList.remove("invalid"); u.classList.remove("invalid"); }
      let next;
      try { next = collect(doc, inputs, nameIn.value); } catch (err) { msg.append(errorBox(err)); err.input?.classList.add("invalid"); err.input?.focus(); return; }
      try {
        const saved = await api(`/bicycles/${id}`, { method: "PUT", body: { base_version: bike.head_version, document: next, message: message.value } });
        bike = await api(`/bicycles/${id}`);
        const warned = saved.warnings || [];
        toast(`Saved version ${bike.head_version}${warned.length ? ` with ${warned.length} warning${warned.length > 1 ? "s" : ""} (beside the fields)` : ""}`);
        drawEditor(warned); drawHistory(); drawEigen();
      } catch (err) {
        if (err instanceof ApiError && err.status === 409) {
          msg.append(errorBox(`${err.message}\nSomeone saved version ${err.problem.current?.version ?? "?"} meanwhile. Reload to see it; your edits are still in the table.`));
        } else {
          msg.append(errorBox(err));
          const f = err.problem?.field || "";
          const name = f.replace(/^(parameters|uncertainty)\./, "");
          const target = inputs[name] && (f.startsWith("uncertainty") ? inputs[name].u : inputs[name].v);
          if (target) { target.classList.add("invalid"); target.focus(); }
        }
      }
    };
  }

  async function drawHistory() {
    const revs = await api(`/bicycles/${id}/revisions`);
    const diffBox = h("div", { id: "diff", "aria-live": "polite" });
    history.replaceChildren(h("h2", {}, "Revision history"), table([
      { label: "Version", key: "version", num: true },
      { label: "When", render: (r) => new Date(r.created_at).toLocaleString() },
      { label: "Message", render: (r) => r.message + (r.restored_from ? ` (restored ${r.restored_from})` : "") },
      { label: "", render: (r) => h("span", {},
        r.version > 1 ? h("button", { type: "button", class: "secondary", dataset: { diff: r.version }, onclick: () => showDiff(r.version - 1, r.version, diffBox) }, `Diff ${r.version - 1}→${r.version}`) : null, " ",
        r.version !== bike.head_version ? h("button", { type: "button", class: "secondary", onclick: () => restore(r.version) }, "Restore") : null) },
    ], revs.slice().reverse()), diffBox);
  }

  async function showDiff(from, to, box) {
    const d = await api(`/bicycles/${id}/diff?from=${from}&to=${to}`);
    const rows = [];
    for (const section of ["parameters", "uncertainty"]) {
      for (const [k, c] of Object.entries(d.changes[section] || {})) {
        const show = (x) => (x === null || x === undefined ? "—" : typeof x === "number" ? `${showNumber(toShown(k, x))}` : Array.isArray(x) ? showUncertainty(k, x) : String(x));
        rows.push({ section, k, from: show(c.from), to: show(c.to), unit: shownUnit(k) });
      }
    }
    for (const key of ["name", "notes"]) if (d.changes[key]) rows.push({ section: key, k: key, from: d.changes[key].from, to: d.changes[key].to, unit: "" });
    box.replaceChildren(h("h3", {}, `Changes from version ${from} to ${to}`), rows.length ? table([
      { label: "Section", key: "section" }, { label: "Field", key: "k" },
      { label: "From", render: (r) => h("span", { class: "diff-from" }, r.from) }, { label: "To", render: (r) => h("span", { class: "diff-to" }, r.to) },
      { label: "Unit", key: "unit" }], rows) : h("p", {}, "No changes."));
  }

  async function restore(version) {
    if (!(await confirmDialog(`Restore version ${version}?`, `Version ${version} comes back as a new version ${bike.head_version + 1}; nothing is lost.`, "Restore"))) return;
    try {
      await api(`/bicycles/${id}/restore`, { method: "POST", body: { version, base_version: bike.head_version } });
      bike = await api(`/bicycles/${id}`);
      drawEditor(); drawHistory(); drawEigen();
    } catch (err) { history.append(errorBox(err)); }
  }

  async function drawEigen() {
    const e = await api(`/bicycles/${id}/eigenvalues?speeds=0:10:101`);
    // every root as a grey dot, and each labelled mode as a coloured line (BicycleParameters' style)
    const traces = [];
    for (const [part, axis, idx] of [["real", "y", 0], ["imag", "y2", 1]]) {
      traces.push({ x: e.speeds.flatMap((v) => [v, v, v, v]), y: e.eigenvalues.flatMap((r) => r.map((z) => z[idx])), yaxis: axis, mode: "markers",
        marker: { size: 3, color: "#b8bec6" }, name: "every root", legendgroup: "all", showlegend: part === "real", meta: { mode: "all", part },
        hovertemplate: `v %{x:.2f} m/s<br>${part === "real" ? "Re %{y:.3f} 1/s" : "Im %{y:.3f} rad/s"}<extra></extra>` });
      for (const mode of ["weave", "capsize", "castor"]) {
        const y = (e.modes[mode] || []).map((z) => (z ? z[idx] : null));
        if (part === "imag" && y.every((v) => v === null || Math.abs(v) < 1e-9)) continue;
        traces.push({ x: e.speeds, y, yaxis: axis, mode: "lines", name: MODE_WORDS[mode], legendgroup: mode, showlegend: part === "real",
          line: { color: MODE_COLORS[mode], width: 2 }, meta: { mode, part }, connectgaps: false,
          hovertemplate: `${mode}<br>v %{x:.2f} m/s<br>${part === "real" ? "Re %{y:.3f} 1/s" : "Im %{y:.3f} rad/s"}<extra></extra>` });
      }
    }
    const crit = criticalMarks([{ label: bike.name, weave_speed: e.weave_speed, capsize_speed: e.capsize_speed }], { xmin: e.speeds[0], xmax: e.speeds.at(-1) });
    root.dataset.critical = JSON.stringify(crit.marks);
    await plot(eig, traces, { grid: { rows: 2, columns: 1 }, height: 560, shapes: crit.shapes, annotations: crit.annotations,
      xaxis: { title: { text: "speed (m/s)" }, anchor: "y2" }, yaxis: { title: { text: "real part (1/s)" }, domain: [0.55, 1], range: rangeOf(traces, "y") },
      yaxis2: { title: { text: "imaginary part (rad/s)" }, domain: [0, 0.45], range: rangeOf(traces, "y2") }, margin: { l: 60, r: 20, t: 20, b: 40 } });
    eigDl.replaceChildren(h("button", { type: "button", class: "secondary", id: "download-eigen", onclick: () => download(`${bike.name}-eigenvalues.csv`, eigenCsv(e), "text/csv") },
      "Download eigenvalues (CSV)"), " ", h("span", { class: "muted" }, `weave speed ${fmt(e.weave_speed)} m/s, capsize speed ${fmt(e.capsize_speed)} m/s`));
  }

  drawEditor();
  await Promise.all([drawHistory(), drawEigen()]);
  root.dataset.ready = "bicycle";
}

// The next document: untouched fields keep their stored values exactly (no display rounding written back).
function collect(doc, inputs, name) {
  const parameters = { ...doc.parameters };
  const uncertainty = { ...(doc.uncertainty || {}) };
  for (const [k, { v, u }] of Object.entries(inputs)) {
    if (v.value !== v.dataset.initial) {
      const t = v.value.trim();
      if (!t) delete parameters[k];
      else {
        const x = Number(t);
        if (!Number.isFinite(x)) { const e = new Error(`${k}: "${v.value}" is not a number`); e.input = v; throw e; }
        parameters[k] = fromShown(k, x);
      }
    }
    if (u.value !== u.dataset.initial) {
      try {
        const parsed = parseUncertainty(k, u.value);
        if (parsed === undefined) delete uncertainty[k]; else uncertainty[k] = parsed;
      } catch (err) { err.input = u; throw err; }
    }
  }
  return { name, parameters, uncertainty: Object.keys(uncertainty).length ? uncertainty : null, notes: doc.notes || "" };
}

// The eigenvalues with the mode names as column names, then every root in the sweep's order.
function eigenCsv(e) {
  const header = ["speed_mps", "weave_real", "weave_imag", "capsize_real", "castor_real", ...[1, 2, 3, 4].flatMap((k) => [`root${k}_real`, `root${k}_imag`])];
  const rows = e.speeds.map((v, i) => [v, e.modes.weave?.[i]?.[0], e.modes.weave?.[i]?.[1], e.modes.capsize?.[i]?.[0], e.modes.castor?.[i]?.[0],
    ...e.eigenvalues[i].flatMap((z) => z)]);
  return csv(header, rows);
}
