/* Memory view, spatial relations: every registered calculus (GET /memories/{id}/relations/summary
   enumerates the registry), and the intervals of one chosen relation as a timeline per object pair. */
"use strict";

(() => {
  const MEMORY = document.getElementById("main").dataset.memoryId;
  const ENC = encodeURIComponent(MEMORY);
  const box = document.getElementById("relations");
  if (!box) return;
  let t0 = 0;

  function summaryTable(calculi) {
    const rows = calculi.flatMap((c) => c.relations.map((r, i) => RM.el("tr", { "data-key": r.key },
      i === 0 ? RM.el("th", { scope: "rowgroup", rowspan: c.relations.length, title: c.doc || "" },
        `${c.name}${c.arity === 3 ? " (triadic)" : ""}${c.derive ? "" : " (on request)"}`) : null,
      RM.el("td", {}, `${r.name} (${r.code})${r.symmetric ? " ↔" : ""}`),
      RM.el("td", { class: "num", title: r.intervals === null ? "computed when plotted" : null }, RM.fmtNum(r.intervals)),
      RM.el("td", { class: "num" }, RM.fmtNum(r.seconds, 2)))));
    return RM.el("div", { class: "scroll" }, RM.el("table", { class: "list", id: "relations-summary" },
      RM.el("thead", {}, RM.el("tr", {}, RM.el("th", {}, "calculus"), RM.el("th", {}, "relation (symbol)"),
        RM.el("th", { class: "num" }, "intervals"), RM.el("th", { class: "num" }, "seconds held"))),
      RM.el("tbody", {}, rows)));
  }

  function pairLabel(r) {
    const objs = r.objects || [r.subject, r.object];
    return objs.length > 2 ? `${objs[0]} | ${objs.slice(1).join(", ")}` : `${objs[0]} – ${objs[1]}`;
  }

  async function plot(key) {
    await RM.plotly();
    const div = document.getElementById("relations-chart");
    RM.say("relations-status", `Loading ${key}…`);
    const r = await RM.fetchJSON(`/memories/${ENC}/relations${RM.query({ relation: key, limit: 10000 })}`);
    if (!r.ok) { RM.say("relations-status", `Could not load ${key}: ${RM.problemText(r.problem)}`, "warn"); return; }
    const items = r.data.items;
    div.dataset.intervals = items.length;
    if (!items.length) { Plotly.purge(div); RM.say("relations-status", `${key} never holds in this memory.`, "info"); return; }
    const minWidth = 1e-3;
    const lanes = [...new Set(items.map(pairLabel))];
    const trace = {
      type: "bar", orientation: "h", base: items.map((i) => i.start - t0),
      x: items.map((i) => Math.max(i.end - i.start, minWidth)), y: items.map(pairLabel),
      text: items.map((i) => `${key}: ${pairLabel(i)}<br>${RM.fmtNum(i.start - t0, 2)} – ${RM.fmtNum(i.end - t0, 2)} s`),
      hovertemplate: "%{text}<extra></extra>", textposition: "none", marker: { color: RM.PALETTE[0] },
    };
    const layout = {
      height: Math.min(120 + 22 * lanes.length, 1600), margin: { t: 10, l: 10, r: 10, b: 40 },
      xaxis: { title: { text: "seconds from start" } },
      yaxis: { automargin: true, type: "category", categoryorder: "array", categoryarray: lanes, autorange: "reversed" },
      showlegend: false, bargap: 0.3,
    };
    Plotly.newPlot(div, [trace], layout, RM.PLOTLY_CONFIG);
    RM.say("relations-status", `${RM.fmtNum(items.length)} intervals of ${key} over ${lanes.length} object tuples.`, "info");
  }

  async function load() {
    const [h, s] = await Promise.all([RM.fetchJSON(`/memories/${ENC}`), RM.fetchJSON(`/memories/${ENC}/relations/summary`)]);
    if (!h.ok || !s.ok) {
      RM.say("relations-status", `Could not load the relations: ${RM.problemText((h.ok ? s : h).problem)}`, "warn");
      box.dataset.ready = "true";
      return;
    }
    t0 = h.data.start ?? 0;
    const calculi = s.data.calculi;
    const found = calculi.flatMap((c) => c.relations).filter((r) => r.intervals > 0);
    const select = RM.el("select", { name: "relation", id: "relation-select" },
      calculi.map((c) => RM.el("optgroup", { label: c.name }, c.relations.map((r) =>
        RM.el("option", { value: r.key, disabled: r.intervals === 0 ? true : null },
          `${r.name} (${r.intervals === null ? "on request" : RM.fmtNum(r.intervals)})`)))));
    const form = RM.el("form", { class: "filters", id: "relations-form" }, RM.el("label", {}, "Relation ", select),
      RM.el("button", { type: "submit" }, "Plot"));
    form.addEventListener("submit", (ev) => { ev.preventDefault(); plot(select.value); });
    box.replaceChildren(summaryTable(calculi), form);
    if (!found.length) {
      RM.say("relations-status", "No spatial relations in this memory (it needs object geometry).", "info");
    } else {
      select.value = found[0].key;
      await plot(found[0].key);
    }
    box.dataset.ready = "true";
  }

  RM.whenUsable().then(load);  // below the fold: after the tree and the timeline
})();
