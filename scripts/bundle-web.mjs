// Bundles the front end into dist/ (a self-contained static site: relative URLs only, no CDN):
//   dist/index.html, dist/www/{main.js, worker.js, ui.css, cubecorr_bg.wasm}
// three.js is bundled from node_modules. CUBECORR_MOCK_PKG=1 bundles tests/e2e/mock-pkg/cubecorr.js in place of
// www/pkg/cubecorr.js (UI development without the wasm; never for release).
import { build } from 'esbuild';
import { copyFileSync, existsSync, mkdirSync, rmSync, statSync, readFileSync } from 'node:fs';
import { gzipSync } from 'node:zlib';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const root = resolve(dirname(fileURLToPath(import.meta.url)), '..');
const out = join(root, 'dist');
const mock = process.env.CUBECORR_MOCK_PKG === '1';
const pkgJs = mock ? join(root, 'tests/e2e/mock-pkg/cubecorr.js') : join(root, 'www/pkg/cubecorr.js');
const pkgWasm = join(root, 'www/pkg/cubecorr_bg.wasm');
if (!existsSync(pkgJs)) {
  console.error('www/pkg/cubecorr.js is missing: run `npm run build:wasm` first');
  process.exit(1);
}

const pkgAlias = {
  name: 'cubecorr-pkg',
  setup(b) {
    b.onResolve({ filter: /^\.\/pkg\/cubecorr\.js$/ }, () => ({ path: pkgJs }));
  },
};

rmSync(out, { recursive: true, force: true });
mkdirSync(join(out, 'www'), { recursive: true });
await build({
  absWorkingDir: root,
  entryPoints: { main: 'www/main.js', worker: 'www/worker.js' },
  outdir: join(out, 'www'),
  bundle: true,
  format: 'esm',
  target: ['chrome113', 'firefox115', 'safari16.4'],
  minify: true,
  sourcemap: process.env.CUBECORR_SOURCEMAP === '1' ? 'linked' : false,
  legalComments: 'linked',
  plugins: [pkgAlias],
  logLevel: 'warning',
  // worker.js feature-tests optional exports (matchMeshesAsync, gpuAvailable)
  logOverride: { 'import-is-undefined': 'silent' },
});
copyFileSync(join(root, 'index.html'), join(out, 'index.html'));
copyFileSync(join(root, 'www/ui.css'), join(out, 'www/ui.css'));
if (!mock) copyFileSync(pkgWasm, join(out, 'www/cubecorr_bg.wasm'));

const report = (rel) => {
  const p = join(out, rel);
  if (!existsSync(p)) return;
  const raw = statSync(p).size, gz = gzipSync(readFileSync(p), { level: 9 }).length;
  console.log(`[build-web] dist/${rel}: ${raw} bytes raw, ${gz} bytes gzip`);
};
for (const f of ['www/cubecorr_bg.wasm', 'www/main.js', 'www/worker.js', 'www/ui.css', 'index.html']) report(f);
if (mock) console.log('[build-web] MOCK package bundled (tests/e2e/mock-pkg): not the real matcher');
