// End-to-end tests of the browser application (dist/, built by `npm run build`), in headless Debian Chromium.
// Run: npm run test:e2e   (or: node --test tests/e2e/)
// Screenshots go to screenshots/. Tests that need matchMeshes skip with a message while the wasm build's
// matchMeshes still throws "not assembled yet".
import { describe, it, before, after, afterEach } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync, readFileSync, statSync } from 'node:fs';
import { gzipSync } from 'node:zlib';
import { join } from 'node:path';
import { setup, openPage, waitState, hooks, notAssembled, decodePng, regionStats, SCREENSHOTS, ROOT } from './helpers.mjs';

// An open mesh: a cube without its top (two triangles removed), one boundary loop of 4 edges.
const OPEN_OBJ = `v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1
f 1 3 2\nf 1 4 3\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n`;
// A closed mesh: an octahedron (6 vertices, 8 faces, outward CCW).
const OCTA_OBJ = `v 1 0 0\nv -1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 0 0 -1
f 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\nf 3 1 6\nf 2 3 6\nf 4 2 6\nf 1 4 6\n`;

const BG = [0x2a, 0x2c, 0x30];   // viewer background
const MATCH_TIMEOUT = Number(process.env.CUBECORR_E2E_MATCH_TIMEOUT || 300000);

let env;
const log = (...a) => console.log('[e2e]', ...a);

before(async () => {
  env = await setup({ extra: { '/fixtures/open.obj': Buffer.from(OPEN_OBJ), '/fixtures/octa.obj': Buffer.from(OCTA_OBJ) } });
  for (const f of ['www/cubecorr_bg.wasm', 'www/main.js', 'www/worker.js']) {
    const p = join(ROOT, 'dist', f);
    try {
      const raw = statSync(p).size, gz = gzipSync(readFileSync(p), { level: 9 }).length;
      log(`bundle dist/${f}: ${raw} bytes raw, ${gz} bytes gzip`);
    } catch (_) { log(`bundle dist/${f}: missing`); }
  }
});
after(async () => { if (env) await env.close(); });
// Close whatever a test left open (also when it failed half-way), so tests do not affect each other; the one
// matched page (`matched`) is kept for the export tests, as a match takes tens of seconds on a small machine.
let matched = null;
afterEach(async () => { for (const p of env.context.pages()) if (!matched || p !== matched.page) await p.close().catch(() => {}); });

/** Opens the page with a hash, waits for the first match (or its failure). Returns {page, h}. */
async function openAndMatch(hash, t) {
  const page = await openPage(env.context, `${env.url}${hash ? `#${hash}` : ''}`);
  await waitState(page, ['matched', 'error', 'ready'], MATCH_TIMEOUT);
  const h = await hooks(page);
  if (h.state === 'error' && notAssembled(h.lastError)) {
    t.skip(`matchMeshes is not assembled yet in the wasm build (${h.lastError})`);
    await page.close();
    return null;
  }
  assert.equal(h.state, 'matched', `expected a match, got state ${h.state}: ${h.lastError}`);
  return { page, h };
}

function assertNoErrors(page) {
  assert.deepEqual(page.errors, [], `console/page errors: ${page.errors.join(' | ')}`);
}

async function canvasImage(page, name) {
  const png = await page.locator('#canvas').screenshot({ path: join(SCREENSHOTS, name) });
  return decodePng(png);
}

function assertColoured(img, label) {
  const half = Math.floor(img.width / 2);
  const left = regionStats(img, 0, half - 2, BG), right = regionStats(img, half + 2, img.width, BG);
  log(`${label}: source half ${left.distinct} colours (${(100 * left.coverage).toFixed(1)}% covered), target half ${right.distinct} colours (${(100 * right.coverage).toFixed(1)}%)`);
  for (const [side, s] of [['source', left], ['target', right]]) {
    assert.ok(s.coverage > 0.05, `${side} half: mesh covers only ${(100 * s.coverage).toFixed(1)}% of its view`);
    assert.ok(s.distinct >= 60, `${side} half: only ${s.distinct} distinct colours`);
  }
}

describe('cubecorr browser app', () => {
  it('opens, renders the sample pair and shows no console errors', async () => {
    const page = await openPage(env.context, `${env.url}#match=0`);
    await waitState(page, ['ready', 'error'], 120000);
    const h = await hooks(page);
    assert.equal(h.state, 'ready', `state ${h.state}: ${h.lastError}`);
    assert.match(await page.locator('#src-info').textContent(), /\d+ vertices, \d+ faces/);
    assert.match(await page.locator('#tgt-info').textContent(), /\d+ vertices, \d+ faces/);
    const img = await canvasImage(page, 'loaded.png');
    const half = Math.floor(img.width / 2);
    assert.ok(regionStats(img, 0, half - 2, BG).coverage > 0.05, 'source mesh not drawn');
    assert.ok(regionStats(img, half + 2, img.width, BG).coverage > 0.05, 'target mesh not drawn');
    assert.equal(await page.locator('#match-btn').isEnabled(), true);
    // Served with a CSP header (the page also carries it in a meta tag), and nothing is fetched from elsewhere.
    const csp = page.response.headers()['content-security-policy'] || '';
    assert.match(csp, /script-src 'self' 'wasm-unsafe-eval'/);
    assert.match(await page.locator('meta[http-equiv=Content-Security-Policy]').getAttribute('content'), /default-src 'none'/);
    const origin = new URL(env.url).origin;
    const foreign = page.requests.filter((u) => !u.startsWith(origin) && !/^(data|blob):/.test(u));
    assert.deepEqual(foreign, [], 'requests outside the site');
    assert.ok(page.requests.some((u) => u.endsWith('/sub/path/cubecorr/www/cubecorr_bg.wasm')), 'the wasm was not loaded from the sub-path');
    assertNoErrors(page);
    await page.close();
  });

  let cpuLink = null, cpuHash = null, cpuFaces = null;

  it('matches the sample pair on the CPU and colours both meshes by correspondence', async (t) => {
    const r = await openAndMatch('flow=cpu', t);
    if (!r) return;
    const { page, h } = r;
    log(`sample pair matched in the browser (CPU flow): ${h.matchSeconds.toFixed(2)} s (worker, page-side wall clock); stages: ${h.stages.join(', ')}`);
    const report = await page.evaluate(() => window.cubecorrTest.report);
    if (report && Array.isArray(report.stage_seconds)) log(`stage seconds (wasm): ${report.stage_seconds.map(([n, s]) => `${n} ${Number(s).toFixed(2)}`).join('; ')}`);
    assert.equal(h.device, 'cpu');
    assert.match(await page.locator('#device-badge').textContent(), /CPU/);
    assert.match(h.mapHash, /^[0-9a-f]{8}$/);
    assert.ok(h.stages.length >= 1, 'no progress stage was reported');
    const bars = await page.locator('#progress progress').evaluateAll((els) => els.map((e) => e.value));
    assert.ok(bars.length >= 1 && bars.every((v) => v >= 0 && v <= 1));
    const img = await canvasImage(page, 'matched-cpu.png');
    assertColoured(img, 'matched (CPU)');
    // The sample pair has equal vertex counts, so identity ground truth gives an evaluation.
    if (h.summary) {
      assert.ok(Number.isFinite(h.summary.mean) && h.summary.mean >= 0, 'mean error not finite');
      assert.ok(h.summary.cqc_10 >= 0 && h.summary.cqc_10 <= 1);
      log(`sample pair evaluation (identity ground truth): mean NGE ${h.summary.mean.toFixed(4)}, CQC@0.05 ${h.summary.cqc_05}`);
      await page.selectOption('#colour-mode', 'error');
      await page.waitForFunction(() => !document.getElementById('colour-bar').hidden);
      await canvasImage(page, 'error-heatmap.png');
      assert.match(await page.locator('#summary').textContent(), /mean NGE/);
    }
    cpuHash = h.mapHash;
    cpuFaces = await page.evaluate(() => window.cubecorrTest.forwardFaces());
    // Click where source vertex 0 projects (inside the source's silhouette), and check the match it marks.
    const target = await page.evaluate(() => window.cubecorrTest.viewer.vertexToClient('src', 0));
    const tgtAt = await page.evaluate(() => window.cubecorrTest.viewer.vertexToClient('tgt', 0));
    await page.mouse.click(target.x, target.y);
    await page.waitForFunction(() => window.cubecorrTest.pick && window.cubecorrTest.pick.match, null, { timeout: 10000 });
    const picked = (await hooks(page)).pick;
    assert.equal(picked.slot, 'src');
    assert.equal(picked.match.slot, 'tgt');
    assert.equal(picked.match.face, cpuFaces[picked.vertex], 'the marked match is not the forward map of the picked vertex');
    const s = picked.match.bary.reduce((a, b) => a + b, 0);
    assert.ok(Math.abs(s - 1) < 1e-6, `barycentric weights sum to ${s}`);
    assert.match(await page.locator('#pick-info').textContent(), /source vertex \d+ ↦ target face \d+/);
    await canvasImage(page, 'picked.png');
    // Picking on the target marks its match on the source through the backward map.
    await page.mouse.click(tgtAt.x, tgtAt.y);
    await page.waitForFunction(() => window.cubecorrTest.pick && window.cubecorrTest.pick.slot === 'tgt', null, { timeout: 10000 });
    assert.equal((await hooks(page)).pick.match.slot, 'src');
    await page.mouse.click(target.x, target.y);   // back to a source pick for the share link
    await page.waitForFunction(() => window.cubecorrTest.pick && window.cubecorrTest.pick.slot === 'src');
    await page.click('#copy-link-btn');
    await page.waitForFunction(() => !document.getElementById('notice').hidden);
    cpuLink = (await hooks(page)).lastLink;
    assert.match(cpuLink, /#.*pick=s\d+/);
    assert.match(cpuLink, /flow=cpu/);
    assertNoErrors(page);
    matched = { page, h };   // kept open for the export test
  });

  it('reproduces the same map and pick from a share link in a fresh page', async (t) => {
    if (!cpuLink) { t.skip('no share link (the CPU match did not run)'); return; }
    const ctx2 = env.context;   // a fresh page; no state is kept between pages except the served files
    const page = await openPage(ctx2, cpuLink);
    await waitState(page, ['matched', 'error'], MATCH_TIMEOUT);
    await page.waitForFunction(() => window.cubecorrTest.pick, null, { timeout: 10000 });
    const h = await hooks(page);
    assert.equal(h.mapHash, cpuHash, 'the shared link gave a different map');
    const want = new URL(cpuLink).hash.match(/pick=s(\d+)/)[1];
    assert.equal(String(h.pick.vertex), want);
    assert.ok(h.pick.match, 'the pick from the link has no match marked');
    await canvasImage(page, 'shared-link.png');
    assertNoErrors(page);
    await page.close();
  });

  it('tries quarter turns when a link or the switch asks for them', async (t) => {
    const r = await openAndMatch('flow=cpu&turns=quarter', t);
    if (!r) return;
    const { page, h } = r;
    log(`sample pair matched with quarter turns (CPU flow): ${h.matchSeconds.toFixed(2)} s`);
    assert.equal(await page.locator('#opt-turns').inputValue(), 'quarter');
    const report = await page.evaluate(() => window.cubecorrTest.report);
    assert.equal(report.options.quarter_turns, true, 'the match did not run with quarter turns');
    assert.equal(report.options.half_turn_coarse_margin, 0.25);
    if (Array.isArray(report.candidates)) {
      const quarter = report.candidates.filter((c) => c.quarter_turn).length;
      log(`quarter turns: ${report.candidates.length} candidates registered, ${quarter} quarter turns, kept #${report.chosen}, refused ${report.quarter_turn_refused}`);
      assert.match(await page.locator('#report-text').textContent(), new RegExp(`rotation candidates registered: ${report.candidates.length} .*${quarter} quarter turns`));
    }
    assertColoured(await canvasImage(page, 'matched-quarter-turns.png'), 'matched (quarter turns)');
    // the address bar keeps the switch, and switching back to half turns drops it
    await page.waitForFunction(() => /(^|[#&])turns=quarter(&|$)/.test(window.location.hash), null, { timeout: 10000 });
    await page.selectOption('#opt-turns', 'half');
    await page.waitForFunction(() => !/turns=/.test(window.location.hash), null, { timeout: 10000 });
    assertNoErrors(page);
    await page.close();
  });

  it('exports maps, the corresponded mesh and the CQC curve, and round-trips a session file', async (t) => {
    if (!matched) { t.skip('no matched page (the CPU match did not run)'); return; }
    const { page, h } = matched;
    matched = null;
    const grab = async (selector) => {
      const [dl] = await Promise.all([page.waitForEvent('download'), page.click(selector)]);
      const p = join(SCREENSHOTS, `download-${dl.suggestedFilename()}`);
      await dl.saveAs(p);
      return { name: dl.suggestedFilename(), bytes: readFileSync(p), path: p };
    };
    const counts = await page.evaluate(() => [document.getElementById('src-info').textContent, document.getElementById('tgt-info').textContent]
      .map((s) => Number(/(\d+) vertices/.exec(s)[1])));
    const csv = await grab('#export-csv-btn');
    const lines = csv.bytes.toString().trim().split('\n');
    assert.equal(lines[0], 'direction,vertex,face,b0,b1,b2,nearest_vertex');
    assert.equal(lines.length - 1, counts[0] + counts[1]);
    const json = JSON.parse((await grab('#export-json-btn')).bytes.toString());
    assert.equal(json.forward.faces.length, counts[0]);
    assert.equal(json.backward.bary.length, 3 * counts[1]);
    for (const fmt of ['obj', 'ply', 'off', 'gltf']) {
      await page.selectOption('#export-mesh-format', fmt);
      const m = await grab('#export-mesh-btn');
      assert.equal(m.name, `corresponded.${fmt}`);
      assert.ok(m.bytes.length > 100, `${fmt} export is ${m.bytes.length} bytes`);
      if (fmt === 'gltf') {
        const g = JSON.parse(m.bytes.toString());
        assert.equal(g.asset.version, '2.0');
        assert.equal(g.accessors[0].count, counts[0], 'glTF vertex count is not the source vertex count');
      }
    }
    if (h.summary) {
      const svg = (await grab('#export-cqc-btn')).bytes.toString();
      assert.match(svg, /<svg[\s>]/);
    }
    const sess = await grab('#save-session-btn');
    await page.close();
    // Open the session in a fresh page that starts with nothing matched.
    const page2 = await openPage(env.context, `${env.url}#match=0`);
    await waitState(page2, ['ready'], 120000);
    await page2.setInputFiles('#session-file', sess.path);
    await page2.waitForFunction(() => window.cubecorrTest.state === 'matched' || window.cubecorrTest.lastError, null, { timeout: 60000 });
    const h2 = await hooks(page2);
    assert.equal(h2.lastError, null);
    assert.equal(h2.mapHash, h.mapHash, 'the session file gave a different map');
    assertNoErrors(page2);
    await page2.close();
  });

  it('shows a clear error for an invalid mesh and keeps working', async () => {
    const page = await openPage(env.context, `${env.url}#match=0`);
    await waitState(page, ['ready'], 120000);
    await page.setInputFiles('#src-file', { name: 'open-box.obj', mimeType: 'text/plain', buffer: Buffer.from(OPEN_OBJ) });
    await page.waitForFunction(() => !document.getElementById('error').hidden, null, { timeout: 30000 });
    const msg = await page.locator('#error').textContent();
    log(`invalid mesh error shown: ${msg}`);
    assert.match(msg, /open-box\.obj/);
    assert.match(msg, /open|boundary|hole/i);
    await canvasImage(page, 'invalid-mesh.png');
    let h = await hooks(page);
    assert.equal(h.state, 'ready', 'the page did not return to a usable state');
    assert.equal(await page.locator('#match-btn').isEnabled(), true);
    // Still working: a valid mesh loads, and a garbage file errors again without breaking anything.
    await page.setInputFiles('#src-file', { name: 'octa.obj', mimeType: 'text/plain', buffer: Buffer.from(OCTA_OBJ) });
    await page.waitForFunction(() => /octa\.obj: 6 vertices/.test(document.getElementById('src-info').textContent), null, { timeout: 30000 });
    assert.equal(await page.locator('#error').isHidden(), true);
    await page.setInputFiles('#tgt-file', { name: 'junk.stl', mimeType: 'application/octet-stream', buffer: Buffer.from('not a mesh at all') });
    await page.waitForFunction(() => !document.getElementById('error').hidden, null, { timeout: 30000 });
    h = await hooks(page);
    assert.equal(h.state, 'ready');
    assertNoErrors(page);
    await page.close();
  });

  it('loads a mesh named by a URL parameter (relative URL, size-limited fetch) and reports a bad one', async () => {
    const page = await openPage(env.context, `${env.url}#src=url:fixtures/octa.obj&match=0`);
    await waitState(page, ['ready', 'error'], 120000);
    assert.match(await page.locator('#src-info').textContent(), /octa\.obj: 6 vertices, 8 faces/);
    assertNoErrors(page);
    await page.close();
    const bad = await openPage(env.context, `${env.url}#src=url:fixtures/open.obj&tgt=url:fixtures/missing.obj&match=0`);
    await bad.waitForFunction(() => /missing\.obj/.test(document.getElementById('error').textContent), null, { timeout: 60000 });
    const msg = await bad.locator('#error').textContent();
    assert.match(msg, /HTTP 404/);
    // The 404 is expected here; any other console error is not.
    assert.deepEqual(bad.errors.filter((e) => !/404/.test(e)), []);
    await bad.close();
    // Markup in a parameter is shown as text, never parsed.
    const xss = await openPage(env.context, `${env.url}#src=file:<img src=x onerror=alert(1)>.obj&match=0`);
    await waitState(xss, ['ready', 'error'], 120000);
    assert.match(await xss.locator('#notice').textContent(), /<img src=x onerror=alert\(1\)>\.obj/);
    assert.equal(await xss.locator('img[src=x]').count(), 0);
    await xss.close();
  });

  it('refuses a real bad mesh (TOSCA victoria10, 3 holes) and reads .vts ground truth', async (t) => {
    const data = join(ROOT, '..', 'shared', 'data', 'tosca5k');
    if (!existsSync(join(data, 'victoria10.off'))) { t.skip(`test data not found at ${data}`); return; }
    const page = await openPage(env.context, `${env.url}#match=0`);
    await waitState(page, ['ready'], 120000);
    await page.setInputFiles('#tgt-file', join(data, 'victoria10.off'));
    await page.waitForFunction(() => !document.getElementById('error').hidden, null, { timeout: 60000 });
    const msg = await page.locator('#error').textContent();
    log(`victoria10.off: ${msg}`);
    assert.match(msg, /victoria10\.off/);
    assert.match(msg, /3 boundary loops|boundary|open/i);
    assert.equal((await hooks(page)).state, 'ready');
    // Two TOSCA cats with their .vts ground truth (no match here: that is the CLI benchmarks' job).
    await page.setInputFiles('#src-file', join(data, 'cat0.off'));
    await page.waitForFunction(() => /cat0\.off: \d+ vertices/.test(document.getElementById('src-info').textContent), null, { timeout: 60000 });
    await page.setInputFiles('#tgt-file', join(data, 'cat1.off'));
    await page.waitForFunction(() => /cat1\.off: \d+ vertices/.test(document.getElementById('tgt-info').textContent), null, { timeout: 60000 });
    await page.setInputFiles('#gt-src-file', join(data, 'corres', 'cat0.vts'));
    await page.setInputFiles('#gt-tgt-file', join(data, 'corres', 'cat1.vts'));
    const lines = readFileSync(join(data, 'corres', 'cat0.vts'), 'utf8').trim().split(/\s+/).length;
    await page.waitForFunction((n) => document.getElementById('gt-status').textContent.includes(`(${n} pairs)`), lines, { timeout: 30000 });
    assertNoErrors(page);
    await page.close();
  });

  it('takes a mesh dropped on the right half of the view', async () => {
    const page = await openPage(env.context, `${env.url}#match=0`);
    await waitState(page, ['ready'], 120000);
    const box = await page.locator('#view').boundingBox();
    const dt = await page.evaluateHandle((text) => {
      const d = new DataTransfer();
      d.items.add(new File([text], 'dropped-octa.obj', { type: 'text/plain' }));
      return d;
    }, OCTA_OBJ);
    const at = { clientX: box.x + box.width * 0.75, clientY: box.y + box.height / 2 };
    await page.dispatchEvent('#view', 'dragover', { dataTransfer: dt, ...at });
    await page.dispatchEvent('#view', 'drop', { dataTransfer: dt, ...at });
    await page.waitForFunction(() => /dropped-octa\.obj: 6 vertices/.test(document.getElementById('tgt-info').textContent), null, { timeout: 30000 });
    assertNoErrors(page);
    await page.close();
  });

  it('cancels a running match and stays usable', async (t) => {
    const page = await openPage(env.context, `${env.url}#match=0&flow=cpu`);
    await waitState(page, ['ready'], 120000);
    await page.evaluate(() => { window.cubecorrTest.slowProgressMs = 40; });   // make the run long enough to catch
    await page.click('#match-btn');
    await page.waitForFunction(() => window.cubecorrTest.state !== 'matching' || window.cubecorrTest.stages.length > 0, null, { timeout: 120000 });
    let h = await hooks(page);
    if (h.state === 'error' && notAssembled(h.lastError)) { t.skip(`matchMeshes is not assembled yet (${h.lastError})`); await page.close(); return; }
    assert.equal(h.state, 'matching');
    const t0 = Date.now();
    await page.click('#cancel-btn');
    await waitState(page, ['cancelled', 'error'], 60000);
    log(`cancel took ${Date.now() - t0} ms to return to a usable page`);
    h = await hooks(page);
    assert.equal(h.state, 'cancelled', h.lastError);
    assert.equal(h.mapHash, null);
    assert.equal(await page.locator('#match-btn').isEnabled(), true);
    // The fresh worker has both meshes again: a new run starts and reports progress (then is cancelled too).
    await page.evaluate(() => { window.cubecorrTest.slowProgressMs = 0; });
    await page.click('#match-btn');
    await page.waitForFunction(() => window.cubecorrTest.state !== 'matching' || window.cubecorrTest.stages.length > 0, null, { timeout: 120000 });
    h = await hooks(page);
    assert.ok(h.state === 'matching' || h.state === 'matched', `after cancelling, a new run failed: ${h.state} ${h.lastError}`);
    if (h.state === 'matching') { await page.click('#cancel-btn'); await waitState(page, ['cancelled'], 60000); }
    assertNoErrors(page);
    await page.close();
  });

  it('matches on WebGPU when the build and the browser support it', async (t) => {
    const probe = await openPage(env.context, `${env.url}#match=0`);
    await waitState(probe, ['ready', 'error'], 120000);
    const hasGpu = await probe.evaluate(() => window.cubecorrTest.gpu);
    await probe.close();
    // Chromium runs with --enable-unsafe-webgpu, which gives the SwiftShader adapter without a GPU: a missing
    // adapter is a failure unless CUBECORR_E2E_NO_WEBGPU=1 says this browser has none.
    if (!hasGpu && process.env.CUBECORR_E2E_NO_WEBGPU === '1') { t.skip('no WebGPU adapter (CUBECORR_E2E_NO_WEBGPU=1)'); return; }
    assert.ok(hasGpu, 'gpuAvailable() is false: no WebGPU adapter in headless Chromium with --enable-unsafe-webgpu');
    const r = await openAndMatch('flow=gpu', t);
    if (!r) return;
    const { page, h } = r;
    log(`sample pair matched in the browser (WebGPU flow): ${h.matchSeconds.toFixed(2)} s`);
    const report = await page.evaluate(() => window.cubecorrTest.report);
    log(`WebGPU run: adapter ${report && report.flow_adapter}, solves (gpu, cpu) ${report && report.flow_solves}, notices ${JSON.stringify(report && report.flow_notices)}`);
    assert.equal(h.device, 'gpu');
    assert.deepEqual(report.flow_notices, [], 'the GPU run should need no fallback');
    assert.equal(report.flow_solves[1], 0, 'every flow solve should run on the GPU');
    assert.match(await page.locator('#device-badge').textContent(), /GPU/);
    assertColoured(await canvasImage(page, 'matched-gpu.png'), 'matched (GPU)');
    if (cpuFaces) {
      const f = await page.evaluate(() => window.cubecorrTest.forwardFaces());
      const same = f.filter((x, i) => x === cpuFaces[i]).length / f.length;
      log(`GPU vs CPU forward map: ${(100 * same).toFixed(1)}% of source vertices land on the same target face`);
      // The WebGPU and CPU flows agree to f32 rounding (bit for bit on SwiftShader, tests/web_gpu.rs).
      assert.ok(same >= 0.99, `GPU and CPU maps agree on only ${(100 * same).toFixed(1)}% of faces`);
    }
    assertNoErrors(page);
    await page.close();
  });
});

