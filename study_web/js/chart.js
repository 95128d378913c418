// The paper's Figure 2 (top row) as SVG: pass % by interaction number, one
// panel per setting, a line per robot condition with a ±1 SE band.

const NS = "http://www.w3.org/2000/svg";
const PALETTE = ["#1f5fbf", "#e0701a", "#1d7a3a", "#8e44ad", "#b3261e", "#5a6472"];

function el(name, attrs = {}, text) {
  const node = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

/**
 * @param {Array<{setting, condition, interaction, n, pass_pct, se_pct}>} rows
 * @param {Record<string, string>} titles setting -> title
 * @returns {SVGSVGElement[]} one chart per setting
 */
export function passCharts(rows, titles = {}) {
  const settings = [...new Set(rows.map((r) => r.setting))];
  const conditions = [...new Set(rows.map((r) => r.condition))].sort();
  return settings.map((setting) =>
    panel(setting, titles[setting] || setting, rows.filter((r) => r.setting === setting), conditions),
  );
}

function panel(setting, title, rows, conditions) {
  const W = 360, H = 240, m = { l: 44, r: 12, t: 28, b: 40 };
  const maxX = Math.max(2, ...rows.map((r) => r.interaction));
  const x = (i) => m.l + ((i - 1) / (maxX - 1)) * (W - m.l - m.r);
  const y = (p) => m.t + (1 - p / 100) * (H - m.t - m.b);
  const svg = el("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", "data-setting": setting });
  const summary = conditions
    .map((c) => {
      const own = rows.filter((r) => r.condition === c);
      return own.length ? `${c}: ${own[0].pass_pct.toFixed(0)}% first, ${own.at(-1).pass_pct.toFixed(0)}% last` : "";
    })
    .filter(Boolean)
    .join("; ");
  svg.setAttribute("aria-label", `Pass % by interaction, ${title}. ${summary}`);
  svg.append(el("title", {}, `Pass % by interaction, ${title}`));
  svg.append(el("text", { x: m.l, y: 18, "font-size": 14, "font-weight": 600, fill: "#1d232b" }, title));
  for (const p of [0, 25, 50, 75, 100]) {
    svg.append(el("line", { x1: m.l, x2: W - m.r, y1: y(p), y2: y(p), stroke: "#e3e6ea" }));
    svg.append(el("text", { x: m.l - 6, y: y(p) + 4, "font-size": 11, "text-anchor": "end", fill: "#5a6472" }, `${p}`));
  }
  const step = Math.max(1, Math.ceil(maxX / 8));
  for (let i = 1; i <= maxX; i += step) {
    svg.append(el("text", { x: x(i), y: H - m.b + 16, "font-size": 11, "text-anchor": "middle", fill: "#5a6472" }, `${i}`));
  }
  svg.append(el("text", { x: (m.l + W - m.r) / 2, y: H - 6, "font-size": 12, "text-anchor": "middle", fill: "#1d232b" }, "interaction"));
  svg.append(el("text", { x: 12, y: (m.t + H - m.b) / 2, "font-size": 12, "text-anchor": "middle", fill: "#1d232b",
    transform: `rotate(-90 12 ${(m.t + H - m.b) / 2})` }, "pass %"));
  conditions.forEach((condition, k) => {
    const own = rows.filter((r) => r.condition === condition).sort((a, b) => a.interaction - b.interaction);
    if (!own.length) return;
    const color = PALETTE[k % PALETTE.length];
    const se = (r) => r.se_pct ?? 0;
    const upper = own.map((r) => `${x(r.interaction)},${y(Math.min(100, r.pass_pct + se(r)))}`);
    const lower = own.map((r) => `${x(r.interaction)},${y(Math.max(0, r.pass_pct - se(r)))}`).reverse();
    svg.append(el("polygon", { points: [...upper, ...lower].join(" "), fill: color, "fill-opacity": 0.15,
      class: "band", "data-condition": condition }));
    svg.append(el("polyline", { points: own.map((r) => `${x(r.interaction)},${y(r.pass_pct)}`).join(" "),
      fill: "none", stroke: color, "stroke-width": 2, class: "curve", "data-condition": condition }));
    for (const r of own) {
      const dot = el("circle", { cx: x(r.interaction), cy: y(r.pass_pct), r: 2.5, fill: color });
      dot.append(el("title", {}, `${condition}, interaction ${r.interaction}: ${r.pass_pct.toFixed(1)}% pass (n = ${r.n})`));
      svg.append(dot);
    }
    svg.append(el("rect", { x: W - m.r - 120, y: m.t + 4 + 16 * k, width: 10, height: 10, fill: color }));
    svg.append(el("text", { x: W - m.r - 105, y: m.t + 13 + 16 * k, "font-size": 11, fill: "#1d232b" }, condition));
  });
  return svg;
}
