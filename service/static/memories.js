/* Memories: filterable, paged list with selection, and drag-and-drop upload with inline problems. */
"use strict";

(() => {
  const main = document.getElementById("main");
  const form = document.getElementById("filters");
  const table = document.getElementById("memories");
  const selected = new Set();
  let offset = 0;

  // ------------------------------------------------------------------ listing
  function filterParams() {
    const p = {};
    for (const name of ["agent", "environment", "start_after", "end_before", "has_failures", "limit"]) {
      const v = form.elements[name].value.trim();
      if (v) p[name] = v;  // times as typed: the server reads seconds and ISO 8601 alike
    }
    return p;
  }

  function syncFormFromURL() {
    const q = new URLSearchParams(location.search);
    for (const name of ["agent", "environment", "start_after", "end_before", "has_failures", "limit"]) {
      if (q.has(name)) form.elements[name].value = q.get(name);
    }
    offset = Number(q.get("offset") || 0);
  }

  function duration(m) {
    return m.start !== null && m.end !== null ? RM.fmtSeconds(m.end - m.start) : "–";
  }

  function memoryRow(m) {
    const id = encodeURIComponent(m.id);
    const c = m.counts || {};
    const box = RM.el("input", { type: "checkbox", "aria-label": `select ${m.id}`, value: m.id });
    box.checked = selected.has(m.id);
    return RM.el("tr", { "data-id": m.id },
      RM.el("td", {}, box),
      RM.el("td", {}, RM.el("a", { href: `/ui/memories/${id}` }, m.name || m.id), RM.el("div", { class: "hint" }, m.id)),
      RM.el("td", {}, m.agent || "–"), RM.el("td", { class: "opt" }, m.environment || "–"),
      RM.el("td", { class: "opt nowrap" }, RM.fmtTime(m.start)), RM.el("td", { class: "num" }, duration(m)),
      RM.el("td", { class: "num" }, RM.fmtNum(c.actions ?? 0)),
      RM.el("td", { class: "num" }, RM.fmtNum(c.failures ?? 0)),
      RM.el("td", { class: "num opt" }, RM.fmtNum(c.events ?? 0)),
      RM.el("td", { class: "nowrap" }, RM.el("a", { href: `/ui/errors?memory=${id}` }, "errors"), " · ",
        RM.el("a", { href: `/ui/reasoning?memory=${id}` }, "reasoning"), " · ",
        RM.el("a", { href: `/ui/summary?memory=${id}` }, "summary")));
  }

  function render(page) {
    const heads = ["", "Name", "Agent", "Environment", "Start", "Duration", "Actions", "Failures", "Events", "Analyse"];
    const numeric = new Set(["Duration", "Actions", "Failures", "Events"]);
    const optional = new Set(["Environment", "Start", "Events"]);
    const klass = (h) => [numeric.has(h) ? "num" : "", optional.has(h) ? "opt" : ""].join(" ").trim() || null;
    table.replaceChildren(
      RM.el("thead", {}, RM.el("tr", {}, heads.map((h) => RM.el("th", { scope: "col", class: klass(h) }, h)))),
      RM.el("tbody", {}, page.items.map(memoryRow)));
    table.hidden = page.items.length === 0;
    table.dataset.total = page.total;
    const last = Math.min(page.offset + page.items.length, page.total);
    document.getElementById("page-info").textContent =
      page.total ? `${page.offset + 1}–${last} of ${page.total}` : "";
    document.getElementById("prev").disabled = page.offset === 0;
    document.getElementById("next").disabled = last >= page.total;
  }

  async function load() {
    const params = { ...filterParams(), offset: offset || null };
    history.replaceState(null, "", location.pathname + RM.query(params));
    RM.say("status", "Loading…");
    delete main.dataset.ready;
    const r = await RM.fetchJSON("/memories" + RM.query(params));
    if (!r.ok) { RM.say("status", `Could not list memories: ${RM.problemText(r.problem)}`, "error"); main.dataset.ready = "true"; return; }
    RM.say("status", r.data.total ? "" : "No memories match. Drop one above to add it.", r.data.total ? "info" : "warn");
    render(r.data);
    main.dataset.ready = "true";
  }

  function updateSelection() {
    document.getElementById("selected-count").textContent = `${selected.size} selected`;
    document.querySelectorAll("[data-go]").forEach((b) => { b.disabled = selected.size === 0; });
  }

  // ------------------------------------------------------------------ upload
  /** RFC 6901 pointer -> the value in the uploaded document (to show beside the problem). */
  function resolve(doc, pointer) {
    if (doc === undefined || !pointer) return undefined;
    let node = doc;
    for (const raw of pointer.split("/").slice(1)) {
      const key = raw.replace(/~1/g, "/").replace(/~0/g, "~");
      if (node === null || typeof node !== "object" || !(key in node)) return undefined;
      node = node[key];
    }
    return node;
  }

  function preview(value) {
    if (value === undefined) return null;
    const s = JSON.stringify(value);
    return s && s.length > 80 ? `${s.slice(0, 77)}…` : s;
  }

  function showProblems(problem, doc) {
    const list = document.getElementById("upload-errors");
    const errors = Array.isArray(problem.errors) ? problem.errors : [];
    list.replaceChildren(...errors.map((e) => {
      const value = preview(resolve(doc, e.pointer));
      return RM.el("li", { "data-pointer": e.pointer },
        RM.el("code", {}, e.pointer || "/"), " — ", e.detail || e.message || "",
        value !== null ? RM.el("span", { class: "value" }, ` (found ${value})`) : null);
    }));
    list.hidden = errors.length === 0;
  }

  function uploadRequest(files, replace) {
    const json = files.find((f) => /\.json$/i.test(f.name));
    const npz = files.filter((f) => /\.npz$/i.test(f.name));
    const owl = files.find((f) => /\.(owl|rdf|xml)$/i.test(f.name));
    const q = replace ? "?replace=true" : "";
    if (json && npz.length) {
      const body = new FormData();
      body.append("memory", json, json.name);
      npz.forEach((f) => body.append("arrays", f, f.name));
      return { url: `/memories${q}`, init: { method: "POST", body }, json };
    }
    if (json) return { url: `/memories${q}`, init: { method: "POST", body: json, headers: { "content-type": "application/json" } }, json };
    if (owl) {
      const sep = q ? "&" : "?";
      return { url: `/memories/import${q}${sep}format=knowrob-owl`, init: { method: "POST", body: owl, headers: { "content-type": owl.type || "application/rdf+xml" } }, json: null };
    }
    return null;
  }

  async function parsedDoc(file) {
    if (!file) return undefined;
    try { return JSON.parse(await file.text()); } catch (err) { return undefined; }
  }

  async function upload(fileList) {
    const files = Array.from(fileList || []);
    const list = document.getElementById("upload-errors");
    list.hidden = true;
    const req = uploadRequest(files, document.getElementById("replace").checked);
    if (!req) {
      RM.say("upload-status", "Drop a .json memory (optionally with .npz arrays) or a KnowRob .owl log.", "error");
      return;
    }
    RM.say("upload-status", `Uploading ${files.map((f) => f.name).join(", ")}…`);
    const r = await RM.fetchJSON(req.url, req.init);
    if (r.ok) {
      RM.say("upload-status", `Stored memory ${r.data.id}.`, "ok");
      await load();
      return;
    }
    RM.say("upload-status", `Rejected (${r.status}): ${RM.problemText(r.problem)}`, "error");
    showProblems(r.problem, await parsedDoc(req.json));
  }

  function wireDrop() {
    const drop = document.getElementById("drop");
    const input = document.getElementById("file");
    drop.addEventListener("dragover", (ev) => { ev.preventDefault(); drop.classList.add("over"); });
    drop.addEventListener("dragleave", () => drop.classList.remove("over"));
    drop.addEventListener("drop", (ev) => {
      ev.preventDefault();
      drop.classList.remove("over");
      upload(ev.dataTransfer.files);
    });
    drop.addEventListener("keydown", (ev) => { if (ev.key === "Enter" || ev.key === " ") { ev.preventDefault(); input.click(); } });
    input.addEventListener("change", () => upload(input.files));
  }

  // ------------------------------------------------------------------ wiring
  form.addEventListener("submit", (ev) => { ev.preventDefault(); offset = 0; load(); });
  document.getElementById("prev").addEventListener("click", () => {
    offset = Math.max(0, offset - Number(form.elements.limit.value)); load();
  });
  document.getElementById("next").addEventListener("click", () => { offset += Number(form.elements.limit.value); load(); });
  table.addEventListener("change", (ev) => {
    if (ev.target.type !== "checkbox") return;
    if (ev.target.checked) selected.add(ev.target.value); else selected.delete(ev.target.value);
    updateSelection();
  });
  document.querySelectorAll("[data-go]").forEach((b) => b.addEventListener("click", () => {
    location.href = `/ui/${b.dataset.go}${RM.query({ memory: [...selected].join(",") })}`;
  }));
  syncFormFromURL();
  wireDrop();
  load();
})();
