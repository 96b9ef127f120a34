// Session files: one JSON document holding the meshes (sample names, or PLY bytes in base64), the options, the
// maps (typed arrays as little-endian base64), the ground truth and the view. Opening one needs no network.

const FORMAT = 'cubecorr-session';

function toBase64(bytes) {
  let s = '';
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  return btoa(s);
}
function fromBase64(text) {
  const s = atob(text);
  const out = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
  return out;
}
const LITTLE = new Uint8Array(new Uint16Array([1]).buffer)[0] === 1;
function packArray(a) {
  if (!LITTLE) throw new Error('big-endian hosts are not supported');
  return toBase64(new Uint8Array(a.buffer, a.byteOffset, a.byteLength));
}
function unpackArray(text, Type, name) {
  if (typeof text !== 'string') throw new Error(`session: missing ${name}`);
  const bytes = fromBase64(text);
  if (bytes.byteLength % Type.BYTES_PER_ELEMENT) throw new Error(`session: ${name} has a bad length`);
  return new Type(bytes.buffer, 0, bytes.byteLength / Type.BYTES_PER_ELEMENT);
}

/** Encodes a session as a JSON Blob. */
export function encode({ meshes, options, corr, gt, camera, pick }) {
  const m = {};
  for (const [slot, v] of Object.entries(meshes)) {
    m[slot] = v.sample ? { sample: v.sample } : { fileName: v.fileName, originalName: v.originalName, bytes: toBase64(v.bytes) };
  }
  const doc = {
    format: FORMAT, version: 1, meshes: m, options,
    maps: corr ? {
      forwardFaces: packArray(corr.forwardFaces), forwardBary: packArray(corr.forwardBary),
      backwardFaces: packArray(corr.backwardFaces), backwardBary: packArray(corr.backwardBary),
      sourceSphere: corr.sourceSphere && corr.sourceSphere.length ? packArray(corr.sourceSphere) : null,
      targetSphere: corr.targetSphere && corr.targetSphere.length ? packArray(corr.targetSphere) : null,
    } : null,
    groundTruth: { src: gt.src ? packArray(gt.src) : null, tgt: gt.tgt ? packArray(gt.tgt) : null },
    view: { camera, pick },
  };
  return new Blob([JSON.stringify(doc)], { type: 'application/json' });
}

/** Decodes a session file's text; throws an Error with a one-line reason when it is not one. */
export function decode(text) {
  let doc;
  try { doc = JSON.parse(text); } catch (_) { throw new Error('not a JSON file'); }
  if (!doc || doc.format !== FORMAT) throw new Error('not a cubecorr session file');
  if (doc.version !== 1) throw new Error(`unsupported session version ${doc.version}`);
  const meshes = {};
  for (const slot of ['src', 'tgt']) {
    const v = doc.meshes && doc.meshes[slot];
    if (!v) throw new Error(`session: no ${slot} mesh`);
    if (typeof v.sample === 'string') meshes[slot] = { sample: v.sample };
    else if (typeof v.bytes === 'string') {
      meshes[slot] = { fileName: String(v.fileName || `${slot}.ply`), originalName: String(v.originalName || v.fileName || slot), bytes: fromBase64(v.bytes) };
    } else throw new Error(`session: bad ${slot} mesh`);
  }
  const mp = doc.maps;
  const corr = mp ? {
    forwardFaces: unpackArray(mp.forwardFaces, Uint32Array, 'forwardFaces'), forwardBary: unpackArray(mp.forwardBary, Float64Array, 'forwardBary'),
    backwardFaces: unpackArray(mp.backwardFaces, Uint32Array, 'backwardFaces'), backwardBary: unpackArray(mp.backwardBary, Float64Array, 'backwardBary'),
    sourceSphere: mp.sourceSphere ? unpackArray(mp.sourceSphere, Float64Array, 'sourceSphere') : new Float64Array(0),
    targetSphere: mp.targetSphere ? unpackArray(mp.targetSphere, Float64Array, 'targetSphere') : new Float64Array(0),
  } : null;
  const g = doc.groundTruth || {};
  const gt = { src: g.src ? unpackArray(g.src, Uint32Array, 'ground truth') : null, tgt: g.tgt ? unpackArray(g.tgt, Uint32Array, 'ground truth') : null };
  const view = doc.view || {};
  const pick = view.pick && (view.pick.slot === 'src' || view.pick.slot === 'tgt') && Number.isInteger(view.pick.vertex) ? view.pick : null;
  const camera = Array.isArray(view.camera) && view.camera.length === 6 && view.camera.every(Number.isFinite) ? view.camera : null;
  return { meshes, options: doc.options && typeof doc.options === 'object' ? doc.options : {}, corr, gt, camera, pick };
}
