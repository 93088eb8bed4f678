// Where a trial came from, shown wherever a trial is listed or picked.
import { h } from "./ui.js";

// {recorded, simulated, device, firmware, table} of a trial: the server's provenance when it gives
// one, else what the recording job noted in the trial's metadata.
export function provenanceOf(t) {
  const p = t.provenance || {};
  const rec = t.meta?.recording || null;
  const recorded = p.recorded ?? !!rec;
  return {
    recorded,
    simulated: p.simulated ?? (rec ? rec.simulated ?? null : false),
    device: p.device ?? rec?.device ?? null,
    firmware: p.firmware ?? rec?.firmware ?? null,
    table: p.gain_table_hash ?? rec?.gain_table_hash ?? null,
  };
}

export function provenance(t) {
  const p = provenanceOf(t);
  if (!p.recorded) return h("span", { class: "badge", title: "an uploaded file", dataset: { provenance: "uploaded" } }, "uploaded");
  const bits = [p.device ? `from ${p.device}` : null, p.firmware ? `firmware ${p.firmware}` : null, p.table ? `table ${String(p.table).slice(0, 12)}` : null].filter(Boolean);
  return h("span", { dataset: { provenance: p.simulated ? "simulated" : "recorded" } },
    p.simulated ? h("span", { class: "badge warn" }, "simulated") : h("span", { class: "badge ok" }, p.simulated === null ? "recorded" : "recorded on the bike"),
    bits.length ? h("span", { class: "muted small" }, ` ${bits.join(", ")}`) : null);
}
