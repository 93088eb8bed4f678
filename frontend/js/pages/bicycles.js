import { api } from "../api.js";
import { h, field, table, errorBox, toast } from "../ui.js";

export const title = "Bicycles";

export async function render(root, query, { go }) {
  root.append(h("h1", {}, "Bicycles and parameter sets"));
  const list = h("div", { class: "panel" });
  root.append(list);
  async function refresh() {
    const bikes = await api("/bicycles");
    list.replaceChildren(table([
      { label: "Id", key: "id", num: true },
      { label: "Name", render: (b) => h("a", { href: `#/bicycle?id=${b.id}` }, b.name) },
      { label: "Version", key: "head_version", num: true },
      { label: "Created", render: (b) => new Date(b.created_at).toLocaleString() },
      { label: "Export", render: (b) => h("a", { href: `/api/bicycles/${b.id}/revisions/${b.head_version}/benchmark.txt`, download: `${b.name}Benchmark.txt` }, "Benchmark.txt") },
    ], bikes, { caption: `${bikes.length} bicycles` }));
  }
  await refresh();

  const file = h("input", { type: "file", id: "import-file", accept: ".txt,.json,text/plain,application/json" });
  const name = h("input", { id: "import-name", placeholder: "e.g. Rigid rider" });
  const msg = h("div", { "aria-live": "polite" });
  const form = h("form", { class: "panel", "aria-labelledby": "import-title" },
    h("h2", { id: "import-title" }, "Import a parameter set"),
    h("p", { class: "muted" }, "BicycleParameters' <Name>Benchmark.txt (values with ± uncertainties) or RefBike's JSON parameter set."),
    h("div", { class: "row" }, field("File", file), field("Name (for Benchmark.txt)", name), h("button", { type: "submit", id: "import-submit" }, "Import")), msg);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    msg.replaceChildren();
    const f = file.files[0];
    if (!f) { msg.append(errorBox("Choose a file first.")); file.focus(); return; }
    const text = await f.text();
    let body;
    if (f.name.endsWith(".json") || text.trim().startsWith("{")) {
      try { body = { document: JSON.parse(text), message: `imported from ${f.name}` }; }
      catch (err) { msg.append(errorBox(`${f.name}: not valid JSON: ${err.message}`)); return; }
    } else {
      body = { benchmark_txt: text, name: name.value || f.name.replace(/Benchmark\.txt$|\.txt$/i, "") || "imported bicycle", message: `imported from ${f.name}` };
    }
    try {
      const bike = await api("/bicycles", { method: "POST", body });
      toast(`Imported as bicycle ${bike.id}`);
      go("bicycle", { id: bike.id });
    } catch (err) { msg.append(errorBox(err)); }
  });
  root.append(form);
  root.dataset.ready = "bicycles";
}
