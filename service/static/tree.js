/* A virtualised tree of actions (WAI-ARIA tree pattern, flat rows with aria-level).

   Only the rows around the scroll position exist in the DOM: a memory of thousands of actions,
   all expanded, costs the browser a window of rows, not one element per action. A collapsed
   subtree is never built; expanding it adds its rows to the flattened list (`rows`) and the
   window is painted again. Every row has one fixed height, so row i sits at i × height.

   Rows: <li role="treeitem" id="action-ID" data-id data-status data-depth data-row aria-level
   aria-setsize aria-posinset [aria-expanded] [aria-selected]> with a ▸/▾ toggle (parents) and a
   `.node` label (`.leaf` without children). The list (<ul role="tree">) says how many rows the
   tree has in `data-rows`. Keys: ↑/↓ move, → opens or goes to the first child, ← closes or goes
   to the parent, Home/End, Enter/Space select. */
"use strict";

const ActionTree = (() => {
  /** Rows painted around the visible ones: scrolling a little never shows an empty band, and a
   *  tree this small is drawn whole. */
  const OVERSCAN = 60;

  /**
   * @param box      the scrolling container
   * @param options  {roots: [action], children: Map<id, [action]>, label: (action) => nodes,
   *                  status: (action) => class of its status, openDepth: levels expanded at first,
   *                  onSelect: (id) => void}
   */
  function mount(box, { roots, children, label, status, openDepth = 2, onSelect = () => {} }) {
    const parentOf = new Map();
    for (const [id, kids] of children) for (const k of kids) parentOf.set(k.id, id);
    const kidsOf = (id) => children.get(id) || [];
    const open = new Set();
    (function openTo(list, depth) {
      if (depth >= openDepth) return;
      for (const a of list) if (kidsOf(a.id).length) { open.add(a.id); openTo(kidsOf(a.id), depth + 1); }
    })(roots, 0);

    let rows = [];  // [{a, depth, pos, size}] in display order
    let index = new Map();  // id -> row number
    let selectedId = null;
    let focusId = null;
    let scheduled = false;

    const list = RM.el("ul", { class: "tree virtual", role: "tree", "aria-label": "action hierarchy" });
    const rowHeight = () => 1.6 * parseFloat(getComputedStyle(document.documentElement).fontSize);
    box.replaceChildren(list);

    /** Flatten the open part of the tree (depth first, siblings by start time). */
    function rebuild() {
      rows = [];
      const walk = (list, depth) => list.forEach((a, i) => {
        rows.push({ a, depth, pos: i + 1, size: list.length });
        if (open.has(a.id)) walk(kidsOf(a.id), depth + 1);
      });
      walk(roots, 0);
      index = new Map(rows.map((r, i) => [r.a.id, i]));
      list.style.height = `${rows.length * rowHeight()}px`;
      list.dataset.rows = rows.length;
      paint();
    }

    function rowNode(r, i, h) {
      const { a, depth } = r;
      const kids = kidsOf(a.id).length;
      const attrs = {
        role: "treeitem", id: `action-${a.id}`, "data-id": a.id, "data-status": a.status || "", "data-depth": depth, "data-row": i,
        "aria-level": depth + 1, "aria-setsize": r.size, "aria-posinset": r.pos,
        "aria-expanded": kids ? String(open.has(a.id)) : null, "aria-selected": a.id === selectedId ? "true" : null,
        tabindex: a.id === (focusId ?? rows[0].a.id) ? "0" : "-1",
        style: `top:${i * h}px;height:${h}px;padding-left:${depth * 0.8}rem`,
      };
      const cls = `node ${status(a)}${kids ? "" : " leaf"}${a.id === selectedId ? " selected" : ""}`;
      return RM.el("li", attrs,
        RM.el("span", { class: "toggle", "aria-hidden": "true", title: kids ? "expand / collapse" : null }, kids ? (open.has(a.id) ? "▾" : "▸") : ""),
        RM.el("div", { class: cls }, label(a), kids ? RM.el("span", { class: "t" }, `(${kids})`) : null));
    }

    /** Draw the rows in and around the visible band. */
    function paint() {
      scheduled = false;
      const h = rowHeight();
      const first = Math.max(0, Math.floor(box.scrollTop / h) - OVERSCAN);
      const last = Math.min(rows.length, Math.ceil((box.scrollTop + box.clientHeight) / h) + OVERSCAN);
      const hadFocus = list.contains(document.activeElement);
      const nodes = [];
      for (let i = first; i < last; i++) nodes.push(rowNode(rows[i], i, h));
      list.replaceChildren(...nodes);
      if (hadFocus && focusId) { const li = document.getElementById(`action-${focusId}`); if (li) li.focus({ preventScroll: true }); }
    }

    box.addEventListener("scroll", () => { if (!scheduled) { scheduled = true; requestAnimationFrame(paint); } }, { passive: true });

    /** Scroll row `id` into the middle of the box (if it is not already in view). */
    function scrollTo(id) {
      const i = index.get(id);
      if (i === undefined) return;
      const h = rowHeight();
      if (i * h < box.scrollTop || (i + 1) * h > box.scrollTop + box.clientHeight) {
        box.scrollTop = Math.max(0, i * h - box.clientHeight / 2);
      }
      paint();
    }

    function setOpen(id, value) {
      if (!kidsOf(id).length || open.has(id) === value) return;
      if (value) open.add(id); else open.delete(id);
      rebuild();
    }

    /** Open every ancestor of each id (their rows become part of the list). */
    function reveal(ids) {
      for (const id of ids) for (let p = parentOf.get(id); p !== undefined && p !== null; p = parentOf.get(p)) open.add(p);
      rebuild();
    }

    function select(id, scroll = true) {
      selectedId = id;
      focusId = id;
      reveal([id]);
      if (scroll) scrollTo(id);
    }

    function moveFocus(id) {
      focusId = id;
      scrollTo(id);
      const li = document.getElementById(`action-${id}`);
      if (li) li.focus({ preventScroll: true });
    }

    box.addEventListener("click", (ev) => {
      const li = ev.target.closest("li[data-id]");
      if (!li) return;
      if (ev.target.closest(".toggle")) { setOpen(li.dataset.id, !open.has(li.dataset.id)); return; }
      focusId = li.dataset.id;
      onSelect(li.dataset.id);
    });
    box.addEventListener("focusin", (ev) => {
      const li = ev.target.closest("li[data-id]");
      if (li) focusId = li.dataset.id;
    });
    box.addEventListener("dblclick", (ev) => {
      const li = ev.target.closest("li[data-id]");
      if (li && !ev.target.closest(".toggle")) setOpen(li.dataset.id, !open.has(li.dataset.id));
    });
    box.addEventListener("keydown", (ev) => {
      const li = ev.target.closest("li[data-id]");
      if (!li) return;
      const id = li.dataset.id;
      const i = index.get(id);
      const go = {
        ArrowDown: () => i + 1 < rows.length && moveFocus(rows[i + 1].a.id),
        ArrowUp: () => i > 0 && moveFocus(rows[i - 1].a.id),
        Home: () => moveFocus(rows[0].a.id),
        End: () => moveFocus(rows[rows.length - 1].a.id),
        ArrowRight: () => (open.has(id) ? kidsOf(id).length && moveFocus(kidsOf(id)[0].id) : setOpen(id, true)),
        ArrowLeft: () => (open.has(id) ? setOpen(id, false) : parentOf.has(id) && moveFocus(parentOf.get(id))),
        Enter: () => onSelect(id),
        " ": () => onSelect(id),
      }[ev.key];
      if (!go) return;
      ev.preventDefault();
      go();
    });

    rebuild();
    return {
      expandAll() { for (const id of children.keys()) if (id !== null) open.add(id); rebuild(); },
      collapseAll() { open.clear(); rebuild(); },
      /** Collapse everything, then open the ancestors of `ids` and scroll to the first. */
      showOnly(ids) { open.clear(); reveal(ids); if (ids.length) scrollTo(ids[0]); },
      select,
      has: (id) => index.has(id),
      get rowCount() { return rows.length; },
    };
  }

  return { mount };
})();
