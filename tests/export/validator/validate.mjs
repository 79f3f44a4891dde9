// Validates a glTF 2.0 asset (.glb or .gltf) with the Khronos glTF-Validator and prints its JSON report.
//   node validate.mjs FILE [--max-issues N]
// Exit code: 0 when the report has no errors, 1 when it has errors, 2 when the file cannot be read or
// the validator rejects it outright (not glTF at all). Install: scripts/install-node-tools.
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import validator from 'gltf-validator';

function usage(message) {
  console.error(`validate.mjs: ${message}\nusage: node validate.mjs FILE [--max-issues N]`);
  process.exit(2);
}

const args = process.argv.slice(2);
let file = null;
let maxIssues = 0;  // 0: report every issue
for (let i = 0; i < args.length; ++i) {
  if (args[i] === '--max-issues') {
    maxIssues = Number.parseInt(args[++i] ?? '', 10);
    if (!(maxIssues >= 0)) usage('--max-issues needs a number >= 0');
  } else if (file === null) {
    file = args[i];
  } else {
    usage(`unexpected argument ${args[i]}`);
  }
}
if (file === null) usage('missing FILE');

let bytes;
try {
  bytes = new Uint8Array(await readFile(file));
} catch (error) {
  console.error(`validate.mjs: cannot read ${file}: ${error.message}`);
  process.exit(2);
}

let report;
try {
  report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues,
    // A .gltf may reference external buffers next to it; a .glb carries its own.
    externalResourceFunction: (uri) =>
      readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then((data) => new Uint8Array(data)),
  });
} catch (error) {
  console.error(`validate.mjs: the validator rejected ${file}: ${error}`);
  process.exit(2);
}

console.log(JSON.stringify(report, null, 2));
process.exit(report.issues.numErrors > 0 ? 1 : 0);
