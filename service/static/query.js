/* Query console: the JSON query language (POST /query) and SPARQL (POST /sparql), results as a table and poses on a plot. */
"use strict";

(() => {
  const form = document.getElementById("query-form");
  const table = document.getElementById("results");
  const plotDiv = document.getElementById("query-plot");

  /** Shown when GET /query/examples cannot be read (the first questions of memories/QUERY.md). */
  const FALLBACK_EXAMPLES = [
    { title: "Where was the base at the end of each put-down?", lang: "json",
      query: { find: { actions: { type: "PuttingDown" } }, at: "end", pose: { frame: "base_link", relative_to: "map" } } },
    { title: "Which actions failed, and how?", lang: "json", query: { find: { failures: {} } } },
    { title: "Failed vs succeeded per action type", lang: "json",
      query: { find: { actions: {} }, aggregate: "status_counts", group_by: "type" } },
    { title: "Mean duration per action type", lang: "json",
      query: { find: { actions: {} }, aggregate: "mean_duration", group_by: "type" } },
    { title: "Common failure classes of each action type", lang: "json",
      query: { find: { actions: {} }, aggregate: "failure_types", group_by: "type" } },
    { title: "The longest event", lang: "json", query: { find: { events: {} }, aggregate: "longest" } },
    { title: "Participants of each action", lang: "json", query: { find: { actions: {} }, aggregate: "participants" } },
    { title: "How many actions per memory?", lang: "json", query: { find: { actions: {} }, aggregate: "count", group_by: "memory" } },
    { title: "Actions and their types (SPARQL)", lang: "sparql",
      query: "PREFIX rdf: <http://www.w3.org/1999/02/22-rdf-syntax-ns#>\nSELECT ?action ?type WHERE { ?action rdf:type ?type } LIMIT 50" },
  ];

  /** A server example {title, language, query} -> {title, lang, query text, memory}. */
  function normaliseExample(e) {
    let text = e.query ?? e.json ?? e.sparql ?? e.body;
    const lang = e.lang || e.language || (e.sparql || typeof text === "string" ? "sparql" : "json");
    let memory = e.memory || null;
    if (lang === "sparql" && text && typeof text === "object") {
      memory = text.memory || memory;
      text = text.query;
    }
    return { title: e.title || e.question || e.name || "example", question: e.question, lang, query: text, memory };
  }

  async function examples() {
    const r = await RM.fetchJSON("/query/examples");
    if (r.ok && Array.isArray(r.data) && r.data.length) return { source: "server", list: r.data.map(normaliseExample) };
    return { source: "built-in", list: FALLBACK_EXAMPLES };
  }

  /** Show an example; its memory goes to the Memory field, which then decides what runs. */
  function setQuery(ex) {
    form.elements.lang.value = ex.lang === "sparql" ? "sparql" : "json";
    let query = ex.query;
    let memory = ex.memory;
    if (query && typeof query === "object" && !Array.isArray(query) && query.memory) {
      ({ memory, ...query } = query);
    }
    form.elements.q.value = typeof query === "string" ? query : JSON.stringify(query, null, 2);
    form.elements.memory.value = memory || "";
  }

  async function showExamples() {
    const { source, list } = await examples();
    const ul = document.getElementById("examples");
    ul.replaceChildren(...list.map((ex, i) => RM.el("li", {},
      RM.el("button", { type: "button", "data-example": i, "data-lang": ex.lang, title: ex.question || `${ex.lang} example (${source})` },
        ex.lang === "sparql" && !/sparql/i.test(ex.title) ? "SPARQL · " : "", ex.title))));
    ul.addEventListener("click", (ev) => {
      const b = ev.target.closest("[data-example]");
      if (b) setQuery(list[Number(b.dataset.example)]);
    });
    if (!form.elements.q.value && list.length) setQuery(list[0]);
  }

  // ------------------------------------------------------------------ results
  function cellText(v) {
    if (v === null || v === undefined) return "–";
    if (typeof v === "number") return Math.abs(v) > 1e8 ? v.toFixed(3) : RM.fmtNum(v);
    if (typeof v !== "object") return String(v);
    if (Array.isArray(v.position)) return `(${v.position.map((x) => RM.fmtNum(x, 3)).join(", ")})`;
    if (v.value !== undefined && v.type) return String(v.value);
    const s = JSON.stringify(v);
    return s.length > 120 ? `${s.slice(0, 117)}…` : s;
  }

  /** Any answer shape -> a list of flat-ish row objects. */
  function rowsOf(data) {
    if (data && data.head && data.results && Array.isArray(data.results.bindings)) {
      return data.results.bindings.map((b) => Object.fromEntries(data.head.vars.map((v) => [v, b[v] ? b[v].value : null])));
    }
    if (data && typeof data.boolean === "boolean") return [{ answer: data.boolean }];
    if (Array.isArray(data)) return data;
    for (const key of ["rows", "groups", "items", "results", "bindings"]) if (data && Array.isArray(data[key])) return data[key];
    if (data && data.aggregate !== undefined) return [data];
    return data && typeof data === "object" ? [data] : [{ answer: data }];
  }

  function renderTable(rows) {
    const cols = [];
    for (const r of rows.slice(0, 500)) for (const k of Object.keys(r)) if (!cols.includes(k)) cols.push(k);
    table.replaceChildren(
      RM.el("thead", {}, RM.el("tr", {}, cols.map((c) => RM.el("th", { scope: "col" }, c)))),
      RM.el("tbody", {}, rows.slice(0, 2000).map((r) => RM.el("tr", {}, cols.map((c) => RM.el("td", {}, cellText(r[c])))))));
    table.hidden = rows.length === 0;
  }

  function plotPoses(rows) {
    const points = rows.filter((r) => r.pose && Array.isArray(r.pose.position))
      .map((r) => ({ x: r.pose.position[0], y: r.pose.position[1], label: `${r.entity || r.id || ""}` }));
    const paths = rows.filter((r) => r.trajectory).map((r) => ({ row: r, path: Trajectory.parse(r.trajectory) }))
      .filter((p) => p.path.t.length);
    if (paths.length) {
      plotDiv.hidden = false;
      Trajectory.plot(plotDiv, paths[0].path, [], `trajectory of ${paths[0].row.entity || "row 1"}`, paths[0].path.t[0]);
      return `; trajectory of the first of ${paths.length} rows plotted`;
    }
    if (points.length) {
      plotDiv.hidden = false;
      Trajectory.points(plotDiv, points, "poses of the rows (top-down)");
      return `; ${points.length} poses plotted`;
    }
    plotDiv.hidden = true;
    return "";
  }

  // ------------------------------------------------------------------ run
  function sparqlRequest(text, memory) {
    return { url: "/sparql", init: { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify({ query: text, memory }) } };
  }

  async function run(ev) {
    ev.preventDefault();
    const lang = form.elements.lang.value;
    const text = form.elements.q.value;
    const memory = form.elements.memory.value.trim() || null;
    let req;
    if (lang === "json") {
      let body;
      try { body = JSON.parse(text); } catch (err) { RM.say("status", `The query is not valid JSON: ${err.message}`, "error"); return; }
      if (memory && body && typeof body === "object" && !Array.isArray(body)) body.memory = memory;  // the field wins
      req = { url: "/query", init: { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) } };
    } else {
      req = sparqlRequest(text, memory);
    }
    RM.say("status", "Running…");
    downloads.hidden = true;
    delete document.getElementById("main").dataset.ready;
    const [r] = await Promise.all([RM.fetchJSON(req.url, req.init), RM.plotly()]);
    if (!r.ok) {
      const where = (r.problem.errors || []).map((e) => `${e.pointer || "/"}: ${e.detail}`).join("; ");
      RM.say("status", `Query rejected (${r.status}): ${RM.problemText(r.problem)}${where ? ` — ${where}` : ""}`, "error");
      table.hidden = true;
      plotDiv.hidden = true;
      document.getElementById("main").dataset.ready = "true";
      return;
    }
    const rows = rowsOf(r.data);
    lastQuery = lang === "json" ? req : null;
    downloads.hidden = !lastQuery;
    renderTable(rows);
    const plotted = plotPoses(rows);
    const total = r.data && r.data.total !== undefined ? r.data.total : rows.length;
    document.getElementById("main").dataset.ready = "true";
    RM.say("status", `${RM.fmtNum(total)} result${total === 1 ? "" : "s"}${rows.length < total ? ` (${rows.length} shown)` : ""}${plotted}`, "ok");
  }

  // ------------------------------------------------------------------ tables out
  const downloads = document.getElementById("downloads");
  let lastQuery = null;

  /** The last JSON query again, as CSV or Parquet (`?format=`), saved as a file. */
  async function download(format) {
    if (!lastQuery) return;
    const response = await fetch(`${lastQuery.url}?format=${format}`, lastQuery.init);
    if (!response.ok) { RM.say("status", `Could not download the ${format.toUpperCase()}: HTTP ${response.status}`, "error"); return; }
    const url = URL.createObjectURL(await response.blob());
    const link = RM.el("a", { href: url, download: `query.${format}` });
    document.body.append(link);
    link.click();
    link.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10_000);
  }

  downloads.addEventListener("click", (ev) => {
    const b = ev.target.closest("button[data-format]");
    if (b) download(b.dataset.format);
  });
  form.addEventListener("submit", run);
  RM.memoryOptions();
  showExamples().then(() => { document.getElementById("main").dataset.ready = "true"; });
})();
