// Eigenvalue plots named by mode (Meijaard et al. 2007, as BicycleParameters draws them): one colour
// per mode (weave, capsize, castor), the mode in the legend, the weave and capsize critical speeds
// marked, and the axes fitted to every root that is drawn.

export const MODE_COLORS = { weave: "#1f77b4", capsize: "#d62728", castor: "#2ca02c", other: "#7f7f7f" };
export const MODE_WORDS = { weave: "weave", capsize: "capsize", castor: "castor", other: "other root" };

// Traces of one system's tracked eigenvalues: `e` has real/imag (per speed four values) and labels
// (the mode of each track). Real parts go to axis `yReal`, imaginary parts to `yImag`.
export function modeTraces(speeds, e, { system, systemLabel, dash = "solid", width = 2, yReal = "y", yImag = "y2" }) {
  const traces = [];
  const labels = e.labels || ["other", "other", "other", "other"];
  const shown = new Set();
  for (const [part, axis] of [["real", yReal], ["imag", yImag]]) {
    for (let k = 0; k < 4; k++) {
      const mode = labels[k] || "other";
      const group = `${system}-${mode}`;
      const y = e[part].map((r) => r[k]);
      const first = !shown.has(group);
      shown.add(group);
      traces.push({ x: speeds, y, yaxis: axis, mode: "lines", name: `${MODE_WORDS[mode]} · ${systemLabel}`, legendgroup: group,
        showlegend: first, line: { color: MODE_COLORS[mode], dash, width },
        meta: { system, part, track: k, mode },
        hovertemplate: `${MODE_WORDS[mode]} · ${systemLabel}<br>v %{x:.2f} m/s<br>${part === "real" ? "Re %{y:.4f} 1/s" : "Im %{y:.4f} rad/s"}<extra></extra>` });
    }
  }
  return traces;
}

// Vertical lines and labels at the weave and capsize critical speeds of the systems given as
// [{label, weave_speed, capsize_speed}]; systems with the same speed share one label.
export function criticalMarks(systems, { xmin = -Infinity, xmax = Infinity } = {}) {
  const marks = [];
  for (const s of systems) {
    for (const [key, mode] of [["weave_speed", "weave"], ["capsize_speed", "capsize"]]) {
      const v = s[key];
      if (v === null || v === undefined || !Number.isFinite(v) || v < xmin || v > xmax) continue;
      const same = marks.find((m) => m.mode === mode && Math.abs(m.v - v) < 0.02);
      if (same) same.who.push(s.label); else marks.push({ mode, v, who: [s.label] });
    }
  }
  const shapes = marks.map((m) => ({ type: "line", x0: m.v, x1: m.v, yref: "paper", y0: 0, y1: 1,
    line: { color: MODE_COLORS[m.mode], dash: "dot", width: 1.5 } }));
  const annotations = marks.map((m) => ({ x: m.v, xref: "x", y: 1, yref: "paper", yanchor: "top", xanchor: "left", textangle: -90,
    showarrow: false, font: { size: 11, color: MODE_COLORS[m.mode] },
    text: `${m.mode} speed ${m.v.toFixed(2)} m/s${m.who.length > 1 || systems.length > 1 ? ` (${m.who.join(", ")})` : ""}` }));
  return { shapes, annotations, marks: marks.map((m) => ({ mode: m.mode, speed: m.v, systems: m.who })) };
}

// An axis range holding every finite value of the traces on `axis`, with a margin.
export function rangeOf(traces, axis, pad = 0.06) {
  let lo = Infinity, hi = -Infinity;
  for (const t of traces) {
    if ((t.yaxis || "y") !== axis || t.visible === "legendonly") continue;
    for (const v of t.y) if (v !== null && Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  }
  if (!Number.isFinite(lo)) return undefined;
  const span = Math.max(hi - lo, 1e-3);
  return [lo - pad * span, hi + pad * span];
}
