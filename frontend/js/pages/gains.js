// Gain tables: compute from a design, gains against speed, downloads, and the push to a bike (confirm, progress, status).
import { api, waitForJob } from "../api.js";
import { h, field, table, errorBox, toast, plot, plotDiv, fmt, confirmDialog, progressWords } from "../ui.js";

const CHECK_WORDS = { stability: "stable wherever the intended loop is", gain_limits: "every gain within its limit", perturbation_torque: "motor torque after a push within the motor's limit" };
const hash12 = (x) => (x ? String(x).slice(0, 12) : "–");

// The safety gate's report: each check, passed or not, with its value and limit.
export function safetyTable(report, id) {
  if (!report) return h("p", { class: "muted", id }, "No safety report for this push.");
  return h("div", { id, class: "safety" }, h("p", {}, "Safety gate: ", h("span", { class: `badge ${report.passed ? "ok" : "bad"}` }, report.passed ? "passed" : "refused")),
    table([
      { label: "Check", render: (c) => `${CHECK_WORDS[c.name] || c.name.replace(/_/g, " ")}` },
      { label: "Result", render: (c) => h("span", { class: c.passed ? "ok" : "bad" }, c.passed ? "passed" : "failed") },
      { label: "Value", num: true, render: (c) => fmt(c.value) }, { label: "Limit", num: true, render: (c) => fmt(c.limit) },
      { label: "Detail", render: (c) => h("span", { class: "muted small" }, c.message) }], report.checks || []));
}

// A compensated table's block (what the firmware runs beside the gains) and the run it came from.
function compensationPanel(t) {
  const c = t.compensation;
  const b = c.block || {};
  const rows = [];
  const add = (name, value, unit) => rows.push({ name, value, unit });
  if (b.fork_encoder_scale !== undefined) add("fork encoder scale (the law divides by it)", b.fork_encoder_scale, "–");
  if (b.lean_rate_gyro_scale !== undefined) add("lean-rate gyro scale (the law divides by it)", b.lean_rate_gyro_scale, "–");
  if (b.speed_sensor) { add("speed sensor slope", b.speed_sensor.slope, "–"); add("speed sensor offset", b.speed_sensor.offset, "m/s"); }
  if (b.motor_torque_gain !== undefined) add("motor torque gain (the law divides by it)", b.motor_torque_gain, "–");
  if (b.steer_viscous_friction !== undefined) add("viscous steer friction added back", b.steer_viscous_friction, "N m s/rad");
  if (b.steer_coulomb_friction) { add("Coulomb friction cancelled", b.steer_coulomb_friction.tau, "N m"); add("its tanh width", b.steer_coulomb_friction.width, "rad/s"); }
  return h("div", { class: "panel", id: "gains-compensation" }, h("h2", {}, "Compensation block"),
    h("p", {}, "Designed from ", h("a", { id: "gains-run-link", href: `#/diagnosis?run=${c.diagnosis_run_id ?? t.diagnosis_run_id}` }, `diagnosis run ${c.diagnosis_run_id ?? t.diagnosis_run_id}`),
      c.model ? ` (${c.model.replace(/_/g, " ")})` : "", ". The push sends it with the gains (table schema 2); a firmware that cannot run it refuses the push. The safety gate judges the table under the nominal and the diagnosed model, and that model at the edges of its 95 % intervals. The JSON and the C header carry the block; the CSV holds the gains only."),
    rows.length ? table([{ label: "Entry", key: "name", render: (r) => r.name }, { label: "Value", num: true, render: (r) => fmt(r.value) }, { label: "Unit", render: (r) => r.unit }], rows)
      : h("p", { class: "muted" }, "Every entry at its identity: only the gains were re-designed."),
    c.uncompensable?.length ? h("div", {}, h("h3", {}, "What remains uncompensable"), h("ul", { id: "gains-uncompensable" }, c.uncompensable.map((u) => h("li", {}, u)))) : null);
}

export const title = "Gain tables";
const NAMES = ["f1 (φ)", "f2 (δ)", "f3 (φ̇)", "f4 (δ̇)", "g1 (T_φ)", "g2 (T_δ)"];

export async function render(root, query, { go }) {
  const [tables, designs, devices] = await Promise.all([api("/gain-tables"), api("/designs"), api("/devices")]);
  const selId = Number(query.table) || tables.at(-1)?.id;
  const chosen = selId ? await api(`/gain-tables/${selId}`) : null;

  // --- compute from a design
  const dSel = h("select", { id: "gains-design" }, designs.map((d) => h("option", { value: d.id }, `${d.id}: ${d.name}`)));
  const vmin = h("input", { type: "number", id: "gains-vmin", value: "1", step: "0.5" });
  const vmax = h("input", { type: "number", id: "gains-vmax", value: "8", step: "0.5" });
  const tname = h("input", { id: "gains-name", placeholder: "table name", size: 24 });
  const cmsg = h("div", { "aria-live": "polite" });
  const compute = h("form", { class: "panel", "aria-labelledby": "compute-title" }, h("h2", { id: "compute-title" }, "New table from a design"),
    h("div", { class: "row" }, field("Design", dSel), field("from (m/s)", vmin), field("to (m/s)", vmax), field("Name", tname),
      h("button", { type: "submit", id: "gains-compute" }, "Compute and store")), cmsg);
  compute.addEventListener("submit", async (e) => {
    e.preventDefault(); cmsg.replaceChildren(h("span", { class: "muted" }, "computing…"));
    try {
      const g = await api(`/plots/designs/${dSel.value}/gains?v_min=${vmin.value}&v_max=${vmax.value}`);
      const t = await api("/gain-tables", { method: "POST", body: { name: tname.value || `design ${dSel.value} v${g.design_version}`, speeds: g.speeds, F_total: g.F_total, G: g.G,
        design_id: Number(dSel.value), design_version: g.design_version, notes: `weave interpolation error bound ${fmt(g.weave_error_bound)}` } });
      toast(`stored gain table ${t.id}`); go("gains", { table: t.id });
    } catch (err) { cmsg.replaceChildren(errorBox(err)); }
  });

  const list = h("div", { class: "panel" }, h("h2", {}, "Stored tables"), tables.length ? table([
    { label: "Id", key: "id", num: true }, { label: "Name", render: (t) => h("a", { href: `#/gains?table=${t.id}` }, t.name) },
    { label: "Rows", num: true, render: (t) => t.speeds.length }, { label: "Table sha256", render: (t) => h("code", {}, hash12(t.content_hash)) },
    { label: "Design", render: (t) => (t.design_revision ? `${t.design_revision.design_id} v${t.design_revision.version}` : "–") },
    { label: "Compensated", render: (t) => (t.compensation ? h("a", { href: `#/diagnosis?run=${t.diagnosis_run_id}` }, `run ${t.diagnosis_run_id}`) : "–") },
  ], tables, { rowAttrs: (t) => ({ class: t.id === selId ? "highlight" : "" }) }) : h("p", { class: "muted" }, "No gain tables yet."));

  root.append(h("h1", {}, "Gain tables"), h("div", { class: "grid2" }, h("div", {}, compute, list), h("div", { id: "gains-detail" })));
  const detail = root.querySelector("#gains-detail");
  if (!chosen) { root.dataset.ready = "gains"; return; }

  const gp = plotDiv("gains-plot", "Gains against speed");
  const dls = h("p", {}, "Download: ", ...["csv", "json", "h"].flatMap((f) => [h("a", { href: `/api/gain-tables/${chosen.id}/download/${f}`, download: "" }, f === "h" ? "C header" : f.toUpperCase()), " "]));
  detail.append(h("div", { class: "panel" }, h("h2", {}, `Table ${chosen.id}: ${chosen.name}`), h("p", {}, "sha256 ", h("code", { id: "table-hash" }, hash12(chosen.content_hash))),
    h("p", { class: "muted" }, chosen.notes || ""), dls, gp));
  if (chosen.compensation) detail.append(compensationPanel(chosen));
  const cols = chosen.speeds.map((_, i) => [...chosen.F_total[i], ...chosen.G[i]]);
  await plot(gp, NAMES.map((n, j) => ({ x: chosen.speeds, y: cols.map((r) => r[j]), name: n, mode: "lines+markers", yaxis: j < 4 ? "y" : "y2", meta: { gain: n },
    hovertemplate: `${n}<br>v %{x:.2f} m/s<br>%{y:.4g}<extra></extra>` })), {
    grid: { rows: 2, columns: 1 }, height: 520, xaxis: { title: { text: "speed (m/s)" }, anchor: "y2" },
    yaxis: { title: { text: "F_total (N m/rad, N m s/rad)" }, domain: [0.42, 1] }, yaxis2: { title: { text: "G (–)" }, domain: [0, 0.33] } });

  // --- devices and pushes
  const devSel = h("select", { id: "push-device" }, devices.filter((d) => !d.retired).map((d) => h("option", { value: d.id }, `${d.name} (${d.serial_url})`)));
  const bar = h("progress", { id: "push-progress", max: "100", value: "0", "aria-label": "push progress" });
  const pstat = h("span", { id: "push-status", "aria-live": "polite" });
  const pushBtn = h("button", { type: "button", id: "push-button", disabled: !devices.length }, "Push to bike…");
  const history = h("div", { id: "push-history" });
  // whether the chosen bike answers now (the server probes it: HELLO, or a telemetry line)
  const reach = h("span", { id: "device-reachability", "aria-live": "polite" });
  let probe = 0;
  async function checkReach() {
    const mine = ++probe;
    if (!devSel.value) { reach.replaceChildren(); return; }
    reach.replaceChildren(h("span", { class: "muted" }, "checking…"));
    try {
      const r = await api(`/devices/${devSel.value}/reachability`);
      if (mine === probe) reach.replaceChildren(h("span", { class: `badge ${r.reachable ? "ok" : "bad"}`, title: r.detail },
        r.reachable ? "reachable" : "not reachable"), h("span", { class: "muted" }, ` ${r.detail}`));
    } catch (err) { if (mine === probe) reach.replaceChildren(errorBox(err)); }
  }
  devSel.addEventListener("change", checkReach);
  checkReach();
  const gate = h("div", { id: "push-gate" });
  const dname = h("input", { id: "device-name", placeholder: "name" });
  const durl = h("input", { id: "device-url", placeholder: "socket://127.0.0.1:5760", size: 26 });
  const dmsg = h("div", { id: "device-message" });
  const addDev = h("form", { class: "row" }, field("Device name", dname), field("Serial URL", durl), h("button", { type: "submit", class: "secondary" }, "Register device"), dmsg);
  addDev.addEventListener("submit", async (e) => {
    e.preventDefault();
    // a serial URL names its kind: socket://host:port, rfc2217://…, loop:// or a device path
    const url = durl.value.trim();
    if (!/^([a-z][a-z0-9+.-]*:\/\/.+|loop:\/\/|\/dev\/\S+|COM\d+)$/i.test(url)) {
      dmsg.replaceChildren(errorBox(`"${url || "(empty)"}" is not a serial URL: give e.g. socket://127.0.0.1:5760, rfc2217://host:port, loop:// or /dev/ttyACM0.`));
      durl.classList.add("invalid"); durl.focus(); return;
    }
    durl.classList.remove("invalid");
    try { await api("/devices", { method: "POST", body: { name: dname.value, serial_url: url } }); go("gains", { table: chosen.id, t: Date.now() }); }
    catch (err) { dmsg.replaceChildren(errorBox(err)); }
  });
  detail.append(h("div", { class: "panel" }, h("h2", {}, "Push to a bike"),
    h("div", { class: "row" }, field("Device", devSel), reach, pushBtn, bar, pstat), gate, history, h("h3", {}, "Register a device"), addDev));

  async function drawHistory() {
    const pushes = await api("/pushes");
    const mine = pushes.filter((p) => p.gain_table_id === chosen.id);
    const devName = (id) => devices.find((d) => d.id === id)?.name || `device ${id}`;
    history.replaceChildren(mine.length ? table([{ label: "Push", key: "id", num: true }, { label: "Device", render: (p) => devName(p.device_id) },
      { label: "When", render: (p) => new Date(p.created_at).toLocaleString() },
      { label: "Table sha256", render: (p) => h("code", {}, hash12(p.table_hash || chosen.content_hash)) },
      { label: "Outcome", render: (p) => h("span", { class: `badge ${p.outcome === "succeeded" ? "ok" : p.outcome === "failed" ? "bad" : "warn"}` }, p.outcome.replace(/_/g, " ")) },
      { label: "Safety gate", render: (p) => (p.safety ? h("details", {}, h("summary", {}, p.safety.passed ? "passed" : "refused"), safetyTable(p.safety)) : h("span", { class: "muted" }, p.outcome === "not_sent" ? "refused" : "–")) },
      { label: "Detail", key: "detail" }], mine) : h("p", { class: "muted" }, "Never pushed."));
  }
  pushBtn.addEventListener("click", async () => {
    const dev = devices.find((d) => d.id === Number(devSel.value));
    // the person pushing names the bike: the server refuses a push whose confirmation does not match
    const typed = h("input", { id: "push-confirm-name", autocomplete: "off" });
    const ok = await confirmDialog("Push this gain table?", h("div", {},
      h("p", {}, `Table ${chosen.id} “${chosen.name}” (sha256 ${chosen.content_hash.slice(0, 12)}…, ${chosen.speeds.length} rows) goes to ${dev.name} at ${dev.serial_url}. The bike keeps its previous table until the new one is verified whole; the server's safety gate checks the table first.`),
      field(`Type the bike's name (${dev.name}) to confirm`, typed)), "Push");
    if (!ok) return;
    pushBtn.disabled = true; bar.value = 0; pstat.textContent = "queued";
    try {
      const push = await api(`/devices/${dev.id}/pushes`, { method: "POST", body: { gain_table_id: chosen.id,
        confirm_device: typed.value, confirm_table_hash: chosen.content_hash.slice(0, 12) } });
      gate.replaceChildren(safetyTable(push.safety, "push-safety"));
      const job = await waitForJob(push.job_id, (j) => { const p = progressWords(j); bar.value = p.percent; pstat.textContent = p.text; });
      const final = await api(`/pushes/${push.id}`);
      bar.value = 100;
      pstat.replaceChildren(h("span", { class: final.outcome === "succeeded" ? "ok" : "bad" }, `${final.outcome}: ${final.detail}`));
      if (job.status !== "succeeded") toast(`push ${final.outcome}`);
    } catch (err) {
      pstat.replaceChildren(errorBox(err));
      if (err.problem?.checks?.length) gate.replaceChildren(safetyTable({ passed: false, checks: err.problem.checks }, "push-safety"));
    }
    pushBtn.disabled = false;
    drawHistory();
  });
  await drawHistory();
  root.dataset.ready = "gains";
}
