// MikkTSpace reference tangents for the mesh-loading tests (tests/test_mesh_load.py).
// Usage: node tests/node/mikktspace.mjs < mesh.json
// stdin: {"position": [...], "normal": [...], "uv": [...]}, a NON-indexed triangle soup (9
// position / normal numbers and 6 uv numbers per triangle, corners in order). stdout:
// {"tangent": [...]}, 4 numbers (x, y, z, w) per corner in the same order. The package is
// mikktspace-wasm (Mikkelsen's reference algorithm, via the Rust port of his C code), the module
// three.js' BufferGeometryUtils.computeMikkTSpaceTangents takes; its CommonJS build is the one
// that loads its WebAssembly in Node. Exit status 2 when no tangents could be produced.
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
const { generateTangents } = require("mikktspace");

let text = "";
process.stdin.setEncoding("utf8");
for await (const chunk of process.stdin) text += chunk;

try {
  const mesh = JSON.parse(text);
  const position = new Float32Array(mesh.position);
  const normal = new Float32Array(mesh.normal);
  const uv = new Float32Array(mesh.uv);
  const corners = position.length / 3;
  if (corners % 3 !== 0 || normal.length !== position.length || uv.length !== corners * 2) {
    throw new Error("expected a triangle soup: 9 position, 9 normal and 6 uv numbers a triangle");
  }
  const tangent = generateTangents(position, normal, uv);
  if (tangent.length !== corners * 4) {
    throw new Error(`mikktspace returned ${tangent.length} numbers for ${corners} corners`);
  }
  process.stdout.write(JSON.stringify({ tangent: Array.from(tangent) }) + "\n");
} catch (err) {
  console.error(`mikktspace failed: ${err}`);
  process.exit(2);
}
