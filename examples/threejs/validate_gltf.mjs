// Validate glTF/GLB files with the Khronos glTF validator: node validate_gltf.mjs FILE...
// Prints one JSON line per file: {file, errors, warnings, messages}; exit code 1 on errors.
import fs from "fs";
import validator from "gltf-validator";

let bad = 0;
for (const f of process.argv.slice(2)) {
  const r = await validator.validateBytes(new Uint8Array(fs.readFileSync(f)),
                                          { uri: f, maxIssues: 100 });
  const messages = r.issues.messages.filter((m) => m.severity <= 1)
    .map((m) => `${m.code}: ${m.message} ${m.pointer || ""}`);
  console.log(JSON.stringify({ file: f, errors: r.issues.numErrors,
                               warnings: r.issues.numWarnings, messages }));
  if (r.issues.numErrors) bad = 1;
}
process.exit(bad);
