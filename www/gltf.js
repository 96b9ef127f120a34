// A minimal glTF 2.0 writer (one triangle mesh, optional per-vertex colours), buffer embedded as a data URI, so
// the file stands alone. Used for the corresponded-mesh export, which the wasm writes only as OBJ/OFF/PLY.

function toBase64(bytes) {
  let s = '';
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  return btoa(s);
}

/**
 * positions: #V*3 (Float32Array or numbers), indices: #F*3, colours: #V*3 in [0,1] or null.
 * Returns the glTF JSON text.
 */
export function writeGltf(positions, indices, colours = null, name = 'mesh') {
  const pos = Float32Array.from(positions), idx = Uint32Array.from(indices);
  const col = colours ? Float32Array.from(colours) : null;
  const n = pos.length / 3;
  const min = [Infinity, Infinity, Infinity], max = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < n; i++) for (let d = 0; d < 3; d++) { min[d] = Math.min(min[d], pos[3 * i + d]); max[d] = Math.max(max[d], pos[3 * i + d]); }
  const parts = [pos, idx].concat(col ? [col] : []);
  const total = parts.reduce((a, p) => a + p.byteLength, 0);
  const bytes = new Uint8Array(total);
  const views = [];
  let off = 0;
  for (const p of parts) { bytes.set(new Uint8Array(p.buffer, p.byteOffset, p.byteLength), off); views.push({ buffer: 0, byteOffset: off, byteLength: p.byteLength }); off += p.byteLength; }
  views[0].target = 34962; views[1].target = 34963; if (col) views[2].target = 34962;
  const accessors = [
    { bufferView: 0, componentType: 5126, count: n, type: 'VEC3', min, max },
    { bufferView: 1, componentType: 5125, count: idx.length, type: 'SCALAR' },
  ];
  const attributes = { POSITION: 0 };
  if (col) { accessors.push({ bufferView: 2, componentType: 5126, count: n, type: 'VEC3' }); attributes.COLOR_0 = 2; }
  const doc = {
    asset: { version: '2.0', generator: 'cubecorr web' },
    scene: 0, scenes: [{ nodes: [0] }], nodes: [{ mesh: 0, name }],
    meshes: [{ name, primitives: [{ attributes, indices: 1, mode: 4 }] }],
    buffers: [{ byteLength: total, uri: `data:application/octet-stream;base64,${toBase64(bytes)}` }],
    bufferViews: views, accessors,
  };
  return JSON.stringify(doc);
}
