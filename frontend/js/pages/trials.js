// Trials: upload with a progress bar and precise errors, and the list.
import { api, upload, waitForJob } from "../api.js";
import { h, field, table, errorBox, toast, fmt, progressWords } from "../ui.js";
import { provenance } from "../trials-common.js";

export const title = "Trials";

export async function render(root, query, { go }) {
  const file = h("input", { type: "file", id: "trial-file", multiple: true, accept: ".log,.csv,text/plain,text/csv" });
  const kind = h("select", { id: "trial-kind" }, h("option", { value: "" }, "from the file name"), h("option", { value: "impulse" }, "impulse"), h("option", { value: "sine" }, "sine"));
  const controller = h("select", { id: "trial-controller" }, h("option", { value: "" }, "from the file name"), h("option", { value: "sil" }, "off (SIL only)"), h("option", { value: "mm" }, "on (model matching)"));
  const speed = h("input", { type: "number", id: "trial-speed", step: "any", min: "0", placeholder: "from the file name" });
  const freq = h("input", { type: "number", id: "trial-frequency", step: "any", min: "0", placeholder: "from the file name" });
  const bar = h("progress", { id: "upload-progress", max: "100", value: "0", "aria-label": "upload progress" });
  const pct = h("span", { id: "upload-percent" }, "");
  const msg = h("div", { id: "upload-messages", "aria-live": "polite" });
  const form = h("form", { class: "panel", "aria-labelledby": "upload-title" },
    h("h2", { id: "upload-title" }, "Upload recordings"),
    h("p", { class: "muted" }, "Teensy logs (eigen_{mm|normal}_sil6.5n2_{speed}kph.log, bode_{mm|normal}_4mps_{f}Hz.log) or RefBike CSV; kind, controller and speed come from the file name unless given here."),
    h("div", { class: "row" }, field("Files", file), field("Kind", kind), field("Controller", controller), field("Speed (m/s)", speed), field("Frequency (Hz)", freq)),
    h("div", { class: "row" }, h("button", { type: "submit", id: "upload-submit" }, "Upload"), bar, pct), msg);
  const list = h("div", { class: "panel", id: "trial-list" });
  root.append(h("h1", {}, "Trials"), form, recordPanel(await api("/devices"), () => refresh()), list);

  const showArchived = h("input", { type: "checkbox", id: "show-archived", checked: query.archived === "1" });
  showArchived.addEventListener("change", () => refresh());
  async function refresh() {
    const all = await api("/trials");
    const archived = all.filter((t) => t.archived).length;
    const trials = showArchived.checked ? all : all.filter((t) => !t.archived);
    list.replaceChildren(h("h2", {}, "Recordings"),
      archived ? h("p", {}, h("label", { class: "check" }, showArchived, ` show the ${archived} archived trial${archived > 1 ? "s" : ""}`)) : "",
      trials.length ? h("div", { class: "scroll" }, table([
      { label: "Id", key: "id", num: true },
      { label: "File", render: (t) => h("span", {}, h("a", { href: `#/trial?id=${t.id}` }, t.filename), t.archived ? h("span", { class: "badge warn" }, " archived") : null) },
      { label: "Kind", render: (t) => t.kind || h("span", { class: "warn" }, "unknown") },
      { label: "Controller", render: (t) => ({ sil: "off", mm: "on" })[t.controller] || "?" },
      { label: "Speed (m/s)", num: true, render: (t) => fmt(t.speed_mps) },
      { label: "f (Hz)", num: true, render: (t) => fmt(t.frequency_hz) },
      { label: "Duration (s)", num: true, render: (t) => fmt(t.meta?.duration_s) },
      { label: "Source", render: (t) => provenance(t) },
      { label: "Review", render: (t) => h("span", { class: `badge ${t.review_status === "accepted" ? "ok" : t.review_status === "rejected" ? "bad" : ""}` }, t.review_status) },
      { label: "", render: (t) => h("a", { href: `#/review?trial=${t.id}` }, "review plots") },
    ], trials, { caption: `${trials.length} trials` })) : h("p", { class: "muted" }, "No trials yet."));
  }

  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    msg.replaceChildren();
    const files = [...file.files];
    if (!files.length) { msg.append(errorBox("Choose one or more files.")); file.focus(); return; }
    const total = files.reduce((s, f) => s + f.size, 0);
    let done = 0, ok = 0, lastId = null;
    for (const f of files) {
      const fd = new FormData();
      fd.append("file", f, f.name);
      for (const [k, el] of [["kind", kind], ["controller", controller], ["speed_mps", speed], ["frequency_hz", freq]]) if (el.value) fd.append(k, el.value);
      try {
        // sending is 80 % of the work of a file and the server's reading the rest: the bar reaches 100 only when it answers
        const t = await upload("/trials", fd, (frac) => {
          const p = Math.round(100 * (done + 0.8 * frac * f.size) / total);
          bar.value = p;
          pct.textContent = frac < 1 ? `${p} %: sending ${f.name}` : `${p} %: the server is reading ${f.name}…`;
        });
        ok += 1; lastId = t.id;
        msg.append(t.kind ? h("p", { class: "ok" }, `${f.name}: stored as trial ${t.id} (${t.kind}, ${t.meta.rows} rows)`)
          : h("p", { class: "ok" }, `${f.name}: stored as trial ${t.id} (${t.meta.rows} rows), `, h("span", { class: "warn" }, "but its kind, controller and speed could not be read from the name: "),
            h("a", { href: `#/trial?id=${t.id}` }, "set them on the trial page"), " before using it in a diagnosis."));
      } catch (err) {
        const dup = err.status === 409 && /trial (\d+)/.exec(err.problem?.detail || "");
        msg.append(h("div", { class: "error", role: "alert" }, `${f.name}: ${err.message}`,
          dup ? h("span", {}, " — ", h("a", { href: `#/trial?id=${dup[1]}` }, `open trial ${dup[1]} to correct what it is`)) : null));
      }
      done += f.size;
      bar.value = Math.round(100 * done / total); pct.textContent = `${bar.value} %`;
    }
    bar.value = 100; pct.textContent = "100 %";
    if (ok) toast(`${ok} of ${files.length} uploaded`);
    await refresh();
    if (files.length === 1 && lastId) list.querySelector(`a[href="#/trial?id=${lastId}"]`)?.focus();
  });
  await refresh();
  root.dataset.ready = "trials";
}

// Record a trial from a bike: the server's `record` job streams telemetry into a Teensy log and stores it as a trial.
function recordPanel(devices, refresh) {
  const live = devices.filter((d) => !d.retired);
  const dev = h("select", { id: "rec-device" }, live.map((d) => h("option", { value: d.id }, `${d.name} (${d.serial_url})`)));
  const kind = h("select", { id: "rec-kind" }, h("option", { value: "impulse" }, "impulse"), h("option", { value: "sine" }, "sine"));
  const controller = h("select", { id: "rec-controller" }, h("option", { value: "sil" }, "off (SIL only)"), h("option", { value: "mm" }, "on (model matching)"));
  const speed = h("input", { type: "number", id: "rec-speed", step: "any", min: "0", value: "4", required: true });
  const freq = h("input", { type: "number", id: "rec-frequency", step: "any", min: "0", placeholder: "sine trials" });
  const duration = h("input", { type: "number", id: "rec-duration", step: "any", min: "0", value: "20", placeholder: "until stopped" });
  const perturb = h("select", { id: "rec-perturbation" }, h("option", { value: "auto" }, "as the trial kind (simulated bike)"),
    h("option", { value: "none" }, "none (a person perturbs the bike)"));
  const amplitude = h("input", { type: "number", id: "rec-amplitude", step: "any", min: "0", placeholder: "default" });
  const start = h("button", { type: "submit", id: "rec-start", disabled: !live.length }, "Start recording");
  const stop = h("button", { type: "button", id: "rec-stop", class: "secondary", disabled: true }, "Stop and store");
  const bar = h("progress", { id: "rec-progress", max: "100", value: "0", "aria-label": "recording progress" });
  const status = h("span", { id: "rec-status", "aria-live": "polite" });
  const out = h("div", { id: "rec-result", "aria-live": "polite" });
  const form = h("form", { class: "panel", "aria-labelledby": "record-title" },
    h("h2", { id: "record-title" }, "Record a trial"),
    h("p", { class: "muted" }, live.length ? "Streams the bike's telemetry (framed, or the plain CSV stream for devices whose notes say legacy-csv) into a Teensy log; the trial is stored only when the recording is complete. Leave the duration empty to record until you stop."
      : "No device registered: register one on the gain-tables page."),
    h("div", { class: "row" }, field("Device", dev), field("Kind", kind), field("Controller", controller), field("Speed (m/s)", speed), field("Frequency (Hz)", freq)),
    h("div", { class: "row" }, field("Duration (s)", duration), field("Perturbation", perturb), field("Amplitude (N m)", amplitude)),
    h("div", { class: "row" }, start, stop, bar, status), out);
  let jobId = null;
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    out.replaceChildren();
    const body = { kind: kind.value, controller: controller.value, speed_mps: Number(speed.value) };
    if (freq.value) body.frequency_hz = Number(freq.value);
    if (duration.value) body.duration_s = Number(duration.value);
    if (perturb.value !== "none") body.perturbation = { kind: kind.value, ...(amplitude.value ? { amplitude: Number(amplitude.value) } : {}) };
    start.disabled = true; bar.value = 0; status.textContent = "queued";
    try {
      const job = await api(`/devices/${dev.value}/recordings`, { method: "POST", body });
      jobId = job.id; stop.disabled = false;
      const final = await waitForJob(job.id, (j) => {
        const secs = j.result?.seconds_recorded;
        bar.value = Math.round(100 * j.progress);
        if (!duration.value) bar.removeAttribute("value");  // no end known: an indeterminate bar
        status.textContent = secs != null && j.status === "running" ? `recording: ${fmt(secs, 3)} s, ${j.result.rows} rows` : progressWords(j).text;
      }, { interval: 500 });
      bar.value = final.status === "succeeded" ? 100 : 0;
      if (final.status === "succeeded") {
        const r = final.result;
        status.textContent = `stored: ${fmt(r.seconds_recorded, 3)} s, ${r.rows} rows`;
        out.replaceChildren(h("p", { class: "ok" }, "Stored as ", h("a", { href: `#/trial?id=${r.trial_id}`, id: "rec-trial-link" }, `trial ${r.trial_id} (${r.filename})`),
          r.notes?.length ? ` — ${r.notes.join("; ")}` : ""));
        toast(`recorded trial ${r.trial_id}`);
        await refresh();
      } else {
        out.replaceChildren(errorBox(final.error?.detail || final.message || final.status));
      }
    } catch (err) { out.replaceChildren(errorBox(err)); status.textContent = ""; }
    start.disabled = false; stop.disabled = true; jobId = null;
  });
  stop.addEventListener("click", async () => {
    if (jobId == null) return;
    stop.disabled = true; status.textContent = "stopping…";
    try { await api(`/recordings/${jobId}/stop`, { method: "POST" }); } catch (err) { out.replaceChildren(errorBox(err)); }
  });
  return form;
}
