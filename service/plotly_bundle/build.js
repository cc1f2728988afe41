// Builds dist/plotly.min.js: Plotly.js's core with the trace types in traces.json, the ones
// robomemory's pages draw. The full bundle (every trace type) takes a cold headless Chromium
// about 0.9 s of main-thread time to evaluate; this one a third of that.
//
// The esbuild options are plotly.js's own (its esbuild-config.js, as it builds its dist
// bundles), with our entry in place of lib/index.js and minified like its *.min.js.
//
//     node build.js            (make install runs it after `npm ci`)
"use strict";
const fs = require("fs");
const path = require("path");
const esbuild = require("esbuild");
const { environmentPlugin } = require("esbuild-plugin-environment");
const { glsl } = require("esbuild-plugin-glsl");
const InlineCSSPlugin = require("esbuild-plugin-inline-css");

const here = __dirname;
const traces = JSON.parse(fs.readFileSync(path.join(here, "traces.json"), "utf8"));
const version = require("plotly.js/package.json").version;

// Plotly's custom-bundle entry: the core, then Plotly.register with each trace module
// (`scatter` is in the core already and registering it again is harmless).
const entry = [
  `var Plotly = require("plotly.js/lib/core");`,
  `Plotly.register([${traces.map((t) => `require("plotly.js/lib/${t}")`).join(", ")}]);`,
  `module.exports = Plotly;`,
].join("\n");

esbuild
  .build({
    stdin: { contents: entry, resolveDir: here, sourcefile: "robomemory-plotly.js" },
    outfile: path.join(here, "dist", "plotly.min.js"),
    format: "iife",
    globalName: "Plotly",
    bundle: true,
    minify: true,
    legalComments: "eof",
    banner: { js: `/* plotly.js v${version} (MIT), traces: ${traces.join(", ")}; built by robomemory's service/plotly_bundle */` },
    plugins: [InlineCSSPlugin(), glsl({ minify: true }), environmentPlugin({ NODE_DEBUG: false })],
    alias: { regl: "@plotly/regl", stream: "stream-browserify" },
    define: { global: "window", "define.amd": "false" },
    target: "es2016",
    logLevel: "warning",
  })
  .catch(() => process.exit(1));
