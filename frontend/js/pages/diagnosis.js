// Diagnosis: where the mismatch is, the ranked explanations in words, and before/after plots.
import { api, waitForJob } from "../api.js";
import { h, field, table, errorBox, plot, plotDiv, fmt, progressWords, csv, download } from "../ui.js";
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
    r.parameter_uncertainty?.sentence ? h("p", { id: "diag-parameter-uncertainty" }, r.parameter_uncertainty.sentence) : null));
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
