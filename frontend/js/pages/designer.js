// Reference designer: pick changes and dependent parameters, solve_at; live solve, residual, feasibility, eigenvalues.
import { api, ApiError } from "../api.js";
import { h, field, table, errorBox, toast, plot, plotDiv, fmt, debounce, COLORS, csv, download } from "../ui.js";
import { PARAMS, shownUnit, toShown, fromShown, showNumber } from "../params.js";

export const title = "Reference designer";

const SYSTEMS = [
  ["plant", "plant (open loop)", COLORS.plant, "dot"],
  ["reference", "reference (open loop)", COLORS.reference, "solid"],
  ["on", "matched closed loop", COLORS.on, "dash"],
  ["off", "plant + SIL", COLORS.off, "dot"],
  ["reference_sil", "reference + SIL", COLORS.reference_sil, "solid"],
];
const THESIS = { changes: { c: 0.0763 }, dependent: ["IRyy", "IBxx", "IBxz", "IFyy", "zB"], solve_at: 5 };

export async function render(root, query, { go }) {
  const [bikes, designs] = await Promise.all([api("/bicycles"), api("/designs")]);
  let design = query.design ? designs.find((d) => d.id === Number(query.design)) : null;
  if (design) design = await api(`/designs/${design.id}`);
  const bikeId = design?.bicycle_id || Number(query.bicycle) || bikes.find((b) => /thesis/i.test(b.name))?.id || bikes[0]?.id;
  const start = design ? { changes: design.current.changes, dependent: design.current.dependent, solve_at: design.current.solve_at } : THESIS;

  const bikeSel = h("select", { id: "design-bicycle" }, bikes.map((b) => h("option", { value: b.id, selected: b.id === bikeId }, `${b.id}: ${b.name}`)));
  const loadSel = h("select", { id: "design-load" }, h("option", { value: "" }, "— new design —"),
    designs.map((d) => h("option", { value: d.id, selected: design?.id === d.id }, `${d.id}: ${d.name} (v${d.head_version})`)));
  loadSel.addEventListener("change", () => go("designer", loadSel.value ? { design: loadSel.value } : { bicycle: bikeSel.value }));

  let plant = (await api(`/bicycles/${bikeId}`)).current.document.parameters;
  const picks = {};
  const pickBox = h("div", { class: "params-pick", id: "param-picks" });
  function drawPicks(changes, dependent) {
    pickBox.replaceChildren();
    for (const p of PARAMS) {
      if (p.name === "g") continue;
      const ch = h("input", { type: "checkbox", id: `chg-${p.name}`, checked: p.name in changes, "aria-label": `change ${p.name}` });
      const val = h("input", { type: "number", step: "any", id: `val-${p.name}`, "aria-label": `new value of ${p.name} (${shownUnit(p.name)})`,
        value: p.name in changes ? showNumber(toShown(p.name, changes[p.name])) : p.name in plant ? showNumber(toShown(p.name, plant[p.name])) : "", disabled: !(p.name in changes) });
      val.dataset.initial = val.value;
      val.dataset.si = String(p.name in changes ? changes[p.name] : plant[p.name] ?? NaN);
      const dep = h("input", { type: "checkbox", id: `dep-${p.name}`, checked: dependent.includes(p.name), "aria-label": `solve ${p.name} (dependent)` });
      ch.addEventListener("change", () => { val.disabled = !ch.checked; if (ch.checked) dep.checked = false; update(); });
      dep.addEventListener("change", () => { if (dep.checked) { ch.checked = false; val.disabled = true; } update(); });
      val.addEventListener("input", update);
      picks[p.name] = { ch, val, dep };
      pickBox.append(h("div", {}, h("code", {}, p.name), ch, val, h("span", { class: "muted" }, shownUnit(p.name)), dep, h("span", { class: "muted" }, "dep.")));
    }
  }

  const solveMode = h("select", { id: "solve-mode", "aria-label": "solve_at" },
    h("option", { value: "speed" }, "at one speed"), h("option", { value: "each_speed" }, "at each speed (varies with v)"), h("option", { value: "all_speeds" }, "at all speeds (constant)"));
  const solveSpeed = h("input", { type: "number", id: "solve-speed", step: "0.1", min: "0.1", max: "30", value: "5" });
  if (typeof start.solve_at === "number") solveSpeed.value = String(start.solve_at); else solveMode.value = start.solve_at;
  solveSpeed.disabled = solveMode.value !== "speed";
  solveMode.addEventListener("change", () => { solveSpeed.disabled = solveMode.value !== "speed"; update(); });
  solveSpeed.addEventListener("input", update);
  const withSil = h("input", { type: "checkbox", id: "with-sil" });
  withSil.addEventListener("change", update);
  bikeSel.addEventListener("change", async () => { plant = (await api(`/bicycles/${bikeSel.value}`)).current.document.parameters; drawPicks(current().changes, current().dependent); update(); });

  const status = h("div", { id: "design-status", "aria-live": "polite" });
  const eig = plotDiv("designer-eig", "Eigenvalues against speed: real parts (top) and imaginary parts (bottom) of plant, reference and matched closed loop", true);
  const resid = plotDiv("designer-residual", "Matchability residual per speed");
  const feas = h("div", { id: "design-feasibility" });
  const sugg = h("div", { id: "design-suggestions" });
  const refTable = h("div", { id: "design-reference" });
  const name = h("input", { id: "design-name", value: design ? design.name : "", placeholder: "e.g. shorter trail", size: 30 });
  const saveMsg = h("div", { "aria-live": "polite" });
  const save = h("button", { type: "button", id: "design-save" }, design ? "Save as new revision" : "Save design");

  root.append(h("h1", {}, "Reference designer"), h("div", { class: "grid2" },
    h("div", {},
      h("div", { class: "panel" }, h("div", { class: "row" }, field("Plant (controlled bicycle)", bikeSel), field("Load a design", loadSel)),
        h("fieldset", {}, h("legend", {}, "Parameters: tick to change (with the new value) or to solve as dependent"), pickBox),
        h("div", { class: "row" }, field("solve_at", solveMode), field("speed (m/s)", solveSpeed),
          h("label", {}, withSil, " add the SIL controller (6.5 m/s, 2, 0.7) to the loops"))),
      h("div", { class: "panel" }, h("h2", {}, "Suggested dependent sets (match at all speeds)"), sugg),
      h("div", { class: "panel" }, h("h2", {}, "Feasibility"), feas),
      h("div", { class: "panel" }, h("h2", {}, "Save"), h("div", { class: "row" }, field("Design name", name), save), saveMsg)),
    h("div", {},
      h("div", { class: "panel" }, status, eig),
      h("div", { class: "panel" }, h("h2", {}, "Matchability residual per speed"), resid),
      h("div", { class: "panel" }, h("h2", {}, "Solved reference"), refTable))));

  function current() {
    const changes = {}, dependent = [];
    for (const [k, { ch, val, dep }] of Object.entries(picks)) {
      if (ch.checked) changes[k] = val.value === val.dataset.initial ? Number(val.dataset.si) : fromShown(k, Number(val.value));
      if (dep.checked) dependent.push(k);
    }
    const solve_at = solveMode.value === "speed" ? Number(solveSpeed.value) : solveMode.value;
    return { bicycle_id: Number(bikeSel.value), changes, dependent, solve_at };
  }

  let inflight = null;
  let last = null;
  async function refresh() {
    const body = { ...current(), speeds: "0.5:8:76", sil: withSil.checked ? {} : null };
    if (Object.values(body.changes).some((v) => !Number.isFinite(v))) { status.replaceChildren(errorBox("Every changed parameter needs a number.")); return; }
    inflight?.abort();
    const ctl = new AbortController();
    inflight = ctl;
    status.replaceChildren(h("span", { class: "muted" }, "solving…"));
    try {
      const out = await api("/plots/design-preview", { method: "POST", body, signal: ctl.signal });
      if (ctl !== inflight) return;
      last = out;
      await draw(out);
      root.dataset.ready = "designer";
      root.dataset.solved = JSON.stringify(body);
    } catch (err) {
      if (err.name === "AbortError") return;
      status.replaceChildren(errorBox(err));
    }
  }
  const debounced = debounce(refresh, 200);
  function update() { debounced(); }

  async function draw(out) {
    const badge = out.status === "solved" ? h("span", { class: "badge ok" }, "solved") : h("span", { class: "badge bad" }, out.status);
    status.replaceChildren(h("h2", {}, "Eigenvalues against speed ", badge),
      out.status === "solved"
        ? h("p", {}, `max residual over 0.5–8 m/s: ${fmt(out.residual)}`, out.feasibility?.feasible === false ? h("span", { class: "bad" }, " · physically infeasible (see Feasibility)") : h("span", { class: "ok" }, " · physically feasible"))
        : h("p", { class: "bad", role: "alert" }, out.message));
    const traces = [];
    for (const [key, label, color, dash] of SYSTEMS) {
      const e = out.eigen[key];
      if (!e) continue;
      for (const [part, axis] of [["real", "y"], ["imag", "y2"]]) {
        for (let k = 0; k < 4; k++) {
          traces.push({ x: out.speeds, y: e[part].map((r) => r[k]), yaxis: axis, mode: "lines", name: label, legendgroup: key,
            showlegend: part === "real" && k === 0, line: { color, dash, width: key === "plant" ? 1.5 : 2 },
            meta: { system: key, part, track: k },
            hovertemplate: `${label}<br>v %{x:.2f} m/s<br>${part === "real" ? "Re" : "Im"} %{y:.4f} ${part === "real" ? "1/s" : "rad/s"}<extra></extra>` });
        }
      }
    }
    const solveLine = typeof out.solve_at === "number" ? [{ type: "line", x0: out.solve_at, x1: out.solve_at, yref: "paper", y0: 0, y1: 1, line: { color: "#999", dash: "dot" } }] : [];
    await plot(eig, traces, {
      grid: { rows: 2, columns: 1, roworder: "top to bottom" }, height: 560, shapes: solveLine,
      xaxis: { title: { text: "speed (m/s)" }, anchor: "y2" }, yaxis: { title: { text: "real part (1/s)" }, range: [-12, 6], domain: [0.55, 1] },
      yaxis2: { title: { text: "imaginary part (rad/s)" }, range: [-0.5, 12], domain: [0, 0.45] }, legend: { orientation: "h", y: -0.12 },
    });
    if (out.residual_per_speed) {
      const r = out.residual_per_speed;
      await plot(resid, r.conditions.map((c, j) => ({ x: r.speeds, y: r.values.map((row) => row[j]), mode: "lines", name: c, meta: { condition: c },
        hovertemplate: `${c}<br>v %{x:.2f} m/s<br>|residual| %{y:.3e}<extra></extra>` })),
      { yaxis: { title: { text: "|residual| (reference − plant)" }, type: "log", exponentformat: "e" }, xaxis: { title: { text: "speed (m/s)" } }, height: 320 });
    } else Plotly.purge(resid);
    drawFeasibility(out.feasibility);
    drawSuggestions(out.suggestions || []);
    drawReference(out);
  }

  function drawFeasibility(f) {
    if (!f) { feas.replaceChildren(h("p", { class: "muted" }, "No solved reference to check.")); return; }
    feas.replaceChildren(
      h("p", {}, f.feasible ? h("span", { class: "badge ok" }, "feasible") : h("span", { class: "badge bad" }, `${f.violations.length} violated constraint(s)`),
        ` ${f.checked.length} constraints checked`, f.skipped.length ? `, skipped: ${f.skipped.join("; ")}` : ""),
      f.violations.length ? h("ul", { id: "violations" }, f.violations.map((v) => h("li", {}, h("strong", {}, v.constraint), `: ${v.message} (margin ${fmt(v.margin)})`))) : null);
  }

  function drawSuggestions(list) {
    if (!list.length) { sugg.replaceChildren(h("p", { class: "muted" }, "No dependent set found that matches at all speeds with these changes.")); return; }
    sugg.replaceChildren(table([
      { label: "Dependent set", render: (s) => s.dependent.join(", ") },
      { label: "Relative change", key: "change", num: true },
      { label: "", render: (s) => h("button", { type: "button", class: "secondary", onclick: () => useSet(s.dependent) }, "Use (all speeds)") },
    ], list));
  }
  function useSet(dependent) {
    for (const [k, p] of Object.entries(picks)) p.dep.checked = dependent.includes(k);
    solveMode.value = "all_speeds"; solveSpeed.disabled = true;
    refresh();
  }

  function drawReference(out) {
    if (!out.reference) { refTable.replaceChildren(h("p", { class: "muted" }, "Not solved.")); return; }
    const ref = out.reference;
    const names = [...Object.keys(out.changes), ...out.dependent];
    const rows = names.map((k) => ({ k, role: k in out.changes ? "changed" : "dependent", plant: plant[k],
      ref: ref.varies_with_speed ? (k in out.changes ? out.changes[k] : null) : ref.values[k] }));
    const parts = [table([
      { label: "Parameter", key: "k" }, { label: "Role", key: "role" },
      { label: "Plant", num: true, render: (r) => fmt(toShown(r.k, r.plant), 5) },
      { label: "Reference", num: true, render: (r) => (r.ref === null ? "varies (below)" : fmt(toShown(r.k, r.ref), 5)) },
      { label: "Unit", render: (r) => shownUnit(r.k) }], rows)];
    if (ref.varies_with_speed) {
      const ps = ref.per_speed;
      const pick = ps.speeds.map((v, i) => i).filter((i) => i % 10 === 0);
      parts.push(h("h3", {}, "Dependent values per speed"), table([{ label: "v (m/s)", num: true, render: (i) => fmt(ps.speeds[i]) },
        ...out.dependent.map((k) => ({ label: k, num: true, render: (i) => fmt(ps[k][i], 5) }))], pick));
    }
    parts.push(h("button", { type: "button", class: "secondary", onclick: () => download("reference.json", JSON.stringify(out.reference, null, 1), "application/json") }, "Download reference (JSON)"), " ",
      h("button", { type: "button", class: "secondary", onclick: () => downloadEigen(out) }, "Download eigenvalues (CSV)"));
    refTable.replaceChildren(...parts);
  }

  function downloadEigen(out) {
    const header = ["speed_mps"], rows = out.speeds.map((v) => [v]);
    for (const [key] of SYSTEMS) {
      const e = out.eigen[key]; if (!e) continue;
      for (let k = 0; k < 4; k++) { header.push(`${key}_re${k + 1}`, `${key}_im${k + 1}`); rows.forEach((r, i) => r.push(e.real[i][k], e.imag[i][k])); }
    }
    download("eigenvalues.csv", csv(header, rows), "text/csv");
  }

  save.addEventListener("click", async () => {
    saveMsg.replaceChildren();
    if (!name.value.trim()) { saveMsg.append(errorBox("Give the design a name.")); name.focus(); return; }
    const c = current();
    try {
      if (design) {
        await api(`/designs/${design.id}`, { method: "PUT", body: { base_version: design.head_version, name: name.value, changes: c.changes, dependent: c.dependent, solve_at: c.solve_at } });
        toast("Saved a new revision"); go("designer", { design: design.id });
      } else {
        const d = await api("/designs", { method: "POST", body: { name: name.value, bicycle_id: c.bicycle_id, changes: c.changes, dependent: c.dependent, solve_at: c.solve_at } });
        toast(`Saved design ${d.id}`); go("designer", { design: d.id });
      }
    } catch (err) { saveMsg.append(errorBox(err instanceof ApiError && err.status === 409 ? `${err.message}: reload to see the current revision.` : err)); }
  });

  drawPicks(start.changes, start.dependent);
  await refresh();
}
