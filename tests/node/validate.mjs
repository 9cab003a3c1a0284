// Validate a .glb or .gltf with Khronos' glTF validator and print its report as JSON on stdout.
// Usage: node tests/node/validate.mjs FILE  (a .gltf's external files are read beside it).
// Exit status 0 when the report was produced (whatever it says), 2 when it could not be.
import { readFile } from "node:fs/promises";
import path from "node:path";
import { validateBytes } from "gltf-validator";

const file = process.argv[2];
if (!file) {
  console.error("usage: node validate.mjs FILE.glb|FILE.gltf");
  process.exit(2);
}
const folder = path.dirname(path.resolve(file));

try {
  const bytes = new Uint8Array(await readFile(file));
  const report = await validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 0, // every issue, not the first 100
    writeTimestamp: false,
    externalResourceFunction: async (uri) =>
      new Uint8Array(await readFile(path.resolve(folder, decodeURIComponent(uri)))),
  });
  process.stdout.write(JSON.stringify(report, null, 2) + "\n");
} catch (err) {
  console.error(`validation failed: ${err}`);
  process.exit(2);
}
