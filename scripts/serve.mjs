#!/usr/bin/env node
// A tiny static server for the built site (dist/), bound to 127.0.0.1 only.
//   node scripts/serve.mjs [--root dist] [--port 8080] [--base /]
// --port 0 picks a free port. --base serves the site under a sub-path (e.g. /cubecorr/) to check that it only
// uses relative URLs. Sends application/wasm for .wasm, a Content-Security-Policy header (the page also carries
// the same policy in a meta tag), nosniff, and no-cache. Only GET/HEAD; paths outside the root are refused.
import { createServer } from 'node:http';
import { createReadStream, existsSync, statSync } from 'node:fs';
import { extname, join, normalize, resolve, sep, dirname } from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

export const CSP = [
  "default-src 'none'",
  "script-src 'self' 'wasm-unsafe-eval'",
  "worker-src 'self'",
  "connect-src 'self' https:",
  "img-src 'self' blob: data:",
  "style-src 'self'",
  "base-uri 'none'",
  "form-action 'none'",
  "object-src 'none'",
  "frame-ancestors 'none'",
].join('; ');

const MIME = {
  '.html': 'text/html; charset=utf-8', '.js': 'text/javascript; charset=utf-8', '.mjs': 'text/javascript; charset=utf-8',
  '.css': 'text/css; charset=utf-8', '.wasm': 'application/wasm', '.json': 'application/json', '.map': 'application/json',
  '.svg': 'image/svg+xml', '.png': 'image/png', '.txt': 'text/plain; charset=utf-8', '.obj': 'text/plain; charset=utf-8',
  '.off': 'text/plain; charset=utf-8', '.ply': 'application/octet-stream', '.stl': 'model/stl', '.glb': 'model/gltf-binary',
  '.gltf': 'model/gltf+json', '.vts': 'text/plain; charset=utf-8',
};

/**
 * Starts the server. `extra` maps URL paths (below base) to Buffers, for tests. Resolves to {server, url}.
 */
export function startServer({ root = 'dist', port = 8080, base = '/', extra = {} } = {}) {
  const absRoot = resolve(root);
  if (!base.startsWith('/')) base = `/${base}`;
  if (!base.endsWith('/')) base += '/';
  const server = createServer((req, res) => {
    const headers = { 'Content-Security-Policy': CSP, 'X-Content-Type-Options': 'nosniff', 'Cache-Control': 'no-cache', 'Referrer-Policy': 'no-referrer' };
    if (req.method !== 'GET' && req.method !== 'HEAD') { res.writeHead(405, headers); res.end(); return; }
    let path;
    try { path = decodeURIComponent(new URL(req.url, 'http://x').pathname); } catch (_) { res.writeHead(400, headers); res.end(); return; }
    if (path === base.slice(0, -1)) { res.writeHead(301, { ...headers, Location: base }); res.end(); return; }
    if (!path.startsWith(base)) { res.writeHead(404, headers); res.end('not found'); return; }
    const rel = path.slice(base.length);
    if (Object.prototype.hasOwnProperty.call(extra, `/${rel}`)) {
      const body = extra[`/${rel}`];
      res.writeHead(200, { ...headers, 'Content-Type': MIME[extname(rel)] || 'application/octet-stream', 'Content-Length': body.length });
      res.end(req.method === 'HEAD' ? undefined : body);
      return;
    }
    let file = normalize(join(absRoot, rel));
    if (file !== absRoot && !file.startsWith(absRoot + sep)) { res.writeHead(403, headers); res.end(); return; }
    if (existsSync(file) && statSync(file).isDirectory()) file = join(file, 'index.html');
    if (!existsSync(file) || !statSync(file).isFile()) { res.writeHead(404, headers); res.end('not found'); return; }
    const st = statSync(file);
    res.writeHead(200, { ...headers, 'Content-Type': MIME[extname(file)] || 'application/octet-stream', 'Content-Length': st.size });
    if (req.method === 'HEAD') { res.end(); return; }
    createReadStream(file).pipe(res);
  });
  return new Promise((ok, fail) => {
    server.on('error', fail);
    server.listen(port, '127.0.0.1', () => ok({ server, url: `http://127.0.0.1:${server.address().port}${base}` }));
  });
}

if (import.meta.url === pathToFileURL(process.argv[1] || '').href) {
  const args = process.argv.slice(2);
  const opt = (name, dflt) => { const i = args.indexOf(`--${name}`); return i >= 0 && args[i + 1] !== undefined ? args[i + 1] : dflt; };
  const here = dirname(fileURLToPath(import.meta.url));
  const root = opt('root', join(here, '..', 'dist'));
  if (!existsSync(join(root, 'index.html'))) { console.error(`${root}/index.html not found: run \`npm run build\` first`); process.exit(1); }
  const { url } = await startServer({ root, port: Number(opt('port', process.env.PORT || 8080)), base: opt('base', '/') });
  console.log(`cubecorr is served at ${url}  (Ctrl-C stops)`);
}
