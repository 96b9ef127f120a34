// A small JavaScript stand-in for the wasm package (www/pkg/cubecorr.js), implementing the API of
// notes WASM_API (the contract of src/wasm.rs) crudely: nearest-vertex matching of normalised positions, no
// sphere map. It exists only so that the front end can be developed and its UI tested while the real wasm build
// is not available: `CUBECORR_MOCK_PKG=1 scripts/build-web.sh`. Never shipped, never used by `npm test`.

export default async function init() { /* nothing to load */ }

export function version() { return '0.0.0-mock'; }

function icosphere(subdiv) {
  const t = (1 + Math.sqrt(5)) / 2;
  let v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
    [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]].map(normalize);
  let f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6],
    [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]];
  for (let s = 0; s < subdiv; s++) {
    const cache = new Map();
    const mid = (a, b) => {
      const k = a < b ? `${a},${b}` : `${b},${a}`;
      if (!cache.has(k)) { v.push(normalize(v[a].map((x, i) => (x + v[b][i]) / 2))); cache.set(k, v.length - 1); }
      return cache.get(k);
    };
    const nf = [];
    for (const [a, b, c] of f) { const ab = mid(a, b), bc = mid(b, c), ca = mid(c, a); nf.push([a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]); }
    f = nf;
  }
  return { v, f };
}
function normalize(p) { const l = Math.hypot(...p); return p.map((x) => x / l); }

const SAMPLES = {
  'blob-rest': (p) => [p[0] * 1.6, p[1], p[2] * 0.8],
  'blob-walk': (p) => [p[0] * 1.5 + 0.2 * p[1] * p[1], p[1] * 1.1, p[2] * 0.8 + 0.3 * Math.max(0, p[0]) ** 2],
  'blob-ball': (p) => p,
};
export function sampleNames() { return Object.keys(SAMPLES); }
export function samplePair() { return ['blob-rest', 'blob-walk']; }

export class Mesh {
  constructor(v, f) { this.v = v; this.f = f; }
  static fromBytes(bytes, fileName) {
    const text = new TextDecoder().decode(bytes);
    const v = [], f = [];
    for (const line of text.split(/\r?\n/)) {
      const p = line.trim().split(/\s+/);
      if (p[0] === 'v') v.push(p.slice(1, 4).map(Number));
      else if (p[0] === 'f') {
        const ids = p.slice(1).map((s) => parseInt(s, 10) - 1);
        for (let i = 1; i + 1 < ids.length; i++) f.push([ids[0], ids[i], ids[i + 1]]);
      }
    }
    if (!/\.obj$/i.test(fileName)) throw new Error(`unsupported format: ${fileName} (the mock reads OBJ only)`);
    if (v.length < 4 || f.length < 4) throw new Error('empty mesh: no triangles');
    const edges = new Map();
    for (const t of f) for (let i = 0; i < 3; i++) {
      const a = t[i], b = t[(i + 1) % 3];
      if (a < 0 || a >= v.length || b < 0 || b >= v.length) throw new Error(`face index out of range: ${Math.max(a, b) + 1}`);
      const k = a < b ? `${a},${b}` : `${b},${a}`;
      edges.set(k, (edges.get(k) || 0) + 1);
    }
    const boundary = [...edges.values()].filter((c) => c === 1).length;
    if (boundary) throw new Error(`open mesh: ${boundary} boundary edges`);
    return new Mesh(v, f);
  }
  static sample(name) {
    const fn = SAMPLES[name];
    if (!fn) throw new Error(`unknown sample: ${name}`);
    const { v, f } = icosphere(4);
    return new Mesh(v.map(fn), f);
  }
  get vertexCount() { return this.v.length; }
  get faceCount() { return this.f.length; }
  positions() { return Float32Array.from(this.v.flat()); }
  indices() { return Uint32Array.from(this.f.flat()); }
  infoJson() { return JSON.stringify({ vertices: this.v.length, faces: this.f.length, closed: true, repairs: [] }); }
  toBytes(format) {
    // The mock writes OBJ text whatever the format asked for.
    return new TextEncoder().encode(this.v.map((p) => `v ${p.join(' ')}`).join('\n') + '\n' + this.f.map((t) => `f ${t.map((i) => i + 1).join(' ')}`).join('\n') + '\n');
  }
  free() {}
}

function normalised(m) {
  const n = m.v.length, c = [0, 0, 0];
  for (const p of m.v) for (let i = 0; i < 3; i++) c[i] += p[i] / n;
  let r = 0;
  for (const p of m.v) r = Math.max(r, Math.hypot(p[0] - c[0], p[1] - c[1], p[2] - c[2]));
  return m.v.map((p) => p.map((x, i) => (x - c[i]) / r));
}

function oneWay(a, b, bm, progress, stage) {
  const pa = normalised(a), pb = normalised(b);
  const faceOf = new Uint32Array(b.v.length), corner = new Uint8Array(b.v.length);
  b.f.forEach((t, fi) => t.forEach((vi, k) => { faceOf[vi] = fi; corner[vi] = k; }));
  const faces = new Uint32Array(pa.length), bary = new Float64Array(pa.length * 3), verts = new Uint32Array(pa.length);
  for (let i = 0; i < pa.length; i++) {
    if (i % 256 === 0 && progress(stage, i / pa.length) === false) throw new Error('cancelled');
    let best = 0, bd = Infinity;
    for (let j = 0; j < pb.length; j++) {
      const d = (pa[i][0] - pb[j][0]) ** 2 + (pa[i][1] - pb[j][1]) ** 2 + (pa[i][2] - pb[j][2]) ** 2;
      if (d < bd) { bd = d; best = j; }
    }
    verts[i] = best; faces[i] = faceOf[best]; bary[i * 3 + corner[best]] = 1;
  }
  progress(stage, 1);
  return { faces, bary, verts };
}

export class Correspondence {
  constructor(fw, bw, report) { this.fw = fw; this.bw = bw; this.report = report; }
  forwardFaces() { return this.fw.faces.slice(); }
  forwardBary() { return this.fw.bary.slice(); }
  forwardVertices() { return this.fw.verts.slice(); }
  backwardFaces() { return this.bw.faces.slice(); }
  backwardBary() { return this.bw.bary.slice(); }
  backwardVertices() { return this.bw.verts.slice(); }
  reportJson() { return JSON.stringify(this.report); }
  static fromArrays(ff, fb, bf, bb, _sourceSphere, _targetSphere, src, tgt) {
    const nearest = (faces, bary, m) => Uint32Array.from(faces, (f, i) => {
      const w = [bary[3 * i], bary[3 * i + 1], bary[3 * i + 2]];
      return m.f[f][w.indexOf(Math.max(...w))];
    });
    if (ff.length !== src.vertexCount || bf.length !== tgt.vertexCount) throw new Error('map length does not match the meshes');
    return new Correspondence({ faces: ff, bary: fb, verts: nearest(ff, fb, tgt) }, { faces: bf, bary: bb, verts: nearest(bf, bb, src) }, { flow: { device: 'cpu' }, from: 'arrays' });
  }
  free() {}
}

const KNOWN = new Set(['grid', 'flow', 'levels', 'alpha']);
export function matchMeshes(src, tgt, optionsJson, onProgress) {
  const opts = JSON.parse(optionsJson || '{}');
  for (const k of Object.keys(opts)) if (!KNOWN.has(k)) throw new Error(`unknown option: ${k}`);
  const progress = onProgress || (() => true);
  for (const stage of ['sphere', 'hks', 'align']) {
    for (let i = 0; i <= 10; i++) {
      const t = Date.now() + 20; while (Date.now() < t) { /* pretend to work */ }
      if (progress(stage, i / 10) === false) throw new Error('cancelled');
    }
  }
  const fw = oneWay(src, tgt, tgt, progress, 'flow');
  const bw = oneWay(tgt, src, src, progress, 'maps');
  return new Correspondence(fw, bw, { options: opts, flow: { device: 'cpu' }, seconds: {} });
}

export function evaluate(src, tgt, corr, gtSrc, gtTgt) {
  const n = src.vertexCount;
  const err = new Float64Array(n).fill(NaN);
  let pairs;
  if (gtSrc === undefined) {
    if (src.vertexCount !== tgt.vertexCount) throw new Error('identity ground truth needs equal vertex counts');
    pairs = Array.from({ length: n }, (_, i) => [i, i]);
  } else pairs = Array.from(gtSrc, (s, k) => [s, gtTgt[k]]);
  let area = 0;
  for (const [a, b, c] of tgt.f) {
    const u = tgt.v[b].map((x, i) => x - tgt.v[a][i]), w = tgt.v[c].map((x, i) => x - tgt.v[a][i]);
    area += Math.hypot(u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]) / 2;
  }
  const s = Math.sqrt(area);
  for (const [i, j] of pairs) {
    const f = corr.fw.faces[i], t = tgt.f[f];
    const p = [0, 1, 2].map((d) => t.reduce((acc, vi, k) => acc + corr.fw.bary[3 * i + k] * tgt.v[vi][d], 0));
    err[i] = Math.hypot(...p.map((x, d) => x - tgt.v[j][d])) / s;
  }
  const vals = [...err].filter((x) => !Number.isNaN(x)).sort((a, b) => a - b);
  const q = (p) => vals[Math.min(vals.length - 1, Math.floor(p * vals.length))];
  const cqc = (r) => vals.filter((x) => x <= r).length / vals.length;
  const summary = { count: vals.length, mean: vals.reduce((a, b) => a + b, 0) / vals.length, median: q(0.5), p95: q(0.95), p99: q(0.99), max: vals[vals.length - 1], cqc_025: cqc(0.025), cqc_05: cqc(0.05), cqc_10: cqc(0.1), cqc_area: 0 };
  const rs = Array.from({ length: 51 }, (_, k) => k * 0.005);
  return {
    perVertexError: () => err.slice(),
    summaryJson: () => JSON.stringify(summary),
    cqcSvg: () => `<svg xmlns="http://www.w3.org/2000/svg" width="320" height="200" viewBox="0 0 320 200"><polyline fill="none" stroke="black" points="${rs.map((r) => `${r * 1200 + 10},${190 - cqc(r) * 180}`).join(' ')}"/></svg>`,
    cqcCsv: () => 'radius,fraction\n' + rs.map((r) => `${r},${cqc(r)}`).join('\n') + '\n',
    free() {},
  };
}

export function parseVts(bytes) {
  return Uint32Array.from(new TextDecoder().decode(bytes).split(/\s+/).filter(Boolean).map((s) => parseInt(s, 10) - 1));
}

export function correspondedMesh(src, tgt, corr, format) {
  const v = src.v.map((_, i) => {
    const t = tgt.f[corr.fw.faces[i]];
    return [0, 1, 2].map((d) => t.reduce((acc, vi, k) => acc + corr.fw.bary[3 * i + k] * tgt.v[vi][d], 0));
  });
  return new Mesh(v, src.f).toBytes(format);
}
