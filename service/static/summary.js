/* Time and frequency: donut charts of reasoning vs actions (counts and time), as in the paper's Fig. 4. */
"use strict";

(() => {
  const ids = RM.memoryIds();
  const COLORS = { actions: "#0072B2", reasoning: "#E69F00" };

  function donut(target, labels, values, texts, title, centre) {
    const trace = {
      type: "pie", hole: 0.55, sort: false, direction: "clockwise", values,
      labels: labels.map((l, i) => `${l}: ${texts[i]}`), textinfo: "percent", textposition: "inside",
      insidetextorientation: "horizontal", hovertemplate: "%{label}<br>%{percent}<extra></extra>",
      marker: { colors: [COLORS.actions, COLORS.reasoning], line: { color: "#fff", width: 2 } },
    };
    const layout = {
      title: { text: title, font: { size: 15 }, y: 0.97 }, showlegend: true,
      legend: { orientation: "h", x: 0.5, xanchor: "center", y: -0.05 },
      annotations: [{ text: centre, showarrow: false, font: { size: 14 } }],
      margin: { t: 50, b: 30, l: 20, r: 20 }, height: 360,
    };
    Plotly.newPlot(target, [trace], layout, RM.PLOTLY_CONFIG);
  }

  function row(label, value, klass = "num") {
    return RM.el("tr", {}, RM.el("th", { scope: "row" }, label), RM.el("td", { class: klass }, value));
  }

  function figures(s) {
    const table = document.getElementById("figures");
    table.replaceChildren(RM.el("tbody", {},
      row("Actions (each task once)", RM.fmtNum(s.n_actions)),
      row("Recorded action levels", RM.fmtNum(s.n_recorded_actions)),
      row("Leaf actions", RM.fmtNum(s.n_leaf_actions)),
      row("Reasoning tasks", RM.fmtNum(s.n_reasoning)),
      row("Failures", RM.fmtNum(s.n_failures)),
      row("Time in action execution", RM.fmtSeconds(s.action_time)),
      row("Time in reasoning", RM.fmtSeconds(s.reasoning_time)),
      row("Reasoning while executing", RM.fmtSeconds(s.overlap_time)),
      row("Episode time", RM.fmtSeconds(s.episode_time))));
    table.dataset.nActions = s.n_actions;
    table.dataset.nReasoning = s.n_reasoning;
  }

  function perMemory(s) {
    const table = document.getElementById("per-memory");
    if (s.memories.length < 2) { table.replaceChildren(); return; }
    const heads = ["Memory", "Actions", "Reasoning tasks", "Failures", "Execution", "Reasoning"];
    table.replaceChildren(
      RM.el("thead", {}, RM.el("tr", {}, heads.map((h, i) => RM.el("th", { class: i ? "num" : null }, h)))),
      RM.el("tbody", {}, s.memories.map((m) => RM.el("tr", {},
        RM.el("td", {}, RM.el("a", { href: `/ui/memories/${encodeURIComponent(m.memory)}` }, RM.memoryLabel(m.memory))),
        RM.el("td", { class: "num" }, RM.fmtNum(m.n_actions)), RM.el("td", { class: "num" }, RM.fmtNum(m.n_reasoning)),
        RM.el("td", { class: "num" }, RM.fmtNum(m.n_failures)),
        RM.el("td", { class: "num" }, RM.fmtSeconds(m.action_time)),
        RM.el("td", { class: "num" }, RM.fmtSeconds(m.reasoning_time))))));
  }

  /** Nothing to compare: say so in place of a one-slice donut. */
  function nothing(div, caption, text) {
    Plotly.purge(div);
    div.replaceChildren(RM.el("p", { class: "status info no-data" }, text));
    document.getElementById(caption).textContent = "";
  }

  function countsChart(s) {
    const div = document.getElementById("pie-counts");
    if (!s.n_reasoning || !s.n_actions) {
      nothing(div, "cap-counts", `Actions: ${s.n_actions ? RM.fmtNum(s.n_actions) : "none recorded"} · ` +
        `reasoning tasks: ${s.n_reasoning ? RM.fmtNum(s.n_reasoning) : "none recorded"} — no count chart.`);
      return;
    }
    donut(div, ["Actions", "Reasoning tasks"], [s.n_actions, s.n_reasoning],
      [RM.fmtNum(s.n_actions), RM.fmtNum(s.n_reasoning)], "Number of actions vs reasoning tasks",
      `${RM.fmtNum(s.n_actions + s.n_reasoning)} items`);
    document.getElementById("cap-counts").textContent =
      `${RM.fmtNum(s.n_reasoning)} reasoning tasks, ${RM.fmtNum(s.n_actions)} actions`;
  }

  function timeChart(s) {
    const div = document.getElementById("pie-time");
    if (!(s.reasoning_time > 0) || !(s.action_time > 0)) {
      nothing(div, "cap-time", `Action execution: ${s.action_time > 0 ? RM.fmtSeconds(s.action_time) : "none recorded"} · ` +
        `reasoning: ${s.reasoning_time > 0 ? RM.fmtSeconds(s.reasoning_time) : "none recorded"} — no time chart.`);
      return;
    }
    donut(div, ["Action execution", "Reasoning"], [s.action_time, s.reasoning_time],
      [RM.fmtSeconds(s.action_time), RM.fmtSeconds(s.reasoning_time)], "Time in action execution vs reasoning",
      RM.fmtSeconds(s.action_time + s.reasoning_time));
    document.getElementById("cap-time").textContent =
      `execution ${RM.fmtSeconds(s.action_time)}, reasoning ${RM.fmtSeconds(s.reasoning_time)}`;
  }

  function where() {
    return ids.length ? RM.scopeText(ids) : "any memory";
  }

  function charts(s) {
    countsChart(s);
    timeChart(s);
  }

  async function load() {
    RM.selectionForm();
    document.getElementById("scope").textContent = RM.scopeText(ids);
    RM.say("status", "Loading…");
    const [r] = await Promise.all([
      RM.fetchJSON("/analytics/summary" + RM.query({ memory: ids.length ? ids.join(",") : null })),
      RM.plotly(),
    ]);
    if (!r.ok) {
      RM.say("status", `Could not load the summary: ${RM.problemText(r.problem)}`, "error");
      document.getElementById("main").dataset.ready = "true";
      return;
    }
    const s = r.data;
    await RM.memoryNames();
    if (!s.memories.length) RM.say("status", "No memories stored yet.", "warn");
    else if (!s.n_reasoning) RM.say("status", `No reasoning tasks recorded in ${where()}: the charts have nothing to compare the actions with.`, "warn");
    else RM.say("status", "");
    charts(s);
    figures(s);
    perMemory(s);
    document.getElementById("main").dataset.ready = "true";
  }

  load();
})();
