/* Memory view, object affordances: each object's functional class (tool, ingredient, support
   area, container) and its probabilities under an affordance model (GET /memories/{id}/affordances),
   or "no class" with the model's reason when it abstains (class null). */
"use strict";

(() => {
  const MEMORY = document.getElementById("main").dataset.memoryId;
  const ENC = encodeURIComponent(MEMORY);
  const box = document.getElementById("affordances");
  if (!box) return;
  const COLORS = { tool: "#0072B2", ingredient: "#009E73", support: "#E69F00", container: "#CC79A7" };

  function bar(probabilities, classes) {
    return RM.el("span", { class: "probs", role: "img",
      "aria-label": classes.map((c) => `${c} ${Math.round(100 * probabilities[c])}%`).join(", ") },
    classes.map((c) => RM.el("span", { class: "prob", title: `${c}: ${RM.fmtNum(100 * probabilities[c], 1)} %`,
      style: `width:${(100 * probabilities[c]).toFixed(1)}%;background:${COLORS[c] || "#777"}` })));
  }

  function verdict(o) {
    if (o.class === null) return RM.el("td", { class: "abstained" }, RM.el("i", {}, "no class"), ` — ${o.reason}`);
    return RM.el("td", {}, RM.el("b", {}, o.class));
  }

  function expected(o) {
    if (!o.expected) return "–";
    if (o.class === null) return `? ${o.expected}`;
    return o.expected === o.class ? `✓ ${o.expected}` : `✗ ${o.expected}`;
  }

  function table(data) {
    const rows = data.objects.map((o) => RM.el("tr", { "data-object": o.id, "data-class": o.class === null ? "" : o.class,
      "data-abstained": o.class === null ? "true" : "false" },
      RM.el("th", { scope: "row" }, o.id),
      RM.el("td", {}, o.type || "–"),
      verdict(o),
      RM.el("td", { class: "num" }, o.probability === null ? "–" : `${RM.fmtNum(100 * o.probability, 1)} %`),
      RM.el("td", {}, Object.keys(o.probabilities).length ? bar(o.probabilities, data.classes) : "–"),
      RM.el("td", {}, expected(o))));
    return RM.el("div", { class: "scroll" }, RM.el("table", { class: "list", id: "affordance-table" },
      RM.el("thead", {}, RM.el("tr", {}, ["object", "type", "class", "p", "probabilities", "expected by kind"]
        .map((h) => RM.el("th", { scope: "col" }, h)))),
      RM.el("tbody", {}, rows)));
  }

  function legend(classes) {
    return RM.el("p", { class: "legend" }, classes.map((c) =>
      RM.el("span", {}, RM.el("span", { class: "swatch", style: `background:${COLORS[c]}` }), ` ${c} `)));
  }

  async function load() {
    const model = new URLSearchParams(location.search).get("model");
    RM.say("affordances-status", "Loading…");
    const r = await RM.fetchJSON(`/memories/${ENC}/affordances${RM.query({ model })}`);
    if (!r.ok) {
      RM.say("affordances-status", `No affordances: ${RM.problemText(r.problem)}`, r.status === 404 ? "info" : "warn");
      box.dataset.ready = "true";
      return;
    }
    const data = r.data;
    if (!data.objects.length) {
      RM.say("affordances-status", "No objects with geometry to classify in this memory.", "info");
    } else {
      const a = data.agreement;
      RM.say("affordances-status", `Model ${data.model} (${data.kernel} kernel, ${data.method}); `
        + (data.domain && !data.domain.in_domain ? `no answer: ${data.domain.reason}; `
          : `${a.with_expected} of ${a.scored} objects as their kind suggests, ${data.abstained} without a class; `)
        + `threshold p ≥ ${RM.fmtNum(data.threshold, 2)}`
        + (data.hands.length ? `; hands observed: ${data.hands.join(", ")}` : ""), data.domain && !data.domain.in_domain ? "warn" : "info");
      box.replaceChildren(legend(data.classes), table(data));
    }
    box.dataset.ready = "true";
  }

  RM.whenUsable().then(load);  // below the fold: after the tree and the timeline
})();
