// Diagnosis: where the mismatch is, the ranked explanations in words, and before/after plots.
import { api, waitForJob } from "../api.js";
import { h, field, table, errorBox, plot, plotDiv, fmt } from "../ui.js";

export const title = "Diagnosis";

export async function render(root, query, { go }) {
  const [designs, trials, runs] = await Promise.all([api("/designs"), api("/trials"), api("/diagnosis-runs")]);
  const dSel = h("select", { id: "diag-design" }, designs.map((d) => h("option", { value: d.id }, `${d.id}: ${d.name}`)));
  const boxes = trials.map((t) => h("input", { type: "checkbox", value: t.id, id: `diag-trial-${t.id}`, checked: true }));
  const bar = h("progress", { id: "diag-progress", max: "100", value: "0", "aria-label": "diagnosis progress" });
  const stat = h("span", { id: "diag-status", "aria-live": "polite" });
  const form = h("form", { class: "panel", "aria-labelledby": "diag-title" }, h("h2", { id: "diag-title" }, "Run a diagnosis"),
    h("div", { class: "row" }, field("Design the trials were run with", dSel)),
    h("fieldset", {}, h("legend", {}, `Trials (${trials.length})`), h("div", { class: "params-pick" }, trials.map((t, i) => h("div", {}, boxes[i], h("label", { for: boxes[i].id }, t.filename))))),
    h("div", { class: "row" }, h("button", { type: "submit", id: "diag-run", disabled: !trials.length }, "Diagnose"), bar, stat));
  const runList = h("div", { class: "panel" }, h("h2", {}, "Runs"), runs.length ? table([
    { label: "Run", render: (r) => h("a", { href: `#/diagnosis?run=${r.id}` }, String(r.id)) }, { label: "Trials", render: (r) => r.trial_ids.length, num: true },
    { label: "Status", render: (r) => r.job?.status || "?" }, { label: "When", render: (r) => new Date(r.created_at).toLocaleString() }], runs) : h("p", { class: "muted" }, "No runs yet."));
  const report = h("div", { id: "diag-report" });
  root.append(h("h1", {}, "Diagnosis"), h("div", { class: "grid2" }, h("div", {}, form, runList), report));

  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const ids = boxes.filter((b) => b.checked).map((b) => Number(b.value));
    try {
      const run = await api("/diagnosis-runs", { method: "POST", body: { trial_ids: ids, design_id: Number(dSel.value) } });
      await waitForJob(run.job.id, (j) => { bar.value = Math.round(100 * j.progress); stat.textContent = `${j.status}: ${j.message || ""}`; }, { interval: 1000 });
      go("diagnosis", { run: run.id });
    } catch (err) { stat.replaceChildren(errorBox(err)); }
  });

  const runId = Number(query.run) || runs.find((r) => r.job?.status === "succeeded")?.id;
  if (runId) await drawReport(report, await api(`/diagnosis-runs/${runId}`));
  else report.append(h("div", { class: "panel" }, h("p", { class: "muted" }, "Run a diagnosis to see where theory and trials disagree and what explains it.")));
  root.dataset.ready = "diagnosis";
}

const OBS = { weave_real: "weave damping σ", weave_imag: "weave frequency ω", lean_rate_gain: "lean-rate gain", fork_angle_gain: "fork-angle gain", gain_ratio: "lean-rate / fork-angle gain ratio", lean_rate_phase: "lean-rate phase (deg)", fork_angle_phase: "fork-angle phase (deg)" };
const describe = (m) => `${OBS[m.observable] || m.observable.replace(/_/g, " ")} with matching ${m.controller === "mm" ? "on" : m.controller === "sil" ? "off" : m.controller}` +
  `${m.where ? ` over ${typeof m.where === "string" ? m.where : JSON.stringify(m.where)}` : ""}: measured ${m.size > 0 ? "above" : "below"} theory by ${fmt(Math.abs(m.size))} (z = ${fmt(m.z, 3)})`;

async function drawReport(box, run) {
  const job = run.job;
  box.append(h("div", { class: "panel" }, h("h2", {}, `Run ${run.id}`), h("p", {}, `${run.trial_ids.length} trials · job ${job?.status}`, job?.error ? h("span", { class: "bad" }, ` · ${job.error.message || JSON.stringify(job.error)}`) : "")));
  const r = job?.result;
  if (!r) return;
  const verdict = { explained: ["ok", "explained"], ambiguous: ["warn", "ambiguous"], no_significant_mismatch: ["", "no significant mismatch"] }[r.verdict] || ["", r.verdict];
  box.append(h("div", { class: "panel" }, h("h2", {}, "Where the mismatch is ", h("span", { class: `badge ${verdict[0]}` }, verdict[1])),
    r.mismatch?.length ? h("ul", { id: "diag-mismatch" }, r.mismatch.map((m) => h("li", {}, describe(m)))) : h("p", {}, "No observable differs significantly from theory.")));
  box.append(h("div", { class: "panel" }, h("h2", {}, "Ranked explanations"), h("ol", { id: "diag-ranking" }, (r.ranking || []).map((e) => h("li", {},
    h("strong", {}, e.label), ` — Δ BIC ${fmt(e.delta_bic, 3)}, error ${fmt(e.error_before, 3)} → ${fmt(e.error_after, 3)}`, h("br"), h("span", {}, e.explanation)))),
    r.separating_measurement ? h("p", { class: "warn" }, `To tell the leaders apart: ${r.separating_measurement}`) : null));
  const ba = plotDiv("diag-before-after", "Error per observable before (nominal model) and after (best explanation)");
  box.append(h("div", { class: "panel" }, h("h2", {}, "Before / after"), ba));
  const keys = Object.keys(r.fit?.nominal || {});
  await plot(ba, [
    { type: "bar", name: "before (nominal model)", x: keys, y: keys.map((k) => r.fit.nominal[k]), marker: { color: "#d97706" }, meta: { fit: "nominal" } },
    { type: "bar", name: `after (${r.ranking?.[0]?.label || "best"})`, x: keys, y: keys.map((k) => r.fit.best[k]), marker: { color: "#17733a" }, meta: { fit: "best" } },
  ], { barmode: "group", yaxis: { title: { text: "normalised error" } }, height: 380 });
  box.append(heldOutPanel(r.held_out || {}));
  if (r.comparison) await drawComparison(box, r.comparison, r.ranking?.[0]?.label || "best");
  const rk = r.ranking || [];
  const rp = plotDiv("diag-ranking-plot", "Mean error before and after each ranked explanation");
  box.append(h("div", { class: "panel" }, rp));
  await plot(rp, [{ type: "bar", orientation: "h", name: "after", y: rk.map((e) => e.label), x: rk.map((e) => e.error_after), marker: { color: "#17733a" } },
    { type: "scatter", mode: "markers", name: "before", y: rk.map((e) => e.label), x: rk.map((e) => e.error_before), marker: { color: "#d97706", size: 10, symbol: "line-ns-open" } }],
  { height: 80 + 30 * rk.length, yaxis: { autorange: "reversed", automargin: true }, xaxis: { title: { text: "mean normalised error" } } });
}

// The winner refitted without some trials and asked to predict them, beside the nominal model.
function heldOutPanel(held) {
  const items = [];
  const badge = (ok) => h("span", { class: `badge ${ok ? "ok" : "warn"}` }, ok ? "improves" : "does not improve");
  if (held.error_held_out) {
    const k = Object.keys(held.error_held_out);
    items.push(h("li", { "data-check": "bode_trials" }, "Refit without the Bode trials, Bode gains predicted: ",
      k.map((key) => `${key} ${fmt(held.error_held_out[key], 3)} dB vs nominal ${fmt(held.error_nominal[key], 3)} dB`).join(", "), " ", badge(held.improves)));
  }
  if (held.each_speed) {
    const e = held.each_speed;
    items.push(h("li", { "data-check": "each_speed" }, `Refit without each impulse speed in turn (${e.speeds.map((v) => fmt(v, 2)).join(", ")} m/s), its weave predicted: `,
      `${fmt(e.weave_error_held_out, 3)} vs nominal ${fmt(e.weave_error_nominal, 3)} rad/s `, badge(e.improves)));
  }
  if (held.each_frequency_band) {
    const e = held.each_frequency_band;
    items.push(h("li", { "data-check": "each_frequency_band" }, `Refit without each band of Bode frequencies in turn (${e.bands_hz.map(([a, b]) => `${fmt(a, 2)}–${fmt(b, 2)}`).join(", ")} Hz), its gains predicted: `,
      `${fmt(e.bode_error_held_out_db, 3)} vs nominal ${fmt(e.bode_error_nominal_db, 3)} dB `, badge(e.improves)));
  }
  return h("div", { class: "panel" }, h("h2", {}, "Held-out checks"),
    items.length ? h("ul", { id: "diag-held-out" }, items)
      : h("p", { id: "diag-held-out", class: "muted" }, "Too few conditions to hold any out (needs three impulse speeds or four Bode windows)."));
}

const CTL = { sil: "matching off", mm: "matching on" };
const COLOUR = { sil: "#1f5fa8", mm: "#a8321f" };

// Measured values (mean ± scatter per condition) beside the nominal model (dashed) and the best
// explanation (solid): the fit improving, per observable.
async function drawComparison(box, cmp, bestLabel) {
  const panel = h("div", { class: "panel" }, h("h2", {}, "Measured against both models"));
  box.append(panel);
  const weavePlot = async (id, key, title, unit) => {
    const div = plotDiv(id, `${title} against speed: trials, nominal model and ${bestLabel}`);
    panel.append(div);
    const traces = [];
    for (const ctl of [...new Set(cmp.weave.map((w) => w.controller))]) {
      const rows = cmp.weave.filter((w) => w.controller === ctl);
      const x = rows.map((w) => w.speed_mps);
      traces.push({ type: "scatter", mode: "markers", name: `trials, ${CTL[ctl] || ctl}`, x, y: rows.map((w) => w[key]),
        error_y: { type: "data", array: rows.map((w) => w[`${key}_std`]), visible: true }, marker: { color: COLOUR[ctl], size: 8 }, meta: { series: "measured", controller: ctl } },
      { type: "scatter", mode: "lines", name: `nominal, ${CTL[ctl] || ctl}`, x, y: rows.map((w) => w.nominal[key]), line: { color: COLOUR[ctl], dash: "dash" }, meta: { series: "nominal", controller: ctl } },
      { type: "scatter", mode: "lines", name: `best, ${CTL[ctl] || ctl}`, x, y: rows.map((w) => w.best[key]), line: { color: COLOUR[ctl] }, meta: { series: "best", controller: ctl } });
    }
    await plot(div, traces, { xaxis: { title: { text: "speed (m/s)" } }, yaxis: { title: { text: unit } }, height: 360 });
  };
  if (cmp.weave?.length) {
    await weavePlot("diag-cmp-sigma", "sigma", "Weave damping σ", "σ (1/s)");
    await weavePlot("diag-cmp-omega", "omega", "Weave frequency ω", "ω (rad/s)");
  }
  if (cmp.bode?.length) {
    // per controller, lean rate and fork angle: trials (with scatter), nominal (dashed), best (solid)
    const bodePlot = async (id, title, keys, scatterKey, unit) => {
      const div = plotDiv(id, `${title}: trials, nominal model and ${bestLabel}`);
      panel.append(div);
      const traces = [];
      for (const ctl of [...new Set(cmp.bode.map((b) => b.controller))]) {
        const rows = cmp.bode.filter((b) => b.controller === ctl && b[keys[0]] != null);
        const x = rows.map((b) => b.frequency_hz);
        for (const [key, label, symbol] of [[keys[0], "lean rate", "circle"], [keys[1], "fork angle", "square"]]) {
          traces.push({ type: "scatter", mode: "markers", name: `${label} trials, ${CTL[ctl] || ctl}`, x, y: rows.map((b) => b[key]),
            error_y: { type: "data", array: rows.map((b) => b[scatterKey]), visible: true }, marker: { color: COLOUR[ctl], symbol, size: 8 }, meta: { series: "measured", controller: ctl, output: key } },
          { type: "scatter", mode: "lines", name: `${label} nominal, ${CTL[ctl] || ctl}`, x, y: rows.map((b) => b.nominal[key]), line: { color: COLOUR[ctl], dash: "dash" }, meta: { series: "nominal", controller: ctl, output: key } },
          { type: "scatter", mode: "lines", name: `${label} best, ${CTL[ctl] || ctl}`, x, y: rows.map((b) => b.best[key]), line: { color: COLOUR[ctl] }, meta: { series: "best", controller: ctl, output: key } });
        }
      }
      await plot(div, traces, { xaxis: { title: { text: "frequency (Hz)" } }, yaxis: { title: { text: unit } }, height: 400 });
    };
    await bodePlot("diag-cmp-bode", "Gains from hand torque", ["lean_rate_db", "fork_angle_db"], "scatter_db", "gain (dB)");
    if (cmp.bode.some((b) => b.lean_rate_deg != null)) {
      await bodePlot("diag-cmp-phase", "Phases relative to hand torque", ["lean_rate_deg", "fork_angle_deg"], "scatter_deg", "phase (deg)");
    }
  }
}
