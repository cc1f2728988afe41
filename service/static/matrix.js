/* Count matrices (action × error, action × reasoning task): sortable headers, clickable cells. */
"use strict";

(() => {
  const main = document.getElementById("main");
  const KIND = main.dataset.kind;
  const SPEC = {
    errors: {
      url: "/analytics/errors",
      cell: "/analytics/errors/cell",
      colParam: "failure_type",
      corner: "action type \\ failure type",
      what: "failures",
      empty: "No failures in the selected memories.",
    },
    reasoning: {
      url: "/analytics/reasoning",
      cell: "/analytics/reasoning/cell",
      colParam: "task_type",
      corner: "action type \\ reasoning task",
      what: "reasoning tasks",
      empty: "No reasoning tasks attributed to actions in the selected memories.",
    },
  }[KIND];

  const ids = RM.memoryIds();
  const table = document.getElementById("matrix");
  let data = null;
  let rowOrder = [];
  let colOrder = [];
  let rowSort = { by: "total", dir: "desc" };
  let colSort = { by: "total", dir: "desc" };
  let picked = null;

  function compare(keyOf, labels, dir) {
    const sign = dir === "asc" ? 1 : -1;
    return (a, b) => sign * (keyOf(a) - keyOf(b)) || String(labels[a]).localeCompare(String(labels[b]));
  }

  function sortRows() {
    const { by, dir } = rowSort;
    if (by === "name") {
      rowOrder.sort((a, b) => (dir === "asc" ? 1 : -1) * String(data.rows[a]).localeCompare(String(data.rows[b])));
      return;
    }
    const key = by === "total" ? (i) => data.row_totals[i] : (i) => data.counts[i][Number(by.slice(4))];
    rowOrder.sort(compare(key, data.rows, dir));
  }

  function sortCols() {
    const { by, dir } = colSort;
    if (by === "name") {
      colOrder.sort((a, b) => (dir === "asc" ? 1 : -1) * String(data.cols[a]).localeCompare(String(data.cols[b])));
      return;
    }
    const key = by === "total" ? (j) => data.col_totals[j] : (j) => data.counts[Number(by.slice(4))][j];
    colOrder.sort(compare(key, data.cols, dir));
  }

  function toggle(current, by) {
    if (current.by !== by) return { by, dir: by === "name" ? "asc" : "desc" };
    return { by, dir: current.dir === "desc" ? "asc" : "desc" };
  }

  function shade(n, max) {
    if (!n) return "";
    const a = 0.12 + 0.78 * (n / max);
    return `background: rgba(0, 114, 178, ${a.toFixed(3)}); color: ${a > 0.5 ? "#fff" : "#1b1b1b"}`;
  }

  function header(axis, index, label, title) {
    const sort = axis === "col" ? rowSort : colSort;
    const by = index === "total" ? "total" : `${axis}:${index}`;
    const dir = sort.by === by ? sort.dir : null;
    return RM.el("button", {
      type: "button", class: "hdr", "data-axis": axis, "data-index": index, "data-label": label,
      "data-dir": dir, title: `${label}: ${title}`,
      "aria-label": `${label}: ${title}${dir ? ` (${dir === "desc" ? "descending" : "ascending"})` : ""}`,
    }, RM.el("span", { class: "lbl" }, label), RM.el("span", { class: "arrow", "aria-hidden": "true" }, dir === "desc" ? "▼" : dir === "asc" ? "▲" : ""));
  }

  function cell(count, row, col, max) {
    const rowLabel = row === null ? "" : data.rows[row];
    const colLabel = col === null ? "" : data.cols[col];
    const isPicked = picked && picked.row === rowLabel && picked.col === colLabel;
    return RM.el("button", {
      type: "button", class: `cell${count ? "" : " zero"}`, style: max ? shade(count, max) : null,
      "data-row": rowLabel, "data-col": colLabel, "data-count": count, disabled: count ? null : true,
      "aria-pressed": isPicked ? "true" : "false",
      "aria-label": `${rowLabel || "all action types"} × ${colLabel || `all ${SPEC.what}`}: ${count}`,
    }, count ? RM.fmtNum(count) : "·");
  }

  function render() {
    const max = Math.max(1, ...data.counts.flat());
    const head = RM.el("tr", {}, RM.el("th", { scope: "col" }, RM.el("span", { class: "hint" }, SPEC.corner)),
      colOrder.map((j) => RM.el("th", { scope: "col" }, header("col", j, data.cols[j], `sort rows by ${data.cols[j]}`))),
      RM.el("th", { scope: "col", class: "total" }, header("col", "total", "Total", "sort rows by total")));
    const body = rowOrder.map((i) => RM.el("tr", { "data-row": data.rows[i] },
      RM.el("th", { scope: "row" }, header("row", i, data.rows[i], `sort columns by ${data.rows[i]}`)),
      colOrder.map((j) => RM.el("td", {}, cell(data.counts[i][j], i, j, max))),
      RM.el("td", { class: "total" }, cell(data.row_totals[i], i, null, 0))));
    const foot = RM.el("tr", { class: "totals" },
      RM.el("th", { scope: "row", class: "total" }, header("row", "total", "Total", "sort columns by total")),
      colOrder.map((j) => RM.el("td", { class: "total", "data-col-total": data.cols[j] }, cell(data.col_totals[j], null, j, 0))),
      RM.el("td", { class: "total", "data-grand-total": data.total }, cell(data.total, null, null, 0)));
    table.replaceChildren(RM.el("thead", {}, head), RM.el("tbody", {}, body), RM.el("tfoot", {}, foot));
    table.hidden = false;
    document.querySelectorAll("[data-sort]").forEach((b) => {
      const [axis, by] = b.dataset.sort.split("-");
      const sort = axis === "rows" ? rowSort : colSort;
      b.setAttribute("aria-pressed", String(sort.by === (by === "frequency" ? "total" : "name")));
    });
  }

  function onTableClick(ev) {
    const hdr = ev.target.closest("button.hdr");
    if (hdr) {
      const { axis, index } = hdr.dataset;
      if (axis === "col") { rowSort = toggle(rowSort, index === "total" ? "total" : `col:${index}`); sortRows(); }
      else { colSort = toggle(colSort, index === "total" ? "total" : `row:${index}`); sortCols(); }
      render();
      return;
    }
    const btn = ev.target.closest("button.cell");
    if (btn && !btn.disabled) showCell(btn.dataset.row || null, btn.dataset.col || null);
  }

  function onSortBar(ev) {
    const b = ev.target.closest("[data-sort]");
    if (!b || !data) return;
    const [axis, by] = b.dataset.sort.split("-");
    const key = by === "frequency" ? "total" : "name";
    if (axis === "rows") { rowSort = { by: key, dir: key === "name" ? "asc" : "desc" }; sortRows(); }
    else { colSort = { by: key, dir: key === "name" ? "asc" : "desc" }; sortCols(); }
    render();
  }

  function actionLink(memory, action) {
    if (!action) return "–";
    return RM.el("a", { href: `/ui/memories/${encodeURIComponent(memory)}#action-${encodeURIComponent(action)}` }, action);
  }

  function failureRow(r) {
    return RM.el("tr", {}, RM.el("td", {}, r.memory), RM.el("td", {}, actionLink(r.memory, r.action)),
      RM.el("td", {}, r.action_type), RM.el("td", {}, r.failure), RM.el("td", {}, r.failure_type),
      RM.el("td", { class: "nowrap" }, RM.fmtTime(r.time)), RM.el("td", {}, r.handler || "–"));
  }

  function taskRow(r) {
    return RM.el("tr", {}, RM.el("td", {}, r.memory), RM.el("td", {}, r.task), RM.el("td", {}, r.task_type),
      RM.el("td", { class: "nowrap" }, RM.fmtTime(r.start)), RM.el("td", { class: "nowrap" }, RM.fmtTime(r.end)),
      RM.el("td", {}, actionLink(r.memory, r.action)), RM.el("td", {}, r.action_type), RM.el("td", {}, r.rule));
  }

  const HEADS = {
    errors: ["Memory", "Action", "Action type", "Failure", "Failure type", "Time", "Handler"],
    reasoning: ["Memory", "Task", "Task type", "Start", "End", "Action", "Action type", "Counted by"],
  };

  async function showCell(row, col) {
    picked = { row: row || "", col: col || "" };
    render();
    const section = document.getElementById("cell");
    const title = document.getElementById("cell-title");
    const out = document.getElementById("cell-table");
    section.hidden = false;
    title.textContent = `${row || "All action types"} × ${col || `all ${SPEC.what}`}`;
    out.replaceChildren();
    const params = { memory: ids.length ? ids.join(",") : null, action_type: row, [SPEC.colParam]: col };
    const r = await RM.fetchJSON(SPEC.cell + RM.query(params));
    if (!r.ok) { title.textContent += ` — could not load: ${RM.problemText(r.problem)}`; return; }
    title.textContent += ` — ${r.data.total} ${SPEC.what}`;
    const make = KIND === "errors" ? failureRow : taskRow;
    out.replaceChildren(RM.el("thead", {}, RM.el("tr", {}, HEADS[KIND].map((h) => RM.el("th", {}, h)))),
      RM.el("tbody", {}, r.data.items.map(make)));
    section.scrollIntoView({ block: "nearest" });
  }

  async function load() {
    RM.selectionForm();
    document.getElementById("scope").textContent = RM.scopeText(ids);
    RM.say("status", "Loading…");
    const r = await RM.fetchJSON(SPEC.url + RM.query({ memory: ids.length ? ids.join(",") : null }));
    if (!r.ok) { RM.say("status", `Could not load the matrix: ${RM.problemText(r.problem)}`, "error"); done(); return; }
    data = r.data;
    rowOrder = data.rows.map((_, i) => i);
    colOrder = data.cols.map((_, j) => j);
    const extra = data.unattributed && Object.keys(data.unattributed).length
      ? ` Not during any action: ${Object.entries(data.unattributed).map(([k, v]) => `${k} ${v}`).join(", ")}.` : "";
    if (!data.rows.length) { RM.say("status", SPEC.empty + extra, "warn"); done(); return; }
    RM.say("status", `${RM.fmtNum(data.total)} ${SPEC.what}, ${data.rows.length} action types × ${data.cols.length} types, over ${ids.length ? RM.scopeText(ids) : `all ${(data.memories || []).length} memories`}.${extra}`);
    table.addEventListener("click", onTableClick);
    document.querySelector(".sortbar").addEventListener("click", onSortBar);
    render();
    done();
  }

  function done() { main.dataset.ready = "true"; }

  load();
})();
