// Words for users: what the two "theory" values are, effect names, and server messages in plain words.
import { h } from "./ui.js";
import { PARAMS } from "./params.js";

export const THEORY_WORDS = {
  continuous: "continuous model",
  sampled: "sampled 100 Hz loop, through the trials' estimator",
};

// Why review's theory and diagnosis's nominal differ for the same design and speed.
export function theoryNote(id) {
  return h("details", { class: "note", id },
    h("summary", {}, "Two theory values for one quantity: which is which?"),
    h("p", {}, h("strong", {}, "Continuous model: "), "the bicycle and its controllers as differential equations; its eigenvalues are exact for that model (the review page's lines)."),
    h("p", {}, h("strong", {}, "Sampled 100 Hz loop, through the trials' estimator: "), "the same design run as the bike runs it (the controller updates every 10 ms), ",
      "simulated and then measured with the same window fit as the recorded trials (the diagnosis page's \u201cnominal\u201d). ",
      "This is the value to compare trials with; the two differ most where the weave is fast or strongly damped."),
    h("p", { class: "muted" }, "Choose which one the plots show with \u201cTheory shown\u201d."));
}

const OBSERVABLES = { weave_real: "weave damping σ", weave_imag: "weave frequency ω", sigma: "weave damping σ", omega: "weave frequency ω",
  lean_rate_gain: "lean-rate gain", fork_angle_gain: "fork-angle gain", gain_ratio: "ratio of lean-rate to fork-angle gain",
  lean_rate_phase: "lean-rate phase", fork_angle_phase: "fork-angle phase", lean_rate_db: "lean-rate gain", fork_angle_db: "fork-angle gain",
  weave_sil: "weave, matching off", weave_mm: "weave, matching on", bode_sil: "Bode gains, matching off", bode_mm: "Bode gains, matching on",
  bode_sil_db: "Bode gains, matching off (dB)", bode_mm_db: "Bode gains, matching on (dB)", phase_sil_deg: "Bode phases, matching off (deg)", phase_mm_deg: "Bode phases, matching on (deg)",
  phase_sil: "Bode phases, matching off", phase_mm: "Bode phases, matching on" };

const paramWords = (name) => PARAMS.find((p) => p.name === name)?.label;

// A snake_case or parameter name as words ("fork_angle_gain" -> "fork-angle gain", "IHzz" -> "front frame inertia zz (IHzz)").
export function words(key) {
  if (key === null || key === undefined) return "";
  const k = String(key);
  if (OBSERVABLES[k]) return OBSERVABLES[k];
  const p = paramWords(k);
  if (p) return `${p} (${k})`;
  return k.replace(/_/g, " ");
}

// A frequency band in Hz: "1.5 Hz" for a single frequency, "1.5–2.05 Hz" otherwise.
export function band(a, b, fmt) {
  return Math.abs(a - b) < 1e-9 ? `${fmt(a, 3)} Hz` : `${fmt(a, 3)}–${fmt(b, 3)} Hz`;
}

// Pydantic's and the server's technical phrasings, in words.
const PHRASES = [
  [/List should have at least (\d+) items? after validation(, not \d+)?/i, (m) => `choose at least ${m[1]}`],
  [/List should have at most (\d+) items? after validation(, not \d+)?/i, (m) => `choose at most ${m[1]}`],
  [/Input should be greater than or equal to ([-0-9.e+]+)/i, (m) => `must be at least ${m[1]}`],
  [/Input should be greater than ([-0-9.e+]+)/i, (m) => `must be more than ${m[1]}`],
  [/Input should be less than or equal to ([-0-9.e+]+)/i, (m) => `must be at most ${m[1]}`],
  [/Input should be less than ([-0-9.e+]+)/i, (m) => `must be less than ${m[1]}`],
  [/Input should be a valid number.*/i, () => "must be a number"],
  [/Input should be a valid integer.*/i, () => "must be a whole number"],
  [/String should have at least 1 character/i, () => "must not be empty"],
  [/Field required/i, () => "is missing"],
  [/Extra inputs are not permitted/i, () => "is not expected here"],
];
const FIELD_WORDS = { trial_ids: "Trials", design_id: "Design", serial_url: "Serial URL", confirm_device: "Device name", name: "Name",
  speed_mps: "Speed", frequency_hz: "Frequency", gain_table_id: "Gain table", kind: "Kind", controller: "Controller" };

// One sentence from a problem document: its title and detail with pydantic's phrases in words and the
// field named as the form names it (no "(field: ...)" suffix).
export function problemText(status, p) {
  let detail = String(p.detail || "");
  for (const [re, say] of PHRASES) { const m = re.exec(detail); if (m) detail = detail.replace(re, say(m)); }
  const f = p.field ? String(p.field).split(".").at(-1) : "";
  const fieldName = f ? FIELD_WORDS[f] || (paramWords(f) ? `${paramWords(f)} (${f})` : f.replace(/_/g, " ")) : "";
  if (fieldName && detail && !detail.toLowerCase().includes(f.toLowerCase()) && !detail.toLowerCase().includes(fieldName.toLowerCase())) {
    detail = `${fieldName}: ${detail}`;
  }
  detail = detail.replace(/^[a-z_]+\.([A-Za-z_]+): /, (_, k) => `${FIELD_WORDS[k] || paramWords(k) || k.replace(/_/g, " ")}: `);
  const title = p.title || (status ? `The server answered ${status}` : "Something went wrong");
  return detail ? `${title}: ${detail}` : title;
}

// A failed job's reason in words (its error is {detail, field}).
export function jobErrorText(job) {
  const e = job?.error;
  if (!e) return job?.message || job?.status || "";
  return problemText(0, { title: "Stopped", detail: e.detail || e.message || job.message || "", field: e.field }).replace(/^Stopped: /, "");
}

const EFFECTS = {
  steer_viscous_friction: "viscous friction in the steering", steer_coulomb_friction: "dry friction in the steering",
  motor_torque_gain: "steer motor torque off by a factor", fork_encoder_scale: "fork-angle encoder scale off",
  lean_rate_gyro_scale: "lean-rate gyro scale off", speed_sensor_calibration: "speed sensor reading off",
  control_delay: "a delay in the control loop", tire_lateral_slip: "lateral tyre slip", nominal: "the nominal model",
};
// what a motor torque factor scales: every command, or all but the steer-into-lean part
const SCOPES = { sil: "with matching off", mm: "with matching on", all: "", except_sil: "(all but the steer-into-lean torque)" };

// An effect label of the diagnosis ("parameter_error(IHzz) + control_delay") in words.
export function effectWords(label) {
  if (!label) return "";
  return String(label).split(" + ").map((part) => {
    const p = /^parameter_error\((\w+)\)$/.exec(part);
    if (p) return `an error in the ${paramWords(p[1]) || p[1]} (${p[1]})`;
    const m = /^(\w+)\[(\w+)\]$/.exec(part);
    if (m) return `${EFFECTS[m[1]] || m[1].replace(/_/g, " ")} ${SCOPES[m[2]] ?? m[2].replace(/_/g, " ")}`.trim();
    return EFFECTS[part] || part.replace(/_/g, " ");
  }).join(" and ");
}

// A job's stage message with the effect labels in it in words.
export function stageWords(message) {
  return String(message || "").replace(/parameter_error\(\w+\)|\b[a-z]+(?:_[a-z]+)+(?:\[\w+\])?/g, (t) => effectWords(t));
}

// The report's explanation sentence with its error names in words ("bode mm db" -> "Bode gains, matching on (dB)").
export function explanationWords(text) {
  return String(text || "")
    .replace(/\bbode (mm|sil) db\b/g, (_, c) => `Bode gains, matching ${c === "mm" ? "on" : "off"} (dB)`)
    .replace(/\bphase (mm|sil) deg\b/g, (_, c) => `Bode phases, matching ${c === "mm" ? "on" : "off"} (deg)`)
    .replace(/\bweave (mm|sil)\b/g, (_, c) => `weave, matching ${c === "mm" ? "on" : "off"}`);
}
