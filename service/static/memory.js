/* Memory view: Gantt timeline, action hierarchy by success, trajectory with action boundaries, ESEC. */
"use strict";

(() => {
  const MEMORY = document.getElementById("main").dataset.memoryId;
  const ENC = encodeURIComponent(MEMORY);
  const STATUS = {
    succeeded: { icon: "✓", color: "#0072B2" },
    failed: { icon: "✗", color: "#D55E00" },
    active: { icon: "…", color: "#E69F00" },
    cancelled: { icon: "⊘", color: "#6b6b6b" },
  };
  /** Status is never colour alone: failed bars are hatched, active dotted, cancelled crossed. */
  const PATTERN = { failed: "/", active: ".", cancelled: "x" };
  const LANES = [
    ["actions", "action"], ["annotations", "annotation"], ["activities", "activity"], ["motions", "motion"], ["derived_motions", "derived motion"],
    ["situations", "situation"], ["reasoning", "reasoning"],
  ];
  const SHORT = {
    action: "A", annotation: "Ann", activity: "Act", motion: "M", "derived motion": "DM", situation: "S", reasoning: "R", event: "E", failure: "F",
  };
  const KIND_COLORS = {
    annotations: "#000000", activities: "#009E73", motions: "#CC79A7", derived_motions: "#56B4E9", situations: "#F0E442", reasoning: "#E69F00",
  };

  let head = null;
  let data = null;
  let t0 = 0;
  let tEnd = 0;
  let byId = new Map();
  let children = new Map();
  let selectedId = null;
  let trajectoryReady = false;

  const rel = (t) => (t === null || t === undefined ? null : t - t0);
  const fmtRel = (t) => (t === null || t === undefined ? "–" : `${RM.fmtNum(t - t0, 2)} s`);

  // ------------------------------------------------------------------ timeline
  /** Lane label; on a phone the kind is abbreviated (A action, Act activity, M motion, S situation, …). */
  function lane(kindLabel, type) {
    return window.innerWidth > 760 ? `${kindLabel}: ${type}` : `${SHORT[kindLabel] || kindLabel} ${type}`.slice(0, 26);
  }

  function barTrace(kind, kindLabel, name, items, color, minWidth) {
    const timed = items.filter((i) => i.start !== null && i.start !== undefined);
    return {
      type: "bar", orientation: "h", name, base: timed.map((i) => rel(i.start)),
      x: timed.map((i) => Math.max((i.end ?? tEnd) - i.start, minWidth)), y: timed.map((i) => lane(kindLabel, i.type)),
      customdata: timed.map((i) => (kind === "actions" ? i.id : "")),
      text: timed.map((i) => `${i.id}<br>${i.type}${i.status ? ` (${i.status})` : ""}${kind === "annotations" && (i.objects || []).length ? `<br>${i.objects.join(", ")}` : ""}<br>${fmtRel(i.start)} – ${fmtRel(i.end ?? tEnd)}${i.end === null && kind !== "actions" ? " (open)" : ""}`),
      hovertemplate: "%{text}<extra></extra>", textposition: "none", opacity: kind === "actions" ? 0.9 : 0.75,
      marker: {
        color: typeof color === "function" ? timed.map(color) : color,
        line: { width: 0.5, color: "#333" },
        pattern: kind === "actions" ? { shape: timed.map((i) => PATTERN[i.status] || ""), fgcolor: "#fff", size: 6 } : undefined,
      },
    };
  }

  /** Above this many timed actions the action lane is drawn by WebGL: SVG bars cost the
   *  browser a DOM node each, WebGL line segments a few floats. */
  const GL_ACTIONS = 1000;
  /** On the WebGL timeline status is the dash of the segment as well as its colour. */
  const DASH = { succeeded: "solid", failed: "dash", active: "dot", cancelled: "dashdot" };

  /** One scattergl trace per status: each action a thick segment [start, end] on its lane. */
  function glActionTraces(items, minWidth) {
    const timed = items.filter((i) => i.start !== null && i.start !== undefined);
    const byStatus = new Map();
    for (const i of timed) {
      const st = STATUS[i.status] ? i.status : "succeeded";
      if (!byStatus.has(st)) byStatus.set(st, { x: [], y: [], text: [], customdata: [] });
      const tr = byStatus.get(st);
      const y = lane("action", i.type);
      const end = Math.max(i.end ?? tEnd, i.start + minWidth);
      const text = `${i.id}<br>${i.type} (${st})<br>${fmtRel(i.start)} – ${fmtRel(i.end ?? tEnd)}`;
      tr.x.push(rel(i.start), rel(end), null);
      tr.y.push(y, y, null);
      tr.text.push(text, text, "");
      tr.customdata.push(i.id, i.id, "");
    }
    return [...byStatus.entries()].map(([st, tr]) => ({
      type: "scattergl", mode: "lines", name: `action ${STATUS[st].icon} ${st} (${DASH[st]})`, ...tr,
      hovertemplate: "%{text}<extra></extra>", connectgaps: false,
      line: { width: 9, color: STATUS[st].color, dash: DASH[st] },
    }));
  }

  function pointTrace(name, points, symbol, color) {
    return {
      type: "scatter", mode: "markers", name, x: points.map((p) => rel(p.time)), y: points.map((p) => p.lane),
      text: points.map((p) => p.text), hovertemplate: "%{text}<extra></extra>", customdata: points.map((p) => p.action || ""),
      marker: { symbol, size: 9, color, line: { width: 1, color: "#000" } },
    };
  }

  function drawGantt() {
    const div = document.getElementById("gantt");
    const minWidth = Math.max((tEnd - t0) * 0.002, 1e-3);
    const traces = [];
    const lanes = [];
    const addLanes = (names) => names.forEach((n) => { if (!lanes.includes(n)) lanes.push(n); });
    for (const [kind, label] of LANES) {
      const items = data[kind] || [];
      if (!items.length) continue;
      const sorted = [...items].sort((a, b) => (a.start ?? 0) - (b.start ?? 0));
      addLanes(sorted.map((i) => lane(label, i.type)));
      const color = kind === "actions" ? (i) => (STATUS[i.status] || STATUS.succeeded).color : KIND_COLORS[kind];
      if (kind === "actions" && items.length > GL_ACTIONS) { traces.push(...glActionTraces(sorted, minWidth)); continue; }
      traces.push(barTrace(kind, label, kind === "actions" ? "action (✓ blue, ✗ failed: hatched vermillion, … active: dotted, ⊘ cancelled: crossed)" : label, items, color, minWidth));
    }
    const events = (data.events || []).map((e) => ({ time: e.time, lane: lane("event", e.type), text: `${e.id}<br>${e.type} ${(e.objects || []).join(" – ")}<br>${fmtRel(e.time)}` }));
    const failures = (data.actions || []).flatMap((a) => (a.failures || []).map((f) => ({
      time: f.time, lane: lane("failure", f.type), action: a.id, text: `${f.id}: ${f.type}<br>of ${a.id} (${a.type})<br>${fmtRel(f.time)}`,
    })));
    addLanes(events.map((p) => p.lane));
    addLanes(failures.map((p) => p.lane));
    if (events.length) traces.push({ ...pointTrace("event", events, "diamond", "#000"), type: events.length > GL_ACTIONS ? "scattergl" : "scatter" });
    if (failures.length) traces.push(pointTrace("failure", failures, "x-thin-open", "#D55E00"));
    if (!traces.length) {
      div.replaceChildren(RM.el("p", { class: "status warn" }, "This memory has no timed items to draw."));
      return;
    }
    const layout = {
      barmode: "overlay", height: Math.min(140 + 22 * lanes.length, 2400), margin: { t: 10, l: 10, r: 10, b: 40 },
      xaxis: { title: { text: "seconds from start" }, range: [0, Math.max(tEnd - t0, minWidth)] },
      yaxis: { automargin: true, type: "category", categoryorder: "array", categoryarray: lanes, autorange: "reversed", fixedrange: true },
      legend: { orientation: "h", y: 1.02, yanchor: "bottom" }, showlegend: window.innerWidth > 760,
      hovermode: "closest", bargap: 0.25,
    };
    Plotly.newPlot(div, traces, layout, RM.PLOTLY_CONFIG);
    div.on("plotly_click", (ev) => {
      const id = ev.points && ev.points[0] && ev.points[0].customdata;
      if (id) location.hash = `action-${encodeURIComponent(id)}`;
    });
  }

  // ------------------------------------------------------------------ hierarchy
  function indexActions() {
    byId = new Map((data.actions || []).map((a) => [a.id, a]));
    children = new Map();
    for (const a of data.actions || []) {
      const key = a.parent && byId.has(a.parent) ? a.parent : null;
      if (!children.has(key)) children.set(key, []);
      children.get(key).push(a);
    }
    for (const list of children.values()) list.sort((a, b) => (a.start ?? 0) - (b.start ?? 0));
  }

  function nodeLabel(a) {
    const st = STATUS[a.status] ? a.status : "succeeded";
    const fails = a.failures || [];
    const esec = esecActions.has(a.id);
    return [
      RM.el("span", { class: `st ${st}`, title: a.status || "" }, `${STATUS[st].icon} `),
      RM.el("b", {}, a.type), " ",
      RM.el("span", { class: `st ${st}` }, a.status || ""),
      RM.el("span", { class: "t" }, `${fmtRel(a.start)} – ${fmtRel(a.end)}`),
      fails.length ? RM.el("span", { class: "fail" }, `✗ ${fails.map((f) => f.type).join(", ")}`) : null,
      esec ? RM.el("span", { class: "t" }, "· ESEC") : null,
    ];
  }

  let tree = null;
  let esecActions = new Set();

  function drawTree() {
    esecActions = new Set(data.esec_actions || []);
    const box = document.getElementById("tree");
    const roots = children.get(null) || [];
    if (!roots.length) { box.replaceChildren(RM.el("p", { class: "hint" }, "No actions in this memory.")); return; }
    tree = ActionTree.mount(box, {
      roots, children, label: nodeLabel, status: (a) => (STATUS[a.status] ? a.status : "succeeded"),
      onSelect: (id) => { history.replaceState(null, "", `#action-${encodeURIComponent(id)}`); select(id, false); },
    });
  }

  function showFailures() {
    tree.showOnly((data.actions || []).filter((a) => a.status === "failed" || (a.failures || []).length).map((a) => a.id));
  }

  // ------------------------------------------------------------------ selection
  function select(id, scroll = true) {
    const a = byId.get(id);
    if (!a) { RM.say("status", `No action ${id} in this memory.`, "warn"); return; }
    selectedId = id;
    tree.select(id, scroll);
    if (scroll) document.getElementById(`action-${id}`)?.scrollIntoView({ block: "center" });
    // labels and comments a NEEM's annotations collection gives entities (never episodic annotations)
    const named = data.object_labels || {};
    const typeLabel = ((head.meta || {}).type_labels || {})[a.type] || {};
    const rows = [
      ["Action", `${a.id} (${a.type}${typeLabel.label ? `: ${typeLabel.label}` : ""})`],
      ["Label", a.label], ["Comment", a.comment],
      ["Status", `${(STATUS[a.status] || STATUS.succeeded).icon} ${a.status || "–"}`],
      ["Time", `${fmtRel(a.start)} – ${fmtRel(a.end)}`], ["Task", a.task], ["Goal", a.goal],
      ["Participants", (a.participants || []).map((p) => (named[p] && named[p].label ? `${p} (${named[p].label})` : p)).join(", ")],
      ["Failures", (a.failures || []).map((f) => `${f.type} at ${fmtRel(f.time)}${f.handler ? ` → ${f.handler}` : ""}`).join("; ")],
    ].filter(([, v]) => v);
    document.getElementById("selected").replaceChildren(RM.el("table", { class: "list", "data-action": id },
      RM.el("tbody", {}, rows.map(([k, v]) => RM.el("tr", {}, RM.el("th", { scope: "row" }, k), RM.el("td", {}, v))))));
    document.getElementById("traj-action").disabled = !trajectoryReady;
    loadEsec(id);
  }

  function onHash() {
    const m = location.hash.match(/^#action-(.+)$/);
    if (m) select(decodeURIComponent(m[1]));
  }

  // ------------------------------------------------------------------ ESEC
  const BLOCKS = ["touching", "static", "dynamic"];

  /** ESEC chains anywhere in a response: objects with `rows`/`pairs` and block matrices. */
  function chains(obj, out = []) {
    if (!obj || typeof obj !== "object" || out.length > 20) return out;
    if (!Array.isArray(obj) && Array.isArray(obj.rows) && BLOCKS.some((b) => Array.isArray(obj[b]))) { out.push(obj); return out; }
    for (const v of Array.isArray(obj) ? obj : Object.values(obj)) chains(v, out);
    return out;
  }

  function esecTable(chain) {
    const labels = (chain.rows || []).map((r, i) => {
      const pair = chain.pairs && chain.pairs[i];
      return `${Array.isArray(r) ? r.join(",") : r}${pair ? ` (${pair.join(", ")})` : ""}`;
    });
    const times = chain.times || [];
    const body = [];
    for (const b of BLOCKS.filter((x) => Array.isArray(chain[x]))) {
      chain[b].forEach((row, i) => body.push(RM.el("tr", {},
        i === 0 ? RM.el("th", { rowspan: chain[b].length, scope: "rowgroup" }, b) : null,
        RM.el("th", { scope: "row" }, labels[i] || ""), row.map((s) => RM.el("td", {}, s)))));
    }
    const headRow = RM.el("tr", {}, RM.el("th", {}, ""), RM.el("th", {}, "pair \\ t (s)"),
      (chain[BLOCKS.find((x) => Array.isArray(chain[x]))][0] || []).map((_, c) => RM.el("th", {}, times[c] !== undefined ? RM.fmtNum(times[c] - t0, 2) : c + 1)));
    return RM.el("div", { class: "scroll" }, RM.el("table", { class: "esec" }, RM.el("thead", {}, headRow), RM.el("tbody", {}, body)));
  }

  async function loadEsec(id) {
    const box = document.getElementById("esec");
    box.replaceChildren();
    const r = await RM.fetchJSON(`/memories/${ENC}/esec${RM.query({ action: id })}`);
    if (selectedId !== id) return;
    if (!r.ok) { RM.say("esec-status", r.status === 404 ? "No ESEC for this action." : `Could not load the ESEC: ${RM.problemText(r.problem)}`, r.status === 404 ? "info" : "warn"); return; }
    const found = chains(r.data);
    if (!found.length) { RM.say("esec-status", "No ESEC for this action.", "info"); return; }
    const roles = found[0].roles ? Object.entries(found[0].roles).map(([k, v]) => `${k} = ${v}`).join(", ") : "";
    RM.say("esec-status", `${found.length} chain${found.length > 1 ? "s" : ""}${roles ? `; roles ${roles}` : ""}`, "info");
    box.replaceChildren(...found.map(esecTable));
  }

  // ------------------------------------------------------------------ trajectory
  async function frameChoices() {
    const r = await RM.fetchJSON(`/memories/${ENC}/frames`);
    if (r.ok && r.data && Array.isArray(r.data.frames)) {
      const frames = r.data.frames.map((f) => f.frame);
      const targets = new Set([...(r.data.roots || []), ...frames]);
      r.data.frames.forEach((f) => (f.parents || []).forEach((p) => targets.add(p.parent)));
      return { frames: frames.filter((f) => !(r.data.roots || []).includes(f) || frames.length === 1), targets: [...targets] };
    }
    return { frames: head.frames || [], targets: ["map", ...(head.frames || [])] };
  }

  function options(select, values, preferred) {
    select.replaceChildren(...values.map((v) => RM.el("option", { value: v }, v)));
    const pick = preferred.find((p) => values.includes(p));
    if (pick) select.value = pick;
  }

  async function setupTrajectory() {
    const form = document.getElementById("traj-form");
    const { frames, targets } = await frameChoices();
    if (!frames.length) {
      RM.say("traj-status", "No pose data in this memory.", "warn");
      form.querySelectorAll("input, select, button").forEach((n) => { n.disabled = true; });
      return;
    }
    trajectoryReady = true;
    document.getElementById("traj-action").disabled = selectedId === null;
    options(form.elements.frame, frames, ["base_link", "base_footprint", frames[0]]);
    options(form.elements.relative_to, targets, ["map", "world", "odom_combined", targets[0]]);
    form.elements.start.value = head.start;
    form.elements.end.value = head.end;
    form.addEventListener("submit", (ev) => { ev.preventDefault(); plotTrajectory(); });
    document.getElementById("traj-action").addEventListener("click", () => {
      const a = byId.get(selectedId);
      if (!a) return;
      form.elements.start.value = a.start;
      form.elements.end.value = a.end ?? head.end;
      plotTrajectory();
    });
    await plotTrajectory();
  }

  function actionMarks(start, end) {
    const marks = [];
    for (const a of data.actions || []) {
      if (a.start >= start && a.start <= end) marks.push({ time: a.start, kind: "start", label: `${a.type} starts (${a.id})` });
      if (a.end !== null && a.end !== undefined && a.end >= start && a.end <= end) marks.push({ time: a.end, kind: "end", label: `${a.type} ends (${a.id})` });
    }
    return marks;
  }

  async function plotTrajectory() {
    const form = document.getElementById("traj-form");
    const div = document.getElementById("trajectory");
    const frame = form.elements.frame.value;
    const target = form.elements.relative_to.value;
    const given = { start: form.elements.start.value.trim(), end: form.elements.end.value.trim() };
    const start = RM.parseTime(given.start);
    const end = RM.parseTime(given.end);
    if (start === null || end === null) {
      RM.say("traj-status", "Give from and to as seconds or ISO 8601 (2014-04-03T08:08:02.6Z).", "warn");
      return;
    }
    RM.say("traj-status", "Loading poses…");
    const r = await RM.fetchJSON(`/memories/${ENC}/trajectory${RM.query({ frame, relative_to: target, ...given })}`);
    if (!r.ok) {
      Plotly.purge(div);
      RM.say("traj-status", `No pose data for ${frame} in ${target} between ${fmtRel(start)} and ${fmtRel(end)}: ${RM.problemText(r.problem)}`, "warn");
      return;
    }
    const path = Trajectory.parse(r.data);
    if (!path.t.length) { Plotly.purge(div); RM.say("traj-status", `No pose data for ${frame} in ${target} in that interval.`, "warn"); return; }
    const drawn = Trajectory.plot(div, path, actionMarks(start, end), `${frame} in ${target}, ${fmtRel(start)} – ${fmtRel(end)}`, t0);
    RM.say("traj-status", `${RM.fmtNum(path.t.length)} poses; ${drawn} action boundaries marked.`, "info");
    div.dataset.samples = path.t.length;
  }

  // ------------------------------------------------------------------ annotations vs derived
  const pct = (x) => (x === null || x === undefined ? "–" : RM.fmtNum(x, 2));

  function agreementTable(r) {
    const row = (a, d, iou) => RM.el("tr", {},
      RM.el("td", {}, a ? `${a.id} (${(a.objects || []).join(", ")})` : "–"),
      RM.el("td", { class: "num" }, a ? `${fmtRel(a.start)} – ${fmtRel(a.end)}` : ""),
      RM.el("td", {}, d ? `${d.ids.join(", ")} (${d.types.join(", ")}) on ${d.object || "?"}` : "–"),
      RM.el("td", { class: "num" }, d ? `${fmtRel(d.start)} – ${fmtRel(d.end)}${d.open ? " (open)" : ""}` : ""),
      RM.el("td", { class: "num" }, iou === null ? "no match" : RM.fmtNum(iou, 2)));
    const rows = [
      ...r.pairs.map((p) => row(p.annotation, p.derived, p.iou)),
      ...r.unmatched_annotations.map((a) => row(a, null, null)),
      ...r.unmatched_derived.map((d) => row(null, d, null)),
    ];
    return RM.el("table", { class: "list", id: "agreement-pairs" },
      RM.el("thead", {}, RM.el("tr", {}, ["annotation", "interval", "derived", "interval", "IoU"].map((h) => RM.el("th", { scope: "col" }, h)))),
      RM.el("tbody", {}, rows));
  }

  async function compare() {
    const form = document.getElementById("agreement-form");
    const q = { annotation: form.elements.annotation.value, derived: form.elements.derived.value, min_iou: form.elements.min_iou.value };
    RM.say("agreement-status", "Comparing…");
    const r = await RM.fetchJSON(`/memories/${ENC}/agreement${RM.query(q)}`);
    const box = document.getElementById("agreement");
    if (!r.ok) { box.replaceChildren(); RM.say("agreement-status", `Could not compare: ${RM.problemText(r.problem)}`, "warn"); return; }
    const a = r.data;
    RM.say("agreement-status", `precision ${pct(a.precision)} · recall ${pct(a.recall)} · mean IoU ${pct(a.mean_iou)} — ${a.matched} of ${a.annotations} annotations matched by ${a.detections} derived`, "info");
    box.replaceChildren(agreementTable(a));
    box.dataset.precision = a.precision ?? "";
    box.dataset.recall = a.recall ?? "";
  }

  async function setupAgreement() {
    const types = [...new Set((data.annotations || []).map((a) => a.type))].sort();
    if (!types.length) return;
    document.getElementById("agreement-section").hidden = false;
    const form = document.getElementById("agreement-form");
    options(form.elements.annotation, types, ["GraspingSomething", types[0]]);
    form.addEventListener("submit", (ev) => { ev.preventDefault(); compare(); });
    await compare();
  }

  // ------------------------------------------------------------------ 3-D scene
  async function setupScene() {
    const div = document.getElementById("scene3d");
    const form = document.getElementById("scene-form");
    RM.say("scene-status", "Loading the scene…");
    const [r] = await Promise.all([RM.fetchJSON(`/memories/${ENC}/scene`), RM.plotly3d()]);
    if (!r.ok) { RM.say("scene-status", `Could not load the scene: ${RM.problemText(r.problem)}`, "warn"); div.dataset.ready = "true"; return; }
    const data = r.data;
    if (!data.frames.length && !data.objects.length) {
      RM.say("scene-status", "Nothing to draw: this memory has neither poses nor object geometry.", "info");
      form.querySelectorAll("input, select").forEach((n) => { n.disabled = true; });
      div.dataset.ready = "true";
      return;
    }
    const fmt = (t) => `${RM.fmtTime(t)} (${fmtRel(t)} from the start)`;
    const controls = { slider: form.elements.time, label: document.getElementById("scene-label"),
      trajSelect: form.elements.trajectory, spaceSelect: form.elements.space };
    Scene.mount(div, controls, data, fmt);
    const moving = data.frames.filter((f) => f.frame !== f.root).length;
    const trees = data.spaces.length > 1 ? `${data.spaces.length} unconnected trees (pick one under "in")` : `in ${data.spaces[0]}`;
    RM.say("scene-status", `${moving} frames, ${data.objects.length} objects, ${data.times.length} time steps, ${trees}.`, "info");
    div.dataset.ready = "true";
  }

  // ------------------------------------------------------------------ load
  async function load() {
    RM.say("status", "Loading…");
    // Plotly's bundle downloads while the server reads the timeline (memory.html preloads it).
    // Running it takes the main thread for a while: if the bundle is in first, it runs while the
    // data is still on its way; if the data is in first, the tree is drawn and painted first.
    const loading = Promise.all([RM.fetchJSON(`/memories/${ENC}`), RM.fetchJSON(`/analytics/memories/${ENC}/timeline`)]);
    const first = await Promise.race([loading.then(() => "data"), RM.plotlyFetched().then(() => "plotly")]);
    if (first === "plotly") RM.plotly();
    const [h, tl] = await loading;
    performance.mark("rm:data");
    if (!h.ok || !tl.ok) {
      RM.say("status", `Could not load the memory: ${RM.problemText((h.ok ? tl : h).problem)}`, "error");
      document.getElementById("main").dataset.usable = "true";
      document.getElementById("main").dataset.ready = "true";
      return;
    }
    head = h.data;
    data = tl.data;
    t0 = head.start ?? 0;
    tEnd = head.end ?? t0;
    const c = head.counts || {};
    if (head.name) {  // with auth on the server could not read it before the token came along
      document.querySelector("main h1").textContent = head.name;
      document.title = `${head.name} · robomemory`;
    }
    document.getElementById("meta").textContent = [head.id, head.agent, head.environment, RM.fmtTime(head.start),
      `${RM.fmtSeconds(tEnd - t0)}`, `${RM.fmtNum(c.actions || 0)} actions`, `${RM.fmtNum(c.failures || 0)} failures`,
      `${RM.fmtNum(c.events || 0)} events`].filter(Boolean).join(" · ");
    RM.say("status", "");
    indexActions();
    drawTree();  // needs no chart library: usable before Plotly is in
    if (tree) {
      document.getElementById("expand-all").addEventListener("click", () => tree.expandAll());
      document.getElementById("collapse-all").addEventListener("click", () => tree.collapseAll());
      document.getElementById("expand-failed").addEventListener("click", showFailures);
    }
    // Marks (bench/ui.py reads them): `rm:tree` and `rm:usable` once the frame showing the tree,
    // then the tree and the timeline, is painted; `rm:timeline` when Plotly has drawn it.
    await RM.painted();
    performance.mark("rm:tree");
    document.getElementById("main").dataset.tree = "true";
    await RM.plotly();
    performance.mark("rm:plotly");
    drawGantt();
    performance.mark("rm:timeline");
    await RM.painted();
    performance.mark("rm:usable");
    document.getElementById("main").dataset.usable = "true";  // tree and timeline drawn and shown
    window.addEventListener("hashchange", onHash);  // the timeline above the tree has its height now
    onHash();
    await setupAgreement();
    const scene = setupScene();  // its own ready flag (#scene3d[data-ready]): the page need not wait for WebGL
    await setupTrajectory();
    document.getElementById("main").dataset.ready = "true";
    await scene;
  }

  load();
})();
