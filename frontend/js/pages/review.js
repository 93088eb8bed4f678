// Review: weave eigenvalue against speed and Bode gains (steer torque to lean rate and to fork angle),
// theory for matching off and on with the identified trial values as markers (thesis Figures 3-7 to 3-9).
import { api } from "../api.js";
import { h, field, table, errorBox, plot, plotDiv, fmt, COLORS, csv, download } from "../ui.js";
import { MODE_COLORS, criticalMarks, rangeOf } from "../eigen.js";
import { THEORY_WORDS, theoryNote } from "../words.js";

export const title = "Review";

const CTL = { sil: ["off", COLORS.off, "matching off (plant + SIL)"], mm: ["on", COLORS.on, "matching on"] };

export async function render(root, query, { go }) {
  const designs = await api("/designs");
  if (!designs.length) { root.append(h("h1", {}, "Review"), h("p", {}, "No reference design yet: create one in the designer.")); return; }
  const designId = Number(query.design) || (designs.find((d) => /thesis/i.test(d.name)) || designs[0]).id;
  const highlight = query.trial ? Number(query.trial) : null;
  const sel = h("select", { id: "review-design" }, designs.map((d) => h("option", { value: d.id, selected: d.id === designId }, `${d.id}: ${d.name}`)));
  sel.addEventListener("change", () => go("review", { design: sel.value, ...(highlight ? { trial: highlight } : {}) }));
  const bodeSpeed = h("input", { type: "number", id: "review-bode-speed", value: query.speed || "4", step: "0.5", min: "0.5", max: "10" });
  bodeSpeed.addEventListener("change", () => go("review", { design: designId, speed: bodeSpeed.value, ...(highlight ? { trial: highlight } : {}) }));
  const status = h("div", { "aria-live": "polite" }, h("span", { class: "muted" }, "computing theory and analysing trials…"));
  const eig = plotDiv("review-eig", "Weave eigenvalue against speed: theory for matching off and on, and identified values", true);
  const lean = plotDiv("review-bode-lean", "Bode gain from steer torque to lean rate");
  const fork = plotDiv("review-bode-fork", "Bode gain from steer torque to fork angle");
  const dl = h("div", { class: "row" });
  root.append(h("h1", {}, "Review: theory against the trials"),
    h("div", { class: "row" }, field("Design (plant and matching)", sel), field("Bode speed (m/s)", bodeSpeed), dl), status,
    h("div", { class: "panel" }, h("h2", {}, "Eigenvalues against speed: the weave with the trials, and the loops' capsize and castor"), eig),
    h("div", { class: "grid2" }, h("div", { class: "panel" }, h("h2", {}, "Steer torque → lean rate"), lean), h("div", { class: "panel" }, h("h2", {}, "Steer torque → fork angle"), fork)));

  const [theory, markers, runs] = await Promise.all([
    api(`/plots/designs/${designId}/theory?speeds=1:6:51&bode_speed=${Number(bodeSpeed.value)}`),
    api("/plots/review"),
    api("/diagnosis-runs"),
  ]);
  // the same design as the diagnosis sees it (sampled loop through the trials' estimator), when a run has it
  const run = runs.find((r) => r.design_revision?.design_id === designId && r.job?.status === "succeeded");
  const sampled = run ? (await api(`/diagnosis-runs/${run.id}`)).job?.result?.comparison?.weave || [] : [];
  const theorySel = h("select", { id: "review-theory" }, h("option", { value: "continuous" }, THEORY_WORDS.continuous),
    h("option", { value: "sampled", disabled: !sampled.length }, sampled.length ? `${THEORY_WORDS.sampled} (diagnosis run ${run.id})` : `${THEORY_WORDS.sampled} (run a diagnosis of this design first)`),
    h("option", { value: "both", disabled: !sampled.length }, "both"));
  theorySel.value = query.theory && sampled.length ? query.theory : "continuous";
  theorySel.addEventListener("change", () => drawEig());
  dl.before(field("Theory shown", theorySel));
  // trials recorded from the simulated bike are marked apart (own symbol and legend entry), and can be hidden
  const nSim = new Set([...markers.weave, ...markers.bode].filter((m) => m.simulated).map((m) => m.trial_id)).size;
  const showSim = h("input", { type: "checkbox", id: "review-show-simulated", checked: true, disabled: !nSim });
  showSim.addEventListener("change", async () => { await drawEig(); await drawBode(); });
  dl.before(h("label", { class: "check", title: "trials recorded from the simulated bike, not on the real one" }, showSim,
    ` show trials from the simulated bike (${nSim ? `${nSim} trial${nSim > 1 ? "s" : ""}, marked \u25c7` : "none"})`));
  // the trials' marker traces of one controller: the real ones, then (when shown) the simulated bike's apart
  function trialGroups(pts) {
    const real = pts.filter((m) => !m.simulated), sim = pts.filter((m) => m.simulated);
    return [[real, false], ...(sim.length && showSim.checked ? [[sim, true]] : [])];
  }
  root.querySelector("#review-note")?.remove();
  status.after(theoryNote("review-note"));
  const hl = highlight ? [...markers.weave, ...markers.bode].filter((m) => m.trial_id === highlight) : [];
  status.replaceChildren(h("p", {}, `${markers.weave.length} weave fits and ${markers.bode.length} Bode points from trials`,
    markers.skipped.length ? h("span", { class: "warn" }, ` · ${markers.skipped.length} trials skipped (${markers.skipped.map((s) => `${s.filename}: ${s.reason}`).join("; ")})`) : "",
    highlight ? h("span", { id: "highlight-note" }, ` · trial ${highlight} highlighted (${hl.length} values)`) : ""));

  // --- eigenvalues
  const E = theory.eigen;
  const CONT = [["off", "weave, matching off", COLORS.off, "solid"], ["on", "weave, matching on", COLORS.on, "solid"], ["reference_sil", "weave, reference + SIL", COLORS.reference_sil, "dot"]];
  async function drawEig() {
  const which = theorySel.value;
  const traces = [];
  if (which !== "sampled") {
    for (const [key, label, color, dash] of CONT) {
      for (const [part, axis, idx] of [["real", "y", 0], ["imag", "y2", 1]]) {
        traces.push({ x: E.speeds, y: E[key].weave.map((p) => p[idx]), yaxis: axis, mode: "lines", name: `${label} (continuous model)`, legendgroup: key, showlegend: part === "real",
          line: { color, dash, width: 2 }, meta: { theory: key, part, mode: "weave" }, hovertemplate: `${label}, continuous model<br>v %{x:.2f} m/s<br>${part === "real" ? "σ %{y:.3f} 1/s" : "ω %{y:.3f} rad/s"}<extra></extra>` });
      }
    }
    // the other roots of the two loops the trials ran with, so every root is on the axes
    for (const [key, words] of [["off", "matching off"], ["on", "matching on"]]) {
      const labels = E[key].labels || [];
      for (const mode of ["capsize", "castor"]) {
        const k = labels.indexOf(mode);
        if (k < 0) continue;
        traces.push({ x: E.speeds, y: E[key].real.map((r) => r[k]), yaxis: "y", mode: "lines", name: `${mode}, ${words}`, legendgroup: `${key}-${mode}`,
          line: { color: MODE_COLORS[mode], dash: key === "off" ? "dot" : "solid", width: 1.5 }, meta: { theory: key, part: "real", mode },
          hovertemplate: `${mode}, ${words}<br>v %{x:.2f} m/s<br>Re %{y:.3f} 1/s<extra></extra>` });
      }
    }
  }
  if (which !== "continuous") {
    for (const [ctl, [key, color, label]] of Object.entries(CTL)) {
      const rows = sampled.filter((w) => w.controller === ctl);
      for (const [part, axis, k] of [["real", "y", "sigma"], ["imag", "y2", "omega"]]) {
        traces.push({ x: rows.map((w) => w.speed_mps), y: rows.map((w) => w.nominal[k]), yaxis: axis, mode: "lines+markers", name: `weave, ${label} (${THEORY_WORDS.sampled})`,
          legendgroup: `s-${key}`, showlegend: part === "real", line: { color, dash: "dash", width: 2 }, marker: { symbol: "diamond", size: 7, color },
          meta: { sampled: key, part }, hovertemplate: `${label}, ${THEORY_WORDS.sampled}<br>v %{x:.2f} m/s<br>${part === "real" ? "σ %{y:.3f} 1/s" : "ω %{y:.3f} rad/s"}<extra></extra>` });
      }
    }
  }
  for (const [ctl, [key, color, label]] of Object.entries(CTL)) {
    for (const [pts, sim] of trialGroups(markers.weave.filter((m) => m.controller === ctl))) {
    for (const [part, axis, k] of [["real", "y", "sigma"], ["imag", "y2", "omega"]]) {
      traces.push({ x: pts.map((m) => m.speed_mps), y: pts.map((m) => m[k]), yaxis: axis, mode: "markers", name: sim ? `simulated bike, ${label}` : `trials, ${label}`,
        legendgroup: sim ? `sim-${key}` : `m-${key}`, showlegend: part === "real",
        marker: { color, size: sim ? 9 : 8, symbol: pts.map((m) => (m.accepted ? (sim ? "diamond-open" : "circle-open") : (sim ? "y-down-open" : "x-thin-open"))), line: { width: 2 } },
        customdata: pts.map((m) => [m.filename, m.window[0], m.window[1], m.trial_id]),
        meta: { measured: key, part, simulated: sim, trial_ids: pts.map((m) => m.trial_id) },
        hovertemplate: `${sim ? "simulated bike: " : ""}%{customdata[0]}<br>rows %{customdata[1]}–%{customdata[2]}<br>v %{x:.2f} m/s<br>${part === "real" ? "σ" : "ω"} %{y:.3f}<extra>trial %{customdata[3]}${sim ? " (simulated)" : ""}</extra>` });
    }
    }
  }
  const hw = hl.filter((m) => "sigma" in m);
  if (hw.length) for (const [axis, k] of [["y", "sigma"], ["y2", "omega"]]) {
    traces.push({ x: hw.map((m) => m.speed_mps), y: hw.map((m) => m[k]), yaxis: axis, mode: "markers", name: `trial ${highlight}`, showlegend: axis === "y",
      marker: { color: COLORS.measured, size: 13, symbol: "star" }, meta: { highlight: highlight, part: k }, hovertemplate: `trial ${highlight}<br>${k} %{y:.3f}<extra></extra>` });
  }
  const crit = which === "sampled" ? { shapes: [], annotations: [], marks: [] }
    : criticalMarks([["off", "matching off"], ["on", "matching on"]].map(([k, label]) => ({ label, weave_speed: E[k].weave_speed, capsize_speed: E[k].capsize_speed })),
      { xmin: E.speeds[0], xmax: E.speeds.at(-1) });
  root.dataset.critical = JSON.stringify(crit.marks);
  // a little room either side, so the first speed's tick label clears the lower axis's labels
  const xr = [E.speeds[0] - 0.04 * (E.speeds.at(-1) - E.speeds[0]), E.speeds.at(-1) + 0.04 * (E.speeds.at(-1) - E.speeds[0])];
  await plot(eig, traces, { grid: { rows: 2, columns: 1 }, height: 640, xaxis: { title: { text: "speed (m/s)" }, anchor: "y2", range: xr }, shapes: crit.shapes, annotations: crit.annotations,
    yaxis: { title: { text: "real part σ (1/s)" }, domain: [0.55, 1], range: rangeOf(traces, "y") }, yaxis2: { title: { text: "imaginary part ω (rad/s)" }, domain: [0, 0.45], range: rangeOf(traces, "y2") },
    margin: { l: 60, r: 20, t: 20, b: 40 } });
  root.dataset.theory = which;
  }
  await drawEig();

  // --- Bode
  const B = theory.bode;
  async function drawBode() {
  for (const [div, key, label] of [[lean, "lean_rate_db", "lean rate"], [fork, "fork_angle_db", "fork angle"]]) {
    const tr = [["off", "theory, matching off", COLORS.off], ["on", "theory, matching on", COLORS.on]].map(([k, name, color]) => ({
      x: B.frequencies_hz, y: B[k][key], mode: "lines", name, line: { color, width: 2 }, meta: { theory: k, output: key },
      hovertemplate: `${name}<br>%{x:.2f} Hz<br>%{y:.2f} dB<extra></extra>` }));
    for (const [ctl, [k, color, name]] of Object.entries(CTL)) {
      for (const [pts, sim] of trialGroups(markers.bode.filter((m) => m.controller === ctl && Math.abs((m.speed_mps ?? B.speed) - B.speed) < 0.26))) {
        tr.push({ x: pts.map((m) => m.frequency_hz), y: pts.map((m) => m[key]), mode: "markers", name: sim ? `simulated bike, ${name}` : `trials, ${name}`,
          marker: { color, size: sim ? 9 : 8, symbol: sim ? "diamond-open" : "circle-open", line: { width: 2 } },
          customdata: pts.map((m) => [m.filename, m.trial_id]), meta: { measured: k, output: key, simulated: sim, trial_ids: pts.map((m) => m.trial_id) },
          hovertemplate: `${sim ? "simulated bike: " : ""}%{customdata[0]}<br>%{x:.3f} Hz<br>%{y:.2f} dB<extra>trial %{customdata[1]}${sim ? " (simulated)" : ""}</extra>` });
      }
    }
    const hb = hl.filter((m) => key in m);
    if (hb.length) tr.push({ x: hb.map((m) => m.frequency_hz), y: hb.map((m) => m[key]), mode: "markers", name: `trial ${highlight}`, marker: { color: COLORS.measured, size: 13, symbol: "star" }, meta: { highlight, output: key } });
    await plot(div, tr, { height: 420, xaxis: { title: { text: "frequency (Hz)" }, type: "log" }, yaxis: { title: { text: `|${label} / steer torque| (dB)` } },
      title: { text: `at ${fmt(B.speed)} m/s`, font: { size: 13 } } });
  }
  }
  await drawBode();

  // --- plain against compensated tables: matching-on trials by the table that was on the bike, and the target
  const tables = await api("/gain-tables");
  const cmpDiv = plotDiv("review-compensation", "Weave against speed, matching on: trials with a plain table, with a compensated table, and reference + SIL", true);
  const tagBox = h("div", { id: "review-tags" });
  const byTable = Object.fromEntries(tables.map((t) => [t.id, t]));
  root.append(h("div", { class: "panel", id: "review-compensation-panel" }, h("h2", {}, "Plain and compensated tables against the reference"),
    h("p", { class: "muted" }, "Trials with matching on, by the gain table that was on the bike: as the bridge recorded it, or as tagged below. The target is reference + SIL."), cmpDiv, tagBox));
  const GROUPS = [["plain", "plain table", COLORS.off, (m) => m.gain_table_id !== null && m.gain_table_id !== undefined && !m.compensated, "circle-open"],
    ["compensated", "compensated table", COLORS.on, (m) => m.compensated, "diamond"],
    ["unknown", "table not known", COLORS.plant, (m) => m.gain_table_id === null || m.gain_table_id === undefined, "x-thin-open"]];
  const onPts = markers.weave.filter((m) => m.controller === "mm" && m.accepted !== false);
  const ctr = [];
  for (const [part, axis, idx, k] of [["real", "y", 0, "sigma"], ["imag", "y2", 1, "omega"]]) {
    ctr.push({ x: E.speeds, y: E.reference_sil.weave.map((p) => (p ? p[idx] : null)), yaxis: axis, mode: "lines", name: "reference + SIL (the target)", legendgroup: "ref", showlegend: part === "real",
      line: { color: COLORS.reference_sil, dash: "dot", width: 2 }, meta: { series: "reference_sil", part } });
    for (const [key, label, color, test, symbol] of GROUPS) {
      const pts = onPts.filter(test);
      if (!pts.length) continue;
      ctr.push({ x: pts.map((m) => m.speed_mps), y: pts.map((m) => m[k]), yaxis: axis, mode: "markers", name: `trials, ${label}`, legendgroup: key, showlegend: part === "real",
        marker: { color, size: 9, symbol, line: { width: 2 } }, customdata: pts.map((m) => [m.filename, m.trial_id, byTable[m.gain_table_id]?.name || "–"]),
        meta: { series: key, part, trial_ids: pts.map((m) => m.trial_id) },
        hovertemplate: `%{customdata[0]}<br>table %{customdata[2]}<br>v %{x:.2f} m/s<br>${part === "real" ? "σ" : "ω"} %{y:.3f}<extra>trial %{customdata[1]}</extra>` });
    }
  }
  await plot(cmpDiv, ctr, { grid: { rows: 2, columns: 1 }, height: 560, xaxis: { title: { text: "speed (m/s)" }, anchor: "y2" },
    yaxis: { title: { text: "real part σ (1/s)" }, domain: [0.55, 1] }, yaxis2: { title: { text: "imaginary part ω (rad/s)" }, domain: [0, 0.45] }, margin: { l: 60, r: 20, t: 20, b: 40 } });
  // uploaded trials can be tagged with their table; a recorded trial keeps what the bridge noted
  const seen = new Map();
  for (const m of [...markers.weave, ...markers.bode]) if (!seen.has(m.trial_id)) seen.set(m.trial_id, m);
  const rows = [...seen.values()].slice(0, 60);
  tagBox.replaceChildren(h("details", { id: "review-tags-details" }, h("summary", {}, `Which table was on the bike (${rows.length} trials)`), rows.length ? table([
    { label: "Trial", render: (m) => h("a", { href: `#/trial?id=${m.trial_id}` }, m.filename) },
    { label: "Matching", render: (m) => (m.controller === "mm" ? "on" : "off") },
    { label: "Table", render: (m) => {
      if (m.gain_table_source === "recorded") return h("span", {}, byTable[m.gain_table_id]?.name || "not stored here", h("span", { class: "muted small" }, " (recorded by the bridge)"));
      const sel = h("select", { id: `review-tag-${m.trial_id}`, "aria-label": `gain table of trial ${m.trial_id}` }, h("option", { value: "" }, "none / unknown"),
        tables.map((t) => h("option", { value: t.id, selected: t.id === m.gain_table_id }, `${t.id}: ${t.name}${t.compensation ? " (compensated)" : ""}`)));
      const msg = h("span", { "aria-live": "polite" });
      const save = h("button", { type: "button", class: "secondary", id: `review-tag-save-${m.trial_id}` }, "Save");
      save.addEventListener("click", async () => {
        try {
          await api(`/trials/${m.trial_id}/gain-table`, { method: "PUT", body: { gain_table_id: sel.value ? Number(sel.value) : null } });
          go("review", { ...query, design: designId, t: Date.now() });
        } catch (err) { msg.replaceChildren(errorBox(err)); }
      });
      return h("span", { class: "row" }, sel, save, msg);
    } }], rows) : h("p", { class: "muted" }, "No analysed trials.")));

  dl.replaceChildren(
    h("button", { type: "button", class: "secondary", id: "download-theory", onclick: () => {
      const rows = E.speeds.map((v, i) => [v, ...["off", "on", "reference_sil"].flatMap((k) => E[k].weave[i])]);
      download(`theory-eigen-design-${designId}.csv`, csv(["speed_mps", "off_sigma", "off_omega", "on_sigma", "on_omega", "ref_sil_sigma", "ref_sil_omega"], rows), "text/csv");
      const bode = B.frequencies_hz.map((f, i) => [f, B.off.lean_rate_db[i], B.on.lean_rate_db[i], B.off.fork_angle_db[i], B.on.fork_angle_db[i]]);
      download(`theory-bode-design-${designId}.csv`, csv(["frequency_hz", "off_lean_rate_db", "on_lean_rate_db", "off_fork_angle_db", "on_fork_angle_db"], bode), "text/csv");
    } }, "Download theory (CSV)"),
    h("button", { type: "button", class: "secondary", id: "download-markers", onclick: () => {
      // where each value came from: the real bike or the simulated one, and the gain table that was on the bike
      const origin = (m) => [m.simulated ? "simulated" : "real", m.gain_table_id ?? "", m.gain_table_id == null ? "" : (m.compensated ? "compensated" : "plain")];
      const rows = [...markers.weave.map((m) => [m.trial_id, m.filename, m.controller, m.speed_mps, m.sigma, m.omega, "", "", "", ...origin(m)]),
        ...markers.bode.map((m) => [m.trial_id, m.filename, m.controller, m.speed_mps, "", "", m.frequency_hz, m.lean_rate_db, m.fork_angle_db, ...origin(m)])];
      download("trial-values.csv", csv(["trial_id", "file", "controller", "speed_mps", "sigma", "omega", "frequency_hz", "lean_rate_db", "fork_angle_db",
        "bike", "gain_table_id", "table_kind"], rows), "text/csv");
    } }, "Download trial values (CSV)"));
  root.dataset.ready = "review";
}
