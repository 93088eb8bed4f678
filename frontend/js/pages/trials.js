// Trials: upload with a progress bar and precise errors, and the list.
import { api, upload } from "../api.js";
import { h, field, table, errorBox, toast, fmt } from "../ui.js";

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
  root.append(h("h1", {}, "Trials"), form, list);

  async function refresh() {
    const trials = await api("/trials");
    list.replaceChildren(h("h2", {}, "Recordings"), trials.length ? h("div", { class: "scroll" }, table([
      { label: "Id", key: "id", num: true },
      { label: "File", render: (t) => h("a", { href: `#/trial?id=${t.id}` }, t.filename) },
      { label: "Kind", render: (t) => t.kind || "?" },
      { label: "Controller", render: (t) => ({ sil: "off", mm: "on" })[t.controller] || "?" },
      { label: "Speed (m/s)", num: true, render: (t) => fmt(t.speed_mps) },
      { label: "f (Hz)", num: true, render: (t) => fmt(t.frequency_hz) },
      { label: "Duration (s)", num: true, render: (t) => fmt(t.meta?.duration_s) },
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
        const t = await upload("/trials", fd, (frac) => { const p = Math.round(100 * (done + frac * f.size) / total); bar.value = p; pct.textContent = `${p} %`; });
        ok += 1; lastId = t.id;
        msg.append(h("p", { class: "ok" }, `${f.name}: stored as trial ${t.id} (${t.kind || "kind unknown"}, ${t.meta.rows} rows)`));
      } catch (err) {
        msg.append(h("div", { class: "error", role: "alert" }, `${f.name}: ${err.problem?.detail || err.message}`, err.problem?.field ? ` [at ${err.problem.field}]` : ""));
      }
      done += f.size;
    }
    bar.value = 100; pct.textContent = "100 %";
    if (ok) toast(`${ok} of ${files.length} uploaded`);
    await refresh();
    if (files.length === 1 && lastId) list.querySelector(`a[href="#/trial?id=${lastId}"]`)?.focus();
  });
  await refresh();
  root.dataset.ready = "trials";
}
