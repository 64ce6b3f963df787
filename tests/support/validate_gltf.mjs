// Runs Khronos glTF-Validator (npm package gltf-validator) on one .gltf/.glb file.
// Usage: LIGHTBAKE_GLTF_VALIDATOR=<dir holding node_modules> node validate_gltf.mjs FILE
// Prints a JSON summary; exits 1 when the report has errors.
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import { createRequire } from 'node:module';

const root = process.env.LIGHTBAKE_GLTF_VALIDATOR;
const require = createRequire(path.join(path.resolve(root), 'package.json'));
const validator = require('gltf-validator');
const file = process.argv[2];
const data = await readFile(file);
const report = await validator.validateBytes(new Uint8Array(data), {
  uri: path.basename(file),
  maxIssues: 1000,
  externalResourceFunction: async (uri) =>
    new Uint8Array(await readFile(path.join(path.dirname(file), decodeURIComponent(uri)))),
});
const errors = report.issues.messages.filter((m) => m.severity === 0);
console.log(JSON.stringify({ errors: report.issues.numErrors, warnings: report.issues.numWarnings, first_errors: errors.slice(0, 10) }));
process.exit(report.issues.numErrors > 0 ? 1 : 0);
