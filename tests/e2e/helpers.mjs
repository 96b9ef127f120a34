// Shared helpers for the browser end-to-end tests: a static server for dist/ under a sub-path, headless
// Debian Chromium through playwright-core (no browser download), console-error capture, and a tiny PNG decoder
// for reading back screenshots.
import { chromium } from 'playwright-core';
import { mkdtempSync, mkdirSync, rmSync, existsSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { inflateSync } from 'node:zlib';
import { startServer } from '../../scripts/serve.mjs';

export const ROOT = resolve(dirname(fileURLToPath(import.meta.url)), '..', '..');
export const SCREENSHOTS = join(ROOT, 'screenshots');
export const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
export const BASE = '/sub/path/cubecorr/';   // a sub-path, so any absolute URL in the site would break

export const CHROMIUM_ARGS = ['--headless=new', '--no-sandbox', '--enable-unsafe-webgpu', '--disable-background-networking',
  '--disable-component-update', '--disable-sync', '--no-first-run', '--disable-quic',
  // WebGL on SwiftShader in a headless machine without a GPU
  '--enable-unsafe-swiftshader', '--use-angle=swiftshader'];

/** Starts the server on a free port and a browser with a fresh profile. Returns {url, browser, context, close}. */
export async function setup({ extra = {} } = {}) {
  if (!existsSync(join(ROOT, 'dist', 'index.html'))) throw new Error('dist/ is missing: run `npm run build` first');
  const { server, url } = await startServer({ root: join(ROOT, 'dist'), port: 0, base: BASE, extra });
  const profile = mkdtempSync(join(tmpdir(), 'cubecorr-e2e-'));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM, headless: true, args: CHROMIUM_ARGS, ignoreDefaultArgs: ['--headless'],
    viewport: { width: 1280, height: 720 }, acceptDownloads: true,
  });
  mkdirSync(SCREENSHOTS, { recursive: true });
  return {
    url, context,
    async close() {
      await context.close().catch(() => {});
      await new Promise((r) => server.close(r));
      rmSync(profile, { recursive: true, force: true });
    },
  };
}

/** Opens a page and records console errors, page errors and failed requests into `errors`. */
export async function openPage(context, url) {
  const page = await context.newPage();
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => errors.push(`pageerror: ${e.message}`));
  page.on('requestfailed', (r) => errors.push(`requestfailed: ${r.url()} ${r.failure() && r.failure().errorText}`));
  page.requests = [];
  page.on('request', (r) => page.requests.push(r.url()));
  page.errors = errors;
  page.response = await page.goto(url);
  return page;
}

/** Waits until window.cubecorrTest.state is one of `states` (array); returns the state. */
export async function waitState(page, states, timeout = 120000) {
  try {
    await page.waitForFunction((s) => window.cubecorrTest && s.includes(window.cubecorrTest.state), states, { timeout, polling: 100 });
  } catch (e) {
    const diag = await page.evaluate(() => ({ state: window.cubecorrTest && window.cubecorrTest.state, initialUrl: window.cubecorrTest && window.cubecorrTest.initialUrl, nav: performance.getEntriesByType('navigation').map((n) => n.type),
      status: document.getElementById('status') && document.getElementById('status').textContent,
      error: document.getElementById('error') && document.getElementById('error').textContent })).catch((x) => String(x));
    throw new Error(`waiting for state ${states.join('|')}: ${e.message}; page: ${JSON.stringify(diag)}; url ${page.url()}; errors: ${page.errors.join(' | ')}`);
  }
  return page.evaluate(() => window.cubecorrTest.state);
}

export const hooks = (page) => page.evaluate(() => {
  const t = window.cubecorrTest;
  return { state: t.state, mapHash: t.mapHash, matchSeconds: t.matchSeconds, device: t.device, gpu: t.gpu, lastError: t.lastError, pick: t.pick, summary: t.summary, lastLink: t.lastLink, stages: t.stages, matchCount: t.matchCount };
});

/** True when the wasm build's matchMeshes is still a placeholder. */
export const notAssembled = (msg) => typeof msg === 'string' && /not assembled yet/i.test(msg);

// ------------------------------------------------------------------------------------------------ PNG decoding
/** Decodes an 8-bit RGB/RGBA non-interlaced PNG into {width, height, channels, data}. */
export function decodePng(buf) {
  const sig = [137, 80, 78, 71, 13, 10, 26, 10];
  for (let i = 0; i < 8; i++) if (buf[i] !== sig[i]) throw new Error('not a PNG');
  let pos = 8, width = 0, height = 0, depth = 0, type = 0, interlace = 0;
  const idat = [];
  while (pos < buf.length) {
    const len = buf.readUInt32BE(pos), kind = buf.toString('ascii', pos + 4, pos + 8), body = buf.subarray(pos + 8, pos + 8 + len);
    if (kind === 'IHDR') { width = body.readUInt32BE(0); height = body.readUInt32BE(4); depth = body[8]; type = body[9]; interlace = body[12]; }
    else if (kind === 'IDAT') idat.push(body);
    else if (kind === 'IEND') break;
    pos += 12 + len;
  }
  if (depth !== 8 || (type !== 2 && type !== 6) || interlace) throw new Error(`unsupported PNG (depth ${depth}, type ${type})`);
  const ch = type === 6 ? 4 : 3, stride = width * ch;
  const raw = inflateSync(Buffer.concat(idat));
  const data = Buffer.alloc(height * stride);
  for (let y = 0; y < height; y++) {
    const f = raw[y * (stride + 1)], line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let x = 0; x < stride; x++) {
      const a = x >= ch ? data[y * stride + x - ch] : 0, b = y ? data[(y - 1) * stride + x] : 0, c = x >= ch && y ? data[(y - 1) * stride + x - ch] : 0;
      let p;
      if (f === 0) p = 0; else if (f === 1) p = a; else if (f === 2) p = b; else if (f === 3) p = (a + b) >> 1;
      else { const pa = Math.abs(b - c), pb = Math.abs(a - c), pc = Math.abs(a + b - 2 * c); p = pa <= pb && pa <= pc ? a : pb <= pc ? b : c; }
      data[y * stride + x] = (line[x] + p) & 255;
    }
  }
  return { width, height, channels: ch, data };
}

/**
 * Colour statistics of a region of a decoded PNG: how many distinct colours (quantised to 5 bits per channel)
 * differ from the background colour `bg` (RGB) by more than 24 in some channel, and the fraction of such pixels.
 */
export function regionStats(img, x0, x1, bg) {
  const seen = new Set();
  let fg = 0, total = 0;
  for (let y = 0; y < img.height; y++) for (let x = x0; x < x1; x++) {
    const i = (y * img.width + x) * img.channels, r = img.data[i], g = img.data[i + 1], b = img.data[i + 2];
    total++;
    if (Math.abs(r - bg[0]) > 24 || Math.abs(g - bg[1]) > 24 || Math.abs(b - bg[2]) > 24) {
      fg++;
      seen.add(((r >> 3) << 10) | ((g >> 3) << 5) | (b >> 3));
    }
  }
  return { distinct: seen.size, coverage: fg / total };
}
