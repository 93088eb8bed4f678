// Reference designer: pick changes and dependent parameters, solve_at; live solve, residual, feasibility, eigenvalues.
import { api, ApiError } from "../api.js";
import { h, field, table, errorBox, toast, plot, plotDiv, fmt, debounce, csv, download } from "../ui.js";
import { PARAMS, BODIES, shownUnit, shortLabel, toShown, fromShown, showNumber } from "../params.js";
import { modeTraces, criticalMarks, rangeOf } from "../eigen.js";

export const title = "Reference designer";

// [key, words, line style, shown by default]
const SYSTEMS = [
  ["plant", "plant", "dot", false],
  ["reference", "reference", "solid", true],
  ["on", "matched loop", "dash", true],
  ["off", "plant + SIL", "dashdot", false],
  ["reference_sil", "reference + SIL", "longdash", false],
];
const ROLE_WORDS = { plant: "keep", change: "change to", dependent: "solve for" };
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
  // one row per parameter, grouped by body; a role select (keep / change to / solve for) is one Tab stop
  const pickBox = h("table", { class: "picks", id: "param-picks" });
  function drawPicks(changes, dependent) {
    const bodies = BODIES.map((b) => h("tbody", { dataset: { body: b.key } },
      h("tr", { class: "group" }, h("th", { colspan: "4", scope: "rowgroup", id: `body-${b.key}` }, b.label)),
      b.names.map((name) => {
        const role = name in changes ? "change" : dependent.includes(name) ? "dependent" : "plant";
        const sel = h("select", { id: `role-${name}`, class: "role", "aria-label": `${name} (${shortLabel(name)}): keep, change or solve for` },
          Object.entries(ROLE_WORDS).map(([v, w]) => h("option", { value: v, selected: v === role }, w)));
        const val = h("input", { type: "number", step: "any", id: `val-${name}`, class: "num", "aria-label": `new value of ${name} (${shownUnit(name)})`,
          value: name in changes ? showNumber(toShown(name, changes[name])) : name in plant ? showNumber(toShown(name, plant[name])) : "", disabled: role !== "change" });
        val.dataset.initial = val.value;
        val.dataset.si = String(name in changes ? changes[name] : plant[name] ?? NaN);
        const row = h("tr", { dataset: { role } },
          h("th", { scope: "row" }, h("label", { for: sel.id }, h("code", {}, name), " ", h("span", { class: "muted" }, shortLabel(name)))),
          h("td", {}, sel), h("td", { class: "num" }, val), h("td", { class: "muted" }, shownUnit(name)));
        sel.addEventListener("change", () => { val.disabled = sel.value !== "change"; row.dataset.role = sel.value; update(); });
        val.addEventListener("input", update);
        picks[name] = { sel, val, row };
        return row;
      })));
    pickBox.replaceChildren(h("thead", {}, h("tr", {}, ["Parameter", "Role", "New value", "Unit"].map((t) => h("th", { scope: "col" }, t)))), ...bodies);
  }
  const setRole = (name, role) => { const p = picks[name]; p.sel.value = role; p.val.disabled = role !== "change"; p.row.dataset.role = role; };

  const solveMode = h("select", { id: "solve-mode" },
    h("option", { value: "speed" }, "at one speed"), h("option", { value: "each_speed" }, "at each speed (varies with v)"), h("option", { value: "all_speeds" }, "at all speeds (constant)"));
  const solveSpeed = h("input", { type: "number", id: "solve-speed", step: "0.1", min: "0.1", max: "30", value: "5" });
  if (typeof start.solve_at === "number") solveSpeed.value = String(start.solve_at); else solveMode.value = start.solve_at;
  solveSpeed.disabled = solveMode.value !== "speed";
  solveMode.addEventListener("change", () => { solveSpeed.disabled = solveMode.value !== "speed"; update(); });
  solveSpeed.addEventListener("input", update);
  const withSil = h("input", { type: "checkbox", id: "with-sil" });
  withSil.addEventListener("change", () => { if (withSil.checked) { shown.add("off"); shown.add("reference_sil"); } drawSystems(); update(); });
  // which systems the eigenvalue plot shows (five at once crowd two panels)
  const shown = new Set(SYSTEMS.filter((s) => s[3]).map((s) => s[0]));
  const sysBox = h("div", { class: "row", id: "design-systems", role: "group", "aria-label": "Systems on the eigenvalue plot" });
  function drawSystems() {
    sysBox.replaceChildren(h("span", { class: "muted" }, "Show:"), ...SYSTEMS.map(([key, words]) => {
      const box = h("input", { type: "checkbox", id: `show-${key}`, checked: shown.has(key) });
      box.addEventListener("change", () => { if (box.checked) shown.add(key); else shown.delete(key); if (last) drawEigen(last); });
      return h("label", { class: "check" }, box, ` ${words}`);
    }));
  }
  drawSystems();
  bikeSel.addEventListener("change", async () => { plant = (await api(`/bicycles/${bikeSel.value}`)).current.document.parameters; drawPicks(current().changes, current().dependent); update(); });

  const status = h("div", { id: "design-status", "aria-live": "polite" });
  const eig = plotDiv("designer-eig", "Eigenvalues against speed by mode (weave, capsize, castor): real parts (top) and imaginary parts (bottom)", true);
  const resid = plotDiv("designer-residual", "Matchability residual per speed");
  const feas = h("div", { id: "design-feasibility" });
  const sugg = h("div", { id: "design-suggestions" });
  const refTable = h("div", { id: "design-reference" });
  const residDl = h("div", { class: "row" });
  const name = h("input", { id: "design-name", value: design ? design.name : "", placeholder: "e.g. shorter trail", size: 30 });
  const saveMsg = h("div", { "aria-live": "polite" });
  const save = h("button", { type: "button", id: "design-save" }, design ? "Save as new revision" : "Save design");

  root.append(h("h1", {}, "Reference designer"), h("div", { class: "grid2" },
    h("div", {},
      h("div", { class: "panel" }, h("div", { class: "row" }, field("Plant (controlled bicycle)", bikeSel), field("Load a design", loadSel)),
        h("div", { class: "row" }, field("Match the reference", solveMode), field("Speed (m/s)", solveSpeed),
          h("label", { class: "check" }, withSil, " add the steer-into-lean controller (6.5 m/s, 2, 0.7) to the loops")),
        h("fieldset", {}, h("legend", {}, "Parameters by body: keep the plant's value, change it, or solve for it (dependent)"), pickBox)),
      h("div", { class: "panel" }, h("h2", {}, "Suggested dependent sets (match at all speeds)"), sugg),
      h("div", { class: "panel" }, h("h2", {}, "Feasibility"), feas),
      h("div", { class: "panel" }, h("h2", {}, "Save"), h("div", { class: "row" }, field("Design name", name), save), saveMsg)),
    h("div", {},
      h("div", { class: "panel" }, status, sysBox, eig),
      h("div", { class: "panel" }, h("h2", {}, "Matchability residual per speed"), resid, residDl),
      h("div", { class: "panel" }, h("h2", {}, "Solved reference"), refTable))));

  function current() {
    const changes = {}, dependent = [];
    for (const [k, { sel, val }] of Object.entries(picks)) {
      if (sel.value === "change") changes[k] = val.value === val.dataset.initial ? Number(val.dataset.si) : fromShown(k, Number(val.value));
      if (sel.value === "dependent") dependent.push(k);
    }
    const solve_at = solveMode.value === "speed" ? Number(solveSpeed.value) : solveMode.value;
    return { bicycle_id: Number(bikeSel.value), changes, dependent, solve_at };
  }

  let inflight = null;
  let last = null;
  async function refresh() {
    const body = { ...current(), speeds: "0.5:8:76", sil: withSil.checked ? {} : null };
    if (Object.values(body.changes).some((v) => !Number.isFinite(v))) { stale(); status.replaceChildren(errorBox("Every changed parameter needs a number.")); return; }
    inflight?.abort();
    const ctl = new AbortController();
    inflight = ctl;
    status.replaceChildren(h("span", { class: "muted" }, "solving…"));
    try {
      const out = await api("/plots/design-preview", { method: "POST", body, signal: ctl.signal });
      if (ctl !== inflight) return;
      last = out.status === "solved" ? out : null;
      await draw(out);
      root.dataset.ready = "designer";
      if (out.status === "solved") root.dataset.solved = JSON.stringify(body);
    } catch (err) {
      if (err.name === "AbortError") return;
      stale();
      status.replaceChildren(errorBox(err));
    }
  }
  // a failed solve leaves nothing of the previous one on the page (plots, reference, downloads)
  function stale() {
    last = null;
    delete root.dataset.solved;
    for (const div of [eig, resid]) Plotly.purge(div);
    residDl.replaceChildren();
    feas.replaceChildren(h("p", { class: "muted" }, "No solved reference to check."));
    refTable.replaceChildren(h("p", { class: "muted" }, "Not solved."));
  }
  const debounced = debounce(refresh, 200);
  function update() { debounced(); }

  async function draw(out) {
    const badge = out.status === "solved" ? h("span", { class: "badge ok" }, "solved") : h("span", { class: "badge bad" }, out.status);
    status.replaceChildren(h("h2", {}, "Eigenvalues against speed ", badge),
      out.status === "solved"
        ? h("p", {}, `largest matching residual over 0.5–8 m/s: ${fmt(out.residual)}`, out.feasibility?.feasible === false ? h("span", { class: "bad" }, " · physically infeasible (see Feasibility)") : h("span", { class: "ok" }, " · physically feasible"))
        : h("p", { class: "bad", role: "alert" }, out.message || "No reference matches these choices."));
    if (out.status !== "solved") { stale(); drawSuggestions(out.suggestions || []); return; }
    await drawEigen(out);
    if (out.residual_per_speed) {
      const r = out.residual_per_speed;
      await plot(resid, r.conditions.map((c, j) => ({ x: r.speeds, y: r.values.map((row) => row[j]), mode: "lines", name: c, meta: { condition: c },
        hovertemplate: `${c}<br>v %{x:.2f} m/s<br>|residual| %{y:.3e}<extra></extra>` })),
      { yaxis: { title: { text: "|residual| (reference − plant)" }, type: "log", exponentformat: "e" }, xaxis: { title: { text: "speed (m/s)" } }, height: 320 });
      residDl.replaceChildren(h("button", { type: "button", class: "secondary", id: "download-residual", onclick: () => download("matching-residual.csv",
        csv(["speed_mps", ...r.conditions], r.speeds.map((v, i) => [v, ...r.values[i]])), "text/csv") }, "Download residual (CSV)"));
    } else { Plotly.purge(resid); residDl.replaceChildren(); }
    drawFeasibility(out.feasibility);
    drawSuggestions(out.suggestions || []);
    drawReference(out);
  }

  async function drawEigen(out) {
    const traces = [], systems = [];
    for (const [key, words, dash] of SYSTEMS) {
      const e = out.eigen[key];
      if (!e || !shown.has(key)) continue;
      traces.push(...modeTraces(out.speeds, e, { system: key, systemLabel: words, dash, width: key === "plant" ? 1.5 : 2 }));
      systems.push({ label: words, weave_speed: e.weave_speed, capsize_speed: e.capsize_speed });
    }
    const crit = criticalMarks(systems, { xmin: out.speeds[0], xmax: out.speeds.at(-1) });
    const solveLine = typeof out.solve_at === "number" ? [{ type: "line", x0: out.solve_at, x1: out.solve_at, yref: "paper", y0: 0, y1: 1, line: { color: "#999", dash: "dot" } }] : [];
    root.dataset.critical = JSON.stringify(crit.marks);
    await plot(eig, traces, {
      grid: { rows: 2, columns: 1, roworder: "top to bottom" }, height: 600, shapes: [...solveLine, ...crit.shapes], annotations: crit.annotations,
      xaxis: { title: { text: "speed (m/s)" }, anchor: "y2" }, yaxis: { title: { text: "real part (1/s)" }, range: rangeOf(traces, "y"), domain: [0.55, 1] },
      yaxis2: { title: { text: "imaginary part (rad/s)" }, range: rangeOf(traces, "y2"), domain: [0, 0.45] },
      margin: { l: 60, r: 20, t: 20, b: 40 },
    });
  }

  function drawFeasibility(f) {
    if (!f) { feas.replaceChildren(h("p", { class: "muted" }, "No solved reference to check.")); return; }
    feas.replaceChildren(
      h("p", {}, f.feasible ? h("span", { class: "badge ok" }, "feasible") : h("span", { class: "badge bad" }, `${f.violations.length} violated constraint(s)`),
        ` ${f.checked.length} constraints checked`, f.skipped.length ? `, skipped: ${f.skipped.join("; ")}` : ""),
      f.violations.length ? h("ul", { id: "violations" }, groupViolations(f.violations).map((g) => h("li", {}, h("strong", {}, g.constraint.replace(/_/g, " ")),
        g.speeds.length ? `: at ${g.speeds.length > 1 ? `${fmt(Math.min(...g.speeds), 3)}–${fmt(Math.max(...g.speeds), 3)} m/s (${g.speeds.length} speeds checked)` : `${fmt(g.speeds[0], 3)} m/s`}` : "",
        `, worst margin ${fmt(g.worst.margin, 3)}: ${g.worst.message.replace(/^at [0-9.e+-]+ m\/s: /, "")}`))) : null);
  }

  // one line per violated constraint: the speeds it is violated at and its worst margin
  function groupViolations(list) {
    const groups = new Map();
    for (const v of list) {
      const g = groups.get(v.constraint) || { constraint: v.constraint, speeds: [], worst: v };
      const m = /^at ([0-9.e+-]+) m\/s: /.exec(v.message || "");
      if (m) g.speeds.push(Number(m[1]));
      if (v.margin < g.worst.margin) g.worst = v;
      groups.set(v.constraint, g);
    }
    return [...groups.values()];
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
    for (const [k, p] of Object.entries(picks)) {
      if (dependent.includes(k)) setRole(k, "dependent");
      else if (p.sel.value === "dependent") setRole(k, "plant");
    }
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
      const labels = e.labels || [];
      for (let k = 0; k < 4; k++) {
        const mode = `${labels[k] || "other"}${labels.filter((l) => l === labels[k]).length > 1 ? labels.slice(0, k + 1).filter((l) => l === labels[k]).length : ""}`;
        header.push(`${key}_${mode}_real`, `${key}_${mode}_imag`); rows.forEach((r, i) => r.push(e.real[i][k], e.imag[i][k]));
      }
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
