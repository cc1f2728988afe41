// Builds dist/: Plotly.js's core with the trace types in traces.json, the ones robomemory's pages
// draw, as ES modules: `plotly.js` (the 2-D traces; sets window.Plotly), `plotly-3d.js` (registers
// the 3-D traces into that same Plotly when a page first needs them) and the chunks they share,
// listed in dist/manifest.json. A cold headless Chromium spends about 0.9 s of main-thread time
// evaluating the full bundle (every trace type), 0.3 s for the 2-D and 3-D traces together and
// 0.13 s for the 2-D ones a page needs first: the 3-D stack (and the feature probes of its
// polyfills, each one a thrown exception) comes in only when a 3-D scene is drawn.
//
// The esbuild options are plotly.js's own (its esbuild-config.js, as it builds its dist bundles),
// minified like its *.min.js, with our entries in place of lib/index.js and code splitting on.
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
const out = path.join(here, "dist");
const bundles = JSON.parse(fs.readFileSync(path.join(here, "traces.json"), "utf8"));
const version = require("plotly.js/package.json").version;

// Plotly's custom-bundle entry (its lib/index-*.js): the core, then Plotly.register with each
// trace module. Every entry imports the same core module, which code splitting puts in a shared
// chunk, so the 3-D entry registers into the Plotly the 2-D one made.
function entrySource(traces) {
  return [
    `import Plotly from "plotly.js/lib/core";`,
    ...traces.map((t, i) => `import t${i} from "plotly.js/lib/${t}";`),
    `Plotly.register([${traces.map((_, i) => `t${i}`).join(", ")}]);`,
    `window.Plotly = Plotly;`,
    `export default Plotly;`,
  ].join("\n");
}

const entries = {
  name: "robomemory-entries",
  setup(build) {
    build.onResolve({ filter: /^entry:/ }, (args) => ({ path: args.path.slice(6), namespace: "entry" }));
    build.onLoad({ filter: /.*/, namespace: "entry" }, (args) => ({
      contents: entrySource(bundles[args.path]),
      resolveDir: here,
    }));
  },
};

async function main() {
  fs.rmSync(out, { recursive: true, force: true });
  const result = await esbuild.build({
    entryPoints: Object.keys(bundles).map((name) => ({ in: `entry:${name}`, out: name })),
    outdir: out,
    entryNames: "[name]",
    chunkNames: "chunk-[hash]",
    format: "esm",
    splitting: true,
    bundle: true,
    minify: true,
    metafile: true,
    legalComments: "eof",
    banner: { js: `/* plotly.js v${version} (MIT), bundled by robomemory's service/plotly_bundle */` },
    plugins: [entries, InlineCSSPlugin(), glsl({ minify: true }), environmentPlugin({ NODE_DEBUG: false })],
    alias: { regl: "@plotly/regl", stream: "stream-browserify" },
    define: { global: "window", "define.amd": "false" },
    target: "es2016",
    logLevel: "warning",
  });
  // manifest.json: each entry's file and the chunks it imports (pages preload them together)
  const manifest = { version, bundles: {} };
  for (const [file, meta] of Object.entries(result.metafile.outputs)) {
    if (!meta.entryPoint) continue;
    const name = path.basename(file, ".js");
    const imports = meta.imports.filter((i) => !i.external).map((i) => path.basename(i.path));
    manifest.bundles[name] = { file: path.basename(file), traces: bundles[name], imports };
  }
  fs.writeFileSync(path.join(out, "manifest.json"), JSON.stringify(manifest, null, 2) + "\n");
}

main().catch((err) => {
  console.error(err);
  process.exit(1);
});
