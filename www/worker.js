// cubecorr Web Worker: owns the wasm module and every Mesh / Correspondence object.
//
// Matching is long, so it runs here and the page stays responsive: matchMeshesAsync (the flow on WebGPU as
// options.flow says: auto = a hardware adapter else the CPU, gpu = any adapter, SwiftShader included) unless
// flow is 'cpu', then the synchronous matchMeshes. The report's flow_device says which ran (the badge). The
// page cancels a run by terminating this worker and starting a fresh one (see main.js); onProgress also
// returns false once a 'cancel' message has been seen, which stops the async path at its next progress
// report (the promise rejects with "cancelled").
//
// Protocol: the page posts {id, op, ...}; the worker answers {id, ok: true, result} or {id, ok: false, error}
// (error is the one-line Error message from wasm), and posts {type: 'progress', id, stage, fraction} while
// matching. Typed arrays in results are transferred.
import init, * as cc from './pkg/cubecorr.js';

const meshes = { src: null, tgt: null };
let corr = null;
let cancelled = false;

const ready = init({ module_or_path: new URL('./cubecorr_bg.wasm', import.meta.url) });

function freeCorr() {
  if (corr) { try { corr.free(); } catch (_) { /* already freed */ } }
  corr = null;
}

function meshResult(m) {
  let info = null;
  try { info = JSON.parse(m.infoJson()); } catch (_) { info = null; }
  return { vertexCount: m.vertexCount, faceCount: m.faceCount, positions: m.positions(), indices: m.indices(), info };
}

function corrArrays(c) {
  let report = null;
  try { report = JSON.parse(c.reportJson()); } catch (_) { report = null; }
  return {
    forwardFaces: c.forwardFaces(), forwardBary: c.forwardBary(), forwardVertices: c.forwardVertices(),
    backwardFaces: c.backwardFaces(), backwardBary: c.backwardBary(), backwardVertices: c.backwardVertices(),
    // #Vs*3 source sphere positions (border-vertex figures); not in every build
    sourceSphere: typeof c.sourceSphere === 'function' ? c.sourceSphere() : new Float64Array(0),
    // #Vt*3 target sphere positions: the seed's border vertices are taken on these
    targetSphere: typeof c.targetSphere === 'function' ? c.targetSphere() : new Float64Array(0),
    report,
  };
}

function transferList(obj) {
  const out = new Set();
  for (const v of Object.values(obj)) if (ArrayBuffer.isView(v)) out.add(v.buffer);
  return [...out];
}

function need(slot) {
  const m = meshes[slot];
  if (!m) throw new Error(`no ${slot === 'src' ? 'source' : 'target'} mesh loaded`);
  return m;
}

const ops = {
  async hello() {
    let gpu = false;
    if (typeof cc.gpuAvailable === 'function') {
      try { gpu = await cc.gpuAvailable(); } catch (_) { gpu = false; }
    }
    return {
      version: cc.version(), sampleNames: cc.sampleNames(), samplePair: cc.samplePair(), gpu,
      hasAsync: typeof cc.matchMeshesAsync === 'function',
    };
  },
  load({ slot, source }) {
    const m = source.kind === 'sample' ? cc.Mesh.sample(source.name) : cc.Mesh.fromBytes(source.bytes, source.fileName);
    if (meshes[slot]) meshes[slot].free();
    meshes[slot] = m;
    freeCorr();
    return meshResult(m);
  },
  async match({ options, id, slowProgressMs }) {
    const src = need('src'), tgt = need('tgt');
    freeCorr();
    cancelled = false;
    const onProgress = (stage, fraction) => {
      postMessage({ type: 'progress', id, stage, fraction });
      if (slowProgressMs) { const t = Date.now() + slowProgressMs; while (Date.now() < t) { /* test hook */ } }
      return !cancelled;
    };
    const json = JSON.stringify(options || {});
    const useAsync = typeof cc.matchMeshesAsync === 'function' && (options || {}).flow !== 'cpu';
    const t0 = performance.now();
    corr = useAsync ? await cc.matchMeshesAsync(src, tgt, json, onProgress) : cc.matchMeshes(src, tgt, json, onProgress);
    const r = corrArrays(corr);
    r.seconds = (performance.now() - t0) / 1000;
    return r;
  },
  setCorrespondence({ forwardFaces, forwardBary, backwardFaces, backwardBary, sourceSphere, targetSphere }) {
    const src = need('src'), tgt = need('tgt');
    freeCorr();
    // fromArrays(forward faces/bary, backward faces/bary, source sphere #Vs*3, target sphere #Vt*3, src, tgt);
    // either sphere may be empty.
    corr = cc.Correspondence.fromArrays(forwardFaces, forwardBary, backwardFaces, backwardBary,
      sourceSphere || new Float64Array(0), targetSphere || new Float64Array(0), src, tgt);
    return corrArrays(corr);
  },
  evaluate({ gtSrc, gtTgt }) {
    if (!corr) throw new Error('no correspondence yet');
    const ev = cc.evaluate(need('src'), need('tgt'), corr, gtSrc || undefined, gtTgt || undefined);
    try {
      return { perVertexError: ev.perVertexError(), summary: JSON.parse(ev.summaryJson()), cqcSvg: ev.cqcSvg(), cqcCsv: ev.cqcCsv() };
    } finally { ev.free(); }
  },
  parseVts({ bytes }) { return { indices: cc.parseVts(bytes) }; },
  meshBytes({ slot, format }) { return { bytes: need(slot).toBytes(format) }; },
  correspondedMesh({ format }) {
    if (!corr) throw new Error('no correspondence yet');
    return { bytes: cc.correspondedMesh(need('src'), need('tgt'), corr, format) };
  },
};

self.onmessage = async (ev) => {
  const msg = ev.data || {};
  if (msg.op === 'cancel') { cancelled = true; return; }
  const { id, op } = msg;
  try {
    await ready;
    const fn = ops[op];
    if (!fn) throw new Error(`unknown operation ${op}`);
    const result = await fn(msg);
    postMessage({ id, ok: true, result }, transferList(result || {}));
  } catch (e) {
    const message = (e && e.message) ? e.message : String(e);
    postMessage({ id, ok: false, error: message });
  }
};
