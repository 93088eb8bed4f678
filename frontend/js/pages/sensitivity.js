// Sensitivity of the match: which measurement errors spoil a reference design (thesis Figures
// 4-1 to 4-3, one-at-a-time) next to the Sobol indices (all parameters wrong at once), and the
// measurement precision that keeps the match within a chosen tolerance. Runs `match_sensitivity`.
import { api, waitForJob } from "../api.js";
import { jobErrorText } from "../words.js";
import { h, field, table, errorBox, plot, plotDiv, fmt, markReady, progressWords, csv, download } from "../ui.js";
import { PARAMS, shownUnit, toShown } from "../params.js";

export const title = "Sensitivity";

const METRICS = [
  { key: "eigenvalue_error", label: "eigenvalue error", unit: "1/s" },
  { key: "bode_error", label: "Bode error", unit: "dB" },
];
// the three one-at-a-time summaries, in the thesis's figure order
const SUMMARIES = [
  { key: "slope", label: "slope (Fig. 4-1)", long: "error per unit change of the parameter" },
  { key: "error_20pct", label: "error at ±20 % (Fig. 4-2)", long: "error when the value is 20 % off" },
  { key: "max_error", label: "max error within uncertainty (Fig. 4-3)", long: "largest error within the measurement uncertainty" },
];
const RANK_BY = [...SUMMARIES.map((s) => ({ key: s.key, label: s.label })), { key: "ST", label: "Sobol total index" }, { key: "S1", label: "Sobol first-order index" }];
const SOBOL_N = [32, 64, 128, 256, 512, 1024, 2048];
const label = (name) => PARAMS.find((p) => p.name === name)?.label || name;

export async function render(root, query, { go }) {
  let stopped = false;
  const stop = () => { stopped = true; };
  const [designs, jobs] = await Promise.all([api("/designs"), api("/jobs?limit=200")]);
  const runs = jobs.filter((j) => j.kind === "match_sensitivity");

  const dSel = h("select", { id: "sens-design" }, designs.map((d) => h("option", { value: d.id }, `${d.id}: ${d.name}`)));
  if (query.design) dSel.value = query.design;
  const nSel = h("select", { id: "sens-n" }, SOBOL_N.map((n) => h("option", { value: n, selected: n === 256 }, String(n))));
  const tolEig = h("input", { id: "sens-tol-eig", type: "number", min: "0", step: "any", value: "0.2", required: true });
  const tolBode = h("input", { id: "sens-tol-bode", type: "number", min: "0", step: "any", value: "1", required: true });
  const runBtn = h("button", { type: "submit", id: "sens-run", disabled: !designs.length }, "Run study");
  const cancelBtn = h("button", { type: "button", id: "sens-cancel", class: "secondary", disabled: true }, "Cancel");
  const bar = h("progress", { id: "sens-progress", max: "100", value: "0", "aria-label": "sensitivity study progress" });
  const stat = h("span", { id: "sens-status", "aria-live": "polite" });
  const form = h("form", { class: "panel", "aria-labelledby": "sens-form-title" },
    h("h2", { id: "sens-form-title" }, "Run a sensitivity study"),
    h("p", { class: "muted" }, "Each parameter is moved over its measurement uncertainty with the controller of the nominal design applied; the Sobol study moves all of them at once."),
    h("div", { class: "row" },
      field("Reference design", dSel),
      field("Sobol base sample N", nSel, "N × (d + 2) plants"),
      field("Eigenvalue tolerance (1/s)", tolEig),
      field("Bode tolerance (dB)", tolBode)),
    h("div", { class: "row" }, runBtn, cancelBtn, bar, stat));
  const runList = h("div", { class: "panel", id: "sens-runs" }, h("h2", {}, "Studies"), runs.length ? table([
    { label: "Job", render: (j) => h("a", { href: `#/sensitivity?job=${j.id}` }, String(j.id)) },
    { label: "Design", render: (j) => designName(designs, j.params?.options?.design?.id) },
    { label: "N", render: (j) => j.params?.options?.sobol_n ?? "512", num: true },
    { label: "Status", render: (j) => j.status },
    { label: "When", render: (j) => new Date(j.created_at).toLocaleString() }], runs.slice(0, 10)) : h("p", { class: "muted" }, "No studies yet."));
  const report = h("div", { id: "sens-report" });
  root.append(h("h1", {}, "Sensitivity of the match"), h("div", { class: "grid2" }, form, runList), report);

  let current = null;
  cancelBtn.addEventListener("click", async () => {
    if (!current) return;
    cancelBtn.disabled = true;
    try { await api(`/jobs/${current}/cancel`, { method: "POST" }); stat.textContent = "cancelling…"; } catch (err) { stat.replaceChildren(errorBox(err)); }
  });
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const design = designs.find((d) => String(d.id) === dSel.value);
    if (!design) return;
    const te = Number(tolEig.value), tb = Number(tolBode.value);
    if (!(te > 0) || !(tb > 0)) { stat.replaceChildren(errorBox(new Error("tolerances must be positive numbers"))); return; }
    runBtn.disabled = true;
    try {
      const d = await api(`/designs/${design.id}`);
      const rev = d.current;
      const options = { changed: rev.changes, dependent: rev.dependent, solve_at: rev.solve_at, design: { id: design.id, version: rev.version, name: design.name }, sobol_n: Number(nSel.value), tolerance: { eigenvalue_error: te, bode_error: tb } };
      const job = await api("/jobs", { method: "POST", body: { kind: "match_sensitivity", params: { bicycle_id: rev.plant_revision.bicycle_id, version: rev.plant_revision.version, options } } });
      current = job.id;
      cancelBtn.disabled = false;
      const done = await waitForJob(job.id, (j) => {
        const p = progressWords(j);
        bar.value = p.percent;
        stat.textContent = `study ${j.id}: ${p.text}`;
      }, { interval: 500 });
      current = null;
      cancelBtn.disabled = true;
      if (stopped) return;
      if (done.status === "succeeded") go("sensitivity", { job: done.id });
      else stat.replaceChildren(h("span", { class: done.status === "cancelled" ? "warn" : "bad" }, `job ${done.id} ${done.status}${done.error ? ": " + jobErrorText(done) : ""}`));
    } catch (err) { stat.replaceChildren(errorBox(err)); }
    finally { runBtn.disabled = false; }
  });

  const jobId = Number(query.job) || runs.find((j) => j.status === "succeeded")?.id;
  if (jobId) {
    const job = runs.find((j) => j.id === jobId) || await api(`/jobs/${jobId}`);
    await drawReport(report, job, designs);
  } else {
    report.append(h("div", { class: "panel" }, h("p", { class: "muted" }, "Run a study to see which parameters have to be measured best.")));
  }
  markReady(root, "sensitivity");
  return stop;
}

function designName(designs, id) {
  const d = designs.find((x) => x.id === id);
  return d ? `${d.id}: ${d.name}` : "–";
}

function sobolOf(r, metric) {
  const s = r.sobol?.[metric];
  if (!s || s.error) return null;
  return Object.fromEntries(s.parameters.map((p) => [p.name, p]));
}

// Order parameters by one summary (largest first); NaN/None last.
function order(r, metric, by) {
  const names = r.setup.names;
  const oat = Object.fromEntries((r.oat?.parameters || []).map((p) => [p.name, p]));
  const sob = sobolOf(r, metric);
  const val = (n) => (by === "ST" || by === "S1" ? sob?.[n]?.[by] : oat[n]?.[metric]?.[by]);
  return [...names].sort((a, b) => (val(b) ?? -Infinity) - (val(a) ?? -Infinity));
}

async function drawReport(box, job, designs) {
  const r = job.result;
  box.append(h("div", { class: "panel" }, h("h2", {}, `Study ${job.id}`),
    h("p", {}, `job ${job.status}`, job.params?.options?.design ? ` · design ${designName(designs, job.params.options.design.id)} v${job.params.options.design.version}` : "",
      r ? ` · bicycle ${r.bicycle_id} v${r.version} · ${r.setup.names.length} parameters · Sobol N ${r.sobol?.n_base ?? "–"} (${r.sobol?.n_samples ?? 0} plants) · ${fmt(r.timing_s?.total, 3)} s on ${r.cluster?.workers ?? "?"} workers` : "",
      job.error ? h("span", { class: "bad" }, ` · ${jobErrorText(job)}`) : "")));
  if (!r) return;
  const rankSel = h("select", { id: "sens-rank-by" }, RANK_BY.map((o) => h("option", { value: o.key, selected: o.key === "max_error" }, o.label)));
  const plots = METRICS.map((m) => plotDiv(`sens-plot-${m.key}`, `${m.label}: one-at-a-time summaries and Sobol indices per parameter`, true));
  const numbers = METRICS.map(() => h("div", {}));
  const tops = METRICS.map((m) => h("p", { id: `sens-top-${m.key}` }));
  box.append(h("div", { class: "panel" }, h("h2", {}, "Parameters ranked by their effect on the match"),
    h("div", { class: "row" }, field("Rank by", rankSel),
      h("button", { type: "button", class: "secondary", id: "sens-download", onclick: () => download(`sensitivity-study-${job.id}.csv`, studyCsv(r), "text/csv") }, "Download plotted values (CSV)")),
    METRICS.map((m, i) => h("section", { "aria-labelledby": `sens-h-${m.key}` },
      h("h3", { id: `sens-h-${m.key}` }, `${m.label[0].toUpperCase()}${m.label.slice(1)} (${m.unit})`),
      r.sobol?.[m.key]?.error ? h("p", { class: "warn" }, `Sobol indices unavailable: ${r.sobol[m.key].error}`) : null,
      tops[i], plots[i],
      h("details", {}, h("summary", {}, `Numbers (${m.label})`), numbers[i])))));
  const draw = async () => {
    for (const [i, m] of METRICS.entries()) {
      const names = order(r, m.key, rankSel.value);
      tops[i].textContent = `Top parameters: ${names.slice(0, 5).map((n) => `${n} (${label(n)})`).join(", ")}`;
      await drawMetric(plots[i], r, m, names);
      numbers[i].replaceChildren(numberTable(r, m, names));
    }
  };
  rankSel.addEventListener("change", draw);
  await draw();
  if (r.precision) box.append(precisionPanel(r));
}

async function drawMetric(div, r, m, names) {
  const oat = Object.fromEntries((r.oat?.parameters || []).map((p) => [p.name, p]));
  const sob = sobolOf(r, m.key);
  const gap = 0.025, w = (1 - 3 * gap) / 4;
  const dom = (k) => [k * (w + gap), k * (w + gap) + w];
  const traces = SUMMARIES.map((s, k) => ({
    type: "bar", orientation: "h", name: s.label, y: names, x: names.map((n) => oat[n]?.[m.key]?.[s.key] ?? null),
    xaxis: k ? `x${k + 1}` : "x", yaxis: "y", marker: { color: ["#0b5cad", "#7c3aed", "#b3261e"][k] },
    meta: { metric: m.key, summary: s.key }, showlegend: false,
    hovertemplate: `%{y}: %{x:.4g} ${s.key === "slope" ? m.unit + " per SI unit" : m.unit}<extra>${s.long}</extra>`,
  }));
  if (sob) {
    for (const [idx, color, nm] of [["S1", "#17733a", "first-order S1"], ["ST", "#d97706", "total ST"]]) {
      traces.push({
        type: "bar", orientation: "h", name: `Sobol ${nm}`, y: names, x: names.map((n) => sob[n]?.[idx] ?? null),
        error_x: { type: "data", array: names.map((n) => sob[n]?.[`${idx}_conf`] ?? 0), visible: true, thickness: 1 },
        xaxis: "x4", yaxis: "y", marker: { color }, meta: { metric: m.key, summary: idx }, offsetgroup: idx,
        hovertemplate: `%{y}: ${idx} %{x:.3f} ± %{error_x.array:.3f}<extra></extra>`,
      });
    }
  }
  const unitOf = (s) => (s.key === "slope" ? `${m.unit} per SI unit` : m.unit);
  const axis = (k, text, extra = {}) => ({ domain: dom(k), title: { text, font: { size: 12 } }, anchor: "y", zeroline: true, ...extra });
  const height = 170 + 22 * names.length, margin = { l: 70, r: 16, t: 54, b: 90 };
  await plot(div, traces, {
    height, barmode: "group", bargap: 0.25, margin,
    yaxis: { autorange: "reversed", automargin: true, tickfont: { size: 12 } },
    xaxis: axis(0, `slope (${unitOf(SUMMARIES[0])})`, { type: "log", dtick: 1, exponentformat: "power" }),
    xaxis2: axis(1, `error at ±20 % (${m.unit})`),
    xaxis3: axis(2, `max error in uncertainty (${m.unit})`),
    xaxis4: axis(3, `Sobol index (${Math.round(100 * (r.sobol?.[m.key]?.conf_level ?? 0.95))} % CI)`, { range: [0, 1.05] }),
    annotations: [...SUMMARIES.map((s) => s.label), "Sobol S1 / ST"].map((t, k) => ({ text: `<b>${t}</b>`, xref: "paper", yref: "paper", x: dom(k)[0] + w / 2, y: 1.0, yanchor: "bottom", showarrow: false, font: { size: 12 } })),
    legend: { orientation: "h", x: 1, xanchor: "right", y: -62 / (height - margin.t - margin.b), yanchor: "top" },
  });
}

function numberTable(r, m, names) {
  const oat = Object.fromEntries((r.oat?.parameters || []).map((p) => [p.name, p]));
  const sob = sobolOf(r, m.key) || {};
  const pm = (v, c) => (v === undefined || v === null ? "–" : `${fmt(v, 3)} ± ${fmt(c, 2)}`);
  return table([
    { label: "Parameter", render: (n) => h("abbr", { title: label(n) }, n) },
    ...SUMMARIES.map((s) => ({ label: s.label, num: true, render: (n) => fmt(oat[n]?.[m.key]?.[s.key]) })),
    { label: "Sobol S1", num: true, render: (n) => pm(sob[n]?.S1, sob[n]?.S1_conf) },
    { label: "Sobol ST", num: true, render: (n) => pm(sob[n]?.ST, sob[n]?.ST_conf) },
  ], names, { caption: `${m.label} (${m.unit}); slope in ${m.unit} per SI unit of the parameter` });
}

function precisionPanel(r) {
  const p = r.precision;
  const tol = p.tolerance || {};
  const shown = (name, v) => (v === null || v === undefined ? "any" : `± ${fmt(toShown(name, v), 3)}`);
  const mark = (ok) => h("span", { class: `badge ${ok ? "ok" : "bad"}` }, ok ? "ok" : "too coarse");
  const dist = r.sobol?.distribution || {};
  const cols = [
    { label: "Parameter", render: (e) => h("span", { title: label(e.name) }, `${e.name} (${shownUnit(e.name)})`) },
    { label: "Current uncertainty", num: true, render: (e) => `± ${fmt(toShown(e.name, Math.max(...e.uncertainty)), 3)}` },
  ];
  for (const m of METRICS) {
    if (tol[m.key] === undefined) continue;
    cols.push(
      { label: `${m.label}: needed alone`, num: true, render: (e) => shown(e.name, e[m.key]?.alone) },
      { label: `${m.label}: needed with all wrong (rss)`, num: true, render: (e) => h("span", {}, shown(e.name, e[m.key]?.budget), " ", mark(e[m.key]?.ok_budget)) },
    );
  }
  const sentence = METRICS.filter((m) => dist[m.key]?.fraction_within !== undefined)
    .map((m) => `${fmt(100 * dist[m.key].fraction_within, 3)} % of the Sobol draws keep the ${m.label} within ${fmt(tol[m.key])} ${m.unit} (95th percentile ${fmt(dist[m.key].p95, 3)} ${m.unit})`);
  return h("div", { class: "panel", id: "sens-precision" }, h("h2", {}, "Measurement precision needed"),
    h("p", {}, `To keep the match within ${METRICS.map((m) => `${fmt(tol[m.key])} ${m.unit} (${m.label})`).join(" and ")}: the precision each parameter needs when it is the only error ("alone"), and when every parameter is off at once, each given tolerance / √d of the error (${p.combine}). Worst first.`),
    sentence.length ? h("p", { id: "sens-within" }, `${sentence.join("; ")}.`) : null,
    h("div", { style: "overflow-x:auto" }, table(cols, p.parameters, { caption: "Precision in the units shown; “any” means the error stays within tolerance however far the value is off" })));
}

// Every plotted number of a study: one row per parameter, each summary and Sobol index per metric.
function studyCsv(r) {
  const oat = Object.fromEntries((r.oat?.parameters || []).map((p) => [p.name, p]));
  const header = ["parameter", "quantity"];
  for (const m of METRICS) header.push(...SUMMARIES.map((s) => `${m.key}_${s.key}`), `${m.key}_S1`, `${m.key}_S1_conf`, `${m.key}_ST`, `${m.key}_ST_conf`);
  const rows = r.setup.names.map((n) => {
    const row = [n, label(n)];
    for (const m of METRICS) {
      const sob = sobolOf(r, m.key) || {};
      row.push(...SUMMARIES.map((s) => oat[n]?.[m.key]?.[s.key]), sob[n]?.S1, sob[n]?.S1_conf, sob[n]?.ST, sob[n]?.ST_conf);
    }
    return row;
  });
  return csv(header, rows);
}
