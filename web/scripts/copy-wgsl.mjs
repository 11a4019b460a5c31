// Copy the WGSL programs from the Python package (their one source) into web/wgsl/ for
// `npm pack`; the page loads them unchanged.
import { cpSync, mkdirSync, readdirSync, rmSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const src = join(here, "..", "..", "src", "dropsim", "webgpu", "wgsl");
const dst = join(here, "..", "wgsl");
rmSync(dst, { recursive: true, force: true });
mkdirSync(dst, { recursive: true });
for (const f of readdirSync(src)) if (f.endsWith(".wgsl")) cpSync(join(src, f), join(dst, f));
console.log(`copied the WGSL programs into ${dst}`);
