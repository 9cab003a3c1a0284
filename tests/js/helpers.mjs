// Shared by tests/js/*.test.mjs (not a test file itself): the real node registry and the
// real example graphs. The registry is the service's GET /api/nodes answer, written by
// tests/test_web_units.py to a temp file named by TEXGRAPH_REGISTRY_JSON (never a committed
// fixture, so it cannot go stale); TEXGRAPH_ID_CASES_JSON names [[id, valid], ...] judged by
// texgraph's own ID_PATTERN (texgraph/core/graph.py).

import fs from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";

export const ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "..", "..");
export const EXAMPLES = path.join(ROOT, "examples");

function envJSON(name) {
  const file = process.env[name];
  if (!file) {
    throw new Error(`${name} is not set: run these tests through pytest ` +
                    "(tests/test_web_units.py), which writes it from the service");
  }
  return JSON.parse(fs.readFileSync(file, "utf8"));
}

let cached = null;

/** {nodes: [spec...], channels: [...]} as served by /api/nodes. */
export function registryData() {
  cached ||= envJSON("TEXGRAPH_REGISTRY_JSON");
  return cached;
}

/** type -> spec, as web/app.js builds it. */
export function registry() {
  return new Map(registryData().nodes.map((s) => [s.type, s]));
}

export function idCases() {
  return envJSON("TEXGRAPH_ID_CASES_JSON");
}

export function exampleNames() {
  return fs.readdirSync(EXAMPLES).filter((f) => f.endsWith(".json")).sort();
}

/** A fresh (mutable) copy of examples/<name>. */
export function example(name) {
  return JSON.parse(fs.readFileSync(path.join(EXAMPLES, name), "utf8"));
}

/** A link as comparable text: "<to> <path> <- <ref>". */
export function linkText(l) {
  return `${l.to} ${l.path.join(".")} <- ${l.ref}`;
}
