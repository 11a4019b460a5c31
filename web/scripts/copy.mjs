// Copy the page's engine (src/dropsim/webgpu/js/) and the WGSL programs it runs
// (src/dropsim/webgpu/wgsl/) from the Python package, their one source, into web/src/ and
// web/wgsl/ for `npm pack`: the page loads the WGSL files unchanged, and the Python package
// serves the same files to `dropsim view --client`.
import { cpSync, mkdirSync, readdirSync, rmSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const pkg = join(here, "..", "..", "src", "dropsim", "webgpu");
for (const [from, to, ext] of [["js", "src", [".js", ".ts"]], ["wgsl", "wgsl", [".wgsl"]]]) {
  const dst = join(here, "..", to);
  rmSync(dst, { recursive: true, force: true });
  mkdirSync(dst, { recursive: true });
  for (const f of readdirSync(join(pkg, from))) {
    if (ext.some((e) => f.endsWith(e))) cpSync(join(pkg, from, f), join(dst, f));
  }
}
console.log("copied the engine and the WGSL programs into web/src and web/wgsl");
