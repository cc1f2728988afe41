/* Shared helpers for the robomemory dashboards: fetch with problem+json, DOM building, formats. */
"use strict";

const RM = (() => {
  let capabilities = null;
  const TOKEN_KEY = "robomemory.token";

  /** The API token of this tab (the login form puts it in session storage), or "". */
  function token() {
    try { return sessionStorage.getItem(TOKEN_KEY) || ""; } catch (err) { return ""; }
  }

  function setToken(value) {
    try {
      if (value) sessionStorage.setItem(TOKEN_KEY, value);
      else sessionStorage.removeItem(TOKEN_KEY);
    } catch (err) { /* storage disabled: the token lives as long as the page */ }
  }

  /** Show the sign-in panel, saying why (a 401 or 403 problem). */
  function askToSignIn(problem) {
    const panel = document.getElementById("login-panel");
    if (!panel) return;
    panel.hidden = false;
    const reason = document.getElementById("login-reason");
    if (reason && problem && problem.detail) reason.textContent = problem.detail;
    const input = document.getElementById("login-token");
    if (input && document.activeElement !== input) input.focus();
  }

  function wireLogin() {
    const form = document.getElementById("login");
    if (form) {
      form.addEventListener("submit", (ev) => {
        ev.preventDefault();
        setToken(form.elements.token.value.trim());
        location.reload();
      });
    }
    const account = document.getElementById("account");
    if (account && token()) account.hidden = false;
    const out = document.getElementById("sign-out");
    if (out) out.addEventListener("click", () => { setToken(""); location.reload(); });
  }
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", wireLogin);
  else wireLogin();

  /** GET/POST JSON with the tab's token; never throws for HTTP errors: {ok, status, data, problem}. */
  async function fetchJSON(url, options = {}) {
    let response;
    const headers = new Headers(options.headers || {});
    if (token() && !headers.has("Authorization")) headers.set("Authorization", `Bearer ${token()}`);
    try {
      response = await fetch(url, { ...options, headers });
    } catch (err) {
      return { ok: false, status: 0, data: null, problem: { title: "Network error", detail: String(err) } };
    }
    const type = response.headers.get("content-type") || "";
    let body = null;
    if (type.includes("json")) {
      try { body = await response.json(); } catch (err) { body = null; }
    } else {
      body = await response.text();
    }
    if (response.ok) return { ok: true, status: response.status, data: body, problem: null };
    const problem = body && typeof body === "object" ? body : { title: response.statusText, detail: String(body || "") };
    if (response.status === 401) askToSignIn(problem);
    return { ok: false, status: response.status, data: null, problem };
  }

  /** el("td", {class: "num"}, "3") — attributes, then children (strings or nodes). */
  function el(tag, attrs = {}, ...children) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === null || v === undefined || v === false) continue;
      if (k === "dataset") Object.assign(node.dataset, v);
      else if (k.startsWith("on") && typeof v === "function") node.addEventListener(k.slice(2), v);
      else node.setAttribute(k, v === true ? "" : String(v));
    }
    for (const c of children.flat()) {
      if (c === null || c === undefined || c === false) continue;
      node.append(c instanceof Node ? c : document.createTextNode(String(c)));
    }
    return node;
  }

  /** Show a message in a status box; kind: info | warn | error | ok; empty text hides it. */
  function say(target, text, kind = "info") {
    const node = typeof target === "string" ? document.getElementById(target) : target;
    if (!node) return;
    node.className = `status ${kind}`;
    node.textContent = text || "";
  }

  function problemText(problem) {
    if (!problem) return "unknown error";
    return [problem.title, problem.detail].filter(Boolean).join(": ");
  }

  /** Memory ids of the page: `?memory=a,b&memory=c` -> ["a", "b", "c"]. */
  function memoryIds() {
    const params = new URLSearchParams(location.search);
    return params.getAll("memory").flatMap((v) => v.split(",")).map((s) => s.trim()).filter(Boolean);
  }

  function query(params) {
    const q = new URLSearchParams();
    for (const [k, v] of Object.entries(params)) {
      if (Array.isArray(v)) v.forEach((x) => q.append(k, x));
      else if (v !== null && v !== undefined && v !== "") q.append(k, v);
    }
    const s = q.toString();
    return s ? `?${s}` : "";
  }

  /** Seconds from what a user types: a number, or ISO 8601 (no zone means UTC, as the server
   * reads it); null when it is neither. The server parses the same text itself. */
  function parseTime(text) {
    const s = String(text ?? "").trim();
    if (!s) return null;
    if (/^[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$/i.test(s)) return Number(s);
    const iso = s.replace(" ", "T");
    const zoned = /(Z|[+-]\d\d:?\d\d)$/i.test(iso) ? iso : (iso.includes("T") ? `${iso}Z` : `${iso}T00:00:00Z`);
    const ms = Date.parse(zoned);
    return Number.isNaN(ms) ? null : ms / 1000;
  }

  /** Times over 1e8 s are Unix stamps (shown as UTC, to the ms); smaller ones are episode seconds. */
  function fmtTime(t) {
    if (t === null || t === undefined) return "–";
    if (Math.abs(t) > 1e8) return new Date(t * 1000).toISOString().replace("T", " ").replace(".000Z", "Z");
    return `${fmtNum(t)} s`;
  }

  const numberFormats = new Map();  // digits -> Intl.NumberFormat: building one per call is slow (a big tree formats thousands)

  function fmtNum(x, digits = 3) {
    if (x === null || x === undefined) return "–";
    const key = Number.isInteger(x) ? -1 : digits;
    if (!numberFormats.has(key)) numberFormats.set(key, new Intl.NumberFormat("en", key < 0 ? {} : { maximumFractionDigits: digits }));
    return numberFormats.get(key).format(Number(x));
  }

  function fmtSeconds(s) {
    if (s === null || s === undefined) return "–";
    if (s >= 3600) return `${fmtNum(s / 3600, 2)} h`;
    return `${fmtNum(s, 2)} s`;
  }

  /** Wire a "memories" selection form to reload the page with ?memory=. */
  // ------------------------------------------------------------------ memories by name
  let named = null;  // id -> header summary, once loaded
  let naming = null;

  /** The stored memories (id -> {id, name, agent, start, …}), every page of GET /memories, once per page load. */
  function memoryNames() {
    if (!naming) {
      naming = (async () => {
        const out = new Map();
        for (let offset = 0; ; offset += 1000) {
          const r = await fetchJSON(`/memories${query({ offset, limit: 1000 })}`);
          if (!r.ok) break;
          r.data.items.forEach((m) => out.set(m.id, m));
          if (offset + r.data.items.length >= r.data.total || !r.data.items.length) break;
        }
        named = out;
        return out;
      })();
    }
    return naming;
  }

  /** A memory as people know it: its name, with the id when the name is not the id. */
  function memoryLabel(id) {
    const m = named && named.get(id);
    const name = m && m.name && m.name !== id ? m.name : null;
    return name ? `${name} (${id})` : id;
  }

  /** Wire the memory picker (macros.html `memory_picker`): fill it with the stored memories by
   * name, filter it as the user types, reload the page with ?memory= (none picked: all). */
  async function selectionForm(formId = "selection") {
    const form = document.getElementById(formId);
    if (!form) return;
    const picker = form.elements.memory;
    const chosen = () => [...picker.selectedOptions].map((o) => o.value);
    form.addEventListener("submit", (ev) => {
      ev.preventDefault();
      const ids = chosen();
      location.search = ids.length ? query({ memory: ids.join(",") }) : "";
    });
    form.elements.all.addEventListener("click", () => { location.search = ""; });
    const names = await memoryNames();
    const wanted = new Set(memoryIds());
    const stored = [...names.values()].map((m) => el("option", {
      value: m.id, selected: wanted.has(m.id),
      "data-search": [m.name, m.id, m.agent, m.environment].filter(Boolean).join(" ").toLowerCase(),
    }, `${memoryLabel(m.id)}${m.agent ? ` · ${m.agent}` : ""}${m.start ? ` · ${fmtTime(m.start)}` : ""}`));
    const missing = [...wanted].filter((id) => !names.has(id)).map((id) => el("option", { value: id, selected: true }, `${id} (not stored)`));
    picker.replaceChildren(...missing, ...stored);
    form.elements.find.addEventListener("input", () => {
      const needle = form.elements.find.value.trim().toLowerCase();
      for (const o of picker.options) o.hidden = Boolean(needle) && !o.selected && !(o.dataset.search || o.value).includes(needle);
    });
    const scope = document.getElementById("scope");
    if (scope) scope.textContent = scopeText(memoryIds());
    form.dataset.ready = "true";
  }

  /** Suggestions for a single-memory field: a <datalist> of the stored memories by name. */
  async function memoryOptions(datalistId = "memory-options") {
    const list = document.getElementById(datalistId);
    if (!list) return;
    const names = await memoryNames();
    list.replaceChildren(...[...names.keys()].map((id) => el("option", { value: id }, memoryLabel(id))));
  }

  function scopeText(ids) {
    return ids.length ? `${ids.length} memor${ids.length === 1 ? "y" : "ies"}: ${ids.map(memoryLabel).join(", ")}` : "all memories";
  }

  const PALETTE = ["#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000"];
  /** WebGL canvases at the screen's pixel ratio: Plotly's default, 2, gives a 1× screen four
   *  times the pixels to draw (slow without a GPU, as in headless Chromium), with no gain. */
  const PLOTLY_CONFIG = { responsive: true, displaylogo: false, plotGlPixelRatio: Math.min(4, Math.max(1, window.devicePixelRatio || 1)) };

  /** Plotly's ES modules (service/plotly_bundle), named by their content hash (base.html), so that
   *  they are cached for good: the 2-D traces, and the 3-D ones registered into the same Plotly. */
  const PLOTLY_URL = document.currentScript && document.currentScript.dataset.plotly;
  const PLOTLY_3D_URL = document.currentScript && document.currentScript.dataset.plotly3d;
  let plotlyLoading = null;
  let plotly3dLoading = null;

  /** Resolves once the Plotly modules this page preloads (`<link rel=modulepreload>`) are fetched,
   *  without running them: a resource timing entry appears when a response is complete. */
  function plotlyFetched() {
    const urls = [...document.querySelectorAll('link[rel="modulepreload"]')].map((l) => l.href);
    return new Promise((resolve) => {
      const watch = new PerformanceObserver(() => {
        const done = new Set(performance.getEntriesByType("resource").map((e) => e.name));
        if (urls.every((u) => done.has(u))) { watch.disconnect(); resolve(); }
      });
      watch.observe({ type: "resource", buffered: true });
    });
  }

  /** Plotly with the 2-D traces (also `window.Plotly`), evaluating its modules on first use:
   *  that takes the main thread for a while, so a page draws what needs no chart first. */
  function plotly() {
    if (!plotlyLoading) {
      plotlyLoading = import(PLOTLY_URL).then(
        (m) => { performance.mark("rm:plotly-evaluated"); return m.default; },
        (err) => { plotlyLoading = null; throw new Error(`could not load Plotly (${err.message})`); });
    }
    return plotlyLoading;
  }

  /** Plotly with the 3-D traces too (a scene): the 2-D modules, then the 3-D ones registered into them. */
  function plotly3d() {
    if (!plotly3dLoading) {
      plotly3dLoading = plotly().then(() => import(PLOTLY_3D_URL)).then(
        (m) => m.default,
        (err) => { plotly3dLoading = null; throw new Error(`could not load Plotly's 3-D traces (${err.message})`); });
    }
    return plotly3dLoading;
  }

  /** Resolves after the next frame is painted (its animation frame, then a task after it). */
  function painted() {
    return new Promise((resolve) => requestAnimationFrame(() => setTimeout(resolve)));
  }

  /** Resolves once the page marks itself usable (`main[data-usable]`, or at once on a page
   *  without that mark): sections below the fold wait for it, so that their requests do not
   *  compete with what the user sees first. */
  function whenUsable() {
    const main = document.getElementById("main");
    return new Promise((resolve) => {
      if (!main || !("memoryId" in main.dataset) || main.dataset.usable) { resolve(); return; }
      const watch = new MutationObserver(() => { if (main.dataset.usable) { watch.disconnect(); resolve(); } });
      watch.observe(main, { attributes: true, attributeFilter: ["data-usable"] });
    });
  }

  return {
    whenUsable, painted, fetchJSON, token, setToken, el, say, problemText, memoryIds, query,
    parseTime, fmtTime, fmtNum, fmtSeconds, selectionForm, scopeText, memoryNames, memoryLabel, memoryOptions,
    PALETTE, PLOTLY_CONFIG, plotly, plotly3d, plotlyFetched,
  };
})();
