// The benchmark parameters (Meijaard et al. 2007 names) with units and how the UI shows them.

export const PARAMS = [
  ["w", "wheelbase", "m"], ["c", "trail", "m"], ["lam", "steer axis tilt", "rad"], ["g", "gravity", "m/s²"],
  ["rR", "rear wheel radius", "m"], ["mR", "rear wheel mass", "kg"], ["IRxx", "rear wheel inertia xx", "kg m²"], ["IRyy", "rear wheel inertia yy", "kg m²"],
  ["xB", "rear frame CoM x", "m"], ["zB", "rear frame CoM z", "m"], ["mB", "rear frame mass", "kg"],
  ["IBxx", "rear frame inertia xx", "kg m²"], ["IBxz", "rear frame inertia xz", "kg m²"], ["IByy", "rear frame inertia yy", "kg m²"], ["IBzz", "rear frame inertia zz", "kg m²"],
  ["xH", "front frame CoM x", "m"], ["zH", "front frame CoM z", "m"], ["mH", "front frame mass", "kg"],
  ["IHxx", "front frame inertia xx", "kg m²"], ["IHxz", "front frame inertia xz", "kg m²"], ["IHyy", "front frame inertia yy", "kg m²"], ["IHzz", "front frame inertia zz", "kg m²"],
  ["rF", "front wheel radius", "m"], ["mF", "front wheel mass", "kg"], ["IFxx", "front wheel inertia xx", "kg m²"], ["IFyy", "front wheel inertia yy", "kg m²"],
].map(([name, label, unit]) => ({ name, label, unit }));

export const DEG = 180 / Math.PI;

// Shown unit and the conversions stored SI <-> shown. Only lam differs (degrees on screen).
export function shownUnit(name) { return name === "lam" ? "deg" : PARAMS.find((p) => p.name === name)?.unit || ""; }
export function toShown(name, si) { return name === "lam" ? si * DEG : si; }
export function fromShown(name, x) { return name === "lam" ? x / DEG : x; }

// A display string that is short; the stored value is never re-derived from it unless edited.
export function showNumber(x) {
  if (typeof x !== "number" || !Number.isFinite(x)) return "";
  return String(Number(x.toPrecision(8)));
}

export function showUncertainty(name, raw) {
  if (raw === undefined || raw === null) return "";
  if (typeof raw === "string") return raw;
  if (Array.isArray(raw)) return raw.map((v) => showNumber(toShown(name, Number(v)))).join(", ");
  return showNumber(toShown(name, Number(raw)));
}

// Parse an edited uncertainty: "" (none), "20%", "0.01" or "minus, plus". Throws with a message.
export function parseUncertainty(name, text) {
  const t = text.trim();
  if (!t) return undefined;
  if (/^[0-9.eE+-]+\s*%$/.test(t)) return t.replace(/\s+/g, "");
  const parts = t.split(/[,;\s]+/).filter(Boolean).map(Number);
  if (!parts.length || parts.length > 2 || parts.some((v) => !Number.isFinite(v) || v < 0)) {
    throw new Error(`uncertainty of ${name}: give a non-negative number, "minus, plus" or a percentage like 20%`);
  }
  const si = parts.map((v) => fromShown(name, v));
  return si.length === 1 ? si[0] : si;
}

// The parameters by body, in the benchmark paper's order (Meijaard et al. 2007, Table 1).
export const BODIES = [
  { key: "R", label: "Rear wheel", names: ["rR", "mR", "IRxx", "IRyy"] },
  { key: "B", label: "Rear frame (with rider)", names: ["xB", "zB", "mB", "IBxx", "IBxz", "IByy", "IBzz"] },
  { key: "H", label: "Front frame (handlebar and fork)", names: ["xH", "zH", "mH", "IHxx", "IHxz", "IHyy", "IHzz"] },
  { key: "F", label: "Front wheel", names: ["rF", "mF", "IFxx", "IFyy"] },
  { key: "geometry", label: "Geometry", names: ["w", "c", "lam"] },
];
// A short quantity name within its body ("inertia xx" rather than "rear frame inertia xx").
export function shortLabel(name) {
  const p = PARAMS.find((x) => x.name === name);
  return p ? p.label.replace(/^(rear|front) (wheel|frame) /, "") : name;
}
