// Diagnosis: where the mismatch is, the ranked explanations in words, and before/after plots.
import { api, waitForJob } from "../api.js";
import { h, field, table, errorBox, plot, plotDiv, fmt, progressWords, csv, download, COLORS } from "../ui.js";
import { jobErrorText, stageWords, effectWords, explanationWords, words, band, THEORY_WORDS, theoryNote } from "../words.js";
import { provenance, provenanceOf } from "../trials-common.js";

export const title = "Diagnosis";

// Why a trial cannot go into a diagnosis as it is stored (null: it can).
export function unusable(t) {
  if (t.archived) return "archived";
  if (!t.kind) return "its kind (impulse or sine) is unknown";
  if (!t.controller) return "its controller (matching on or off) is unknown";
  if (t.speed_mps === null || t.speed_mps === undefined) return "its speed is unknown";
  if (t.kind === "sine" && (t.frequency_hz === null || t.frequency_hz === undefined)) return "its sine frequency is unknown";
  if (t.review_status === "rejected") return "it was rejected in review";
  return null;
}

export async function render(root, query, { go }) {
  let stopped = false;
  const [designs, allTrials, runs] = await Promise.all([api("/designs"), api("/trials"), api("/diagnosis-runs")]);
  const trials = allTrials.filter((t) => !t.archived);
  const dSel = h("select", { id: "diag-design" }, designs.map((d) => h("option", { value: d.id }, `${d.id}: ${d.name}`)));
  const why = Object.fromEntries(trials.map((t) => [t.id, unusable(t)]));
  const boxes = trials.map((t) => h("input", { type: "checkbox", value: t.id, id: `diag-trial-${t.id}`, checked: !why[t.id], disabled: !!why[t.id] }));
  const usableCount = trials.filter((t) => !why[t.id]).length;
  const bar = h("progress", { id: "diag-progress", max: "100", value: "0", "aria-label": "diagnosis progress" });
  const stat = h("span", { id: "diag-status", "aria-live": "polite" });
  const runBtn = h("button", { type: "submit", id: "diag-run", disabled: !usableCount }, "Diagnose");
  const picker = h("table", { id: "diag-trials", class: "compact" },
    h("thead", {}, h("tr", {}, ["", "Trial", "Kind", "Speed (m/s)", "Source"].map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, trials.map((t, i) => h("tr", { class: why[t.id] ? "left-out" : "" },
      h("td", {}, boxes[i]),
      h("td", {}, h("label", { for: boxes[i].id }, t.filename), why[t.id] ? h("div", { class: "warn small", id: `diag-why-${t.id}` }, "left out: ", why[t.id], " · ",
        h("a", { href: `#/trial?id=${t.id}` }, "fix it on the trial page")) : null),
      h("td", {}, trialKind(t)), h("td", { class: "num" }, fmt(t.speed_mps)), h("td", {}, provenance(t))))));
  const leftOut = trials.length - usableCount;
  const form = h("form", { class: "panel", "aria-labelledby": "diag-title" }, h("h2", { id: "diag-title" }, "Run a diagnosis"),
    h("div", { class: "row" }, field("Design the trials were run with", dSel)),
    h("fieldset", {}, h("legend", {}, `Trials: ${usableCount} of ${trials.length} ticked`),
      leftOut ? h("p", { class: "warn", id: "diag-left-out" }, `${leftOut} trial${leftOut > 1 ? "s are" : " is"} left out; the reason is under ${leftOut > 1 ? "each" : "it"}.`) : null,
      trials.length ? h("div", { class: "scroll" }, picker) : h("p", { class: "muted" }, "No trials yet: upload recordings on the Trials page.")),
    h("div", { class: "row" }, runBtn, bar, stat));
  const runList = h("div", { class: "panel" }, h("h2", {}, "Runs"), runs.length ? table([
    { label: "Run", render: (r) => h("a", { href: `#/diagnosis?run=${r.id}` }, String(r.id)) }, { label: "Trials", render: (r) => r.trial_ids.length, num: true },
    { label: "Status", render: (r) => r.job?.status || "?" }, { label: "When", render: (r) => new Date(r.created_at).toLocaleString() }], runs) : h("p", { class: "muted" }, "No runs yet."));
  const report = h("div", { id: "diag-report" });
  root.append(h("h1", {}, "Diagnosis"), h("div", { class: "grid2" }, h("div", { class: "no-print" }, form, runList), report));

  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const ids = boxes.filter((b) => b.checked && !b.disabled).map((b) => Number(b.value));
    if (!ids.length) { stat.replaceChildren(errorBox("Tick at least one trial.")); return; }
    runBtn.disabled = true;
    try {
      const run = await api("/diagnosis-runs", { method: "POST", body: { trial_ids: ids, design_id: Number(dSel.value) } });
      const job = await waitForJob(run.job.id, (j) => {
        const p = progressWords(j, stageWords);
        bar.value = p.percent; stat.textContent = p.text;
      }, { interval: 1000 });
      if (stopped) return;
      if (job.status === "succeeded") go("diagnosis", { run: run.id });
      else stat.replaceChildren(errorBox(`The diagnosis ${job.status}: ${jobErrorText(job)}`));
    } catch (err) { stat.replaceChildren(errorBox(err)); }
    runBtn.disabled = !usableCount;
  });

  const runId = Number(query.run) || runs.find((r) => r.job?.status === "succeeded")?.id;
  if (runId) await drawReport(report, await api(`/diagnosis-runs/${runId}`), allTrials, query);
  else report.append(h("div", { class: "panel" }, h("p", { class: "muted" }, "Run a diagnosis to see where theory and trials disagree and what explains it.")));
  root.dataset.ready = "diagnosis";
  return () => { stopped = true; };
}

const trialKind = (t) => (t.kind ? `${t.kind}${t.kind === "sine" && t.frequency_hz ? ` ${fmt(t.frequency_hz)} Hz` : ""}, matching ${({ sil: "off", mm: "on" })[t.controller] || "?"}` : "unknown");

const CTLW = (c) => (c === "mm" ? "matching on" : c === "sil" ? "matching off" : c);
const UNITS = { weave_real: "1/s", weave_imag: "rad/s", lean_rate_gain: "dB", fork_angle_gain: "dB", gain_ratio: "dB", lean_rate_phase: "deg", fork_angle_phase: "deg" };
function where(w) {
  if (!w) return "";
  if (typeof w === "string") return ` at ${w.replace(/_/g, " ").replace(/\b(\d[\d.]*)-\1\b/g, "$1").replace(/(\d)-(\d)/g, "$1–$2")}`;
  const parts = [];
  if (Array.isArray(w.speed_mps)) parts.push(`${fmt(w.speed_mps[0], 3)}–${fmt(w.speed_mps[1], 3)} m/s`.replace(/^(\S+)–\1 /, "$1 "));
  if (Array.isArray(w.frequency_hz)) parts.push(band(w.frequency_hz[0], w.frequency_hz[1], fmt));
  for (const [k, v] of Object.entries(w)) if (!["speed_mps", "frequency_hz"].includes(k)) parts.push(`${words(k)} ${Array.isArray(v) ? v.map((x) => fmt(x, 3)).join("–") : fmt(v, 3)}`);
  return parts.length ? ` over ${parts.join(", ")}` : "";
}
const describe = (m) => `${words(m.observable)} with ${CTLW(m.controller)}${where(m.where)}: measured ${m.size > 0 ? "above" : "below"} theory by ${fmt(Math.abs(m.size))}${UNITS[m.observable] ? ` ${UNITS[m.observable]}` : ""} (${fmt(Math.abs(m.z), 2)} standard errors)`;

async function drawReport(box, run, trials, query) {
  const job = run.job;
  const byId = Object.fromEntries(trials.map((t) => [t.id, t]));
  const used = run.trial_ids.map((id) => byId[id]).filter(Boolean);
  const sim = used.filter((t) => provenanceOf(t).simulated).length;
  box.append(h("div", { class: "panel" }, h("h2", {}, `Run ${run.id}`, h("span", { class: "print-only" }, ` · design ${run.design_revision?.design_id ?? "?"} v${run.design_revision?.version ?? "?"}`)),
    h("p", {}, `${run.trial_ids.length} trials · ${job?.status === "succeeded" ? "finished" : job?.status}`, sim ? h("span", { class: "warn" }, ` · ${sim} of them simulated`) : "",
      job?.error ? h("span", { class: "bad" }, ` · ${jobErrorText(job)}`) : ""),
    h("details", {}, h("summary", {}, "Trials in this run"), h("ul", { class: "plain", id: "diag-run-trials" }, used.map((t) => h("li", {}, `${t.id}: ${t.filename} `, provenance(t))))),
    job?.result ? h("div", { class: "row no-print" },
      h("button", { type: "button", class: "secondary", id: "diag-download-json", onclick: () => download(`diagnosis-run-${run.id}.json`, JSON.stringify(job.result, null, 1), "application/json") }, "Download report (JSON)"),
      h("button", { type: "button", class: "secondary", id: "diag-print", onclick: () => window.print() }, "Print report / save as PDF")) : null));
  const r = job?.result;
  if (!r) return;
  const verdict = { explained: ["ok", "explained"], ambiguous: ["warn", "ambiguous"], no_significant_mismatch: ["", "no significant mismatch"], within_parameter_uncertainty: ["", "within parameter uncertainty"] }[r.verdict] || ["", words(r.verdict)];
  box.append(h("div", { class: "panel" }, h("h2", {}, "Where the mismatch is ", h("span", { class: `badge ${verdict[0]}` }, verdict[1])),
    r.mismatch?.length ? h("ul", { id: "diag-mismatch" }, r.mismatch.map((m) => h("li", {}, describe(m)))) : h("p", {}, "No observable differs significantly from theory."),
    r.parameter_uncertainty?.sentence ? h("p", { id: "diag-parameter-uncertainty" }, stageWords(r.parameter_uncertainty.sentence)) : null));
  const rk = r.ranking || [];
  box.append(h("div", { class: "panel" }, h("h2", {}, "Ranked explanations"), h("ol", { id: "diag-ranking" }, rk.map((e) => h("li", {},
    h("strong", {}, capital(effectWords(e.label))), ` — Δ BIC ${fmt(e.delta_bic, 3)}, error ${fmt(e.error_before, 3)} → ${fmt(e.error_after, 3)}`, h("br"), h("span", {}, explanationWords(e.explanation))))),
    r.separating_measurement ? h("p", { class: "warn" }, `To tell the leaders apart: ${r.separating_measurement}`) : null,
    h("button", { type: "button", class: "secondary no-print", id: "diag-download-ranking", onclick: () => download(`diagnosis-run-${run.id}-ranking.csv`,
      csv(["rank", "explanation", "effect_label", "delta_bic", "error_before", "error_after"], rk.map((e, i) => [i + 1, effectWords(e.label), e.label, e.delta_bic, e.error_before, e.error_after])), "text/csv") },
    "Download ranking (CSV)")));
  const ba = plotDiv("diag-before-after", "Error per observable before (nominal model) and after (best explanation)");
  box.append(h("div", { class: "panel" }, h("h2", {}, "Before / after"), ba));
  const keys = Object.keys(r.fit?.nominal || {});
  const best = capital(effectWords(rk[0]?.label)) || "best";
  await plot(ba, [
    { type: "bar", name: "before (nominal model)", x: keys.map((k) => wrap(words(k), 16)), y: keys.map((k) => r.fit.nominal[k]), marker: { color: "#d97706" }, meta: { fit: "nominal" } },
    { type: "bar", name: "after (the best explanation, first above)", x: keys.map((k) => wrap(words(k), 16)), y: keys.map((k) => r.fit.best[k]), marker: { color: "#17733a" }, meta: { fit: "best" } },
  ], { barmode: "group", yaxis: { title: { text: "normalised error" } }, xaxis: { tickangle: 0 }, height: 400 });
  box.append(heldOutPanel(r.held_out || {}));
  if (r.comparison) await drawComparison(box, r.comparison, best, run, query);
  const rp = plotDiv("diag-ranking-plot", "Mean error before and after each ranked explanation");
  box.append(h("div", { class: "panel" }, h("h2", {}, "Error of each explanation"), rp));
  const names = rk.map((e, i) => wrap(`${i + 1}. ${capital(effectWords(e.label))}`, 44));
  const lines = Math.max(1, ...names.map((t) => t.split("<br>").length));
  await plot(rp, [{ type: "bar", orientation: "h", name: "after", y: names, x: rk.map((e) => e.error_after), marker: { color: "#17733a" }, meta: { series: "after" } },
    { type: "scatter", mode: "markers", name: "before", y: names, x: rk.map((e) => e.error_before), marker: { color: "#d97706", size: 10, symbol: "line-ns-open" }, meta: { series: "before" } }],
  { height: 110 + rk.length * (17 * lines + 12), yaxis: { autorange: "reversed", automargin: true, tickfont: { size: 12 } }, xaxis: { title: { text: "mean normalised error" } }, margin: { l: 20, r: 20, t: 20, b: 40 } });
  if (job.status === "succeeded") await closeTheLoop(box, run, trials);
}

// --- after the diagnosis: the compensated table, and the model checked against other trials ------
const hash12 = (x) => (x ? String(x).slice(0, 12) : "–");
const pct = (x) => (x === null || x === undefined ? "–" : `${fmt(100 * x, 3)} %`);

// The contract's compensation block in words (entries absent are the identity).
export function blockWords(b) {
  const out = [];
  if (!b) return out;
  if (b.fork_encoder_scale !== undefined) out.push(`fork encoder reading divided by ${fmt(b.fork_encoder_scale)}`);
  if (b.lean_rate_gyro_scale !== undefined) out.push(`lean-rate gyro reading divided by ${fmt(b.lean_rate_gyro_scale)}`);
  if (b.speed_sensor) out.push(`speed corrected for a sensor reading ${fmt(b.speed_sensor.slope)} v ${b.speed_sensor.offset < 0 ? "−" : "+"} ${fmt(Math.abs(b.speed_sensor.offset))} m/s`);
  if (b.motor_torque_gain !== undefined) out.push(`motor torque command divided by ${fmt(b.motor_torque_gain)}`);
  if (b.steer_viscous_friction !== undefined) out.push(`viscous steer friction ${fmt(b.steer_viscous_friction)} N m s/rad added back`);
  if (b.steer_coulomb_friction) out.push(`Coulomb friction ${fmt(b.steer_coulomb_friction.tau)} N m cancelled (tanh width ${fmt(b.steer_coulomb_friction.width)} rad/s)`);
  return out;
}

async function closeTheLoop(box, run, trials) {
  let model;
  try { model = await api(`/diagnosis-runs/${run.id}/model`); } catch (err) {
    box.append(h("div", { class: "panel", id: "diag-compensation" }, h("h2", {}, "Compensated gains"), errorBox(err))); return;
  }
  const [tables, validations] = await Promise.all([api(`/diagnosis-runs/${run.id}/gain-tables`), api(`/diagnosis-runs/${run.id}/validations`)]);
  const effects = model.effects.length ? model.effects.map((e) => `${effectWords(e.effect)} (${Object.entries(e.parameters).map(([k, v]) => `${k} ${fmt(v)}, 95 % ${fmt(e.ci95[k]?.[0])}–${fmt(e.ci95[k]?.[1])}`).join("; ")})`).join(", ")
    : "none: the nominal model (nothing to compensate)";
  const name = h("input", { id: "diag-comp-name", value: `compensated for run ${run.id}`, size: 28, maxlength: 200 });
  const btn = h("button", { type: "button", id: "diag-compensate" }, "Compensate");
  const bar = h("progress", { id: "diag-comp-progress", max: "100", value: "0", "aria-label": "compensation progress" });
  const stat = h("span", { id: "diag-comp-status", "aria-live": "polite" });
  const out = h("div", { id: "diag-comp-result" });
  box.append(h("div", { class: "panel", id: "diag-compensation" }, h("h2", {}, "Compensated gains"),
    h("p", { id: "diag-model" }, `The diagnosed model (design ${model.design_revision.design_id} v${model.design_revision.version}, plant ${model.plant_revision.bicycle_id} v${model.plant_revision.version}, ${model.trial_ids.length} trials): ${effects}.`),
    h("p", { class: "muted" }, "Compensate designs a gain table for the bike as diagnosed — sensor and motor errors inverted, friction cancelled, the rest re-designed against the 100 Hz loop — so that its weave comes as close as it can to the reference + SIL. It is stored as a new gain table tied to this run; the safety gate judges it under the nominal and the diagnosed model before any push."),
    h("div", { class: "row no-print" }, field("New table's name", name), btn, bar, stat), out));
  btn.addEventListener("click", async () => {
    btn.disabled = true; stat.textContent = "queued";
    try {
      const job = await api(`/diagnosis-runs/${run.id}/compensations`, { method: "POST", body: { name: name.value.trim() || `compensated for run ${run.id}` } });
      const done = await waitForJob(job.id, (j) => { const p = progressWords(j); bar.value = p.percent; stat.textContent = p.text; }, { interval: 500 });
      if (done.status !== "succeeded") { stat.replaceChildren(errorBox(`The compensation ${done.status}: ${jobErrorText(done)}`)); btn.disabled = false; return; }
      bar.value = 100;
      stat.replaceChildren(h("span", { class: "ok" }, done.result.created ? `stored as table ${done.result.gain_table_id}` : `the same table is already stored (${done.result.gain_table_id})`));
      await drawCompensation(out, await api(`/gain-tables/${done.result.gain_table_id}`));
    } catch (err) { stat.replaceChildren(errorBox(err)); }
    btn.disabled = false;
  });
  if (tables.length) await drawCompensation(out, tables.at(-1));
  box.append(validationPanel(run, trials, validations));
}

async function drawCompensation(out, table) {
  const c = table.compensation || {};
  const p = c.predicted || { speeds: [] };
  const block = blockWords(c.block);
  const sigma = plotDiv("diag-comp-sigma", "Predicted weave damping against speed: reference + SIL, the diagnosed bike with the plain and with the compensated table");
  const omega = plotDiv("diag-comp-omega", "Predicted weave frequency against speed: reference + SIL, the diagnosed bike with the plain and with the compensated table");
  const rows = p.speeds.map((v, i) => ({ v, plain: p.error_plain[i], comp: p.error_compensated[i] }));
  out.replaceChildren(
    h("p", { id: "diag-comp-table" }, `Table ${table.id} “${table.name}” (sha256 `, h("code", {}, hash12(table.content_hash)), `, ${table.speeds.length} rows). The firmware runs it with: `,
      block.length ? block.join("; ") : "no compensation entries (the gains alone are re-designed)", "."),
    h("h3", {}, "Predicted weave (matching on) before and after"), sigma, omega,
    h("details", {}, h("summary", {}, "Weave error against reference + SIL per speed"), table_([{ label: "Speed (m/s)", num: true, render: (r) => fmt(r.v, 3) },
      { label: "Plain table", num: true, render: (r) => pct(r.plain) }, { label: "Compensated table", num: true, render: (r) => pct(r.comp) }], rows, "diag-comp-errors")),
    h("h3", {}, "What remains uncompensable"),
    c.uncompensable?.length ? h("ul", { id: "diag-uncompensable" }, c.uncompensable.map((u) => h("li", {}, effectWordsIn(u))))
      : h("p", { id: "diag-uncompensable" }, "Nothing: every effect found is inverted or cancelled by the block."),
    c.notes?.length ? h("details", {}, h("summary", {}, "How each effect was handled"), h("ul", { id: "diag-comp-notes" }, c.notes.map((n) => h("li", {}, stageWords(n))))) : null,
    h("p", {}, h("a", { id: "diag-comp-link", href: `#/gains?table=${table.id}` }, `Go to table ${table.id} on the gains page to push it →`)));
  const SERIES = [["reference_sil", "reference + SIL (the target)", COLORS.reference_sil, "solid"], ["plain", "diagnosed bike, plain table", COLORS.off, "dash"],
    ["compensated", "diagnosed bike, compensated table", COLORS.on, "solid"]];
  for (const [div, idx, unit] of [[sigma, 0, "σ (1/s)"], [omega, 1, "ω (rad/s)"]]) {
    await plot(div, SERIES.map(([key, label, color, dash]) => ({ type: "scatter", mode: "lines+markers", name: label, x: p.speeds, y: p[key].map((z) => (z ? z[idx] : null)),
      // the target drawn wide and pale underneath, so a compensated line lying on it still shows it
      line: key === "reference_sil" ? { color, width: 7 } : { color, dash, width: 2 }, opacity: key === "reference_sil" ? 0.35 : 1,
      marker: { size: key === "reference_sil" ? 1 : 5, color }, meta: { series: key, part: idx ? "imag" : "real" },
      hovertemplate: `${label}<br>v %{x:.2f} m/s<br>${idx ? "ω %{y:.3f} rad/s" : "σ %{y:.3f} 1/s"}<extra></extra>` })),
    { xaxis: { title: { text: "speed (m/s)" } }, yaxis: { title: { text: unit } }, height: 330 });
  }
}

const effectWordsIn = (sentence) => String(sentence).replace(/^(\w+)( \()/, (_, name, rest) => `${capital(effectWords(name))}${rest}`);
const table_ = (cols, rows, id) => { const t = table(cols, rows); t.id = id; return t; };

// "Check against trials": the run's model predicting other trials, beside the nominal model.
function validationPanel(run, trials, validations) {
  const usable = trials.filter((t) => !unusable(t));
  const boxes = usable.map((t) => h("input", { type: "checkbox", value: t.id, id: `diag-val-trial-${t.id}`, checked: !run.trial_ids.includes(t.id) }));
  const btn = h("button", { type: "button", id: "diag-validate", disabled: !usable.length }, "Check against trials");
  const bar = h("progress", { id: "diag-val-progress", max: "100", value: "0", "aria-label": "validation progress" });
  const stat = h("span", { id: "diag-val-status", "aria-live": "polite" });
  const out = h("div", { id: "diag-val-result" });
  const panel = h("div", { class: "panel", id: "diag-validation" }, h("h2", {}, "Check the model against trials"),
    h("p", { class: "muted" }, "Predict other trials with this run's model and with the nominal one: a model that explains the bike predicts trials it was not fitted to better than the nominal model does. Ticked: the trials the run did not use."),
    usable.length ? h("div", { class: "scroll" }, h("table", { class: "compact", id: "diag-val-trials" }, h("tbody", {}, usable.map((t, i) => h("tr", {},
      h("td", {}, boxes[i]), h("td", {}, h("label", { for: boxes[i].id }, t.filename)), h("td", {}, trialKind(t)), h("td", { class: "num" }, fmt(t.speed_mps)),
      h("td", { class: "muted small" }, run.trial_ids.includes(t.id) ? "fitted on" : "")))))) : h("p", { class: "muted" }, "No usable trials."),
    h("div", { class: "row no-print" }, btn, bar, stat), out);
  btn.addEventListener("click", async () => {
    const ids = boxes.filter((b) => b.checked).map((b) => Number(b.value));
    if (!ids.length) { stat.replaceChildren(errorBox("Tick at least one trial.")); return; }
    btn.disabled = true; stat.textContent = "queued";
    try {
      const job = await api(`/diagnosis-runs/${run.id}/validations`, { method: "POST", body: { trial_ids: ids } });
      const done = await waitForJob(job.id, (j) => { const p = progressWords(j); bar.value = p.percent; stat.textContent = p.text; }, { interval: 500 });
      bar.value = 100;
      if (done.status === "succeeded") { stat.replaceChildren(h("span", { class: "ok" }, "done")); drawValidation(out, done); }
      else stat.replaceChildren(errorBox(`The check ${done.status}: ${jobErrorText(done)}`));
    } catch (err) { stat.replaceChildren(errorBox(err)); }
    btn.disabled = false;
  });
  const last = validations.find((j) => j.status === "succeeded");
  if (last) drawValidation(out, last);
  return panel;
}

function drawValidation(out, job) {
  const r = job.result;
  const keys = Object.keys(r.fit?.nominal || {});
  const rows = keys.map((k) => ({ k, n: r.fit.nominal[k], b: r.fit.best[k] }));
  out.replaceChildren(h("p", { id: "diag-val-summary" }, `Job ${job.id}: ${r.trial_ids.length} trials (${r.observations.weave} weave and ${r.observations.bode} Bode observations). The diagnosed model `,
    h("span", { class: `badge ${r.improves ? "ok" : "warn"}` }, r.improves ? "predicts them better" : "does not predict every measure better"), " than the nominal model."),
  table_([{ label: "Measure", render: (x) => explanationWords(words(x.k)) }, { label: "Nominal model", num: true, render: (x) => fmt(x.n, 4) },
    { label: "Diagnosed model", num: true, render: (x) => fmt(x.b, 4) },
    { label: "", render: (x) => (x.n === null || x.b === null ? "" : h("span", { class: x.b < x.n ? "ok" : "warn" }, x.b < x.n ? "better" : "not better")) }], rows, "diag-val-fit"));
}

const capital = (t) => (t ? t[0].toUpperCase() + t.slice(1) : t);
// Break a long label into lines of at most n characters (plotly draws <br> as a line break).
function wrap(text, n) {
  const out = [];
  let line = "";
  for (const w of String(text).split(" ")) {
    if (line && (line + " " + w).length > n) { out.push(line); line = w; } else line = line ? `${line} ${w}` : w;
  }
  if (line) out.push(line);
  return out.join("<br>");
}

// The winner refitted without some trials and asked to predict them, beside the nominal model.
function heldOutPanel(held) {
  const items = [];
  const badge = (ok) => h("span", { class: `badge ${ok ? "ok" : "warn"}` }, ok ? "improves" : "does not improve");
  if (held.error_held_out) {
    const k = Object.keys(held.error_held_out);
    items.push(h("li", { "data-check": "bode_trials" }, "Refit without the Bode trials, Bode gains predicted: ",
      k.map((key) => `${words(key)} ${fmt(held.error_held_out[key], 3)} dB vs nominal ${fmt(held.error_nominal[key], 3)} dB`).join(", "), " ", badge(held.improves)));
  }
  if (held.each_speed) {
    const e = held.each_speed;
    items.push(h("li", { "data-check": "each_speed" }, `Refit without each impulse speed in turn (${e.speeds.map((v) => fmt(v, 2)).join(", ")} m/s), its weave predicted: `,
      `${fmt(e.weave_error_held_out, 3)} vs nominal ${fmt(e.weave_error_nominal, 3)} 1/s `, badge(e.improves)));
  }
  if (held.each_frequency_band) {
    const e = held.each_frequency_band;
    items.push(h("li", { "data-check": "each_frequency_band" }, `Refit without each band of Bode frequencies in turn (${e.bands_hz.map(([a, b]) => band(a, b, fmt)).join(", ")}), its gains predicted: `,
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
async function drawComparison(box, cmp, bestLabel, run, query) {
  // the continuous model of the same design, to show beside the sampled nominal on request
  const designId = run.design_revision?.design_id;
  const speeds = (cmp.weave || []).map((w) => w.speed_mps);
  let cont = null;
  if (designId && speeds.length) {
    const lo = Math.max(0.1, Math.min(...speeds) - 0.5), hi = Math.max(...speeds) + 0.5;
    try { cont = (await api(`/plots/designs/${designId}/theory?speeds=${lo.toFixed(2)}:${hi.toFixed(2)}:41&version=${run.design_revision.version}`)).eigen; } catch { cont = null; }
  }
  const theorySel = h("select", { id: "diag-theory" }, h("option", { value: "sampled" }, `nominal: ${THEORY_WORDS.sampled}`),
    h("option", { value: "continuous", disabled: !cont }, `nominal: ${THEORY_WORDS.continuous}`), h("option", { value: "both", disabled: !cont }, "both"));
  theorySel.value = ["continuous", "both"].includes(query?.theory) && cont ? query.theory : "sampled";
  const panel = h("div", { class: "panel" }, h("h2", {}, "Measured against both models"),
    h("div", { class: "row no-print" }, field("Theory shown", theorySel),
      h("button", { type: "button", class: "secondary", id: "diag-download-comparison", onclick: () => download(`diagnosis-run-${run.id}-comparison.csv`, comparisonCsv(cmp), "text/csv") },
        "Download plotted values (CSV)")),
    theoryNote("diag-theory-note"));
  box.append(panel);
  const weaveDivs = [];
  const visibility = () => {
    const v = theorySel.value;
    for (const div of weaveDivs) {
      const vis = div.data.map((t) => (t.meta?.series === "nominal" ? (v === "continuous" ? "legendonly" : true) : t.meta?.series === "continuous" ? (v === "sampled" ? "legendonly" : true) : true));
      Plotly.restyle(div, { visible: vis });
    }
    box.dataset.theory = v;
  };
  theorySel.addEventListener("change", visibility);
  const weavePlot = async (id, key, title, unit) => {
    const div = plotDiv(id, `${title} against speed: trials, nominal model and ${bestLabel}`);
    panel.append(div);
    const traces = [];
    for (const ctl of [...new Set(cmp.weave.map((w) => w.controller))]) {
      const rows = cmp.weave.filter((w) => w.controller === ctl);
      const x = rows.map((w) => w.speed_mps);
      traces.push({ type: "scatter", mode: "markers", name: `trials, ${CTL[ctl] || ctl}`, x, y: rows.map((w) => w[key]),
        error_y: { type: "data", array: rows.map((w) => w[`${key}_std`]), visible: true }, marker: { color: COLOUR[ctl], size: 8 }, meta: { series: "measured", controller: ctl } },
      { type: "scatter", mode: "lines", name: `nominal (sampled), ${CTL[ctl] || ctl}`, x, y: rows.map((w) => w.nominal[key]), line: { color: COLOUR[ctl], dash: "dash" }, meta: { series: "nominal", controller: ctl } },
      { type: "scatter", mode: "lines", name: `best, ${CTL[ctl] || ctl}`, x, y: rows.map((w) => w.best[key]), line: { color: COLOUR[ctl] }, meta: { series: "best", controller: ctl } });
      const loop = cont?.[ctl === "mm" ? "on" : "off"];
      if (loop) traces.push({ type: "scatter", mode: "lines", name: `nominal (continuous), ${CTL[ctl] || ctl}`, x: cont.speeds, y: loop.weave.map((p) => (p ? p[key === "sigma" ? 0 : 1] : null)),
        line: { color: COLOUR[ctl], dash: "dot", width: 1.5 }, meta: { series: "continuous", controller: ctl } });
    }
    await plot(div, traces, { xaxis: { title: { text: "speed (m/s)" } }, yaxis: { title: { text: unit } }, height: 380 });
    weaveDivs.push(div);
  };
  if (cmp.weave?.length) {
    await weavePlot("diag-cmp-sigma", "sigma", "Weave damping σ", "σ (1/s)");
    await weavePlot("diag-cmp-omega", "omega", "Weave frequency ω", "ω (rad/s)");
    visibility();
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

// Every plotted number of the comparison: one row per condition, trials, nominal (sampled) and best.
function comparisonCsv(cmp) {
  const rows = [];
  for (const w of cmp.weave || []) {
    rows.push(["weave", w.controller, w.speed_mps, "", "sigma_1_per_s", w.sigma, w.sigma_std, w.nominal?.sigma, w.best?.sigma]);
    rows.push(["weave", w.controller, w.speed_mps, "", "omega_rad_per_s", w.omega, w.omega_std, w.nominal?.omega, w.best?.omega]);
  }
  for (const b of cmp.bode || []) {
    for (const [key, sc] of [["lean_rate_db", "scatter_db"], ["fork_angle_db", "scatter_db"], ["lean_rate_deg", "scatter_deg"], ["fork_angle_deg", "scatter_deg"]]) {
      if (b[key] === undefined || b[key] === null) continue;
      rows.push(["bode", b.controller, b.speed_mps ?? "", b.frequency_hz, key, b[key], b[sc], b.nominal?.[key], b.best?.[key]]);
    }
  }
  return csv(["kind", "controller", "speed_mps", "frequency_hz", "quantity", "measured", "measured_scatter", "nominal_sampled", "best"], rows);
}
