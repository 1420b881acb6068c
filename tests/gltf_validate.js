#!/usr/bin/env node
// Validate glTF/GLB files with the official Khronos validator (npm package gltf-validator).
// Usage: node tests/gltf_validate.js FILE...   Prints one JSON object: {"FILE": report, ...}.
// The package is looked up in NODE_PATH, then in .ci/node_modules (where .ci/run installs it).
// Exit code: 0 when every file has 0 errors, 1 when some file has errors, 3 when the
// validator package cannot be loaded.
'use strict';
const fs = require('fs');
const path = require('path');

let validator;
for (const where of ['gltf-validator', path.join(__dirname, '..', '.ci', 'node_modules', 'gltf-validator')]) {
  try { validator = require(where); break; } catch (e) { /* try the next place */ }
}
if (!validator) {
  process.stderr.write('gltf-validator is not installed: run ' +
    '`cd .ci && npm install --no-audit --no-fund --prefix . gltf-validator`\n');
  process.exit(3);
}

(async () => {
  const out = {};
  let errors = 0;
  for (const file of process.argv.slice(2)) {
    const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
      uri: path.basename(file), maxIssues: 200,
      // external resources are not used by dtviewer's GLB files
      externalResourceFunction: () => Promise.reject(new Error('no external resources')),
    });
    out[file] = report;
    errors += report.issues.numErrors;
  }
  process.stdout.write(JSON.stringify(out) + '\n');
  process.exit(errors ? 1 : 0);
})().catch((e) => { process.stderr.write(String(e && e.stack || e) + '\n'); process.exit(2); });
