/* Top-down (x–y) trajectory plots shared by the memory view and the query console. */
"use strict";

const Trajectory = (() => {
  /** {t: [...], position: [[x,y,z]...]} or a list of samples -> {t, x, y}; tolerant of both shapes. */
  function parse(data) {
    const src = data && (data.trajectory || data);
    let t = [];
    let pos = [];
    if (src && Array.isArray(src.position || src.positions)) {
      t = src.t || src.times || src.time || [];
      pos = src.position || src.positions;
    } else {
      const list = Array.isArray(src) ? src : (src && (src.poses || src.samples || src.items)) || [];
      t = list.map((p) => p.time ?? p.t);
      pos = list.map((p) => p.position || (p.pose && p.pose.position) || null);
    }
    const keep = pos.map((p, i) => Array.isArray(p) && p.length >= 2 ? i : -1).filter((i) => i >= 0);
    return { t: keep.map((i) => t[i]), x: keep.map((i) => pos[i][0]), y: keep.map((i) => pos[i][1]) };
  }

  /** Linear interpolation of the path at time `at` (null outside it). */
  function at(path, time) {
    const { t, x, y } = path;
    if (!t.length || time < t[0] || time > t[t.length - 1]) return null;
    let lo = 0;
    let hi = t.length - 1;
    while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (t[mid] <= time) lo = mid; else hi = mid; }
    const w = t[hi] === t[lo] ? 0 : (time - t[lo]) / (t[hi] - t[lo]);
    return [x[lo] + w * (x[hi] - x[lo]), y[lo] + w * (y[hi] - y[lo])];
  }

  function layout(title, xTitle, yTitle) {
    return {
      title: { text: title, font: { size: 14 } }, margin: { t: 40, l: 55, r: 15, b: 90 },
      xaxis: { title: { text: xTitle }, zeroline: false },
      yaxis: { title: { text: yTitle }, scaleanchor: "x", scaleratio: 1, zeroline: false },
      legend: { orientation: "h", x: 0, y: 0, yref: "container", yanchor: "bottom" }, hovermode: "closest",
    };
  }

  /** At most `n` evenly spaced samples (first and last kept), so long paths stay light as SVG. */
  function thin(path, n = 4000) {
    if (path.t.length <= n) return path;
    const step = (path.t.length - 1) / (n - 1);
    const idx = Array.from({ length: n }, (_, i) => Math.round(i * step));
    return { t: idx.map((i) => path.t[i]), x: idx.map((i) => path.x[i]), y: idx.map((i) => path.y[i]) };
  }

  /** Plot a path with markers at `marks` = [{time, label, kind: "start"|"end"}]; returns the marks drawn. */
  function plot(div, path, marks, title, origin = 0) {
    const shown = thin(path);
    const traces = [{
      type: "scatter", mode: "lines", x: shown.x, y: shown.y, name: "path",
      line: { color: "#0072B2", width: 2 },
      text: shown.t.map((t) => `t = ${RM.fmtNum(t - origin)} s`), hoverinfo: "x+y+text",
    }];
    if (path.x.length) {
      traces.push({
        type: "scatter", mode: "markers", x: [path.x[0], path.x[path.x.length - 1]], y: [path.y[0], path.y[path.y.length - 1]],
        name: "first / last sample", marker: { symbol: ["circle", "square"], size: 10, color: "#000" },
      });
    }
    const drawn = { start: [], end: [] };
    for (const m of marks) {
      const p = at(path, m.time);
      if (p) drawn[m.kind].push({ ...m, p });
    }
    const style = { start: { symbol: "triangle-up", color: "#009E73" }, end: { symbol: "x", color: "#D55E00" } };
    for (const kind of ["start", "end"]) {
      if (!drawn[kind].length) continue;
      traces.push({
        type: "scatter", mode: "markers", name: `action ${kind}s`, x: drawn[kind].map((m) => m.p[0]),
        y: drawn[kind].map((m) => m.p[1]), text: drawn[kind].map((m) => m.label), hoverinfo: "text",
        marker: { size: 9, symbol: style[kind].symbol, color: style[kind].color, line: { width: 1, color: "#fff" } },
      });
    }
    Plotly.newPlot(div, traces, layout(title, "x (m)", "y (m)"), RM.PLOTLY_CONFIG);
    return drawn.start.length + drawn.end.length;
  }

  /** Plot points (e.g. query rows with poses) labelled by their entity. */
  function points(div, rows, title) {
    const trace = {
      type: "scatter", mode: "markers+text", x: rows.map((r) => r.x), y: rows.map((r) => r.y),
      text: rows.map((r) => r.label), textposition: "top center", name: "poses",
      marker: { size: 10, color: "#E69F00", line: { width: 1, color: "#000" } },
    };
    Plotly.newPlot(div, [trace], layout(title, "x (m)", "y (m)"), RM.PLOTLY_CONFIG);
  }

  return { parse, at, plot, points };
})();
