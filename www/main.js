// cubecorr browser front end: page logic. The wasm lives in worker.js; this file only moves bytes and arrays
// to and from it, draws with viewer.js and keeps the page responsive.
import { Viewer } from './viewer.js';
import { readLink, writeLink, QUARTER_TURN_OPTIONS } from './share.js';
import { fetchLimited, MAX_MESH_BYTES } from './fetch.js';
import * as session from './session.js';
import { writeGltf } from './gltf.js';
import { targetColours, pullBack, errorColours, drawColourBar } from './colour.js';

const $ = (id) => document.getElementById(id);
const SLOTS = ['src', 'tgt'];
const SLOT_NAME = { src: 'source', tgt: 'target' };

// Test and debugging hooks (read by tests/e2e): plain data only.
const test = {
  state: 'starting', mapHash: null, matchSeconds: null, device: null, gpu: null, lastError: null,
  pick: null, summary: null, lastLink: null, matchCount: 0, stages: [],
  slowProgressMs: 0,
};
window.cubecorrTest = test;
// Read the link before anything can rewrite the address bar (the viewer reports its first camera at once).
const initialLink = readLink(window.location);
let addressBarLive = false;
test.forwardFaces = () => (state.corr ? Array.from(state.corr.forwardFaces) : null);

const state = {
  inputs: { src: null, tgt: null },      // {kind:'sample',name} | {kind:'url',url,bytes,fileName} | {kind:'file',name,bytes}
  meshes: { src: null, tgt: null },      // {vertexCount, faceCount, positions, indices, info}
  corr: null,                            // arrays from the worker
  evaluation: null,                      // {perVertexError, summary, cqcSvg, cqcCsv}
  gt: { src: null, tgt: null },          // Uint32Array from .vts
  pick: null,
  tgtColours: null, srcColours: null,
  hello: null,
  pendingView: null,                     // camera/pick from a link, applied after the first match
  missing: { src: null, tgt: null },     // local files a link names but that were never uploaded
};

// ---------------------------------------------------------------------------------------------------- worker
class Engine {
  constructor() { this.start(); }
  start() {
    this.worker = new Worker(new URL('./worker.js', import.meta.url), { type: 'module' });
    this.nextId = 1;
    this.calls = new Map();
    this.worker.onmessage = (ev) => {
      const m = ev.data;
      const call = this.calls.get(m.id);
      if (!call) return;
      if (m.type === 'progress') { if (call.onProgress) call.onProgress(m.stage, m.fraction); return; }
      this.calls.delete(m.id);
      if (m.ok) call.resolve(m.result); else call.reject(new Error(m.error));
    };
    this.worker.onerror = (ev) => {
      ev.preventDefault();
      const err = new Error(`worker failed: ${ev.message || 'could not start (is the wasm built?)'}`);
      for (const c of this.calls.values()) c.reject(err);
      this.calls.clear();
      this.failed = err;
    };
  }
  call(op, args = {}, { onProgress, transfer = [] } = {}) {
    if (this.failed) return Promise.reject(this.failed);
    const id = this.nextId++;
    return new Promise((resolve, reject) => {
      this.calls.set(id, { resolve, reject, onProgress });
      this.worker.postMessage({ ...args, id, op }, transfer);
    });
  }
  /** Stops whatever runs (the worker is terminated) and starts a fresh worker. */
  restart() {
    this.worker.terminate();
    const err = new Error('cancelled');
    for (const c of this.calls.values()) c.reject(err);
    this.calls.clear();
    this.failed = null;
    this.start();
  }
}
const engine = new Engine();

// ---------------------------------------------------------------------------------------------------- ui helpers
function setState(s, text) {
  test.state = s;
  document.body.dataset.state = s;
  if (text !== undefined) $('status').textContent = text;
  const busy = s === 'matching' || s === 'loading' || s === 'starting';
  $('match-btn').disabled = busy || !(state.meshes.src && state.meshes.tgt);
  $('cancel-btn').disabled = !(s === 'matching' || s === 'loading');
  const has = !!state.corr;
  for (const id of ['save-session-btn', 'export-csv-btn', 'export-json-btn', 'export-mesh-btn']) $(id).disabled = busy || !has;
  $('export-cqc-btn').disabled = busy || !state.evaluation;
}

function showError(message) {
  test.lastError = message;
  const el = $('error');
  el.textContent = message;      // never innerHTML: messages may quote file names or URLs
  el.hidden = !message;
}
function clearError() { showError(''); test.lastError = null; }

function showNotice(message) {
  const el = $('notice');
  el.textContent = message || '';
  el.hidden = !message;
}

function describe(input) {
  if (!input) return '';
  if (input.kind === 'sample') return `sample ${input.name}`;
  if (input.kind === 'url') return input.fileName || input.url;
  return input.name;
}

function setInfo(slot) {
  const m = state.meshes[slot];
  const el = $(`${slot}-info`);
  if (!m) { el.textContent = 'not loaded'; return; }
  let text = `${describe(state.inputs[slot])}: ${m.vertexCount} vertices, ${m.faceCount} faces`;
  const repairs = m.info && (m.info.repairs || m.info.repaired);
  if (Array.isArray(repairs) && repairs.length) text += `; repaired: ${repairs.map((r) => (typeof r === 'string' ? r : JSON.stringify(r))).join('; ')}`;
  el.textContent = text;
}

function progressRow(stage) {
  const box = $('progress');
  let row = [...box.children].find((r) => r.dataset.stage === stage);
  if (!row) {
    row = document.createElement('div');
    row.className = 'row';
    row.dataset.stage = stage;
    const name = document.createElement('span');
    name.textContent = stage;
    const bar = document.createElement('progress');
    bar.max = 1; bar.value = 0;
    const pct = document.createElement('span');
    pct.className = 'pct';
    row.append(name, bar, pct);
    box.append(row);
    test.stages.push(stage);
  }
  return row;
}
function setProgress(stage, fraction) {
  const row = progressRow(stage);
  row.querySelector('progress').value = fraction;
  row.querySelector('.pct').textContent = `${Math.round(fraction * 100)}%`;
}

function download(name, data, type) {
  const blob = data instanceof Blob ? data : new Blob([data], { type });
  const a = document.createElement('a');
  a.href = URL.createObjectURL(blob);
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
}

function fnv1a(hash, bytes) {
  let h = hash;
  for (let i = 0; i < bytes.length; i++) { h ^= bytes[i]; h = Math.imul(h, 16777619) >>> 0; }
  return h;
}
function mapHash(c) {
  let h = 2166136261;
  h = fnv1a(h, new Uint8Array(c.forwardFaces.buffer, c.forwardFaces.byteOffset, c.forwardFaces.byteLength));
  h = fnv1a(h, new Uint8Array(c.forwardBary.buffer, c.forwardBary.byteOffset, c.forwardBary.byteLength));
  return h.toString(16).padStart(8, '0');
}

// ---------------------------------------------------------------------------------------------------- options
function readOptions({ forMatch = true } = {}) {
  const opts = { grid: $('opt-grid').value, flow: $('opt-flow').value, refinement: $('opt-refinement').value };
  if ($('opt-turns').value === 'quarter') Object.assign(opts, QUARTER_TURN_OPTIONS);
  const lv = $('opt-levels').value.trim();
  if (lv) {
    const parts = lv.split(/[\s,]+/).filter(Boolean);
    if (!parts.every((p) => /^\d+$/.test(p)) || parts.length === 0) {
      if (forMatch) throw new Error(`levels: expected grid sizes such as 16,32,64,128, got "${lv}"`);
    } else opts.levels = parts.map(Number);
  }
  const al = $('opt-alpha').value.trim();
  if (al) {
    const a = Number(al);
    if (!Number.isFinite(a) || a <= 0) { if (forMatch) throw new Error(`smoothness: expected a positive number, got "${al}"`); } else opts.alpha = a;
  }
  return opts;
}
function writeOptions(o) {
  if (o.grid) $('opt-grid').value = o.grid;
  if (o.flow) $('opt-flow').value = o.flow;
  $('opt-refinement').value = o.refinement === 'none' ? 'none' : 'zoomout';
  $('opt-turns').value = o.quarter_turns === true ? 'quarter' : 'half';
  $('opt-levels').value = o.levels ? o.levels.join(',') : '';
  $('opt-alpha').value = o.alpha !== undefined ? String(o.alpha) : '';
}

// ---------------------------------------------------------------------------------------------------- link
function currentLink() {
  let opts = {};
  try { opts = readOptions({ forMatch: false }); } catch (_) { opts = {}; }
  if (opts.grid === 'cube') delete opts.grid;
  if (opts.flow === 'auto') delete opts.flow;
  if (opts.refinement === 'zoomout') delete opts.refinement;
  const inp = (slot) => state.inputs[slot] || state.missing[slot] || null;
  const hash = writeLink({ src: inp('src'), tgt: inp('tgt'), options: opts, camera: viewer.getCamera(), pick: state.pick });
  const url = new URL(window.location.href);
  url.hash = hash;
  return url.toString();
}
let linkTimer = null;
function updateAddressBar() {
  if (!addressBarLive) return;
  clearTimeout(linkTimer);
  linkTimer = setTimeout(() => {
    const link = currentLink();
    test.lastLink = link;
    try { history.replaceState(null, '', link); } catch (_) { /* some hosts forbid it: harmless */ }
  }, 150);
}
function localNote() {
  const inp = (s) => state.inputs[s] || state.missing[s];
  const local = SLOTS.filter((s) => inp(s) && inp(s).kind === 'file').map((s) => `${SLOT_NAME[s]} "${inp(s).name}"`);
  return local.length ? `Local files are never uploaded: whoever opens this link must load the same ${local.join(' and ')} themselves (or open a saved session file).` : '';
}

// ---------------------------------------------------------------------------------------------------- meshes
async function loadMesh(slot, input) {
  clearError();
  const prev = { input: state.inputs[slot] };
  setState('loading', `loading the ${SLOT_NAME[slot]} mesh…`);
  try {
    let source;
    if (input.kind === 'sample') source = { kind: 'sample', name: input.name };
    else {
      if (input.kind === 'url' && !input.bytes) {
        const { bytes, fileName } = await fetchLimited(input.url, MAX_MESH_BYTES, window.location.href);
        input.bytes = bytes; input.fileName = fileName;
      }
      source = { kind: 'bytes', bytes: input.bytes, fileName: input.kind === 'url' ? input.fileName : input.name };
    }
    const mesh = await engine.call('load', { slot, source });
    state.inputs[slot] = input;
    state.missing[slot] = null;
    state.meshes[slot] = mesh;
    resetCorrespondence();
    viewer.setMesh(slot, mesh.positions, mesh.indices);
    if (slot === 'tgt') state.tgtColours = targetColours(mesh.positions);
    if (slot === 'tgt' && state.tgtColours) viewer.setColours('tgt', state.tgtColours);
    setInfo(slot);
    updateGtStatus();
    setState('ready', 'meshes loaded');
    updateAddressBar();
    return true;
  } catch (e) {
    if (e.message === 'cancelled') return false;
    state.inputs[slot] = prev.input;   // the worker keeps its previous mesh when a load fails
    showError(`Could not load the ${SLOT_NAME[slot]} mesh (${describe(input)}): ${e.message}`);
    setState(state.meshes.src && state.meshes.tgt ? 'ready' : 'error', 'load failed');
    return false;
  }
}

async function reloadSlot(slot) {
  const input = state.inputs[slot];
  if (!input) return;
  const source = input.kind === 'sample' ? { kind: 'sample', name: input.name }
    : { kind: 'bytes', bytes: input.bytes, fileName: input.kind === 'url' ? input.fileName : input.name };
  await engine.call('load', { slot, source });
}

function resetCorrespondence() {
  state.corr = null; state.evaluation = null; state.pick = null; state.srcColours = null;
  test.mapHash = null; test.summary = null; test.pick = null;
  for (const s of SLOTS) viewer.clearMarkers(s);
  $('pick-info').hidden = true;
  $('results').hidden = true;
  $('report').hidden = true;
  $('device-badge').textContent = 'flow: –';
  $('device-badge').className = 'badge';
  setColourBar(null);
  if (state.meshes.src) viewer.setColours('src', new Float32Array(state.meshes.src.positions.length).fill(0.72));
}

// ---------------------------------------------------------------------------------------------------- matching
function findDevice(report) {
  if (!report || typeof report !== 'object') return null;
  for (const k of ['flow_device', 'flowDevice', 'device']) if (typeof report[k] === 'string') return report[k];
  if (report.flow && typeof report.flow === 'object') { const d = findDevice(report.flow); if (d) return d; }
  for (const [k, v] of Object.entries(report)) {
    if (/device/i.test(k) && typeof v === 'string') return v;
    if (v && typeof v === 'object' && !Array.isArray(v)) { const d = findDevice(v); if (d) return d; }
  }
  return null;
}

async function runMatch() {
  if (!state.meshes.src || !state.meshes.tgt) return;
  clearError();
  let options;
  try { options = readOptions(); } catch (e) { showError(e.message); return; }
  $('progress').replaceChildren();
  test.stages = [];
  setState('matching', 'matching…');
  const t0 = performance.now();
  try {
    const corr = await engine.call('match', { options, slowProgressMs: test.slowProgressMs }, { onProgress: setProgress });
    const seconds = (performance.now() - t0) / 1000;
    await applyCorrespondence(corr);
    test.matchSeconds = seconds;
    test.matchCount += 1;
    setState('matched', `matched in ${seconds.toFixed(2)} s`);
    applyPendingView();
    updateAddressBar();
  } catch (e) {
    if (e.message === 'cancelled') return;   // cancel() has already reset the page
    showError(`Matching failed: ${e.message}`);
    setState('error', 'matching failed');
  }
}

async function applyCorrespondence(corr) {
  state.corr = corr;
  test.mapHash = mapHash(corr);
  test.report = corr.report;
  showReport(corr.report);
  const device = findDevice(corr.report);
  test.device = device;
  const badge = $('device-badge');
  badge.textContent = device ? `flow: ${device.toUpperCase()}` : 'flow: ?';
  badge.className = `badge ${device === 'gpu' ? 'gpu' : device === 'cpu' ? 'cpu' : ''}`;
  // Tooltip: the adapter and why the flow ran where it did (flow_notices: auto chose the CPU, or a GPU
  // failure mid-run finished on the CPU). textContent/title only: never HTML.
  const r = corr.report || {};
  const notes = Array.isArray(r.flow_notices) ? r.flow_notices.filter((n) => typeof n === 'string') : [];
  const adapter = typeof r.flow_adapter === 'string' && r.flow_adapter ? `GPU adapter: ${r.flow_adapter}` : '';
  badge.title = ['where the optical flow ran', adapter, ...notes].filter(Boolean).join('\n');
  const tm = state.meshes.tgt;
  state.srcColours = pullBack(state.tgtColours, tm.indices, corr.forwardFaces, corr.forwardBary);
  await evaluateIfPossible();
  recolour();
}

async function cancel() {
  engine.restart();
  $('progress').replaceChildren();
  setState('loading', 'cancelled; restarting the worker…');
  try {
    for (const s of SLOTS) if (state.inputs[s]) await reloadSlot(s);
    setState('cancelled', 'cancelled');
  } catch (e) {
    showError(`Could not restart after cancelling: ${e.message}`);
    setState('error', 'restart failed');
  }
}

// ---------------------------------------------------------------------------------------------------- evaluation
function gtMode() {
  if (state.gt.src && state.gt.tgt) return 'vts';
  const a = state.meshes.src, b = state.meshes.tgt;
  if (a && b && a.vertexCount === b.vertexCount && !state.gt.src && !state.gt.tgt) return 'identity';
  return null;
}
function updateGtStatus() {
  const mode = gtMode();
  $('gt-status').textContent = mode === 'vts' ? `from .vts files (${state.gt.src.length} pairs)`
    : mode === 'identity' ? 'identity (equal vertex counts: vertex i corresponds to vertex i)'
      : (state.gt.src || state.gt.tgt) ? 'load both .vts files' : 'none';
}

async function evaluateIfPossible() {
  const mode = gtMode();
  const opt = $('colour-mode').querySelector('option[value=error]');
  state.evaluation = null; test.summary = null;
  if (!mode || !state.corr) { opt.disabled = true; $('colour-mode').value = 'corr'; $('results').hidden = true; return; }
  try {
    const ev = await engine.call('evaluate', mode === 'vts' ? { gtSrc: state.gt.src, gtTgt: state.gt.tgt } : {});
    state.evaluation = ev;
    test.summary = ev.summary;
    opt.disabled = false;
    showSummary(ev);
  } catch (e) {
    opt.disabled = true;
    showError(`Evaluation failed: ${e.message}`);
  }
}

function fmt(x, digits = 4) { return typeof x === 'number' && Number.isFinite(x) ? x.toFixed(digits) : '–'; }
function showSummary(ev) {
  const s = ev.summary || {};
  const rows = [['matches', s.count], ['mean NGE', fmt(s.mean)], ['median', fmt(s.median)], ['95th pct', fmt(s.p95)],
    ['max', fmt(s.max)], ['CQC @0.025', fmt(s.cqc_025, 3)], ['CQC @0.05', fmt(s.cqc_05, 3)], ['CQC @0.10', fmt(s.cqc_10, 3)],
    ['CQC area', fmt(s.cqc_area, 3)]];
  if (s.border && typeof s.border === 'object') rows.push(['border: matches', s.border.count], ['border: mean NGE', fmt(s.border.mean)]);
  if (typeof s.geodesics === 'string') rows.push(['geodesics', s.geodesics]);
  const dl = $('summary');
  dl.replaceChildren();
  for (const [k, v] of rows) {
    if (v === undefined) continue;
    const dt = document.createElement('dt'); dt.textContent = k;
    const dd = document.createElement('dd'); dd.textContent = String(v ?? '–');
    dl.append(dt, dd);
  }
  const img = $('cqc-img');
  if (img.src) URL.revokeObjectURL(img.src);
  img.src = URL.createObjectURL(new Blob([ev.cqcSvg], { type: 'image/svg+xml' }));
  $('results').hidden = false;
}

function showReport(report) {
  const box = $('report');
  if (!report || typeof report !== 'object' || Object.keys(report).length === 0) { box.hidden = true; return; }
  const lines = [];
  if (report.flow_device) lines.push(`flow device: ${report.flow_device}`);
  if (typeof report.flow_adapter === 'string' && report.flow_adapter) lines.push(`GPU adapter: ${report.flow_adapter}`);
  if (Array.isArray(report.flow_solves)) lines.push(`flow solves (GPU, CPU): ${report.flow_solves.join(', ')}`);
  if (Array.isArray(report.flow_notices)) for (const n of report.flow_notices) lines.push(`flow notice: ${n}`);
  if (Array.isArray(report.sizes)) lines.push(`sizes (vertices, faces): ${report.sizes.map((s) => s.join(', ')).join(' / ')}`);
  if (Array.isArray(report.stage_seconds)) for (const [n, s] of report.stage_seconds) lines.push(`${n}: ${Number(s).toFixed(2)} s`);
  if (Array.isArray(report.candidates) && report.candidates.length > 0) {
    const c = report.candidates, count = (f) => c.filter(f).length;
    const kept = c[report.chosen];
    const kind = !kept ? '' : kept.quarter_turn ? ' (a quarter turn)' : kept.half_turn ? ' (a half turn)' : '';
    lines.push(`rotation candidates registered: ${c.length} (${count((x) => x.half_turn)} half turns, ${count((x) => x.quarter_turn)} quarter turns); kept #${report.chosen}${kind}`);
    // close calls scored again from nudged rotations (MatchOptions::selection_nudges); NaN arrives as null
    const nudged = c.map((x, i) => [i, x]).filter(([, x]) => typeof x.nudged_curvature_correlation === 'number');
    if (nudged.length > 0) {
      const n = report.options && report.options.selection_nudges;
      const shown = nudged.map(([i, x]) => `#${i} ${Number(x.curvature_correlation).toFixed(4)} -> ${x.nudged_curvature_correlation.toFixed(4)}`);
      lines.push(`close candidates scored again from ${n} nudged copies each (score -> mean): ${shown.join(', ')}`);
    }
    if (report.selection_tie === true) lines.push('the nudged means tied: the candidate of least extremity mismatch was kept');
  }
  if (report.half_turns_dropped > 0) lines.push(`turns dropped by the first gate: ${report.half_turns_dropped}`);
  if (report.quarter_turn_refused === true) lines.push('quarter turn refused: the curvature preferred it, the geodesic distortion of its maps did not');
  const b = report.bijectivity;
  if (b && typeof b === 'object') for (const [k, v] of Object.entries(b)) lines.push(`${k}: ${typeof v === 'number' ? v.toPrecision(4) : JSON.stringify(v)}`);
  $('report-text').textContent = lines.join('\n') + '\n\n' + JSON.stringify(report, null, 1);
  box.hidden = false;
}

function setColourBar(range) {
  const bar = $('colour-bar'), labels = $('colour-bar-labels');
  if (!range) { bar.hidden = true; labels.hidden = true; return; }
  drawColourBar(bar);
  $('cb-min').textContent = '0';
  $('cb-max').textContent = `${range.toPrecision(2)} NGE`;
  bar.hidden = false; labels.hidden = false;
}

function recolour() {
  if (state.tgtColours) viewer.setColours('tgt', state.tgtColours);
  if ($('colour-mode').value === 'error' && state.evaluation) {
    const { colours, max } = errorColours(state.evaluation.perVertexError);
    viewer.setColours('src', colours);
    setColourBar(max);
  } else {
    if (state.srcColours) viewer.setColours('src', state.srcColours);
    setColourBar(null);
  }
}

// ---------------------------------------------------------------------------------------------------- picking
function pointOn(mesh, face, bary) {
  const p = mesh.positions, ix = mesh.indices, out = [0, 0, 0];
  for (let k = 0; k < 3; k++) {
    const v = ix[3 * face + k];
    for (let d = 0; d < 3; d++) out[d] += bary[k] * p[3 * v + d];
  }
  return out;
}
function vertexOf(mesh, v) { return [mesh.positions[3 * v], mesh.positions[3 * v + 1], mesh.positions[3 * v + 2]]; }

function pick({ slot, vertex }) {
  const mesh = state.meshes[slot];
  if (!mesh || !(vertex >= 0 && vertex < mesh.vertexCount)) return;
  const other = slot === 'src' ? 'tgt' : 'src';
  for (const s of SLOTS) viewer.clearMarkers(s);
  viewer.addMarker(slot, vertexOf(mesh, vertex), 0xffffff);
  state.pick = { slot, vertex };
  const info = $('pick-info');
  let text = `${SLOT_NAME[slot]} vertex ${vertex}`;
  let match = null;
  if (state.corr) {
    const faces = slot === 'src' ? state.corr.forwardFaces : state.corr.backwardFaces;
    const bary = slot === 'src' ? state.corr.forwardBary : state.corr.backwardBary;
    const nearest = slot === 'src' ? state.corr.forwardVertices : state.corr.backwardVertices;
    const f = faces[vertex];
    const b = [bary[3 * vertex], bary[3 * vertex + 1], bary[3 * vertex + 2]];
    const point = pointOn(state.meshes[other], f, b);
    viewer.addMarker(other, point, 0xff2bd6);
    match = { slot: other, face: f, bary: b, point, nearestVertex: nearest[vertex] };
    text += ` ↦ ${SLOT_NAME[other]} face ${f} (${b.map((x) => x.toFixed(3)).join(', ')}), nearest vertex ${nearest[vertex]}`;
  } else text += ' (match first to see its correspondent)';
  info.textContent = text;
  info.hidden = false;
  test.pick = { slot, vertex, match };
  updateAddressBar();
}

function applyPendingView() {
  const pv = state.pendingView;
  if (!pv) return;
  state.pendingView = null;
  if (pv.camera) viewer.setCamera(pv.camera);
  if (pv.pick) pick(pv.pick);
}

// ---------------------------------------------------------------------------------------------------- export/session
function mapsCsv() {
  const c = state.corr;
  const lines = ['direction,vertex,face,b0,b1,b2,nearest_vertex'];
  const add = (dir, faces, bary, verts) => {
    for (let i = 0; i < faces.length; i++) lines.push(`${dir},${i},${faces[i]},${bary[3 * i]},${bary[3 * i + 1]},${bary[3 * i + 2]},${verts[i]}`);
  };
  add('forward', c.forwardFaces, c.forwardBary, c.forwardVertices);
  add('backward', c.backwardFaces, c.backwardBary, c.backwardVertices);
  return lines.join('\n') + '\n';
}
function mapsJson() {
  const c = state.corr;
  return JSON.stringify({
    format: 'cubecorr-maps', version: 1,
    source: { name: describe(state.inputs.src), vertexCount: state.meshes.src.vertexCount },
    target: { name: describe(state.inputs.tgt), vertexCount: state.meshes.tgt.vertexCount },
    forward: { faces: Array.from(c.forwardFaces), bary: Array.from(c.forwardBary), vertices: Array.from(c.forwardVertices) },
    backward: { faces: Array.from(c.backwardFaces), bary: Array.from(c.backwardBary), vertices: Array.from(c.backwardVertices) },
    report: c.report,
  });
}

async function saveSession() {
  try {
    const meshes = {};
    for (const s of SLOTS) {
      const inp = state.inputs[s];
      if (inp.kind === 'sample') meshes[s] = { sample: inp.name };
      else {
        const { bytes } = await engine.call('meshBytes', { slot: s, format: 'ply' });
        meshes[s] = { fileName: `${describe(inp).replace(/\.[^./]*$/, '')}.ply`, originalName: describe(inp), bytes };
      }
    }
    let options = {};
    try { options = readOptions({ forMatch: false }); } catch (_) { options = {}; }
    const blob = session.encode({ meshes, options, corr: state.corr, gt: state.gt, camera: viewer.getCamera(), pick: state.pick });
    download('cubecorr-session.json', blob, 'application/json');
  } catch (e) { showError(`Could not save the session: ${e.message}`); }
}

async function openSession(file) {
  clearError();
  try {
    if (file.size > MAX_MESH_BYTES * 3) throw new Error(`file too large (${file.size} bytes)`);
    const s = session.decode(await file.text());
    writeOptions(s.options || {});
    for (const slot of SLOTS) {
      const m = s.meshes[slot];
      const input = m.sample ? { kind: 'sample', name: m.sample } : { kind: 'file', name: m.fileName, bytes: m.bytes };
      if (!(await loadMesh(slot, input))) return;
      if (!m.sample) state.inputs[slot].name = m.originalName || m.fileName;
      setInfo(slot);
    }
    state.gt = { src: s.gt.src || null, tgt: s.gt.tgt || null };
    updateGtStatus();
    if (s.corr) {
      const corr = await engine.call('setCorrespondence', s.corr);
      await applyCorrespondence(corr);
      setState('matched', 'session opened');
    }
    if (s.camera) viewer.setCamera(s.camera);
    if (s.pick) pick(s.pick);
    updateAddressBar();
  } catch (e) {
    showError(`Could not open the session file: ${e.message}`);
    setState(state.meshes.src && state.meshes.tgt ? 'ready' : 'error');
  }
}

async function loadVts(slot, file) {
  clearError();
  try {
    if (file.size > MAX_MESH_BYTES) throw new Error('file too large');
    const { indices } = await engine.call('parseVts', { bytes: new Uint8Array(await file.arrayBuffer()) });
    state.gt[slot] = indices;
    updateGtStatus();
    if (state.corr) { await evaluateIfPossible(); recolour(); }
  } catch (e) { showError(`Could not read the ${SLOT_NAME[slot]} .vts file: ${e.message}`); }
}

// ---------------------------------------------------------------------------------------------------- wiring
const viewer = new Viewer($('canvas'), { onPick: pick, onCameraChange: updateAddressBar });
test.viewer = {
  vertexToClient: (slot, v) => viewer.vertexToClient(slot, v),
  camera: () => viewer.getCamera(),
};

async function fileInput(slot, file) {
  if (!file) return;
  if (file.size > MAX_MESH_BYTES) { showError(`The ${SLOT_NAME[slot]} file is too large (${file.size} bytes; limit ${MAX_MESH_BYTES}).`); return; }
  const bytes = new Uint8Array(await file.arrayBuffer());
  if (await loadMesh(slot, { kind: 'file', name: file.name, bytes })) {
    $(`${slot}-sample`).value = '';
    showNotice('');
  }
}

function wire() {
  for (const slot of SLOTS) {
    $(`${slot}-sample`).addEventListener('change', (e) => { if (e.target.value) loadMesh(slot, { kind: 'sample', name: e.target.value }); });
    $(`${slot}-file`).addEventListener('change', (e) => { fileInput(slot, e.target.files[0]); e.target.value = ''; });
  }
  $('gt-src-file').addEventListener('change', (e) => loadVts('src', e.target.files[0]));
  $('gt-tgt-file').addEventListener('change', (e) => loadVts('tgt', e.target.files[0]));
  $('match-btn').addEventListener('click', runMatch);
  $('cancel-btn').addEventListener('click', cancel);
  $('colour-mode').addEventListener('change', recolour);
  for (const id of ['opt-grid', 'opt-flow', 'opt-refinement', 'opt-turns', 'opt-levels', 'opt-alpha']) $(id).addEventListener('change', updateAddressBar);
  $('copy-link-btn').addEventListener('click', async () => {
    const link = currentLink();
    test.lastLink = link;
    const note = localNote();
    try { await navigator.clipboard.writeText(link); showNotice(`Link copied. ${note}`.trim()); } catch (_) {
      showNotice(`Copy this link from the address bar. ${note}`.trim());
    }
    try { history.replaceState(null, '', link); } catch (_) { /* ignore */ }
  });
  $('save-session-btn').addEventListener('click', saveSession);
  $('session-file').addEventListener('change', (e) => { if (e.target.files[0]) openSession(e.target.files[0]); e.target.value = ''; });
  $('export-csv-btn').addEventListener('click', () => download('cubecorr-maps.csv', mapsCsv(), 'text/csv'));
  $('export-json-btn').addEventListener('click', () => download('cubecorr-maps.json', mapsJson(), 'application/json'));
  $('export-cqc-btn').addEventListener('click', () => { if (state.evaluation) download('cubecorr-cqc.svg', state.evaluation.cqcSvg, 'image/svg+xml'); });
  $('export-mesh-btn').addEventListener('click', async () => {
    const format = $('export-mesh-format').value;
    try {
      if (format === 'gltf') {
        // The source connectivity placed on the target by the forward map, coloured by correspondence.
        const c = state.corr, tm = state.meshes.tgt, n = c.forwardFaces.length;
        const pos = new Float32Array(3 * n);
        for (let i = 0; i < n; i++) pos.set(pointOn(tm, c.forwardFaces[i], [c.forwardBary[3 * i], c.forwardBary[3 * i + 1], c.forwardBary[3 * i + 2]]), 3 * i);
        download('corresponded.gltf', writeGltf(pos, state.meshes.src.indices, state.srcColours, 'corresponded'), 'model/gltf+json');
        return;
      }
      const { bytes } = await engine.call('correspondedMesh', { format });
      download(`corresponded.${format}`, bytes, format === 'gltf' ? 'model/gltf+json' : 'application/octet-stream');
    } catch (e) { showError(`Export failed: ${e.message}`); }
  });

  // Drag and drop: the left half of the view takes the source, the right half the target.
  const view = $('view');
  const sideOf = (e) => (e.clientX - view.getBoundingClientRect().left < view.clientWidth / 2 ? 'src' : 'tgt');
  view.addEventListener('dragover', (e) => {
    e.preventDefault();
    const side = sideOf(e);
    $('drop-left').hidden = side !== 'src';
    $('drop-right').hidden = side !== 'tgt';
  });
  view.addEventListener('dragleave', () => { $('drop-left').hidden = true; $('drop-right').hidden = true; });
  view.addEventListener('drop', (e) => {
    e.preventDefault();
    $('drop-left').hidden = true; $('drop-right').hidden = true;
    const file = e.dataTransfer && e.dataTransfer.files[0];
    if (file) fileInput(sideOf(e), file);
  });
}

async function main() {
  wire();
  setState('starting', 'starting the worker…');
  let hello;
  try { hello = await engine.call('hello'); } catch (e) {
    showError(`Could not start the matching engine: ${e.message}`);
    setState('error', 'engine failed to start');
    return;
  }
  state.hello = hello;
  test.gpu = hello.gpu;
  $('version').textContent = `v${hello.version}${hello.gpu ? ' · WebGPU available' : ' · no WebGPU'}`;
  for (const slot of SLOTS) {
    const sel = $(`${slot}-sample`);
    const none = document.createElement('option');
    none.value = ''; none.textContent = '(file)';
    sel.append(none);
    for (const n of hello.sampleNames) { const o = document.createElement('option'); o.value = n; o.textContent = n; sel.append(o); }
  }
  const link = initialLink;
  addressBarLive = true;
  writeOptions(link.options);
  state.pendingView = (link.camera || link.pick) ? { camera: link.camera, pick: link.pick } : null;
  const wanted = {
    src: link.src || { kind: 'sample', name: hello.samplePair[0] },
    tgt: link.tgt || { kind: 'sample', name: hello.samplePair[1] },
  };
  const missing = [];
  let ok = true;
  for (const slot of SLOTS) {
    const w = wanted[slot];
    if (w.kind === 'file') { state.missing[slot] = w; missing.push(`${SLOT_NAME[slot]} "${w.name}"`); continue; }
    if (w.kind === 'sample') $(`${slot}-sample`).value = w.name;
    ok = (await loadMesh(slot, w)) && ok;
  }
  if (missing.length) {
    showNotice(`This link refers to local files that were never uploaded: load the same ${missing.join(' and ')} with the file pickers (or drop them on the view) to reproduce it.`);
  }
  if (!state.meshes.src || !state.meshes.tgt) { setState(test.lastError ? 'error' : 'ready', 'load both meshes, then Match'); return; }
  if (!ok || link.noMatch) { setState('ready', 'press Match'); return; }
  await runMatch();
}

main();
